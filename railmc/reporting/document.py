"""A report as a list of blocks, rendered to Markdown or to a standalone HTML page.

A block is a tuple whose first item names its kind:

- ``("h1", text)``, ``("h2", text)``, ``("h3", text)``: headings;
- ``("p", text)``: a paragraph;
- ``("list", items)``: a bulleted list of texts;
- ``("table", dataframe, show_index)``: a table (the index as the first column when
  ``show_index``);
- ``("figure", stem, caption)``: the figure ``<stem>.png`` with a link to ``<stem>.svg``;
- ``("pre", text)``: preformatted text.

:data:`Block` is the type of a block, for the functions that build them.

Texts may use a little Markdown, which the HTML rendering translates: ```code```,
``**bold**`` and ``[label](target)`` links. The output depends on the blocks alone (no
date, no path), so the same blocks always render to the same bytes.
"""
from __future__ import annotations

import html
import re
from collections.abc import Iterable
from typing import Any, TypeAlias

import numpy as np
import pandas as pd

#: A block (see the module): its kind, then the kind's items, which differ in number and type from kind to kind.
Block: TypeAlias = tuple[Any, ...]

#: Style sheet of the HTML page.
HTML_STYLE = ("body{font-family:sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;line-height:1.4}"
              "table{border-collapse:collapse;margin:1em 0;font-size:90%}th,td{border:1px solid #ccc;padding:3px 8px;"
              "text-align:right;vertical-align:top}th{background:#f0f0f0}td:last-child{text-align:left}"
              "img{max-width:100%}figure{margin:1.5em 0}figcaption{font-style:italic;color:#444}"
              "pre{background:#f6f6f6;padding:0.5em;overflow-x:auto}")


def format_value(value) -> str:
    """A table cell's text.

    Parameters
    ----------
    value : object
        None and NA give an empty cell and ``n/a``; booleans ``yes``/``no``; integers as
        they are; floats with four significant digits (``n/a`` when not finite).

    Returns
    -------
    str
    """
    if value is None:
        return ""
    if value is pd.NA:
        return "n/a"
    if isinstance(value, (bool, np.bool_)):
        return "yes" if value else "no"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        return "n/a" if not np.isfinite(value) else f"{float(value):.4g}"
    return str(value)


def table_cells(df: pd.DataFrame, index: bool = False) -> tuple[list[str], list[list[str]]]:
    """The header and the rows of a table as text (:func:`format_value`).

    Parameters
    ----------
    df : pandas.DataFrame
    index : bool
        Put the index first, headed by its name.

    Returns
    -------
    (header, rows)
        A list of column titles and a list of rows, each a list of cell texts.
    """
    header = ([str(df.index.name or "")] if index else []) + [str(c) for c in df.columns]
    rows = []
    for idx, row in zip(df.index, df.itertuples(index=False)):
        rows.append(([format_value(idx)] if index else []) + [format_value(v) for v in row])
    return header, rows


def markdown_table(df: pd.DataFrame, index: bool = False) -> str:
    """A table in Markdown (pipe table); ``_(none)_`` for an empty one.

    Pipes and backslashes in the cells are escaped and line breaks become ``<br>``.
    """
    if df.empty:
        return "_(none)_"

    def cell(text):
        return text.replace("\\", "\\\\").replace("|", "\\|").replace("\r", "").replace("\n", "<br>")

    header, rows = table_cells(df, index)
    lines = ["| " + " | ".join(cell(h) for h in header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(cell(c) for c in row) + " |" for row in rows]
    return "\n".join(lines)


def html_table(df: pd.DataFrame, index: bool = False) -> str:
    """A table in HTML (escaped cells); an italic ``(none)`` paragraph for an empty one."""
    if df.empty:
        return "<p><em>(none)</em></p>"
    header, rows = table_cells(df, index)
    out = ["<table>", "<thead><tr>" + "".join(f"<th>{html.escape(h)}</th>" for h in header) + "</tr></thead>",
           "<tbody>"]
    for row in rows:
        out.append("<tr>" + "".join(f"<td>{html.escape(c).replace(chr(10), '<br>')}</td>" for c in row) + "</tr>")
    out += ["</tbody>", "</table>"]
    return "\n".join(out)


def inline_html(text: str) -> str:
    """A text's Markdown (```code```, ``**bold**``, ``[label](target)``) as escaped HTML."""
    text = html.escape(text)
    text = re.sub(r"`([^`]+)`", r"<code>\1</code>", text)
    text = re.sub(r"\*\*([^*]+)\*\*", r"<strong>\1</strong>", text)
    return re.sub(r"\[([^\]]+)\]\(([^)\s]+)\)", r'<a href="\2">\1</a>', text)


def render_markdown(blocks: Iterable[Block]) -> str:
    """A list of blocks (see the module) as a Markdown document.

    Parameters
    ----------
    blocks : list of tuple

    Returns
    -------
    str
        The blocks separated by blank lines, ending in a newline.
    """
    out = []
    for kind, *args in blocks:
        if kind in ("h1", "h2", "h3"):
            out.append("#" * int(kind[1]) + " " + args[0])
        elif kind == "p":
            out.append(args[0])
        elif kind == "list":
            out.append("\n".join(f"- {item}" for item in args[0]))
        elif kind == "table":
            out.append(markdown_table(args[0], index=args[1]))
        elif kind == "figure":
            stem, caption = args
            out.append(f"![{caption}]({stem}.png)\n\n_{caption}_ ([SVG]({stem}.svg))")
        elif kind == "pre":
            out.append("```\n" + args[0] + "\n```")
        else:
            raise ValueError(f"unknown block kind {kind!r}")
    return "\n\n".join(out) + "\n"


def render_html(blocks: Iterable[Block], title: str) -> str:
    """A list of blocks (see the module) as a standalone HTML page.

    Parameters
    ----------
    blocks : list of tuple
    title : str
        The page's title (escaped).

    Returns
    -------
    str
        The page, UTF-8 declared, with its style sheet inline (:data:`HTML_STYLE`).
    """
    out = ["<!DOCTYPE html>", '<html lang="en">', "<head>", '<meta charset="utf-8">',
           f"<title>{html.escape(title)}</title>", f"<style>{HTML_STYLE}</style>", "</head>", "<body>"]
    for kind, *args in blocks:
        if kind in ("h1", "h2", "h3"):
            out.append(f"<{kind}>{inline_html(args[0])}</{kind}>")
        elif kind == "p":
            out.append(f"<p>{inline_html(args[0])}</p>")
        elif kind == "list":
            out.append("<ul>" + "".join(f"<li>{inline_html(item)}</li>" for item in args[0]) + "</ul>")
        elif kind == "table":
            out.append(html_table(args[0], index=args[1]))
        elif kind == "figure":
            stem, caption = args
            out.append(f'<figure><img src="{html.escape(stem)}.png" alt="{html.escape(caption)}">'
                       f'<figcaption>{inline_html(caption)} (<a href="{html.escape(stem)}.svg">SVG</a>)'
                       "</figcaption></figure>")
        elif kind == "pre":
            out.append(f"<pre>{html.escape(args[0])}</pre>")
        else:
            raise ValueError(f"unknown block kind {kind!r}")
    out += ["</body>", "</html>"]
    return "\n".join(out) + "\n"

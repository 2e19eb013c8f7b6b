"""Sphinx configuration of railmc's documentation.

Two parts of the site are written here at each build, from their one source, so that
nothing is said twice: the API reference from ``railmc._LAYERS`` (the public names by
layer, documented as ``railmc.<name>``, which stay while the modules behind them move),
and the guide pages from README.md's sections (included, not copied).
"""
from __future__ import annotations

import dataclasses
import inspect
import json
import re
import sys
from pathlib import Path

DOCS = Path(__file__).resolve().parent
ROOT = DOCS.parent
# Document the checkout beside this file, whatever railmc is installed elsewhere.
sys.path.insert(0, str(ROOT))

import railmc  # noqa: E402  (after the path is set)

project = "railmc"
author = "railmc's authors"
release = version = railmc.__version__

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "numpydoc",
    "myst_parser",
]
source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build"]
html_theme = "alabaster"

# No intersphinx: the build runs without a network.
autosummary_generate = False  # the layer pages hold each entry themselves: no stub pages
autodoc_typehints = "none"  # the signatures and the numpydoc sections say it once
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_validation_checks: set[str] = set()
myst_heading_anchors = 3

#: Titles of the layers of ``railmc._LAYERS`` (a layer added there without one is titled by its key).
LAYER_TITLES = {
    "parameters": "Parameters", "errors": "Errors", "model": "Model", "simulation": "Simulation",
    "recordings": "Recordings", "inference": "Inference", "studies": "Studies", "reporting": "Reporting",
}


def _directive(obj) -> str:
    if inspect.isclass(obj) and issubclass(obj, BaseException):
        return "autoexception"
    if inspect.isclass(obj):
        return "autoclass"
    if callable(obj):
        return "autofunction"
    return "autodata"


def _write(path: Path, text: str) -> None:
    """Write ``text`` unless the file already holds it, so that Sphinx rereads only what changed."""
    path.parent.mkdir(parents=True, exist_ok=True)
    if not path.exists() or path.read_text(encoding="utf-8") != text:
        path.write_text(text, encoding="utf-8")


def _remove_others(folder: Path, pattern: str, kept: list[str]) -> None:
    """Remove the pages of an earlier build that no longer have a source (a renamed section or layer)."""
    for page in folder.glob(pattern):
        if page.stem not in kept:
            page.unlink()


def write_api_pages() -> None:
    """One page per layer: a summary table of its public names, then each one's docstring."""
    layers = railmc._LAYERS
    undocumented = sorted(set(railmc.__all__) - {n for names in layers.values() for n in names})
    if undocumented:
        raise RuntimeError(f"railmc.__all__ names missing from railmc._LAYERS: {undocumented}")
    toc = []
    for layer, names in layers.items():
        title = LAYER_TITLES.get(layer, layer.capitalize())
        lines = [title, "=" * len(title), "", ".. currentmodule:: railmc", "", ".. autosummary::", ""]
        lines += [f"   {name}" for name in names]
        lines.append("")
        for name in names:
            lines += [f".. {_directive(getattr(railmc, name))}:: {name}", ""]
        _write(DOCS / "api" / f"{layer}.rst", "\n".join(lines))
        toc.append(f"   {layer}")
    _remove_others(DOCS / "api", "*.rst", [*layers, "index"])
    index = ["API reference", "=============", "",
             "The public names of :mod:`railmc`, by layer. Each is imported from the package itself,",
             "``railmc.<name>``, whichever module defines it.", "",
             ".. toctree::", "   :maxdepth: 1", "", *toc, ""]
    _write(DOCS / "api" / "index.rst", "\n".join(index))


def _slug(title: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", title.lower()).strip("-")


def _include(start_after: str | None, end_before: str | None) -> list[str]:
    lines = ["```{include} ../../README.md", ":relative-images:"]
    if start_after is not None:
        lines.append(f":start-after: {json.dumps(start_after)}")
    if end_before is not None:
        lines.append(f":end-before: {json.dumps(end_before)}")
    return lines + ["```", ""]


def write_guide_pages() -> None:
    """One page per ``##`` section of README.md, its ``###`` sections one level up.

    Each heading of the README is the marker its text is included after, and the next one
    the marker it ends before, so the pages follow the README as it changes.
    """
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    headings = re.findall(r"^(#{2,3}) (.+)$", readme, flags=re.MULTILINE)
    markers = [f"{hashes} {title}" for hashes, title in headings]
    for marker in markers:
        # the include cuts at the marker's first occurrence: it must be the heading's
        if readme.count(marker) != 1:
            raise RuntimeError(f"README.md heading {marker!r} occurs again in its text: it cannot mark a section")
    sections: list[list[str]] = []
    for i, (hashes, title) in enumerate(headings):
        following = markers[i + 1] if i + 1 < len(markers) else None
        if hashes == "##":
            sections.append([title, f"# {title}", ""])
        else:
            sections[-1] += [f"## {title}", ""]
        sections[-1] += _include(markers[i], following)
    toc = []
    for title, *body in sections:
        _write(DOCS / "guide" / f"{_slug(title)}.md", "\n".join(body))
        toc.append(_slug(title))
    _remove_others(DOCS / "guide", "*.md", [*toc, "index"])
    # The study reports under results/, where README.md's links to them lead from a guide
    # page (guide/results/...): a link to the folder rather than an include of each, so that
    # a report's own links to its tables and figures resolve beside it.
    results = DOCS / "guide" / "results"
    if not results.is_symlink():
        results.symlink_to(Path("..", "..", "results"), target_is_directory=True)
    reports = []
    for path in sorted((ROOT / "results").glob("*/*.md")):
        # entries named by their folder too: two reports may share a title (a line and its variant)
        title = re.search(r"^# (.+)$", path.read_text(encoding="utf-8"), flags=re.MULTILINE)
        label = f"{path.parent.name}: {title.group(1)}" if title else path.parent.name
        reports.append(f"{label} <{path.relative_to(ROOT).with_suffix('').as_posix()}>")
    index = ["# Guide", "", "```{toctree}", ":maxdepth: 2", "", *toc, "```", "",
             "The reports of the studies kept in the repository:", "",
             "```{toctree}", ":maxdepth: 1", "", *reports, "```", ""]
    _write(DOCS / "guide" / "index.md", "\n".join(index))


def _rst_text(text: str) -> str:
    """Plain text as reST: inline markup characters and a leading list marker escaped."""
    escaped = re.sub(r"([\\*`|_])", r"\\\1", text)
    return "\\" + escaped if escaped.startswith(("-", "+")) else escaped


def _field_table(app, what, name, obj, options, lines) -> None:
    """Append the fields of a parameter set (default, unit, description) from their metadata.

    The fields' metadata is where railmc keeps each default's unit and meaning; the table
    reads it there instead of a docstring repeating it.
    """
    if what != "class" or not dataclasses.is_dataclass(obj):
        return
    described = [f for f in dataclasses.fields(obj) if "doc" in f.metadata and "unit" in f.metadata]
    if not described:
        return
    lines += ["", ".. rubric:: Fields", "", ".. list-table::", "   :header-rows: 1", "",
              "   * - field", "     - default", "     - unit", "     - meaning"]
    for f in described:
        default = "" if f.default is dataclasses.MISSING else f"``{f.default!r}``"
        lines += [f"   * - ``{f.name}``", f"     - {default}", f"     - {_rst_text(f.metadata['unit'])}",
                  f"     - {_rst_text(f.metadata['doc'])}"]
    lines.append("")


def setup(app):
    write_api_pages()
    write_guide_pages()
    # after numpydoc (priority 500) has turned the docstring into reST
    app.connect("autodoc-process-docstring", _field_table, priority=600)

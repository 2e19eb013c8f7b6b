"""The Python API's words in the command line's messages: its keywords become the sub-command's flags.

The library's errors name what a caller of its functions passes (``split_at_gaps=True``,
``max_gap=``, ``speed_kmh``); the command line reports them as one line naming its own flags
(``--split-at-gaps``, ``--max-gap``, ``--line-speed-kmh``). :func:`cli_message` rewrites a
message for a sub-command: a keyword written ``name=True``, ``name=`` or ``name = value``,
and a bare name with an underscore, become the flag of the sub-command's option of that name
(or of :data:`ALIASES`); quoted text, and names the sub-command has no option for, are left
as they are.
"""
from __future__ import annotations

import argparse
import re

__all__ = ["ALIASES", "TRANSLATED", "cli_message"]

#: API keywords whose option has another name: keyword -> the option's dest.
ALIASES = {"time": "time_column", "acceleration": "acceleration_column", "speed": "speed_column",
           "position": "position_column", "speed_kmh": "line_speed_kmh"}
#: The sub-commands whose messages are rewritten: those that pass the API's errors on.
TRANSLATED = ("infer", "survey", "report", "calibrate")

_QUOTED = re.compile(r"""((?<!\w)'[^']*'(?!\w)|(?<!\w)"[^"]*"(?!\w))""")  # not an apostrophe
_NAME = re.compile(r"(?<![\w.\-/])([a-z][a-z0-9_]*)(=True\b|\s?=\s?)?")


def _flags(parser: argparse.ArgumentParser) -> dict[str, str]:
    return {a.dest: a.option_strings[-1] for a in parser._actions
            if a.option_strings and a.option_strings[-1].startswith("--")}


def _rewrite(text: str, flags: dict[str, str]) -> str:
    def one(match: re.Match) -> str:
        name, keyword = match.group(1), match.group(2)
        dest = name if name in flags else ALIASES.get(name)
        if dest not in flags or (keyword is None and "_" not in name):
            return match.group(0)
        if keyword is None or keyword == "=True":
            return flags[dest]
        return flags[dest] + " "

    return _NAME.sub(one, text)


def cli_message(text: str, parser: argparse.ArgumentParser) -> str:
    """``text`` with the API's keywords written as ``parser``'s flags (see the module)."""
    flags = _flags(parser)
    parts = _QUOTED.split(text)
    out = "".join(part if i % 2 else _rewrite(part, flags) for i, part in enumerate(parts))
    out = re.sub(r"(--[\w-]+) \(\1\)", r"\1", out)  # "--overwrite (overwrite=True)"
    return re.sub(r" +([,;:)]|$)", r"\1", re.sub(r"  +", " ", out)).strip()

"""The ``railmc`` parser and its entry point."""
from __future__ import annotations

import argparse
import os
import sys

from . import calibrate, history, infer, line, simulate, study
from .common import EXIT_BROKEN_PIPE, EXIT_INTERRUPTED, EXIT_USAGE, Interrupted, Parser, UsageError
from .messages import TRANSLATED, cli_message


def build_parser() -> argparse.ArgumentParser:
    from .. import __version__

    parser = Parser(prog="railmc", description="The railmc command line: one sub-command a job.")
    parser.add_argument("--version", action="version", version=f"railmc {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser)
    simulate.add_parser(sub)
    infer.add_parser(sub)
    line.add_survey_parser(sub)
    calibrate.add_parser(sub)
    study.add_parsers(sub)
    history.add_parser(sub)
    return parser


def subparser(parser: argparse.ArgumentParser, command: str) -> argparse.ArgumentParser:
    """The parser of sub-command ``command``."""
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return action.choices[command]


def main(argv=None) -> int:
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # --help, --version, or a usage error already printed on one line
        return exc.code if isinstance(exc.code, int) else EXIT_USAGE
    try:
        return args.func(args)
    except (UsageError, FileNotFoundError) as exc:
        message = str(exc)
        if args.command in TRANSLATED:  # the library's keywords as this sub-command's flags
            message = cli_message(message, subparser(parser, args.command))
        print(f"railmc {args.command}: error: {message}", file=sys.stderr)
        return EXIT_USAGE
    except Interrupted as exc:
        print(f"railmc {args.command}: {exc}", file=sys.stderr)
        return EXIT_INTERRUPTED
    except KeyboardInterrupt:
        print(f"railmc {args.command}: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    except BrokenPipeError:
        # the reader of a piped listing stopped (``railmc history DB | head``): end quietly, as Python's docs advise,
        # with what it read; stdout to devnull so that the interpreter's last flush finds no closed pipe
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return EXIT_BROKEN_PIPE

"""The ``railmc`` command line: one sub-command a job.

Bad input is refused with exit status 2 and one line on stderr naming the field, file or
flag; an option is either used or refused, never taken and ignored; nothing is written over
an existing path without ``--overwrite`` (and never over a job's own input); Ctrl-C stops
with exit status 130 and one line saying what was kept.

One module per family of sub-commands: :mod:`.simulate`, :mod:`.infer` (simulations),
:mod:`.line` (recordings: ``survey`` and the line branches of ``infer``, ``run`` and
``report``), :mod:`.study` (``run``, ``sensitivity``, ``reproduce``, ``report`` of a study),
:mod:`.history` (``history``, and the history options of ``survey``);
:mod:`.methods` holds the table of the inference methods' flags, :mod:`.common` what they share,
:mod:`.messages` the library's keywords spoken as flags in the messages of ``infer``, ``survey`` and ``report``.
"""
from .common import EXIT_BROKEN_PIPE, EXIT_INTERRUPTED, EXIT_USAGE, UsageError
from .parser import build_parser, main

__all__ = ["main", "build_parser", "EXIT_USAGE", "EXIT_INTERRUPTED", "EXIT_BROKEN_PIPE", "UsageError"]

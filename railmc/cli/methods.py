"""The inference methods' options of ``railmc infer``: one table, the flags declared and checked from it."""
from __future__ import annotations

from dataclasses import dataclass, field


def _channel_list(text: str) -> list[str]:
    return [c.strip() for c in text.split(",") if c.strip()]


def _regularisation(text: str):
    try:
        return float(text)
    except ValueError:
        return text


@dataclass(frozen=True)
class MethodOption:
    """A flag of one or more methods: its ``infer`` keyword, how its text is read, and what a recording allows."""

    name: str  #: the keyword of railmc.infer, and the flag's dest
    methods: tuple[str, ...]  #: the methods that take it
    help: str
    parse: object = str  #: text -> value
    choices: tuple | None = None
    #: for a recording: None (any value), or the one value a recording's inference has and why
    recording: tuple | None = field(default=None)

    @property
    def flag(self) -> str:
        return "--" + self.name.replace("_", "-")


def method_option_table() -> tuple[MethodOption, ...]:
    from ..params import ENDS, EVALUATORS

    return (
        MethodOption("evaluator", ("ce",), "ce: how the CE evaluates its candidates (default superposition)",
                     choices=EVALUATORS),
        MethodOption("channels", ("least_squares",),
                     "least_squares: comma-separated channels to stack (default bogie_acceleration)",
                     parse=_channel_list,
                     recording=(["bogie_acceleration"], "a recording holds the one channel bogie_acceleration")),
        MethodOption("ends", ("least_squares",),
                     "least_squares: 'open' (default) or 'known' (the flat lead-out as known: optimistic)",
                     choices=ENDS, recording=("open", "a recording's ends are open: nothing is known beyond it")),
        MethodOption("regularisation", ("least_squares",),
                     "least_squares: ml (default), gcv, discrepancy, or a number", parse=_regularisation),
    )


def add_method_options(p) -> None:
    for option in method_option_table():
        p.add_argument(option.flag, dest=option.name, default=None, choices=option.choices, help=option.help)


def method_options(args, method: str, *, recording: bool = False) -> dict:
    """The method options given, as ``infer`` keywords; refuse those ``method`` (or a recording) does not take."""
    from .common import UsageError

    options = {o.name: o.parse(getattr(args, o.name)) for o in method_option_table()
               if getattr(args, o.name) is not None}
    wrong = [o.flag for o in method_option_table() if o.name in options and method not in o.methods]
    if wrong:
        raise UsageError(f"{', '.join(wrong)} not taken by --method {method}")
    if recording:
        for o in method_option_table():
            if o.recording is not None and o.name in options and options[o.name] != o.recording[0]:
                raise UsageError(f"{o.flag} {getattr(args, o.name)}: {o.recording[1]}")
    return options

"""The inference methods' options of ``railmc infer``, generated from their one declaration.

Each method declares its options once, in its parameter class
(:func:`railmc.params.option_declarations`); every declared option with a command-line help
becomes a flag here, read by the option's own parser and checked by its own check, so the
command line accepts and refuses what :func:`railmc.infer` and study files do.
"""
from __future__ import annotations

#: What a recording's inference allows of an option (it is least squares, with open ends): the one value (None:
#: none), and why. Other options a recording takes are in
#: RECORDING_TAKES; any other given option is refused.
RECORDING_VALUES = {
    "ends": ("open", "a recording's ends are open: nothing is known beyond it"),
}
#: Options passed to every segment of a recording's inference (railmc.LineSettings takes them): ``channels``, of
#: those the recording holds, which each segment stacks (default every one); ``samples`` and
#: ``property_uncertainty``, the posterior draws of each segment.
RECORDING_TAKES = ("regularisation", "channels", "samples", "property_uncertainty")


def flag_options():
    """The declared options that are flags of ``railmc infer``, in the order of :data:`railmc.params.METHODS`."""
    from ..params import option_declarations

    return tuple(o for o in option_declarations() if o.help)


def add_method_options(p) -> None:
    """Add one flag per declared option (``--regularisation``, ``--evaluator``, ...) to ``p``."""
    for option in flag_options():
        p.add_argument(option.flag, *option.former_flags, dest=option.name, default=None,
                       choices=option.choices if option.parser is None else None,
                       help=option.help + (f" (formerly {', '.join(option.former_flags)})" if option.former else ""))


def method_options(args, method: str, *, recording: bool = False) -> dict:
    """The method options given, as ``infer`` keywords; refuse those ``method`` (or a recording) does not take."""
    from .common import UsageError

    given = [o for o in flag_options() if getattr(args, o.name, None) is not None]
    wrong = [o.flag for o in given if o.method != method]
    if wrong:
        raise UsageError(f"{', '.join(wrong)} not taken by --method {method}")
    options = {}
    for o in given:
        text = getattr(args, o.name)
        try:
            options[o.name] = o.parse(text) if o.parser is not None else o.check(text)
        except (TypeError, ValueError) as exc:
            raise UsageError(f"{o.flag} {text}: {exc}") from None
    if recording:
        for name, value in options.items():
            flag = "--" + name.replace("_", "-")
            if name in RECORDING_VALUES:
                if value != RECORDING_VALUES[name][0]:
                    raise UsageError(f"{flag} {getattr(args, name)}: {RECORDING_VALUES[name][1]}")
            elif name not in RECORDING_TAKES:
                raise UsageError(f"{flag} is not taken for a recording: its segments are inferred by least squares "
                                 f"with the options {', '.join('--' + n for n in RECORDING_TAKES)}")
    return options

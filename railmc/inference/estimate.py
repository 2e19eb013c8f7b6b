"""The former home of :func:`railmc.infer`, kept so that its public names import from here as before.

:func:`~railmc.inference.entry.infer` and the method wiring live in :mod:`.entry`, the laying
of a measurement on the believed model in :mod:`.problem` and :mod:`.recording_problem`,
and the methods' options in :mod:`railmc.params`.
"""
from .entry import (
    LS_CHANNEL,
    METHOD_OPTIONS,
    METHODS,
    MIN_INFERRED_LENGTH,
    RECORDING_LEAD_IN,
    SETTLING_LENGTH,
    InferenceProblem,
    check_method_options,
    infer,
    is_recording,
    samples_at_steps,
)

__all__ = ["METHODS", "METHOD_OPTIONS", "LS_CHANNEL", "SETTLING_LENGTH", "RECORDING_LEAD_IN", "MIN_INFERRED_LENGTH",
           "InferenceProblem", "samples_at_steps", "is_recording", "check_method_options", "infer"]

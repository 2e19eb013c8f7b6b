"""The progress callback of railmc's long runs: one signature for studies, lines and sensitivity analyses.

:func:`railmc.run_study`, :func:`railmc.infer_line` (and :func:`~railmc.studies.line_study.run_line_study`)
and :func:`railmc.studies.sensitivity.run_sensitivity` take ``progress``, a :data:`Progress`,
called after each part (a case, a segment, a chunk of model evaluations) finishes, failed
or not::

    def progress(done: int, failed: int, total: int) -> None: ...

``done`` parts of ``total`` have finished, ``failed`` of them failed. ``total`` is the
number of parts of the current batch (a resumed run counts only the parts it runs; a
sensitivity analysis runs one batch per response evaluation, so ``done`` restarts at 1
with each batch).
"""
from __future__ import annotations

import inspect
import warnings
from collections.abc import Callable

__all__ = ["Progress", "as_progress"]

#: ``progress(done, failed, total)``: called as each part of a run finishes (see the module).
Progress = Callable[[int, int, int], None]


def as_progress(callback, what: str) -> Progress | None:
    """``callback`` as a :data:`Progress`; one of the former ``(done, total)`` of ``what`` is wrapped, with a warning.

    Only :func:`railmc.studies.sensitivity.run_sensitivity` called ``(done, total)``; its
    callers move to ``(done, failed, total)``.
    """
    if callback is None:
        return None
    try:
        inspect.signature(callback).bind(0, 0, 0)
        return callback
    except TypeError:
        pass
    except ValueError:  # no signature to read (a builtin): taken as it is
        return callback
    warnings.warn(f"the progress of {what} is called as progress(done, failed, total); a callback of "
                  "(done, total) is deprecated", DeprecationWarning, stacklevel=3)
    return lambda done, failed, total: callback(done, total)

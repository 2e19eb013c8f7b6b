"""How railmc compiles its kernels: one decorator, one set of Numba options, one registry.

Every kernel is a pure function of arrays compiled in nopython mode, cached on disk
(``cache=True``: a worker loads it instead of compiling it again) and releasing the GIL.
:data:`KERNELS` lists them, so that a worker's set-up can load every one up front.
"""
from __future__ import annotations

from collections.abc import Callable

import numba

__all__ = ["kernel", "KERNELS"]

#: Every compiled kernel by name.
KERNELS: dict[str, Callable] = {}


def kernel(func: Callable | None = None, *, fastmath=False):
    """Compile an array function with railmc's Numba options and register it.

    Parameters
    ----------
    func : callable
        A function of numpy arrays and scalars that Numba compiles in nopython mode.
    fastmath : bool or set of str
        Numba's fastmath flags; off unless a kernel's accuracy has been checked with them.
    """

    def wrap(f: Callable) -> Callable:
        compiled = numba.njit(cache=True, nogil=True, fastmath=fastmath)(f)
        KERNELS[f.__name__] = compiled
        return compiled

    return wrap(func) if func is not None else wrap

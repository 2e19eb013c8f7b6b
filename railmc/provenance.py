"""Where a result comes from: package versions, the railmc commit, the CPU, Numba's target, the BLAS.

The paper's CE amplifies round-off along the track, so the same code can give different
numbers on another CPU or BLAS; stores and reports record these so that a reader can tell.
"""
from __future__ import annotations

import functools
import platform
import subprocess
from importlib import metadata
from pathlib import Path
from typing import TypedDict

__all__ = ["PACKAGES", "package_versions", "git_commit", "machine_info", "Provenance", "provenance"]

#: Packages whose versions results depend on.
PACKAGES = ("numpy", "scipy", "numba", "llvmlite", "xarray", "dask", "distributed", "zarr", "pandas", "SALib")


def package_versions() -> dict[str, str]:
    """Versions of railmc and of :data:`PACKAGES`."""
    from . import __version__

    out = {"railmc": __version__}
    for name in PACKAGES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            out[name] = "unknown"
    return out


@functools.lru_cache(maxsize=1)
def git_commit() -> str | None:
    """The last git commit of railmc's code and studies (``+dirty`` when they differ from it), or None.

    The commit that last changed ``railmc/``, ``studies/`` or ``pyproject.toml``, not HEAD:
    committing results made by some code does not change what made them, so a report
    regenerated from unchanged code names the same commit. None when railmc is not run from
    a git checkout (an installed wheel, say).
    """
    root = Path(__file__).resolve().parent.parent
    paths = ["--", "railmc", "studies", "pyproject.toml"]
    try:
        commit = subprocess.run(["git", "-C", str(root), "log", "-1", "--format=%h", "--abbrev=12", *paths],
                                capture_output=True, text=True, timeout=10, check=True).stdout.strip()
        dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no", *paths],
                               capture_output=True, text=True, timeout=10, check=True).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    if not commit:
        return None
    return f"{commit}+dirty" if dirty else commit


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


@functools.lru_cache(maxsize=1)
def machine_info() -> dict[str, str]:
    """The CPU, Numba's compilation target and the BLAS in use (with the kernel set it chose)."""
    import llvmlite.binding as llvm
    import numpy  # noqa: F401  (loads numpy's and scipy's BLAS, both of which railmc uses,
    import scipy.linalg  # noqa: F401  so that every process sees the same libraries)
    from threadpoolctl import threadpool_info

    blas = [f"{p.get('internal_api', '?')} {p.get('version', '?')} ({p.get('architecture', '?')})"
            for p in threadpool_info() if p.get("user_api") == "blas"]
    return {
        "cpu": _cpu_model(),
        "machine": platform.machine(),
        "numba_target": llvm.get_host_cpu_name(),
        "blas": "; ".join(sorted(set(blas))) or "unknown",
        "python": platform.python_version(),
    }


class Provenance(TypedDict):
    """What :func:`provenance` returns."""

    versions: dict[str, str]
    git_commit: str | None
    machine: dict[str, str]


def provenance() -> Provenance:
    """Everything above in one dictionary: ``versions``, ``git_commit`` and ``machine``."""
    return {"versions": package_versions(), "git_commit": git_commit(), "machine": machine_info()}

"""How far a study's results reproduce: the comparison of a store with its round-off twin.

A study's round-off twin is a second store of the same study whose measurements were
perturbed by ``measurement_perturbation`` (a store attribute, e.g. 1e-12) times their std,
made by ``railmc run STUDY --perturb-measurement 1e-12 --out <stem>_roundoff.zarr`` or by
``railmc reproduce STUDY``. The two runs differ only by round-off-sized input, as two
machines (another CPU, Numba target or BLAS) running the same study do; the spread of
their results is the part of a result that round-off decides.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from ..numerics import POSITION_TOLERANCE
from .results import as_results, levels, ok_mask

#: Suffix of the round-off twin's store name: ``<store stem>_roundoff.zarr``.
TWIN_SUFFIX = "_roundoff"
#: Columns of :func:`roundoff_comparison`.
COMPARISON_COLUMNS = ("n", "ssd_mean", "ssd_mean_twin", "ssd_ratio_median", "ssd_ratio_max",
                      "rms_difference_median", "rms_difference_max", "test_max_ratio")


def twin_path(store_path) -> Path:
    """Where the round-off twin of a store lies: ``<store stem>_roundoff.zarr`` beside it."""
    store_path = Path(store_path)
    return store_path.with_name(f"{store_path.stem}{TWIN_SUFFIX}.zarr")


def roundoff_comparison(ds, twin) -> pd.DataFrame:
    """Compare a store with its round-off twin case by case, over the cases ok in both.

    For each case, ``a`` and ``b`` are the SSD errors (mm^2/m) of the store and of the twin,
    ``ratio = max(a / b, b / a)`` (1 when the two agree) and the RMS errors (mm) give
    ``|rms_a - rms_b|``. Cases are matched by uncertainty level and test number.

    Parameters
    ----------
    ds, twin : path or xarray.Dataset
        The store and its twin (made from the same study).

    Returns
    -------
    pandas.DataFrame
        Indexed by ``level`` (the store's levels); columns ``n`` (cases ok in both),
        ``ssd_mean`` and ``ssd_mean_twin`` (mean SSD of each over those cases),
        ``ssd_ratio_median``, ``ssd_ratio_max``, ``rms_difference_median``,
        ``rms_difference_max`` (mm) and ``test_max_ratio`` (the test number of the
        largest ratio; missing when ``n = 0``). A level with no common ok case has NaN.

    Raises
    ------
    ValueError
        The two stores hold different studies (their fingerprints differ).
    """
    ds, twin = as_results(ds), as_results(twin)
    mine, theirs = ds.attrs.get("fingerprint"), twin.attrs.get("fingerprint")
    if mine and theirs and mine != theirs:
        raise ValueError(f"the round-off twin holds another study (fingerprint {theirs}, not {mine})")
    lv, lv_twin = levels(ds), levels(twin)
    tests, tests_twin = np.asarray(ds["test"].values), np.asarray(twin["test"].values)
    ok, ok_twin = ok_mask(ds), ok_mask(twin)
    values = {name: (np.asarray(ds[name].values, dtype=float), np.asarray(twin[name].values, dtype=float))
              for name in ("ssd_error", "rms_error")}
    rows, worst = [], []
    for i, level in enumerate(lv):
        hit = np.flatnonzero(np.isclose(lv_twin, level, rtol=0, atol=POSITION_TOLERANCE))
        a = b = rms_a = rms_b = np.array([])
        common = np.array([], dtype=int)
        if hit.size:
            k = int(hit[0])
            common = np.intersect1d(tests, tests_twin)
            j = np.searchsorted(tests, common)
            j_twin = np.searchsorted(tests_twin, common)
            a, b = values["ssd_error"][0][i, j], values["ssd_error"][1][k, j_twin]
            rms_a, rms_b = values["rms_error"][0][i, j], values["rms_error"][1][k, j_twin]
            keep = ok[i, j] & ok_twin[k, j_twin] & np.isfinite(a) & np.isfinite(b)
            a, b, rms_a, rms_b, common = a[keep], b[keep], rms_a[keep], rms_b[keep], common[keep]
        with np.errstate(divide="ignore", invalid="ignore"):
            ratio = np.where(a == b, 1.0, np.maximum(a / b, b / a))  # two zero SSDs agree
        difference = np.abs(rms_a - rms_b)
        n = int(a.size)
        rows.append({
            "n": n,
            "ssd_mean": float(a.mean()) if n else np.nan,
            "ssd_mean_twin": float(b.mean()) if n else np.nan,
            "ssd_ratio_median": float(np.median(ratio)) if n else np.nan,
            "ssd_ratio_max": float(ratio.max()) if n else np.nan,
            "rms_difference_median": float(np.nanmedian(difference)) if n else np.nan,
            "rms_difference_max": float(np.nanmax(difference)) if n else np.nan,
        })
        worst.append(int(common[np.argmax(ratio)]) if n else pd.NA)
    out = pd.DataFrame(rows, index=pd.Index(lv, name="level"))
    out["test_max_ratio"] = pd.array(worst, dtype="Int64")
    return out[list(COMPARISON_COLUMNS)]

"""Sensitivity of the leading bogie's acceleration to the vehicle and track properties.

Two analyses (paper section 2.3, and more):

- one-at-a-time: every property of Tables 2 and 3 moved by -/+ a step (default 10 %);
  the change of the bogie acceleration over the profiled section as a normalised RMS
  difference ``rms(a - a_nominal) / rms(a_nominal)``, and the elasticity of its RMS
  ``(rms(a+) - rms(a-)) / rms(a_nominal) / (2 step)``; ranked by the mean normalised
  difference;
- global: Sobol first-order and total indices (SALib, Saltelli's sampling) of the same
  normalised difference over the study's selected properties, each uniform within
  ``nominal * (1 -/+ uncertainty)``; optionally of the inference's SSD error itself.

The analysis functions take a response function, so they can be checked on models with
known answers; :func:`run_sensitivity` evaluates the VTI as a Dask sweep of chunks of
parameter sets, with the runner's cluster and worker conventions.
"""
from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import xarray as xr

from ..deprecation import renamed_keywords
from ..inference.uncertainty import PROPERTY_OWNER, property_units
from ..seeding import PURPOSES, SENSITIVITY_KEY, child_seed
from .cluster import CONNECT_TIMEOUT, client_for, map_parts, scatter
from .progress import Progress, as_progress

#: Every property that one-at-a-time moves: Table 2 (less side_fraction) and Table 3.
ALL_PROPERTIES = tuple(PROPERTY_OWNER)
DIRECTIONS = ("-", "+")


def oat(names: Sequence[str], response: Callable[[list[dict]], np.ndarray], step: float = 0.10) -> xr.Dataset:
    """One-at-a-time sensitivity.

    Parameters
    ----------
    names : property names
    response : callable
        Maps a list of ``{name: relative factor}`` changes to an array of
        ``(normalised RMS difference, RMS ratio rms(a)/rms(a_nominal))`` rows.
    step : relative move of each property

    Returns
    -------
    xarray.Dataset over ``property`` and ``direction``: ``oat_rms_difference``,
    ``oat_elasticity``, ``oat_rank`` (1 = most sensitive).
    """
    names = list(names)
    changes = [{name: 1.0 + sign * step} for name in names for sign in (-1.0, 1.0)]
    out = np.asarray(response(changes), dtype=float).reshape(len(names), 2, 2)
    diff, ratio = out[..., 0], out[..., 1]
    elasticity = (ratio[:, 1] - ratio[:, 0]) / (2 * step)
    score = diff.mean(axis=1)
    order = np.argsort(-score, kind="stable")
    rank = np.empty(len(names), dtype=np.int64)
    rank[order] = np.arange(1, len(names) + 1)
    return xr.Dataset(
        {
            "oat_rms_difference": (("property", "direction"), diff,
                                   {"units": "1", "long_name": "normalised RMS change of the bogie acceleration"}),
            "oat_elasticity": ("property", elasticity,
                               {"units": "1", "long_name": "elasticity of the bogie acceleration's RMS"}),
            "oat_rank": ("property", rank, {"long_name": "rank by mean normalised RMS change (1 = most)"}),
        },
        coords={"property": names, "direction": list(DIRECTIONS),
                "owner": ("property", [PROPERTY_OWNER.get(n, "") for n in names])},
        attrs={"step": step},
    )


@renamed_keywords(level="uncertainty")
def sobol(names: Sequence[str], response: Callable[[list[dict]], np.ndarray], uncertainty: float, n_samples: int = 64,
          seed: int = 0, prefix: str = "sobol") -> xr.Dataset:
    """Sobol first-order and total indices of a scalar response over uniform relative factors.

    Each property's factor is uniform in ``[1 - uncertainty, 1 + uncertainty]`` (the keyword
    was ``level``, still taken, deprecated); ``response`` maps a list of ``{name: factor}`` to
    the scalar outputs. Saltelli's sampling, ``n_samples * (D + 2)``
    evaluations, no second-order indices.
    """
    from SALib.analyze import sobol as sobol_analyze
    from SALib.sample import sobol as sobol_sample

    names = list(names)
    problem = {"num_vars": len(names), "names": names, "bounds": [[1 - uncertainty, 1 + uncertainty]] * len(names)}
    X = sobol_sample.sample(problem, n_samples, calc_second_order=False, seed=seed)
    Y = np.asarray(response([dict(zip(names, row)) for row in X]), dtype=float)
    if Y.ndim > 1:
        Y = Y[:, 0]
    # SALib seeds its bootstrap only for a truthy seed (0 would leave it to global state)
    resample_seed = int(child_seed(seed).generate_state(1)[0]) or 1
    Si = sobol_analyze.analyze(problem, Y, calc_second_order=False, seed=resample_seed)
    attrs = {"units": "1"}
    return xr.Dataset(
        {
            f"{prefix}_S1": ("sobol_property", Si["S1"], {**attrs, "long_name": "Sobol first-order index"}),
            f"{prefix}_S1_conf": ("sobol_property", Si["S1_conf"],
                                  {**attrs, "long_name": "95 % confidence half-width of S1"}),
            f"{prefix}_ST": ("sobol_property", Si["ST"], {**attrs, "long_name": "Sobol total index"}),
            f"{prefix}_ST_conf": ("sobol_property", Si["ST_conf"],
                                  {**attrs, "long_name": "95 % confidence half-width of ST"}),
        },
        coords={"sobol_property": names},
        attrs={"uncertainty": uncertainty, "n_samples": n_samples, "n_evaluations": len(Y)},
    )


# -- the VTI response, evaluated on workers --------------------------------------------

def _apply(study, factors: dict):
    vehicle, track = study.vehicle_params, study.track_params
    v = {k: getattr(vehicle, k) * f for k, f in factors.items() if PROPERTY_OWNER[k] == "vehicle"}
    t = {k: getattr(track, k) * f for k, f in factors.items() if PROPERTY_OWNER[k] == "track"}
    return dataclasses.replace(vehicle, **v), dataclasses.replace(track, **t)


def profile_section(ds: xr.Dataset) -> np.ndarray:
    """The bogie acceleration of a simulation over its profiled section's scans."""
    a = ds["bogie_acceleration"]
    return a.isel(scan=slice(ds.attrs["first_profile_scan"], ds.attrs["last_profile_scan"] + 1)).values


def signal_response(study, profile: xr.DataArray, nominal: np.ndarray, factors_list: list[dict]) -> np.ndarray:
    """(normalised RMS difference, RMS ratio) of the bogie acceleration for each change."""
    from ..simulation import simulate

    rms0 = np.sqrt(np.mean(nominal**2))
    out = np.empty((len(factors_list), 2))
    for k, factors in enumerate(factors_list):
        vehicle, track = _apply(study, factors)
        a = profile_section(simulate(profile, vehicle=vehicle, track=track, contact=study.contact_params,
                              sim=study.simulation_params))
        if a.shape != nominal.shape:
            raise ValueError("a property change moved the scan grid of the profiled section")
        out[k] = np.sqrt(np.mean((a - nominal) ** 2)) / rms0, np.sqrt(np.mean(a**2)) / rms0
    return out


def ssd_response(study, clean: xr.Dataset, factors_list: list[dict]) -> np.ndarray:
    """SSD error (mm^2/m) of the inference with each changed model, against one noisy measurement."""
    from ..inference import add_noise, infer

    measured = add_noise(clean, study.noise, seed=child_seed(study.seed, SENSITIVITY_KEY, PURPOSES["noise"]))
    out = np.empty(len(factors_list))
    for k, factors in enumerate(factors_list):
        vehicle, track = _apply(study, factors)
        primary = study.variants[0]  # the study's primary method, with its options
        result = infer(measured, method=primary.method, vehicle=vehicle, track=track, contact=study.contact_params,
                       sim=study.simulation_params, **primary.options,
                       seed=child_seed(study.seed, SENSITIVITY_KEY, PURPOSES["ce"]))
        out[k] = float(result["ssd_error"])
    return out


def _dask_response(client, fn, shared, chunk: int, progress: Progress | None = None):
    """A response function that evaluates its list of changes as Dask tasks of ``chunk`` each."""

    def response(factors_list):
        pieces = [factors_list[i:i + chunk] for i in range(0, len(factors_list), chunk)]
        results = [None] * len(pieces)
        for k, result in map_parts(client, fn, shared, pieces, progress=progress):
            if isinstance(result, BaseException):
                raise result
            results[k] = result
        return np.concatenate(results, axis=0)

    return response


def run_sensitivity(study, client=None, *, scheduler=None, workers=None, out=None, progress: Progress | None = None,
                    overwrite: bool = False, connect_timeout: float = CONNECT_TIMEOUT) -> Path:
    """One-at-a-time and Sobol sensitivity of a study's model, written to a Zarr store.

    The cluster is chosen as by :func:`railmc.run_study`. ``progress(done, failed, total)``
    (a :data:`~railmc.studies.progress.Progress`) is called as each chunk of model
    evaluations finishes, ``total`` the chunks of the response being evaluated. Returns the
    store's path.
    """
    from ..errors import StoreError
    from ..io import write_dataset
    from ..provenance import provenance
    from .runner import actual_profile, clean_simulation

    progress = as_progress(progress, "run_sensitivity")
    if study.factored or study.profile.vary:
        raise ValueError("the sensitivity analysis moves one model over one profile; a study with [factors] or "
                         "[profile] vary = true has many: run it on a study without them (e.g. one cell's values)")
    spec = study.sensitivity
    path = Path(out) if out is not None else study.sensitivity_path
    if path.suffix != ".zarr":
        raise ValueError(f"the sensitivity store must be a .zarr path, got {str(path)!r}")
    if path.exists() and not overwrite:
        raise StoreError(f"{path} exists: replace it with --overwrite")
    names = list(ALL_PROPERTIES) if spec.properties == "all" else list(spec.properties)
    uncertainty = spec.uncertainty or max(study.uncertainty_levels) or 0.10
    t0 = time.perf_counter()
    profile = actual_profile(study)
    clean = clean_simulation(study, profile)
    nominal = profile_section(clean)
    with client_for(client, scheduler, workers, connect_timeout) as c:
        study_f, profile_f, nominal_f, clean_f = scatter(c, study, profile, nominal, clean)
        signal = _dask_response(c, signal_response, (study_f, profile_f, nominal_f), spec.chunk, progress)
        result = oat(names, signal, spec.step)
        result = result.merge(sobol(study.properties, signal, uncertainty, spec.sobol_samples, spec.seed))
        if spec.sobol_ssd:
            ssd = _dask_response(c, ssd_response, (study_f, clean_f), max(1, spec.chunk // 8), progress)
            result = result.merge(sobol(study.properties, ssd, uncertainty, spec.sobol_samples, spec.seed,
                                        prefix="sobol_ssd"))
    result = result.assign_coords(nominal=("property", [study.nominal(n) for n in names]),
                                  units=("property", property_units(names)))
    result.attrs.update(
        step=spec.step, uncertainty=uncertainty, n_samples=spec.sobol_samples, railmc_sensitivity_version=2,
        study=json.dumps(study.resolved(), sort_keys=True), fingerprint=study.fingerprint(),
        study_name=study.name, provenance=json.dumps(provenance(), sort_keys=True),
        wall_time=time.perf_counter() - t0,
        response="normalised RMS difference of the leading bogie acceleration over the profiled section",
    )
    write_dataset(result, path, overwrite=overwrite)
    return path


def sobol_bound(sens: xr.Dataset) -> float | None:
    """The relative half-width of the Sobol factors of a sensitivity store (None when it has none).

    Its ``uncertainty`` attribute; a store of sensitivity version 1 called it ``level``.
    """
    value = sens.attrs.get("uncertainty", sens.attrs.get("level"))
    return None if value is None else float(value)


def open_sensitivity(path) -> xr.Dataset:
    """Open a sensitivity store written by :func:`run_sensitivity`."""
    from ..errors import StoreError
    from ..io import read_dataset

    path = Path(path)
    try:
        ds = read_dataset(path)
    except Exception as exc:
        raise StoreError(f"{path} is not a railmc sensitivity store ({type(exc).__name__}: {exc})") from None
    if "railmc_sensitivity_version" not in ds.attrs:
        raise StoreError(f"{path} is not a railmc sensitivity store")
    return ds

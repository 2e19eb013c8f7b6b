"""railmc: drive-by inference of the rail longitudinal profile from bogie accelerations.

A 10-DOF car on a finite-element 3-layer track, integrated by Wilson-theta; Cross Entropy
inference of the profile; Monte Carlo studies of its error under property uncertainty.

The public names are imported on first use, so that importing a light module of the
package (a Dask worker's set-up, the command line's parser) does not load every kernel.
"""
from importlib import import_module

__version__ = "0.1.0"

_PUBLIC = {
    "CEParams": "params", "ContactParams": "params", "SimulationParams": "params",
    "TrackParams": "params", "VehicleParams": "params",
    "add_noise": "measurement", "fra_profile": "irregularity", "fra_psd": "irregularity",
    "hertz_stiffness": "contact", "infer": "inference", "load_study": "study",
    "open_results": "store", "perturb": "uncertainty", "profile_errors": "metrics",
    "run_study": "runner", "simulate": "simulation", "ssd_error": "metrics",
    "track_matrices": "track", "vehicle_matrices": "vehicle",
}

__all__ = sorted(_PUBLIC)


def __getattr__(name):
    if name in _PUBLIC:
        value = getattr(import_module(f".{_PUBLIC[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'railmc' has no attribute {name!r}")


def __dir__():
    return sorted(list(globals()) + __all__)

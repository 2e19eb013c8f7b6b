"""railmc: drive-by inference of the rail longitudinal profile from bogie accelerations.

A 10-DOF car on a finite-element 3-layer track, integrated by Wilson-theta; Cross Entropy
inference of the profile; Monte Carlo studies of its error under property uncertainty.

The public names are imported on first use, so that importing a light module of the
package (a Dask worker's set-up, the command line's parser) does not load every kernel;
``__init__.pyi`` lists them for editors and type checkers.
"""
from importlib import import_module

__version__ = "0.2.0"

#: Public names by layer: name -> module that defines it.
_LAYERS = {
    "parameters": {
        "VehicleParams": "params", "TrackParams": "params", "ContactParams": "params",
        "SimulationParams": "params", "CEParams": "params", "LSParams": "params", "SpeedProfile": "params",
        "LoggerParams": "params", "SensorParams": "params", "OdometerParams": "params",
    },
    "errors": {
        "RailmcError": "errors", "StudyError": "errors", "StoreError": "errors",
        "StoreLockedError": "errors", "DataFileError": "errors", "SpeedNotCoveredError": "errors",
        "PlausibilityError": "errors", "PlausibilityWarning": "errors", "ConvergenceWarning": "errors",
    },
    "model": {
        "vehicle_matrices": "model.vehicle", "track_matrices": "model.track",
        "hertz_stiffness": "model.contact", "fra_psd": "model.irregularity", "fra_profile": "model.irregularity",
    },
    "simulation": {
        "simulate": "simulation",
    },
    "recordings": {
        "read_recording": "recording.read", "write_recording": "recording.write",
        "check_plausibility": "recording.plausibility", "log_channels": "recording.logger",
        "sense_channels": "recording.sensor", "odometer_speed": "recording.sensor",
    },
    "inference": {
        "infer": "inference.entry", "infer_passes": "inference.passes", "add_noise": "inference.measurement",
        "perturb": "inference.uncertainty",
        "ssd_error": "inference.metrics", "profile_errors": "inference.metrics",
        "double_integration": "inference.double_integration", "observability": "inference.observability",
        "calibrate": "inference.calibration", "Calibration": "inference.calibration", "read_reference": "io",
    },
    "quality": {
        "track_quality": "quality.profile", "quality_limits": "quality.limits",
        "limit_class": "quality.limits", "QualityLimits": "quality.limits", "read_limits_file": "quality.limits",
        "LimitsTable": "quality.limits",
    },
    "studies": {
        "load_study": "studies.spec", "run_study": "studies.runner", "open_results": "studies.store",
        "infer_line": "studies.line", "infer_pieces": "studies.line", "line_profile": "studies.line",
        "LineSettings": "studies.line", "running_statistics": "studies.convergence",
        "tests_needed": "studies.convergence", "estimates_converged": "studies.convergence",
    },
    "reporting": {
        "write_report": "reporting.report", "write_survey": "reporting.survey_report",
    },
    "history": {
        "History": "history", "PassInfo": "history", "HistoryError": "history", "DuplicatePassError": "history",
    },
}
_PUBLIC = {name: module for names in _LAYERS.values() for name, module in names.items()}

#: The public names, layer by layer in the order of :data:`_LAYERS`.
__all__ = [name for names in _LAYERS.values() for name in names]


def __getattr__(name):
    if name in _PUBLIC:
        value = getattr(import_module(f".{_PUBLIC[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'railmc' has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(__all__))

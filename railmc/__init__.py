"""railmc: drive-by inference of the rail longitudinal profile from bogie accelerations.

A 10-DOF car on a finite-element 3-layer track, integrated by Wilson-theta; Cross Entropy
inference of the profile; Monte Carlo studies of its error under property uncertainty.
"""
__version__ = "0.1.0"

from .contact import hertz_stiffness
from .irregularity import fra_profile, fra_psd
from .inference import infer
from .measurement import add_noise
from .metrics import profile_errors, ssd_error
from .params import CEParams, ContactParams, SimulationParams, TrackParams, VehicleParams
from .simulate import simulate
from .uncertainty import perturb
from .track import track_matrices
from .vehicle import vehicle_matrices

__all__ = [
    "CEParams", "ContactParams", "SimulationParams", "TrackParams", "VehicleParams",
    "add_noise", "fra_profile", "fra_psd", "hertz_stiffness", "infer", "perturb", "profile_errors",
    "simulate", "ssd_error", "track_matrices", "vehicle_matrices",
]

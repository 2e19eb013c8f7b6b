"""railmc: drive-by inference of the rail longitudinal profile from bogie accelerations.

A 10-DOF car on a finite-element 3-layer track, integrated by Wilson-theta; Cross Entropy
inference of the profile; Monte Carlo studies of its error under property uncertainty.
"""
__version__ = "0.1.0"

from .contact import hertz_stiffness
from .irregularity import fra_profile, fra_psd
from .params import ContactParams, SimulationParams, TrackParams, VehicleParams
from .simulate import simulate
from .track import track_matrices
from .vehicle import vehicle_matrices

__all__ = [
    "ContactParams", "SimulationParams", "TrackParams", "VehicleParams",
    "fra_profile", "fra_psd", "hertz_stiffness", "simulate", "track_matrices", "vehicle_matrices",
]

"""Numba kernels of railmc: pure functions of arrays.

They know nothing of parameter classes, xarray, Dask or files, and import nothing from the
rest of railmc; :mod:`railmc.model` prepares their arrays.
"""
from .banded import (
    band_cholesky_solve,
    band_cholesky_solve_rows,
    band_cholesky_solve_vector,
    banded_inverse_band,
    diagonal_matvec_add,
)
from .decorators import KERNELS, kernel
from .normal import phase_matvec, phase_normal_band, phase_rmatvec
from .shape import hermite_shape
from .spectral import spectral_sum
from .vti import scheme_coefficients, vti_adjoint, vti_run, window_origin
from .vti_inputs import ContactLaw, StaticLoads, StepScheme, TrackSystem, VehicleSystem, VTIInputs, WheelMotion

__all__ = ["KERNELS", "kernel", "band_cholesky_solve", "band_cholesky_solve_rows", "band_cholesky_solve_vector",
           "banded_inverse_band", "diagonal_matvec_add", "hermite_shape", "phase_matvec", "phase_normal_band",
           "phase_rmatvec", "spectral_sum", "scheme_coefficients", "vti_adjoint", "vti_run", "window_origin",
           "WheelMotion", "TrackSystem", "VehicleSystem", "StaticLoads", "StepScheme", "ContactLaw", "VTIInputs"]

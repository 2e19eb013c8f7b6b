"""Numba kernels of the vehicle-track interaction: pure functions of arrays.

They know nothing of parameters classes, xarray, Dask or files; :mod:`railmc.model`
prepares their arrays.
"""
from .vti import band_cholesky_solve, wilson_theta_vti

__all__ = ["band_cholesky_solve", "wilson_theta_vti"]

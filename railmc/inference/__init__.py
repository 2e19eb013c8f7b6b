"""Inference of the rail profile from a measured bogie acceleration.

- :mod:`.entry`: :func:`infer`, the one validated entry of every method (its options are
  declared in :mod:`railmc.params`);
- :mod:`.problem` and :mod:`.recording_problem`: a simulation's or a recording's measurement
  laid on the believed model (:class:`InferenceProblem`);
- :mod:`.ce`: the paper's phased Cross Entropy;
- :mod:`.window`: runs of the believed model over a window, and its affine response (the
  design matrix ``a = a0 + G x``);
- :mod:`.measurement`: :func:`add_noise`, the measured signal;
- :mod:`.uncertainty`: :func:`perturb`, property draws for the believed model, and a study's
  own: :class:`PropertyDistribution`, :func:`correlation_matrix`, :func:`design_points`,
  :func:`design_row`, :func:`draw_properties`, :func:`apply_properties`;
- :mod:`.metrics`: :func:`ssd_error` (paper Eq. 2) and :func:`profile_errors`;
- :mod:`.quality`: :func:`track_quality`, :func:`quality_limits` and :func:`limit_class`,
  passed on from their home :mod:`railmc.quality`;
- :mod:`.double_integration`: :func:`double_integration`, the naive baseline;
- :mod:`.observability`: :func:`observability`, what a set of channels sees of each
  wavelength (the axle comb's notches, the posterior std relative to the prior);
- :mod:`.calibration`: :func:`calibrate`, a recording's sensors' gain and bias, its
  odometer and the sensitive properties from a reference section of known geometry
  (:class:`Calibration`);
- :mod:`.comb`: :func:`comb_corrections`, the axle comb's error of segments inferred apart,
  aligned through their overlaps (a line's stitching applies it);
- :mod:`.passes`: :func:`infer_passes`, repeated passes of one line aligned on the first and
  inferred by one joint least squares (each pass's axle comb read by the others).
"""
from .calibration import Calibration, calibrate
from .ce import EVALUATORS, cross_entropy, phase_windows
from .comb import comb_corrections
from .double_integration import double_integration
from .entry import METHODS, InferenceProblem, infer
from .measurement import add_noise
from .metrics import profile_errors, ssd_error
from .observability import observability
from .passes import infer_passes
from .quality import QualityLimits, limit_class, quality_limits, track_quality
from .uncertainty import (
    DEFAULT_PROPERTIES,
    DESIGNS,
    DISTRIBUTIONS,
    PROPERTY_OWNER,
    PropertyDistribution,
    apply_properties,
    check_properties,
    correlation_matrix,
    design_points,
    design_row,
    draw_properties,
    perturb,
    property_units,
)
from .window import AffineWindowResponse, Window, WindowSimulator

__all__ = ["EVALUATORS", "cross_entropy", "phase_windows", "METHODS", "InferenceProblem", "infer", "add_noise",
           "profile_errors", "ssd_error", "DEFAULT_PROPERTIES", "PROPERTY_OWNER", "check_properties", "perturb",
           "property_units", "DISTRIBUTIONS", "DESIGNS", "PropertyDistribution", "correlation_matrix", "design_points",
           "design_row", "draw_properties", "apply_properties", "AffineWindowResponse", "Window", "WindowSimulator",
           "double_integration", "observability", "comb_corrections", "infer_passes", "Calibration", "calibrate",
           "QualityLimits", "limit_class", "quality_limits", "track_quality"]

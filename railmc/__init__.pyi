"""Type stubs of railmc's lazily imported public names (see ``__init__.py``)."""
from __future__ import annotations

# parameters
from .params import VehicleParams, TrackParams, ContactParams, SimulationParams, CEParams, LSParams, SpeedProfile
# errors
from .errors import RailmcError, StudyError, StoreError, StoreLockedError, DataFileError, ConvergenceWarning
# model
from .model.vehicle import vehicle_matrices
from .model.track import track_matrices
from .model.contact import hertz_stiffness
from .model.irregularity import fra_psd, fra_profile
# simulation
from .simulation import simulate
# recordings
from .recording import read_recording, write_recording
# inference
from .inference.entry import infer
from .inference.measurement import add_noise
from .inference.uncertainty import perturb
from .inference.metrics import ssd_error, profile_errors
from .inference.quality import track_quality, quality_limits, limit_class, QualityLimits
from .inference.double_integration import double_integration
# studies
from .studies.spec import load_study
from .studies.runner import run_study
from .studies.store import open_results
from .studies.line import infer_line, line_profile, LineSettings
# reporting
from .reporting.report import write_report
from .reporting.survey_report import write_survey

__version__: str
__all__: list[str]

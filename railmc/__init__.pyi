"""Type stubs of railmc's lazily imported public names (see ``__init__.py``): its ``_LAYERS``, layer by layer."""
from __future__ import annotations

# parameters
from .params import (
    VehicleParams as VehicleParams,
    TrackParams as TrackParams,
    ContactParams as ContactParams,
    SimulationParams as SimulationParams,
    CEParams as CEParams,
    LSParams as LSParams,
    SpeedProfile as SpeedProfile,
    LoggerParams as LoggerParams,
    SensorParams as SensorParams,
    OdometerParams as OdometerParams,
)
# errors
from .errors import (
    RailmcError as RailmcError,
    StudyError as StudyError,
    StoreError as StoreError,
    StoreLockedError as StoreLockedError,
    DataFileError as DataFileError,
    SpeedNotCoveredError as SpeedNotCoveredError,
    PlausibilityError as PlausibilityError,
    PlausibilityWarning as PlausibilityWarning,
    ConvergenceWarning as ConvergenceWarning,
)
# model
from .model.vehicle import vehicle_matrices as vehicle_matrices
from .model.track import track_matrices as track_matrices
from .model.contact import hertz_stiffness as hertz_stiffness
from .model.irregularity import (
    fra_psd as fra_psd,
    fra_profile as fra_profile,
)
# simulation
from .simulation import simulate as simulate
# recordings
from .recording.read import read_recording as read_recording
from .recording.write import write_recording as write_recording
from .recording.plausibility import check_plausibility as check_plausibility
from .recording.logger import log_channels as log_channels
from .recording.sensor import sense_channels as sense_channels
from .recording.sensor import odometer_speed as odometer_speed
# inference
from .inference.entry import infer as infer
from .inference.passes import infer_passes as infer_passes
from .inference.measurement import add_noise as add_noise
from .inference.uncertainty import perturb as perturb
from .inference.metrics import (
    ssd_error as ssd_error,
    profile_errors as profile_errors,
)
from .inference.double_integration import double_integration as double_integration
from .inference.observability import observability as observability
from .inference.calibration import calibrate as calibrate, Calibration as Calibration
from .io import read_reference as read_reference
# quality
from .quality.profile import track_quality as track_quality
from .quality.limits import (
    quality_limits as quality_limits,
    limit_class as limit_class,
    QualityLimits as QualityLimits,
    read_limits_file as read_limits_file,
    LimitsTable as LimitsTable,
)
# studies
from .studies.spec import load_study as load_study
from .studies.runner import run_study as run_study
from .studies.store import open_results as open_results
from .studies.line import (
    infer_line as infer_line,
    infer_pieces as infer_pieces,
    line_profile as line_profile,
    LineSettings as LineSettings,
)
from .studies.convergence import (
    running_statistics as running_statistics,
    tests_needed as tests_needed,
    estimates_converged as estimates_converged,
)
# reporting
from .reporting.report import write_report as write_report
from .reporting.survey_report import write_survey as write_survey
# history
from .history import (
    History as History,
    PassInfo as PassInfo,
    HistoryError as HistoryError,
    DuplicatePassError as DuplicatePassError,
)

__version__: str
__all__: list[str]

"""Parameter sets of the vehicle-track model: the one source of truth for every default.

Every class is a frozen dataclass validated on construction. Each field carries its unit,
a one-line description and its allowed range in ``field(metadata=...)``; reports and
error messages read them from there (:func:`parameter_info`). Values are SI unless the
unit says otherwise. Defaults are those of the paper's Tables 2 and 3 and of the railmc
model specification (wheel-rail contact, integration, track margins).
"""
from __future__ import annotations

import dataclasses
import json
import math
import numbers
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, fields
from typing import Any, ClassVar, Literal, TypedDict, get_args

__all__ = [
    "GRAVITY", "THETA_STABLE", "METHODS", "MethodName", "REGULARISATIONS", "ENDS", "LS_SOLVERS", "EVALUATORS",
    "EvaluatorName", "SIMULATION_METHODS",
    "INTEGRATORS", "CONTACT_LAWS", "AUTO_TRACK_WINDOW", "VehicleParams", "TrackParams", "ContactParams",
    "SimulationParams", "CEParams", "LSParams", "DoubleIntegrationParams", "SpeedProfile", "SPEED_AXES",
    "LoggerParams", "SensorParams", "OdometerParams", "LOGGER_FILTERS", "LOGGER_PHASES", "DRIFT_TREATMENTS",
    "DRIFT_ORDER",
    "parameter_info", "parameter_range", "check_fraction", "MethodOption", "METHOD_PARAMS", "METHOD_OPTIONS",
    "FORMER_OPTION_NAMES",
    "method_options",
    "option_declarations", "check_method_options", "is_unset", "resolve_params", "params_attrs", "params_from_attrs",
]

#: Standard gravity (m/s^2).
GRAVITY = 9.81
#: Smallest Wilson-theta factor for unconditional stability.
THETA_STABLE = 1.37
#: The names of :data:`METHODS` as a type, which pydantic checks and mypy reads (mypy reads no ``Literal``
#: built from a tuple).
MethodName = Literal["least_squares", "ce", "double_integration"]
#: Inference methods of :func:`railmc.infer`, the default first.
METHODS: tuple[MethodName, ...] = get_args(MethodName)
#: How least squares chooses its weight: type-II maximum likelihood, generalised cross-validation,
#: the discrepancy principle (a known noise level); or a number.
REGULARISATIONS = ("ml", "gcv", "discrepancy")
#: What least squares assumes beyond the inferred section: nothing, or the known flat lead-out.
ENDS = ("open", "known")
#: How least squares solves: conjugate gradients (linear cost) or the dense matrix (the oracle).
LS_SOLVERS = ("cg", "dense")
#: The priors of least squares, the default first.
LS_PRIORS = ("fra", "second_difference")
#: The names of :data:`EVALUATORS` as a type (see :data:`MethodName`).
EvaluatorName = Literal["superposition", "brute"]
#: How the CE evaluates its candidates, the default first.
EVALUATORS: tuple[EvaluatorName, ...] = get_args(EvaluatorName)
#: Paths of :func:`railmc.simulate`: the Numba kernel, or the per-step sparse assembly (the oracle).
SIMULATION_METHODS = ("fast", "reference")
#: Time integrators, the default (the paper's) first.
INTEGRATORS = ("wilson", "newmark")
#: Wheel-rail contact laws, the default (the paper's) first.
CONTACT_LAWS = ("linear", "hertz")
#: The track window (m) that ``SimulationParams.track_window = "auto"`` meshes, per integrator: the
#: shortest (by 10 m) that kept the bogie acceleration and the contact forces within 1e-6 of the
#: whole track's on 200 m of FRA class-4 track at 150 km/h (Newmark, which does not damp what the
#: window's ends reflect, needs more).
AUTO_TRACK_WINDOW = {"wilson": 70.0, "newmark": 120.0}


#: A logger's anti-alias filters (:class:`LoggerParams`), the default first.
LOGGER_FILTERS = ("butterworth", "none")
#: How a logger runs its anti-alias filter: in time as it samples (with a phase lag), or forward and backward.
LOGGER_PHASES = ("causal", "zero-phase")
#: How railmc's inference treats the sensors' bias and slow drift (:class:`LoggerParams`), the default first.
DRIFT_TREATMENTS = ("high-pass", "none")


#: What a :class:`SpeedProfile` gives the speed over: the time from the run's start, or the position.
SPEED_AXES = ("time", "position")


@dataclass(frozen=True)
class SpeedProfile:
    """A vehicle speed that varies along a run: linear between knots, held beyond the last.

    Parameters
    ----------
    over : {"time", "position"}
        ``"time"``: ``at`` are seconds from the run's start; ``"position"``: metres of the
        leading wheel in the profile's frame (0 at the profiled section's start).
    at : sequence of float
        The knots, strictly increasing (s or m).
    speed : sequence of float
        The speed at each knot (m/s), every one > 0: a stop has no place in a run (a
        recording with stops is cut into pieces, see :func:`railmc.read_recording`).
    """

    over: str
    at: tuple
    speed: tuple

    def __post_init__(self) -> None:
        if self.over not in SPEED_AXES:
            raise ValueError(f"SpeedProfile.over must be one of {list(SPEED_AXES)}, got {self.over!r}")
        for name in ("at", "speed"):
            values = getattr(self, name)
            if isinstance(values, (str, bytes)) or not hasattr(values, "__len__"):
                raise TypeError(f"SpeedProfile.{name} must be a sequence of numbers, got {values!r}")
            try:
                array = [float(v) for v in values]
            except (TypeError, ValueError):
                raise TypeError(f"SpeedProfile.{name} must be a sequence of numbers, got {values!r}") from None
            if not all(math.isfinite(v) for v in array):
                raise ValueError(f"SpeedProfile.{name} must be finite")
            object.__setattr__(self, name, tuple(array))
        if len(self.at) != len(self.speed) or not self.at:
            raise ValueError(f"SpeedProfile needs as many speeds as knots (at least one), got {len(self.at)} knots "
                             f"and {len(self.speed)} speeds")
        if any(b <= a for a, b in zip(self.at, self.at[1:])):
            raise ValueError("SpeedProfile.at must be strictly increasing")
        if min(self.speed) <= 0:
            raise ValueError(f"SpeedProfile.speed must be > 0 m/s everywhere, got a minimum of {min(self.speed)!r}")

    @classmethod
    def from_kmh(cls, over: str, at, speed_kmh) -> SpeedProfile:
        """Build with the speeds given in km/h."""
        return cls(over, tuple(at), tuple(float(v) / 3.6 for v in speed_kmh))

    def speed_at(self, values):
        """The speed (m/s) at times or positions (as ``over`` says), linear between knots."""
        import numpy as np

        return np.interp(np.asarray(values, dtype=float), self.at, self.speed)

    @property
    def minimum(self) -> float:
        return min(self.speed)

    @property
    def maximum(self) -> float:
        return max(self.speed)


def _param(default, unit: str, doc: str, *, low: float | None = None, low_open: bool = False,
           high: float | None = None, high_open: bool = False, integer: bool = False,
           choices: tuple[str, ...] | None = None, optional: bool = False, keywords: tuple[str, ...] = (),
           speed_profile: bool = False):
    """A dataclass field with its unit, description and allowed range in the metadata."""
    return field(default=default, metadata=dict(unit=unit, doc=doc, low=low, low_open=low_open, high=high,
                                                high_open=high_open, integer=integer, choices=choices,
                                                optional=optional, keywords=keywords, speed_profile=speed_profile))


def _range_text(meta) -> str:
    parts = []
    if meta["low"] is not None:
        parts.append(f"{'>' if meta['low_open'] else '>='} {meta['low']:g}")
    if meta["high"] is not None:
        parts.append(f"{'<' if meta['high_open'] else '<='} {meta['high']:g}")
    return " and ".join(parts)


class _Params:
    """Validation from the field metadata, and the dictionary round trip.

    An inference method's class also declares the method (``METHOD``) and its options of
    :func:`railmc.infer` (``OPTIONS``, see :class:`MethodOption`).
    """

    METHOD: ClassVar[str | None] = None
    OPTIONS: ClassVar[tuple] = ()
    # every subclass is a @dataclass, so fields() and asdict() take it (what @dataclass sets)
    __dataclass_fields__: ClassVar[dict[str, dataclasses.Field[Any]]]

    def __post_init__(self) -> None:
        name = type(self).__name__
        for f in fields(self):
            meta, value = f.metadata, getattr(self, f.name)
            if value is None and meta.get("optional"):
                continue
            if isinstance(value, str) and value in meta.get("keywords", ()):
                continue
            if meta.get("speed_profile") and isinstance(value, (SpeedProfile, Mapping)):
                if isinstance(value, Mapping):
                    unknown = sorted(set(value) - {"over", "at", "speed"})
                    if unknown:
                        raise ValueError(f"{name}.{f.name}: unknown SpeedProfile field(s) {unknown}; allowed: "
                                         "['at', 'over', 'speed']")
                    object.__setattr__(self, f.name, SpeedProfile(**value))
                continue
            if meta.get("choices"):
                if value not in meta["choices"]:
                    raise ValueError(f"{name}.{f.name} must be one of {list(meta['choices'])}, got {value!r}")
                continue
            if meta.get("integer"):
                if isinstance(value, bool) or not isinstance(value, numbers.Integral):
                    raise TypeError(f"{name}.{f.name} must be an integer, got {value!r} ({type(value).__name__})")
                object.__setattr__(self, f.name, int(value))
            elif isinstance(value, bool) or not isinstance(value, numbers.Real):
                words = "".join(f" or {w!r}" for w in meta.get("keywords", ()))
                raise TypeError(f"{name}.{f.name} must be a number{words}, got {value!r} ({type(value).__name__})")
            else:
                object.__setattr__(self, f.name, float(value))
            if not math.isfinite(value):
                raise ValueError(f"{name}.{f.name} must be finite, got {value!r}")
            low, high = meta.get("low"), meta.get("high")
            bad = ((low is not None and (value <= low if meta["low_open"] else value < low))
                   or (high is not None and (value >= high if meta["high_open"] else value > high)))
            if bad:
                raise ValueError(f"{name}.{f.name} must be {_range_text(meta)}, got {value!r}")
        self._check()

    def _check(self) -> None:
        """Cross-field checks of a subclass."""

    def to_dict(self) -> dict[str, Any]:
        """Return the parameters as a plain ``{field: value}`` dictionary."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]):
        """Build from a dictionary as written by :meth:`to_dict`; unknown keys are refused."""
        names = set(cls.field_names())
        unknown = sorted(set(data) - names)
        if unknown:
            raise ValueError(f"{cls.__name__}: unknown field(s) {unknown}; allowed: {sorted(names)}")
        return cls(**dict(data))

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in fields(cls))


class _Bounds(TypedDict, total=False):
    """The range keywords of :func:`_param` that several fields share (typed so that ``**`` unpacking checks)."""

    low: float
    low_open: bool


_POS = _Bounds(low=0.0, low_open=True)
_NONNEG = _Bounds(low=0.0)


@dataclass(frozen=True)
class VehicleParams(_Params):
    """2D car with 10 DOF (paper Table 2, from Zhai et al.).

    Stiffness and damping are per axle (primary) and per bogie (secondary).
    ``side_fraction`` scales every mass, inertia, stiffness and damping: 0.5 puts one
    side of the car on the one modelled rail.
    """

    mw: float = _param(1844.0, "kg", "wheelset mass", **_POS)
    mb: float = _param(5631.0, "kg", "bogie mass", **_POS)
    mv: float = _param(59364.0, "kg", "car body mass", **_POS)
    Ib: float = _param(9487.0, "kg m^2", "bogie pitch inertia", **_POS)
    Iv: float = _param(1.7e6, "kg m^2", "car body pitch inertia", **_POS)
    kpw: float = _param(4.8e6, "N/m", "primary stiffness per axle", **_POS)
    cpw: float = _param(60e3, "N s/m", "primary damping per axle", **_NONNEG)
    ks: float = _param(1.8e6, "N/m", "secondary stiffness per bogie", **_POS)
    cs: float = _param(90e3, "N s/m", "secondary damping per bogie", **_NONNEG)
    Lv: float = _param(11.46, "m", "bogie spacing", **_POS)
    Lb: float = _param(3.0, "m", "axle spacing", **_POS)
    side_fraction: float = _param(0.5, "-", "share of the car carried by the modelled rail", low=0.0,
                                  low_open=True, high=1.0)

    @property
    def wheel_offsets(self) -> tuple[float, float, float, float]:
        """Distance (m) of each wheel behind the leading wheel: 0, Lb, Lv, Lv + Lb."""
        return (0.0, self.Lb, self.Lv, self.Lv + self.Lb)

    @property
    def length(self) -> float:
        """Distance (m) from the leading to the trailing wheel."""
        return self.Lv + self.Lb

    @property
    def static_wheel_load(self) -> float:
        """Static load (N) of one wheel on the modelled rail."""
        return self.side_fraction * (self.mv + 2 * self.mb + 4 * self.mw) * GRAVITY / 4


@dataclass(frozen=True)
class TrackParams(_Params):
    """Finite-element 3-layer ballasted track (paper Table 3, from Zhai et al.)."""

    Er: float = _param(20.6e10, "N/m^2", "rail Young's modulus", **_POS)
    Ar: float = _param(7.7e-3, "m^2", "rail section area", **_POS)
    Ir: float = _param(32.2e-6, "m^4", "rail second moment of area", **_POS)
    mu_r: float = _param(60.64, "kg/m", "rail mass per length", **_POS)
    kp: float = _param(65e6, "N/m", "rail pad stiffness", **_POS)
    cp: float = _param(75e3, "N s/m", "rail pad damping", **_NONNEG)
    ms: float = _param(251.0, "kg", "sleeper mass", **_POS)
    Ls: float = _param(0.545, "m", "sleeper spacing", **_POS)
    kba: float = _param(138e6, "N/m", "ballast stiffness", **_POS)
    cba: float = _param(59e3, "N s/m", "ballast damping", **_NONNEG)
    mba: float = _param(531.4, "kg", "ballast mass", **_POS)
    ksb: float = _param(78e6, "N/m", "sub-ballast stiffness", **_POS)
    csb: float = _param(31.1e3, "N s/m", "sub-ballast damping", **_NONNEG)

    @property
    def foundation_stiffness(self) -> float:
        """Series stiffness (N/m) of pad, ballast and sub-ballast under one sleeper."""
        return 1.0 / (1.0 / self.kp + 1.0 / self.kba + 1.0 / self.ksb)


@dataclass(frozen=True)
class ContactParams(_Params):
    """Hertzian wheel-rail contact: the paper's linear spring, or the nonlinear law.

    ``law = "linear"`` (the paper, the default): ``P = k_hertz d`` for the compression
    ``d = w_r + r - z_w``, wheels always in contact, with
    ``k_hertz = 1.5 * P0**(1/3) / G``, ``G = G_coefficient * R**G_exponent`` (Zhai), P0 the
    static wheel load, unless ``k_hertz`` (N/m) is given. ``law = "hertz"``:
    ``P = (max(d + d0, 0) / G)^(3/2)`` with ``d0 = G P0^(2/3)`` the static compression, so
    ``P = 0`` when the wheel leaves the rail; its tangent at the static load is the linear
    spring's (model specification, section 9).
    """

    wheel_radius: float = _param(0.43, "m", "wheel rolling radius R", **_POS)
    G_coefficient: float = _param(4.57e-8, "m/N^(2/3)", "Hertz constant coefficient (at R = 1 m)", **_POS)
    G_exponent: float = _param(-0.149, "-", "exponent of R in G")
    k_hertz: float | None = _param(None, "N/m", "explicit linear contact stiffness", optional=True, **_POS)
    law: str = _param("linear", "-", "contact law: 'linear' (the paper) or 'hertz' (loss of contact)",
                      choices=CONTACT_LAWS)

    @property
    def G(self) -> float:
        """Hertz flexibility constant (m/N^(2/3))."""
        return self.G_coefficient * self.wheel_radius**self.G_exponent

    def static_compression(self, static_load: float) -> float:
        """Compression (m) of the nonlinear Hertz law under a static wheel load (N)."""
        return self.G * static_load ** (2.0 / 3.0)

    def _check(self) -> None:
        if self.law == "hertz" and self.k_hertz is not None:
            raise ValueError("ContactParams.k_hertz sets the linear spring; the 'hertz' law follows from G")

    def stiffness(self, static_load: float) -> float:
        """Linear contact stiffness (N/m) about a static wheel load (N)."""
        if self.k_hertz is not None:
            return float(self.k_hertz)
        if not (static_load > 0 and math.isfinite(static_load)):
            raise ValueError(f"static wheel load must be > 0, got {static_load!r}")
        return 1.5 * static_load ** (1.0 / 3.0) / self.G


@dataclass(frozen=True)
class SimulationParams(_Params):
    """Run settings: speed, time integration, the meshed track and its flat margins.

    The defaults reproduce the paper: Wilson-theta at the scan interval ``dt`` (2 ms).
    ``substeps`` > 1 integrates at ``dt / substeps`` and records every scan (the profile is
    linear between scans); ``integrator = "newmark"`` uses Newmark's average acceleration
    (``gamma = 1/2``, ``beta = 1/4``) instead. ``track_window`` meshes only a window of that
    length that moves with the car by whole sleeper bays, so that a run's cost per scan does
    not grow with the track's length; ``"auto"`` (the default) takes the window of
    :data:`AUTO_TRACK_WINDOW` that keeps the responses within 1e-6 of the whole track's;
    ``"full"`` or None meshes the whole track (the model specification's literal layout).
    """

    speed: float | SpeedProfile = _param(150.0 / 3.6, "m/s", "vehicle speed: a constant, or a SpeedProfile over time "
                                           "or position", speed_profile=True, **_NONNEG)
    dt: float = _param(0.002, "s", "time step = scan interval", **_POS)
    theta: float = _param(1.420815, "-", "Wilson-theta factor", low=THETA_STABLE)
    lead_in: float = _param(30.0, "m", "flat track before the profiled section", **_POS)
    lead_out: float = _param(30.0, "m", "flat track after the profiled section", **_POS)
    taper_length: float = _param(3.0, "m", "length over which the profile is tapered in and out", **_NONNEG)
    end_clearance: float = _param(5.0, "m", "closest approach of any wheel to a free track end", **_POS)
    substeps: int = _param(1, "-", "integration steps per scan interval", integer=True, low=1, high=1024)
    integrator: str = _param("wilson", "-", "time integration: 'wilson' (Wilson-theta) or 'newmark' "
                             "(average acceleration)", choices=INTEGRATORS)
    track_window: float | str | None = _param("auto", "m", "length of the meshed track window that moves with "
                                              "the car ('auto': long enough for 1e-6; 'full' or None: the whole "
                                              "track)", optional=True, keywords=("auto", "full"), **_POS)

    @classmethod
    def from_kmh(cls, speed_kmh: float, **kwargs: Any) -> SimulationParams:
        """Build with the speed given in km/h."""
        if isinstance(speed_kmh, bool) or not isinstance(speed_kmh, numbers.Real) or not (
                math.isfinite(speed_kmh) and speed_kmh >= 0):
            raise ValueError(f"speed must be a finite number >= 0 km/h, got {speed_kmh!r}")
        return cls(speed=speed_kmh / 3.6, **kwargs)

    @property
    def varies(self) -> bool:
        """Whether the speed is a :class:`SpeedProfile` rather than a constant."""
        return isinstance(self.speed, SpeedProfile)

    @property
    def reference_speed(self) -> float:
        """The constant speed (m/s), or a speed profile's lowest: the one that sets the profile grid."""
        return self.speed.minimum if isinstance(self.speed, SpeedProfile) else self.speed

    @property
    def speed_kmh(self) -> float:
        """The constant speed in km/h (a speed profile's lowest)."""
        return self.reference_speed * 3.6

    @property
    def scan_spacing(self) -> float:
        """Distance (m) between the profile's grid points: travelled per scan at the (lowest) speed."""
        return self.reference_speed * self.dt

    @property
    def window_length(self) -> float | None:
        """The track window (m) to mesh, ``track_window`` resolved (None: the whole track)."""
        window = self.track_window
        if window == "auto":
            return AUTO_TRACK_WINDOW[self.integrator]
        if window == "full":
            return None
        assert not isinstance(window, str), "__post_init__ admits the keywords 'auto' and 'full' only"
        return window


@dataclass(frozen=True)
class CEParams(_Params):
    """Cross Entropy inference settings (paper Table 1 and the model specification, section 7).

    Sigmas and the threshold are in mm, as the paper states them.
    """

    population: int = _param(100, "-", "candidates per iteration k", integer=True, low=1)
    elite_fraction: float = _param(0.10, "-", "share of the population kept as elite", low=0.0, low_open=True,
                                   high=1.0)
    window: int = _param(10, "-", "elevations per phase m", integer=True, low=1)
    stride: int = _param(5, "-", "scans between consecutive phase windows", integer=True, low=1)
    initial_mean_mm: float = _param(0.0, "mm", "initial mean of the first phase")
    initial_sigma_mm: float = _param(1.0, "mm", "initial standard deviation sigma_0", **_POS)
    threshold_mm: float = _param(1e-13, "mm", "a phase converges when max sigma falls below this", **_POS)
    max_iterations: int = _param(100, "-", "iteration cap per phase", integer=True, low=1)
    lag: int = _param(0, "-", "scans between an elevation and the acceleration that judges it", integer=True,
                      low=0)

    def _check(self) -> None:
        if self.n_elite < 2:
            raise ValueError(
                f"CEParams: population {self.population} x elite_fraction {self.elite_fraction} "
                f"leaves {self.n_elite} elite candidate(s); at least 2 are needed for a sigma"
            )
        if self.stride > self.window:
            raise ValueError(
                f"CEParams.stride ({self.stride}) must not exceed the window ({self.window}): "
                "windows would leave elevations out"
            )

    @property
    def n_elite(self) -> int:
        """Number of elite candidates per iteration."""
        return int(round(self.population * self.elite_fraction))


@dataclass(frozen=True)
class LSParams(_Params):
    """Regularised least-squares inference settings (model specification, section 10).

    The exact solve is a conjugate-gradient one on the normal equations, preconditioned by
    a banded approximation of them built from ``kernel_length`` lags of the response to one
    elevation; that approximation also gives the determinant and the posterior variances.
    """

    kernel_length: int = _param(240, "scans", "lags of the unit response kept in the banded approximation",
                                integer=True, low=8)
    kernel_phases: int = _param(7, "-", "unit responses averaged into the kernel (positions between sleepers)",
                                integer=True, low=1)
    tolerance: float = _param(1e-11, "-", "conjugate gradients stop at this residual, relative to the right side",
                              **_POS)
    varying_tolerance: float = _param(1e-5, "-", "the same for a recording: 1e-5 leaves the estimate within 0.01 mm "
                                      "of 1e-7's (set when one stationary model stood for a record at a varying "
                                      "speed; with the per-wheel model 1e-11 takes 7 iterations on 200 m at "
                                      "110-150 km/h)", **_POS)
    inner_tolerance: float = _param(1e-4, "-", "relative residual of the preconditioner's own solve", **_POS)
    posterior_samples: int = _param(128, "-", "draws whose spread gives the posterior standard deviations",
                                    integer=True, low=2)
    dense_unknowns: int = _param(2000, "-", "up to this many unknowns the stationary model is a factored matrix "
                                 "(exact variances, direct preconditioner); beyond, FFT products and samples",
                                 integer=True, low=0)
    max_iterations: int = _param(200, "-", "conjugate-gradient iterations at most", integer=True, low=1)
    search_unknowns: int = _param(1800, "-", "the weight is chosen on at most this many leading unknowns",
                                  integer=True, low=10)
    search_decades: float = _param(9.0, "-", "decades of the weight searched below the data's own scale",
                                   **_POS)
    channel_passes: int = _param(2, "-", "passes re-estimating each channel's noise when several are stacked",
                                 integer=True, low=1, high=10)
    prior: str = _param("fra", "-", "the prior: 'fra' (the FRA PSD's shape, flat beyond prior_length) or "
                        "'second_difference' (the integrated random walk)", choices=LS_PRIORS)
    # 50 m: the longest wave of the FRA profiles railmc generates by default (ProfileSpec.band), and about
    # the longest one bogie accelerometer resolves at a few per cent noise; 150 m holds D3 open
    prior_length: float = _param(50.0, "m", "waves longer than this are held near zero by the 'fra' prior", **_POS)


@dataclass(frozen=True)
class DoubleIntegrationParams(_Params):
    """Double integration, the naive baseline (:mod:`railmc.inference.double_integration`).

    It has no settings of its own; its one option, ``band``, is declared in :attr:`OPTIONS`.
    """


@dataclass(frozen=True)
class LoggerParams(_Params):
    """The recording path: the logger's anti-alias filter and quantisation, and how bias and drift are treated.

    A logger low-passes each channel before it samples it, usually causally (so with a
    phase lag: a 4th-order Butterworth at 100 Hz delays the band by 4.2 ms, 15 cm at
    130 km/h), then quantises it. railmc's forward model passes its predicted channels
    through the same filter, a linear time-invariant operator in time
    (:func:`railmc.model.logger.logger_filter`): the Butterworth of ``order`` at
    ``cutoff_hz``, discretised at the model's step by the bilinear transform (prewarped at
    the cut-off, ``scipy.signal.butter(order, cutoff_hz, fs=1 / dt)``), run from each run's
    start at rest. Least squares takes its adjoint (the time-reversed filter). Quantisation
    is noise to the inference (a step ``q`` adds ``q / sqrt(12)`` RMS), so only
    :func:`railmc.log_channels` applies it.

    A sensor's bias and slow drift integrate twice into long waves (0.02 m s-2 over 2 km
    reads as 3.2 mm RMS). With ``drift = "high-pass"`` (the default) railmc high-passes
    the data and its model alike, in time, at the recording's mean speed over
    ``drift_wavelength`` (a causal Butterworth of order :data:`DRIFT_ORDER`, which takes a
    constant and a ramp to zero), from the first sample, after each channel's level (its mean
    over one period of the cut-off) is taken out: waves longer than that are then read from
    the prior alone, which by default holds waves beyond ``LSParams.prior_length`` (50 m)
    near zero anyway. 70 m, the D2 band's longest, by default: on 400 m of FRA class 5 at
    130 km/h cut mid-line, gain +2 %, bias 0.02 m s-2 and 1 % pink noise left the RMS error
    1.16 times the ideal recording's at 70 m, 1.40 at 100 m, 1.99 at 150 m (13.5 uncorrected);
    give 150 m to keep the D3 band's waves in the data, at that cost.
    Chosen over nuisance unknowns (a constant and a trend per segment) because the high-pass
    is one more time-invariant operator on every channel, exact in every least-squares path
    (the approximations' kernels included), and it takes out the pink noise's slow wander
    too, which a trend does not. ``"none"``: the data as they are.

    One logger for every channel of a recording; ``quantisation_step`` is in each channel's
    SI unit (m s-2, rad/s). 16 bits over +-2 g: ``2 * 2 * 9.81 / 2**16 = 6.0e-4`` m s-2.
    """

    filter: str = _param("butterworth", "-", "anti-alias filter: 'butterworth' or 'none'", choices=LOGGER_FILTERS)
    order: int = _param(4, "-", "order of the Butterworth low-pass", integer=True, low=1, high=12)
    cutoff_hz: float = _param(100.0, "Hz", "cut-off (-3 dB) of the anti-alias low-pass", **_POS)
    phase: str = _param("causal", "-", "'causal' (run in time as the logger samples: a phase lag) or "
                        "'zero-phase' (forward and backward)", choices=LOGGER_PHASES)
    sample_rate: float | None = _param(None, "Hz", "the logger's sample rate (checked against a recording's; "
                                       "None: the recording's own)", optional=True, **_POS)
    quantisation_step: float = _param(0.0, "SI", "quantisation step in the channel's SI unit (0: none)",
                                      **_NONNEG)
    drift: str = _param("high-pass", "-", "how bias and slow drift are treated: 'high-pass' (data and model "
                        "high-passed below drift_wavelength) or 'none'", choices=DRIFT_TREATMENTS)
    drift_wavelength: float = _param(70.0, "m", "waves longer than this are high-passed out of data and model "
                                     "(at the mean speed; 70 m: the D2 band's longest)", **_POS)

    def _check(self) -> None:
        if self.sample_rate is not None and self.filter != "none" and self.cutoff_hz >= 0.5 * self.sample_rate:
            raise ValueError(f"LoggerParams.cutoff_hz must be below half the sample_rate ({0.5 * self.sample_rate:g} "
                             f"Hz), got {self.cutoff_hz!r}")

    @property
    def filters(self) -> bool:
        """Whether the logger filters at all (an anti-alias filter or a drift high-pass)."""
        return self.filter != "none" or self.drift != "none"

    @classmethod
    def from_toml(cls, path) -> LoggerParams:
        """A logger from a TOML file of its fields (a ``[logger]`` table, or the fields at the top level)."""
        import sys

        if sys.version_info >= (3, 11):
            import tomllib
        else:  # pragma: no cover
            import tomli as tomllib

        with open(path, "rb") as fh:
            data: Mapping[str, Any] = tomllib.load(fh)
        if set(data) == {"logger"} and isinstance(data["logger"], Mapping):
            data = data["logger"]
        return cls.from_dict(data)

    @classmethod
    def from_text(cls, text: str) -> LoggerParams:
        """A logger from ``"field=value; field=value"`` (a recording's ``# logger:`` line)."""
        data: dict[str, Any] = {}
        for pair in text.split(";"):
            if not pair.strip():
                continue
            name, sep, value = pair.partition("=")
            name, value = name.strip(), value.strip()
            if not sep or not name or not value:
                raise ValueError(f"logger settings must be 'field=value' pairs separated by ';', got {pair.strip()!r}")
            if name in data:
                raise ValueError(f"logger setting {name!r} given twice")
            data[name] = _logger_value(value)
        return cls.from_dict(data)

    def to_text(self) -> str:
        """The logger as ``"field=value; ..."`` (:meth:`from_text` reads it back)."""
        return "; ".join(f"{k}={v}" for k, v in self.to_dict().items())


@dataclass(frozen=True)
class SensorParams(_Params):
    """What a real sensor does to the channel it measures: ``recorded = gain x true + bias + pink noise``.

    The truth side of a study (a line study's ``[truth.sensor]``, :func:`railmc.sense_channels`):
    railmc's inference assumes a gain of 1 and no bias; a calibration on a reference section
    estimates both (MODEL.md section 12). ``bias`` is in each channel's SI unit (m s-2 for an
    acceleration, rad/s for a pitch rate); ``pink`` is the standard deviation of 1/f noise,
    a fraction of each channel's own standard deviation, added beside the white noise of the
    measurement (:func:`railmc.add_noise`).
    """

    gain: float = _param(1.0, "-", "recorded over true (1: exact)", **_POS)
    bias: float = _param(0.0, "SI", "constant added to each channel, in its SI unit (m s-2, rad/s)")
    pink: float = _param(0.0, "-", "std of 1/f (pink) noise, a fraction of each channel's std", low=0.0, high=1.0,
                         high_open=True)


@dataclass(frozen=True)
class OdometerParams(_Params):
    """What a real odometer does to the position: ``chainage = offset + scale x recorded position``.

    The truth side of a study (a line study's ``[truth.odometer]``, :func:`railmc.odometer_speed`):
    the recorded speed is the true speed over ``scale`` (an odometer ``scale`` = 1.005 reads 0.5 %
    short, so the chainage is 0.5 % longer than recorded), updated ``rate_hz`` times a second
    and held between updates (None: every sample), each update with Gaussian ``noise`` (m/s);
    the recorded positions start ``offset`` m behind the true chainage of the first sample.
    """

    scale: float = _param(1.0, "-", "chainage over recorded position (1: exact)", **_POS)
    offset: float = _param(0.0, "m", "chainage of the recorded position 0 (the first sample's error)")
    rate_hz: float | None = _param(None, "Hz", "updates per second, held between (None: every sample)",
                                   optional=True, **_POS)
    noise: float = _param(0.0, "m/s", "std of each update's speed noise", **_NONNEG)


#: Order of the high-pass that takes bias and drift out of data and model (:class:`LoggerParams`): two zeros at
#: 0 Hz, so a constant and a ramp both decay to zero.
DRIFT_ORDER = 2


def _logger_value(text: str):
    """A ``# logger:`` value: None, an integer, a number, or the word itself."""
    if text in ("None", "null"):  # the word "none" is a filter's or drift's value
        return None
    for kind in (int, float):
        try:
            return kind(text)
        except ValueError:
            pass
    return text


# ---- the options of each inference method, declared once -------------------------------------------------------
# railmc.infer()'s keywords, the [methods.<label>] tables of study files (railmc.studies.methods.MethodSpec) and
# the command line's flags are all read from these declarations, and so accept and refuse the same values.

_UNSET = object()


@dataclass(frozen=True)
class MethodOption:
    """One option of an inference method, as :func:`railmc.infer`, study files and the command line take it.

    Parameters
    ----------
    name : str
        The keyword of :func:`railmc.infer` (and the key of a ``[methods.<label>]`` table).
    method : str
        The method of :data:`METHODS` that takes it.
    default
        The value the method uses when the option is not given (None: see ``doc``).
    doc : str
        What it is, in one line.
    unit : str
        Its unit ("-": none).
    allowed : tuple or callable, optional
        The allowed values (a callable returning them, for names declared in a heavier module).
    unset
        The value of :func:`railmc.infer`'s keyword that means "not given" (by default ``default``).
    help : str
        The command line's help of its flag; empty when the command line takes no such flag.
    study : bool
        Whether a ``[methods.<label>]`` table of a study file takes it.
    settings : type, optional
        The parameter class when the option is a method's settings (``ce``, ``ls``): an
        instance for :func:`railmc.infer`, a table of its fields in a study file.
    former : tuple of str
        Names the option had before (still taken by :func:`railmc.infer`, study files and
        the command line, with a DeprecationWarning).
    """

    name: str
    method: str
    default: Any
    doc: str
    unit: str = "-"
    allowed: Any = None
    unset: Any = _UNSET
    help: str = ""
    study: bool = True
    settings: type | None = None
    former: tuple[str, ...] = ()
    checker: Callable[[MethodOption, Any], Any] | None = field(default=None, repr=False, compare=False)
    parser: Callable[[str], Any] | None = field(default=None, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self.unset is _UNSET:
            object.__setattr__(self, "unset", self.default)

    @property
    def choices(self) -> tuple | None:
        """The allowed values, or None when any value of the right kind passes :meth:`check`."""
        return tuple(self.allowed()) if callable(self.allowed) else self.allowed

    @property
    def flag(self) -> str:
        """The command line's flag (``--assumed-noise`` for ``assumed_noise``)."""
        return "--" + self.name.replace("_", "-")

    @property
    def former_flags(self) -> tuple[str, ...]:
        """The flags of the option's :attr:`former` names (``--noise-level``)."""
        return tuple("--" + name.replace("_", "-") for name in self.former)

    def check(self, value):
        """The value checked and normalised; ValueError or TypeError naming the option and its allowed values."""
        if value is None and self.default is None:
            return None
        if self.checker is None:
            return value
        return self.checker(self, value)

    def resolve(self, value):
        """The value a method runs with: ``default`` when ``value`` is the "not given" one, else :meth:`check`'s."""
        return self.check(self.default if is_unset(value, self.unset) else value)

    def parse(self, text: str):
        """A command-line string as the option's value (then checked)."""
        return self.check(self.parser(text) if self.parser is not None else text)


def is_unset(value, unset) -> bool:
    """Whether an option holds the value that means "not given" (arrays and odd types never do)."""
    if value is unset:
        return True
    try:
        same = value == unset
    except (TypeError, ValueError):
        return False
    return bool(same) if isinstance(same, bool) or type(same).__name__ == "bool_" else False


def _choices_of(option: MethodOption) -> tuple:
    """The option's allowed values; the checkers that call this are declared only with ``allowed=``."""
    choices = option.choices
    assert choices is not None, f"{option.name} is declared without allowed values"
    return choices


def _one_of(option: MethodOption, value):
    choices = _choices_of(option)
    if not isinstance(value, str) or value not in choices:
        raise ValueError(f"{option.name} must be one of {list(choices)}, got {value!r}")
    return value


def _names_of(option: MethodOption, value):
    choices = _choices_of(option)
    if isinstance(value, str) or not hasattr(value, "__iter__"):
        raise ValueError(f"{option.name} must be a list of names among {list(choices)}, got {value!r}")
    value = list(value)
    if not value:
        raise ValueError(f"{option.name} must name at least one of {list(choices)}")
    unknown = [c for c in value if c not in choices]
    if unknown:
        raise ValueError(f"unknown {option.name} name(s) {unknown}; allowed: {list(choices)}")
    if len(set(value)) != len(value):
        raise ValueError(f"{option.name} repeat: {value}")
    return value


def _channels(option: MethodOption, value):
    try:
        return _names_of(option, value)
    except ValueError as exc:
        # the wording study files and infer() have always used
        raise ValueError(str(exc).replace("unknown channels name(s)", "unknown channel(s)")) from None


def _channel_names() -> tuple[str, ...]:
    from .model.vehicle import CHANNELS

    return tuple(CHANNELS)


def _property_names() -> tuple[str, ...]:
    from .inference.uncertainty import PROPERTY_OWNER

    return tuple(PROPERTY_OWNER)


def _properties(option: MethodOption, value):
    from .inference.uncertainty import check_properties

    return list(check_properties(value))


def _regularisation(option: MethodOption, value):
    choices = _choices_of(option)
    if isinstance(value, str):
        if value in choices:
            return value
    # float(value) > 0 is value > 0 for a finite Real (typeshed's numbers.Real has no comparison)
    elif not isinstance(value, bool) and isinstance(value, numbers.Real) and math.isfinite(value) and float(value) > 0:
        return float(value)
    raise ValueError(f"{option.name} must be one of {list(choices)} or a number > 0, got {value!r}")


def _number_or_name(text: str):
    try:
        return float(text)
    except ValueError:
        return text


def _assumed_noise(option: MethodOption, value):
    value = check_fraction(option.name, value)
    if value == 0:
        raise ValueError(f"{option.name} must be > 0: it sets the channels' weights")
    return value


def _relative_std(option: MethodOption, value):
    return check_fraction(option.name, value, high_open=True)


def _count(option: MethodOption, value):
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < 0:
        raise ValueError(f"{option.name} must be an int >= 0, got {value!r}")
    return int(value)


def _flag(option: MethodOption, value):
    if not (isinstance(value, bool) or type(value).__name__ == "bool_"):
        raise TypeError(f"{option.name} must be True or False, got {value!r}")
    return bool(value)


def _band(option: MethodOption, value):
    try:
        shortest, longest = (float(v) for v in value)
        good = (not any(isinstance(v, (bool, str)) for v in value) and math.isfinite(longest)
                and 0 < shortest < longest)
    except (TypeError, ValueError):
        good = False
    if not good:
        raise ValueError(f"{option.name} must be two wavelengths 0 < min < max (m), got {value!r}")
    return (shortest, longest)


def _settings(option: MethodOption, value):
    # a study file gives a table of the fields (railmc.studies.methods), infer() the object
    settings = option.settings
    assert settings is not None, f"{option.name} is declared without its settings class"
    if not isinstance(value, settings):
        raise TypeError(f"{option.name} must be a {settings.__name__} or None, got {type(value).__name__}")
    return value


def _comma_list(text: str) -> list[str]:
    return [c.strip() for c in text.split(",") if c.strip()]


def _declare(cls, method: str, *options: MethodOption) -> None:
    cls.METHOD = method
    cls.OPTIONS = tuple(dataclasses.replace(o, method=method) for o in options)


_declare(CEParams, "ce",
         MethodOption("ce", "", CEParams(), "the CE's settings", settings=CEParams, unset=None, checker=_settings),
         MethodOption("evaluator", "", EVALUATORS[0], "how the CE evaluates its candidates: 'superposition' (the "
                      "linear contact law) or 'brute' (a run of the model per candidate)", allowed=EVALUATORS,
                      unset=None, checker=_one_of,
                      help=f"ce: how the CE evaluates its candidates (default {EVALUATORS[0]})"),
         MethodOption("history", "", False, "whether to return every iteration's means and sigmas", study=False,
                      checker=_flag))
_declare(LSParams, "least_squares",
         MethodOption("channels", "", ("bogie_acceleration",), "the measured channels stacked in the solve (the "
                      "leading bogie's bounce, the paper's sensor, by default)", allowed=_channel_names, unset=None,
                      checker=_channels, parser=_comma_list,
                      help="least_squares: comma-separated channels to stack (default bogie_acceleration)"),
         MethodOption("regularisation", "", REGULARISATIONS[0], "how the prior's weight is chosen from the data "
                      "(type-II maximum likelihood, generalised cross-validation, the discrepancy principle), or "
                      "the weight", unit="m-2", allowed=REGULARISATIONS, checker=_regularisation,
                      parser=_number_or_name, help="least_squares: ml (default), gcv, discrepancy, or a number"),
         MethodOption("assumed_noise", "", None, "the noise std assumed, as a fraction of each channel's std "
                      "(needed by 'discrepancy'; otherwise estimated)", unit="1", checker=_assumed_noise,
                      parser=float, former=("noise_level",),
                      help="least_squares: the noise std assumed, as a fraction of each channel's (default: "
                           "estimated)"),
         MethodOption("ends", "", ENDS[0], "what is assumed beyond the inferred section: nothing ('open'), or the "
                      "known flat lead-out ('known', an optimistic bound for simulations)", allowed=ENDS,
                      checker=_one_of,
                      help="least_squares: 'open' (default) or 'known' (the flat lead-out as known: optimistic)"),
         MethodOption("solver", "", LS_SOLVERS[0], "conjugate gradients (linear cost) or the dense matrix (the "
                      "oracle)", allowed=LS_SOLVERS, checker=_one_of,
                      help="least_squares: 'cg' (default) or 'dense' (the oracle)"),
         MethodOption("ls", "", LSParams(), "least squares' settings", settings=LSParams, unset=None,
                      checker=_settings),
         MethodOption("estimate", "", None, "vehicle and track properties estimated with the profile, their prior "
                      "centred on the believed values with relative std estimate_uncertainty",
                      allowed=_property_names, checker=_properties),
         MethodOption("estimate_uncertainty", "", None, "the relative std of the estimated properties' prior (a "
                      "study's uncertainty level)", unit="1", study=False, checker=_relative_std),
         MethodOption("samples", "", 0, "posterior draws of the profile (perturb-then-optimise; 0: none)",
                      unset=None, study=False, checker=_count, parser=int,
                      help="least_squares: posterior draws of the profile, inferred_profile_samples (default 0)"),
         MethodOption("property_uncertainty", "", 0.0, "the relative std of the vehicle and track each posterior "
                      "draw runs under, drawn from N(believed, (u believed)^2) (0: the believed model)", unit="1",
                      unset=None, study=False, checker=_relative_std, parser=float,
                      help="least_squares: relative std of the properties each draw runs under (default 0)"),
         MethodOption("properties", "", None, "the properties drawn for each posterior draw (default the Monte "
                      "Carlo study's, railmc.inference.DEFAULT_PROPERTIES)", allowed=_property_names, study=False,
                      checker=_properties))
_declare(DoubleIntegrationParams, "double_integration",
         MethodOption("band", "", (1.0, 50.0), "the wavelengths (shortest, longest) kept", unit="m", checker=_band,
                      parser=lambda text: tuple(float(v) for v in _comma_list(text)),
                      help="double_integration: the wavelengths kept, 'shortest,longest' in m (default 1,50)"))

#: The parameter class of each inference method of :data:`METHODS`, which declares its options.
METHOD_PARAMS = {method: next(c for c in (LSParams, CEParams, DoubleIntegrationParams) if c.METHOD == method)
                 for method in METHODS}


def method_options(method: str) -> tuple[MethodOption, ...]:
    """The options :func:`railmc.infer` takes for one method (see :class:`MethodOption`)."""
    if method not in METHOD_PARAMS:
        raise ValueError(f"method must be one of {list(METHODS)}, got {method!r}")
    return METHOD_PARAMS[method].OPTIONS


def option_declarations() -> tuple[MethodOption, ...]:
    """Every method's options, method by method in the order of :data:`METHODS`.

    The command line builds its flags of ``railmc infer`` from those with a ``help``:
    ``option.flag``, ``option.choices``, ``option.default``, ``option.help``, and
    ``option.parse(text)`` for the value (the checks of :func:`railmc.infer`).
    """
    return tuple(o for method in METHODS for o in method_options(method))


#: The former name of each renamed option -> its name now (``noise_level`` -> ``assumed_noise``).
FORMER_OPTION_NAMES = {former: o.name for o in option_declarations() for former in o.former}
#: Options of :func:`railmc.infer` that belong to one method, with the value that means "not given".
METHOD_OPTIONS = {method: {o.name: o.unset for o in method_options(method)} for method in METHODS}


def check_method_options(method: str, given: Mapping[str, Any]) -> None:
    """Refuse options of :func:`railmc.infer` given (not at their "unset" value) that belong to another method."""
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    for option in option_declarations():
        if option.method != method and option.name in given and not is_unset(given[option.name], option.unset):
            raise ValueError(f"{option.name} is an option of method {option.method!r}, not of {method!r}")


PARAMETER_CLASSES = (VehicleParams, TrackParams, ContactParams, SimulationParams, CEParams, LSParams,
                     DoubleIntegrationParams, LoggerParams)


def parameter_info(name: str, cls=None) -> tuple[str, str]:
    """``(description, unit)`` of a parameter field, from its metadata.

    ``cls`` restricts the search to one parameter class; otherwise the first class of
    :data:`PARAMETER_CLASSES` with that field answers. Raises KeyError for an unknown name.
    """
    for c in (cls,) if cls is not None else PARAMETER_CLASSES:
        for f in fields(c):
            if f.name == name:
                return f.metadata["doc"], f.metadata["unit"]
    raise KeyError(name)


def parameter_range(name: str, cls) -> str:
    """The allowed range of a numeric field of ``cls``, as its errors say it (``"> 0"``, ``">= 1 and <= 1024"``;
    ``""`` for a field without bounds). Raises KeyError for an unknown name."""
    for f in fields(cls):
        if f.name == name:
            return _range_text(f.metadata)
    raise KeyError(name)


def check_fraction(name: str, value, *, high: float = 1.0, high_open: bool = False) -> float:
    """A relative level (noise or uncertainty) as a float in [0, high] (or [0, high)).

    The one check behind :func:`railmc.add_noise`, :func:`railmc.perturb`, study files and
    the command line, so that all of them accept and refuse the same values.
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name} must be a number, got {value!r} ({type(value).__name__})")
    value = float(value)
    if not math.isfinite(value) or value < 0 or (value >= high if high_open else value > high):
        bound = f"< {high:g}" if high_open else f"<= {high:g}"
        raise ValueError(f"{name} must be a finite number >= 0 and {bound}, got {value!r}")
    return value


def _check_params(name, value, cls):
    if value is None:
        return cls()
    if not isinstance(value, cls):
        raise TypeError(f"{name} must be a {cls.__name__} or None, got {type(value).__name__}")
    return value


def resolve_params(vehicle=None, track=None, contact=None, sim=None):
    """Defaults for missing parameter sets, and a type check of the given ones."""
    return (_check_params("vehicle", vehicle, VehicleParams), _check_params("track", track, TrackParams),
            _check_params("contact", contact, ContactParams), _check_params("sim", sim, SimulationParams))


def params_attrs(vehicle, track, contact, sim) -> dict:
    """Parameter sets as JSON strings, the form every railmc dataset stores them in."""
    return {name: json.dumps(p.to_dict()) for name, p in
            (("vehicle", vehicle), ("track", track), ("contact", contact), ("sim", sim))}


def params_from_attrs(attrs) -> tuple:
    """Parameter sets back from a railmc dataset's attributes."""
    try:
        return tuple(cls.from_dict(json.loads(attrs[name])) for name, cls in
                     (("vehicle", VehicleParams), ("track", TrackParams),
                      ("contact", ContactParams), ("sim", SimulationParams)))
    except KeyError as exc:
        raise ValueError(f"dataset has no {exc.args[0]!r} attribute: not a railmc simulation") from None

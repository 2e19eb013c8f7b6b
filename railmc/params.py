"""Parameter sets of the vehicle-track model: the one source of truth for every default.

Every class is a frozen dataclass validated on construction. Values are SI unless a
field name says otherwise. Defaults are those of the paper's Tables 2 and 3 and of the
railmc model specification (wheel-rail contact, integration, track margins).
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field, fields
from typing import Any, ClassVar, Mapping

#: Standard gravity (m/s^2).
GRAVITY = 9.81
#: Smallest Wilson-theta factor for unconditional stability.
THETA_STABLE = 1.37


class _Params:
    """Validation and dictionary round trip shared by the parameter dataclasses."""

    #: Fields that must be finite and > 0.
    _positive: ClassVar[tuple[str, ...]] = ()
    #: Fields that must be finite and >= 0.
    _non_negative: ClassVar[tuple[str, ...]] = ()

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if value is None:
                continue
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise TypeError(
                    f"{type(self).__name__}.{f.name} must be a number, got {value!r} "
                    f"({type(value).__name__})"
                )
            if not math.isfinite(value):
                raise ValueError(f"{type(self).__name__}.{f.name} must be finite, got {value!r}")
            if f.name in self._positive and value <= 0:
                raise ValueError(f"{type(self).__name__}.{f.name} must be > 0, got {value!r}")
            if f.name in self._non_negative and value < 0:
                raise ValueError(f"{type(self).__name__}.{f.name} must be >= 0, got {value!r}")
        self._check()

    def _check(self) -> None:
        """Cross-field checks of a subclass."""

    def to_dict(self) -> dict[str, Any]:
        """Return the parameters as a plain ``{field: value}`` dictionary."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]):
        """Build from a dictionary as written by :meth:`to_dict`; unknown keys are refused."""
        names = {f.name for f in fields(cls)}
        unknown = sorted(set(data) - names)
        if unknown:
            raise ValueError(
                f"{cls.__name__}: unknown field(s) {unknown}; allowed: {sorted(names)}"
            )
        return cls(**dict(data))

    @classmethod
    def field_names(cls) -> tuple[str, ...]:
        return tuple(f.name for f in fields(cls))


@dataclass(frozen=True)
class VehicleParams(_Params):
    """2D car with 10 DOF (paper Table 2, from Zhai et al.).

    Stiffness and damping are per axle (primary) and per bogie (secondary).
    ``side_fraction`` scales every mass, inertia, stiffness and damping: 0.5 puts one
    side of the car on the one modelled rail.
    """

    mw: float = 1844.0  #: wheelset mass (kg)
    mb: float = 5631.0  #: bogie mass (kg)
    mv: float = 59364.0  #: car body mass (kg)
    Ib: float = 9487.0  #: bogie pitch inertia (kg m^2)
    Iv: float = 1.7e6  #: car body pitch inertia (kg m^2)
    kpw: float = 4.8e6  #: primary stiffness per axle (N/m)
    cpw: float = 60e3  #: primary damping per axle (N s/m)
    ks: float = 1.8e6  #: secondary stiffness per bogie (N/m)
    cs: float = 90e3  #: secondary damping per bogie (N s/m)
    Lv: float = 11.46  #: bogie spacing (m)
    Lb: float = 3.0  #: axle spacing (m)
    side_fraction: float = 0.5  #: share of the car carried by the modelled rail (-)

    _positive = ("mw", "mb", "mv", "Ib", "Iv", "kpw", "ks", "Lv", "Lb", "side_fraction")
    _non_negative = ("cpw", "cs")

    def _check(self) -> None:
        if self.side_fraction > 1:
            raise ValueError(
                f"VehicleParams.side_fraction must be in (0, 1], got {self.side_fraction!r}"
            )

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

    Er: float = 20.6e10  #: rail Young's modulus (N/m^2)
    Ar: float = 7.7e-3  #: rail section area (m^2)
    Ir: float = 32.2e-6  #: rail second moment of area (m^4)
    mu_r: float = 60.64  #: rail mass per length (kg/m)
    kp: float = 65e6  #: rail pad stiffness (N/m)
    cp: float = 75e3  #: rail pad damping (N s/m)
    ms: float = 251.0  #: sleeper mass (kg)
    Ls: float = 0.545  #: sleeper spacing (m)
    kba: float = 138e6  #: ballast stiffness (N/m)
    cba: float = 59e3  #: ballast damping (N s/m)
    mba: float = 531.4  #: ballast mass (kg)
    ksb: float = 78e6  #: sub-ballast stiffness (N/m)
    csb: float = 31.1e3  #: sub-ballast damping (N s/m)

    _positive = ("Er", "Ar", "Ir", "mu_r", "kp", "ms", "Ls", "kba", "mba", "ksb")
    _non_negative = ("cp", "cba", "csb")

    @property
    def foundation_stiffness(self) -> float:
        """Series stiffness (N/m) of pad, ballast and sub-ballast under one sleeper."""
        return 1.0 / (1.0 / self.kp + 1.0 / self.kba + 1.0 / self.ksb)


@dataclass(frozen=True)
class ContactParams(_Params):
    """Linearised Hertzian wheel-rail contact.

    ``k_hertz = 1.5 * P0**(1/3) / G`` with ``G = G_coefficient * R**G_exponent`` (Zhai),
    P0 the static wheel load, unless ``k_hertz`` (N/m) is given explicitly.
    """

    wheel_radius: float = 0.43  #: wheel rolling radius R (m)
    G_coefficient: float = 4.57e-8  #: Hertz constant coefficient (m/N^(2/3) at R = 1 m)
    G_exponent: float = -0.149  #: exponent of R in G (-)
    k_hertz: float | None = None  #: explicit linear contact stiffness (N/m)

    _positive = ("wheel_radius", "G_coefficient", "k_hertz")
    _non_negative = ()

    @property
    def G(self) -> float:
        """Hertz flexibility constant (m/N^(2/3))."""
        return self.G_coefficient * self.wheel_radius**self.G_exponent

    def stiffness(self, static_load: float) -> float:
        """Linear contact stiffness (N/m) about a static wheel load (N)."""
        if self.k_hertz is not None:
            return float(self.k_hertz)
        if not (static_load > 0 and math.isfinite(static_load)):
            raise ValueError(f"static wheel load must be > 0, got {static_load!r}")
        return 1.5 * static_load ** (1.0 / 3.0) / self.G


@dataclass(frozen=True)
class SimulationParams(_Params):
    """Run settings: speed, Wilson-theta integration and the track's flat margins."""

    speed: float = 150.0 / 3.6  #: constant vehicle speed (m/s)
    dt: float = 0.002  #: time step = scan interval (s)
    theta: float = 1.420815  #: Wilson-theta factor (-), >= 1.37
    lead_in: float = 30.0  #: flat track before the profiled section (m)
    lead_out: float = 30.0  #: flat track after the profiled section (m)
    taper_length: float = 3.0  #: length (m) over which the profile is tapered in and out
    end_clearance: float = 5.0  #: closest approach (m) of any wheel to a free track end

    _positive = ("dt", "theta", "lead_in", "lead_out", "end_clearance")
    _non_negative = ("speed", "taper_length")

    @classmethod
    def from_kmh(cls, speed_kmh: float, **kwargs: Any) -> "SimulationParams":
        """Build with the speed given in km/h."""
        return cls(speed=speed_kmh / 3.6, **kwargs)

    @property
    def speed_kmh(self) -> float:
        return self.speed * 3.6

    @property
    def scan_spacing(self) -> float:
        """Distance (m) travelled between scans."""
        return self.speed * self.dt

    def _check(self) -> None:
        if self.theta < THETA_STABLE:
            raise ValueError(
                f"SimulationParams.theta must be >= {THETA_STABLE} for unconditional "
                f"stability of Wilson-theta, got {self.theta!r}"
            )


@dataclass(frozen=True)
class CEParams(_Params):
    """Cross Entropy inference settings (paper Table 1 and the model specification, section 7).

    Sigmas and the threshold are in mm, as the paper states them.
    """

    population: int = 100  #: candidates per iteration k (-)
    elite_fraction: float = 0.10  #: share of the population kept as elite (-)
    window: int = 10  #: elevations per phase m (-)
    stride: int = 5  #: scans between consecutive phase windows (-)
    initial_mean_mm: float = 0.0  #: initial mean of the first phase (mm)
    initial_sigma_mm: float = 1.0  #: initial standard deviation sigma_0 (mm)
    threshold_mm: float = 1e-13  #: a phase converges when max sigma falls below this (mm)
    max_iterations: int = 100  #: iteration cap per phase (-)
    lag: int = 0  #: scans between an elevation and the acceleration that judges it (-)

    _positive = ("population", "elite_fraction", "window", "stride", "initial_sigma_mm",
                 "threshold_mm", "max_iterations")
    _non_negative = ("lag",)
    _integers: ClassVar[tuple[str, ...]] = ("population", "window", "stride", "max_iterations", "lag")

    def _check(self) -> None:
        for name in self._integers:
            value = getattr(self, name)
            if not isinstance(value, int) or isinstance(value, bool):
                raise TypeError(f"CEParams.{name} must be an integer, got {value!r}")
        if self.elite_fraction > 1:
            raise ValueError(f"CEParams.elite_fraction must be in (0, 1], got {self.elite_fraction!r}")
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

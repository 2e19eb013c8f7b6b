"""Uncertainty in vehicle and track properties: the model the optimiser believes.

A study draws, per case, the believed value of each selected property. :func:`perturb` is the
paper's draw: every property from N(p, (u p)^2) truncated to positive values, u the
uncertainty level. A study may instead give each property its own distribution
(:class:`PropertyDistribution`), correlate them (:func:`correlation_matrix`, a Gaussian
copula) and lay a level's draws on a design (:func:`design_points`, :func:`design_row`):
:func:`draw_properties` maps points of the unit cube to property values, and
:func:`apply_properties` sets them on the parameter sets.
"""
from __future__ import annotations

import dataclasses
import math
import numbers
from typing import Any, Literal, get_args

import numpy as np
import xarray as xr

from ..deprecation import renamed_keywords
from ..params import TrackParams, VehicleParams, check_fraction, parameter_info
from ..seeding import as_generator, child_seed

#: Properties drawn by default (model specification, section 8).
DEFAULT_PROPERTIES = ("kpw", "cpw", "ks", "cs", "kp", "kba", "ksb", "mba")
#: Every property that can be drawn, and the parameter set it belongs to.
PROPERTY_OWNER = {
    **{name: "vehicle" for name in VehicleParams.field_names() if name != "side_fraction"},
    **{name: "track" for name in TrackParams.field_names()},
}
#: The names of :data:`DISTRIBUTIONS` as a type.
DistributionName = Literal["normal", "lognormal", "uniform", "truncated_normal"]
#: The distributions a property can be drawn from (see :class:`PropertyDistribution`).
DISTRIBUTIONS: tuple[DistributionName, ...] = get_args(DistributionName)
#: The names of :data:`DESIGNS` as a type.
DesignName = Literal["random", "lhs", "sobol"]
#: The designs of a level's property draws (see :func:`design_points`).
DESIGNS: tuple[DesignName, ...] = get_args(DesignName)
# Points of the unit cube are kept this far inside it, so that no inverse CDF meets 0 or 1.
_EDGE = 2.0**-53


def property_units(properties) -> list[str]:
    """The unit of each named vehicle or track property (N/m, N s/m, kg, ...), from its field."""
    return [parameter_info(name, VehicleParams if PROPERTY_OWNER[name] == "vehicle" else TrackParams)[1]
            for name in check_properties(properties)]


def check_properties(properties) -> tuple[str, ...]:
    """Validate property names against :data:`PROPERTY_OWNER`; returns them as a tuple."""
    if isinstance(properties, str):
        properties = (properties,)
    properties = tuple(properties)
    unknown = [p for p in properties if p not in PROPERTY_OWNER]
    if unknown:
        raise ValueError(f"unknown property name(s) {unknown}; allowed: {sorted(PROPERTY_OWNER)}")
    if len(set(properties)) != len(properties):
        raise ValueError(f"property names repeat: {list(properties)}")
    return properties


def with_properties(vehicle: VehicleParams, track: TrackParams, names, values):
    """Copies of ``vehicle`` and ``track`` with the named properties set to ``values``."""
    changes: dict[str, dict[str, float]] = {"vehicle": {}, "track": {}}
    for name, value in zip(check_properties(names), values):
        changes[PROPERTY_OWNER[name]][name] = float(value)
    return dataclasses.replace(vehicle, **changes["vehicle"]), dataclasses.replace(track, **changes["track"])


def nominal_values(vehicle: VehicleParams, track: TrackParams, properties) -> list[float]:
    """The values of the named properties in ``vehicle`` and ``track`` (their nominal values)."""
    sets = {"vehicle": vehicle, "track": track}
    return [float(getattr(sets[PROPERTY_OWNER[name]], name)) for name in check_properties(properties)]


def apply_properties(vehicle: VehicleParams, track: TrackParams, properties, values, uncertainty: float = 0.0):
    """Set drawn values of the named properties: the parameter sets and the record :func:`perturb` returns.

    Parameters
    ----------
    vehicle, track : the parameter sets holding the nominal values
    properties : sequence of str
        Names of the properties (see :data:`PROPERTY_OWNER`).
    values : sequence of float
        One drawn value per property, in its own units (:func:`property_units`).
    uncertainty : float
        The uncertainty level of the draw (relative std), recorded in the record's attributes.

    Returns
    -------
    vehicle, track : copies with the drawn values
    drawn : xarray.DataArray
        Every drawn value over dim ``property``, with coords ``nominal`` (the value in the
        given sets), ``owner`` and ``units``.
    """
    properties = check_properties(properties)
    values = list(values)
    if len(values) != len(properties):
        raise ValueError(f"values must give one value per property ({len(properties)}), got {len(values)}")
    nominal = nominal_values(vehicle, track, properties)
    record = xr.DataArray(
        np.asarray(values, dtype=float), dims="property", name="property_value",
        coords={"property": list(properties), "nominal": ("property", np.asarray(nominal, dtype=float)),
                "owner": ("property", [PROPERTY_OWNER[n] for n in properties]),
                "units": ("property", property_units(properties))},
        attrs={"long_name": "property value drawn for the optimiser's model", "uncertainty": float(uncertainty)},
    )
    return (*with_properties(vehicle, track, properties, values), record)


@renamed_keywords(level="uncertainty")
def perturb(vehicle: VehicleParams | None = None, track: TrackParams | None = None, uncertainty: float = 0.0,
            properties=DEFAULT_PROPERTIES, seed=0):
    """Draw the selected properties from N(p, (uncertainty p)^2), truncated to positive values.

    Each property draws standard normals from the one generator of ``seed``, in the order of
    ``properties``, until its value is positive (rejection). A study whose properties are
    all plain (:attr:`PropertyDistribution.is_plain`), uncorrelated and drawn by the
    ``"random"`` design draws each case with this function.

    Parameters
    ----------
    vehicle, track : parameter sets holding the nominal values (defaults when None)
    uncertainty : float
        Relative standard deviation (0.05 = 5 %); the keyword was ``level`` (still taken,
        deprecated).
    properties : sequence of str
        Names of the properties to draw (see :data:`PROPERTY_OWNER`).
    seed : int, SeedSequence or Generator

    Returns
    -------
    vehicle, track : the perturbed parameter sets
    drawn : xarray.DataArray
        Every drawn value over dim ``property``, with coords ``nominal``, ``owner`` and
        ``units`` (each property's unit).
    """
    vehicle = vehicle or VehicleParams()
    track = track or TrackParams()
    uncertainty = check_fraction("uncertainty", uncertainty, high_open=True)
    properties = check_properties(properties)
    rng = as_generator(seed)
    drawn = []
    for name, p in zip(properties, nominal_values(vehicle, track, properties)):
        value = p
        if uncertainty > 0:
            for _ in range(1000):  # truncation to positive values by rejection
                value = p + uncertainty * p * rng.standard_normal()
                if value > 0:
                    break
            else:
                raise ValueError(f"could not draw a positive value of {name} at uncertainty {uncertainty}")
        drawn.append(value)
    return apply_properties(vehicle, track, properties, drawn, uncertainty)


def _finite(name: str, value) -> float | None:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name} must be a number, got {value!r} ({type(value).__name__})")
    if not math.isfinite(value):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    return float(value)


@dataclasses.dataclass(frozen=True)
class PropertyDistribution:
    """How one property is drawn at an uncertainty level above 0.

    At uncertainty level 0 every property keeps its nominal value p (the model as believed).
    At a level u > 0, a property without its own ``std`` has the level's relative std,
    ``s = u p``; one with its own ``std`` (or a uniform one with its own bounds) has the same
    distribution at every level > 0.

    Parameters
    ----------
    distribution : {"normal", "lognormal", "uniform", "truncated_normal"}
        - ``"normal"`` (default): N(p, s^2) truncated to positive values, the draw of
          :func:`perturb`;
        - ``"lognormal"``: the lognormal whose **mean** is p and whose std is s (its median is
          ``p / sqrt(1 + (s/p)^2)``, a little below p); needs p > 0;
        - ``"uniform"``: uniform on [low, high]; without bounds, on ``p -+ sqrt(3) s`` (mean p,
          std s), which must stay >= 0;
        - ``"truncated_normal"``: N(p, s^2) truncated to [low, high]; a bound not given is 0
          (low) or +inf (high). Its mean and std are those of the truncated distribution.
    std : float, optional
        s, > 0: the std of the normal before truncation, of the lognormal, or of the
        uniform (then without ``low`` and ``high``). Default: the level's relative std.
    relative : bool
        True (default): ``std``, ``low`` and ``high`` are fractions or multiples of p
        (``std = 0.05``: 5 % of p; ``low = 0.9``: 0.9 p). False: absolute values in the
        property's own units (:func:`property_units`); it then needs one of them.
    low, high : float, optional
        Bounds (>= 0, low < high) of a ``"uniform"`` (both or neither) or a
        ``"truncated_normal"`` (either or both) draw.

    Examples
    --------
    >>> float(PropertyDistribution("uniform", low=0.8, high=1.2).frozen(100.0, 0.05).mean())
    100.0
    """

    distribution: DistributionName = "normal"
    std: float | None = None
    relative: bool = True
    low: float | None = None
    high: float | None = None

    def __post_init__(self):
        if self.distribution not in DISTRIBUTIONS:
            raise ValueError(f"distribution must be one of {list(DISTRIBUTIONS)}, got {self.distribution!r}")
        if not isinstance(self.relative, bool):
            raise TypeError(f"relative must be true or false, got {self.relative!r}")
        for name in ("std", "low", "high"):
            object.__setattr__(self, name, _finite(name, getattr(self, name)))
        std, low, high, kind = self.std, self.low, self.high, self.distribution
        if std is not None and std <= 0:
            raise ValueError(f"std must be > 0, got {std!r}")
        for name, bound in (("low", low), ("high", high)):
            if bound is not None and bound < 0:
                raise ValueError(f"{name} must be >= 0 (drawn values are positive), got {bound!r}")
        if low is not None and high is not None and not low < high:
            raise ValueError(f"low must be < high, got low = {low!r}, high = {high!r}")
        bounded = low is not None or high is not None
        if bounded and kind not in ("uniform", "truncated_normal"):
            raise ValueError(f"low and high bound a 'uniform' or 'truncated_normal' distribution, not {kind!r}")
        if kind == "uniform" and (low is None) != (high is None):
            raise ValueError("a uniform distribution takes both low and high, or neither (then mean +- sqrt(3) std)")
        if kind == "uniform" and bounded and std is not None:
            raise ValueError("a uniform distribution takes low and high, or std, not both")
        if kind == "truncated_normal" and not bounded:
            raise ValueError("a truncated_normal distribution takes low, high or both (without them it is 'normal')")
        if not self.relative and std is None and not bounded:
            raise ValueError("relative = false applies to std, low and high: give at least one of them")

    @property
    def is_plain(self) -> bool:
        """Whether this is the default: the level's relative normal, truncated to positive values."""
        return self == PropertyDistribution()

    def to_dict(self) -> dict[str, Any]:
        """The fields that differ from their defaults (``{}`` for the plain normal)."""
        default = PropertyDistribution()
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)
                if getattr(self, f.name) != getattr(default, f.name)}

    def frozen(self, nominal: float, uncertainty: float):
        """The distribution at uncertainty level ``uncertainty`` > 0 of a property of nominal value ``nominal``.

        Returns a frozen :mod:`scipy.stats` distribution (``truncnorm``, ``lognorm`` or
        ``uniform``) in the property's units; ValueError if the parameters give none (a
        relative spread of a property whose nominal value is 0, a lognormal of one whose
        nominal value is not positive, a uniform reaching below 0, bounds with no probability).
        """
        from scipy import special, stats

        p = float(nominal)
        u = check_fraction("uncertainty", uncertainty, high_open=True)
        scale = p if self.relative else 1.0
        low = None if self.low is None else self.low * scale
        high = None if self.high is None else self.high * scale
        if self.distribution == "uniform" and low is not None and high is not None:
            if not 0 <= low < high:
                raise ValueError(f"uniform bounds {self.low!r}..{self.high!r} relative to the nominal value {p:g} "
                                 "are not 0 <= low < high: give them with relative = false")
            return stats.uniform(loc=low, scale=high - low)
        s = self.std * scale if self.std is not None else u * p
        if not (s > 0 and math.isfinite(s)):
            where = "its std" if self.std is not None else f"the level's relative std ({u:g})"
            raise ValueError(f"{where} times the nominal value {p:g} is not a spread > 0: give the std with "
                             "relative = false")
        if self.distribution == "lognormal":
            if not p > 0:
                raise ValueError(f"a lognormal needs a nominal value > 0, got {p:g}")
            sigma2 = math.log1p((s / p) ** 2)
            return stats.lognorm(s=math.sqrt(sigma2), scale=p * math.exp(-sigma2 / 2))
        if self.distribution == "uniform":
            low, high = p - math.sqrt(3.0) * s, p + math.sqrt(3.0) * s
            if low < 0:
                raise ValueError(f"uniform on the nominal value +- sqrt(3) std reaches {low:g} < 0: give low and "
                                 "high, or a smaller std")
            return stats.uniform(loc=low, scale=high - low)
        a = ((0.0 if low is None else low) - p) / s
        b = (math.inf if high is None else high - p) / s
        if not float(special.ndtr(b) - special.ndtr(a)) > 1e-12:
            raise ValueError(f"the bounds hold no probability of a normal of mean {p:g} and std {s:g} (they lie "
                             "more than 7 std from the nominal value)")
        return stats.truncnorm(a, b, loc=p, scale=s)


def correlation_matrix(properties, pairs) -> np.ndarray:
    """The correlation matrix of the drawn properties' Gaussian copula from ``[name, name, rho]`` entries.

    ``rho`` is the correlation of the copula's standard normals, one per property; the
    properties' Spearman rank correlation is then ``(6 / pi) asin(rho / 2)`` whatever their
    distributions. A pair not given is uncorrelated.

    Parameters
    ----------
    properties : sequence of str
        The drawn properties, in their order (the matrix's rows).
    pairs : sequence of (str, str, float)
        Two different drawn properties and their correlation, ``|rho| < 1``; a pair at most once.

    Returns
    -------
    numpy.ndarray (n, n)
        Symmetric, unit diagonal, positive definite (ValueError otherwise).
    """
    properties = list(check_properties(properties))
    corr = np.eye(len(properties))
    seen: set[frozenset[str]] = set()
    for entry in pairs:
        if isinstance(entry, str) or len(entry) != 3:
            raise ValueError(f"a correlation entry is [name, name, rho], got {entry!r}")
        a, b, rho = entry
        for name in (a, b):
            if name not in properties:
                raise ValueError(f"entry {list(entry)!r} names {name!r}, which is not drawn; drawn: {properties}")
        if a == b:
            raise ValueError(f"entry {list(entry)!r} pairs {a!r} with itself: give two different properties")
        if frozenset((a, b)) in seen:
            raise ValueError(f"entry {list(entry)!r} gives the pair {a!r}, {b!r} a second time")
        seen.add(frozenset((a, b)))
        rho = _finite(f"rho of entry {list(entry)!r}", rho)
        assert rho is not None
        if not abs(rho) < 1:
            raise ValueError(f"rho of entry {list(entry)!r} must be > -1 and < 1")
        i, j = properties.index(a), properties.index(b)
        corr[i, j] = corr[j, i] = rho
    if len(properties):
        smallest = float(np.linalg.eigvalsh(corr)[0])
        if not smallest > 1e-10:
            raise ValueError(f"the entries' correlation matrix is not positive definite (smallest eigenvalue "
                             f"{smallest:.3g}): the correlations contradict each other")
    return corr


def _check_count(name: str, value, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, numbers.Integral) or value < minimum:
        raise ValueError(f"{name} must be an int >= {minimum}, got {value!r}")
    return int(value)


def _fresh_generator(seed) -> np.random.Generator:
    """A Generator of a new SeedSequence equal to ``seed``: scipy's engines spawn from the one they are given."""
    return as_generator(child_seed(seed))


def design_points(design: str, n: int, dims: int, seed, *, block: int = 0) -> np.ndarray:
    """``n`` points of the unit cube ``[0, 1)^dims``, one row per test, of a design.

    Parameters
    ----------
    design : {"random", "lhs", "sobol"}
        - ``"random"``: independent uniform points;
        - ``"lhs"``: a Latin hypercube (:class:`scipy.stats.qmc.LatinHypercube`, scrambled):
          in each dimension, one point in each of the ``n`` strata ``[k/n, (k+1)/n)``;
        - ``"sobol"``: the first ``n`` points of one scrambled Sobol' sequence
          (:class:`scipy.stats.qmc.Sobol`), so that the first points stay the same whatever
          ``n``; its balance is best when ``n`` is a power of 2.
    n : int >= 1
    dims : int >= 0
    seed : int >= 0 or numpy.random.SeedSequence
    block : int >= 0
        ``"random"`` and ``"lhs"``: which of independent sets of ``n`` points, block ``b``
        drawn from ``child_seed(seed, b)`` (:func:`railmc.seeding.child_seed`). ``"sobol"`` is
        one sequence from ``seed``: its block must be 0 (take more of its points instead).

    Returns
    -------
    numpy.ndarray (n, dims)
    """
    from scipy.stats import qmc

    if design not in DESIGNS:
        raise ValueError(f"design must be one of {list(DESIGNS)}, got {design!r}")
    n, dims, block = _check_count("n", n, 1), _check_count("dims", dims, 0), _check_count("block", block, 0)
    if design == "sobol":
        if block:
            raise ValueError("a Sobol' design is one sequence: its block must be 0 (take more of its points)")
        if dims == 0:
            return np.empty((n, 0))
        return qmc.Sobol(dims, scramble=True, rng=_fresh_generator(seed)).random_base2((n - 1).bit_length())[:n]
    rng = _fresh_generator(child_seed(seed, block))
    if design == "lhs":
        return qmc.LatinHypercube(dims, scramble=True, rng=rng).random(n) if dims else np.empty((n, 0))
    return rng.random((n, dims))


def design_row(design: str, index: int, block_size: int, dims: int, seed) -> np.ndarray:
    """Row ``index`` of a level's design: the unit-cube point of its test ``index``.

    A level's rows stay the same when its tests are extended beyond ``block_size`` (its
    declared number of tests): ``"sobol"`` rows are the points of one sequence, row ``j``
    its point ``j`` (whatever ``block_size``); ``"lhs"`` and ``"random"`` rows come in blocks
    of ``block_size`` rows, row ``j`` being row ``j % block_size`` of block
    ``j // block_size`` (:func:`design_points`), so that a level's declared tests are one
    Latin hypercube and each further batch of ``block_size`` tests another.

    Returns
    -------
    numpy.ndarray (dims,)
    """
    from scipy.stats import qmc

    if design not in DESIGNS:
        raise ValueError(f"design must be one of {list(DESIGNS)}, got {design!r}")
    index, block_size = _check_count("index", index, 0), _check_count("block_size", block_size, 1)
    dims = _check_count("dims", dims, 0)
    if design == "sobol":
        if dims == 0:
            return np.empty(0)
        engine = qmc.Sobol(dims, scramble=True, rng=_fresh_generator(seed))
        if index:
            engine.fast_forward(index)
        return np.array(engine.random(1)[0])
    block, row = divmod(index, block_size)
    return design_points(design, block_size, dims, seed, block=block)[row]


def draw_properties(points, distributions, nominal, uncertainty: float, *, correlation=None,
                    properties=None) -> np.ndarray:
    """Property values at points of the unit cube: each property's inverse CDF, through a Gaussian copula.

    At uncertainty level 0 every value is its nominal one. At a level > 0, with a
    ``correlation`` matrix ``R``, each point ``v`` becomes correlated uniforms
    ``w = Phi(L Phi^-1(v))`` (``R = L L^T``; independent uniform points give ``w`` of that
    Gaussian copula), and each property's value is the inverse CDF of its distribution
    (:meth:`PropertyDistribution.frozen`) at its ``w``. Points are kept ``2**-53`` inside
    the cube.

    Parameters
    ----------
    points : array (n, d)
        Points of ``[0, 1]^d`` (:func:`design_points`, :func:`design_row`).
    distributions : sequence of PropertyDistribution, length d
    nominal : sequence of float, length d
        Each property's nominal value, in its own units.
    uncertainty : float
        The uncertainty level (relative std), 0 <= u < 1.
    correlation : array (d, d), optional
        The copula's correlation matrix (:func:`correlation_matrix`); None: independent.
    properties : sequence of str, optional
        The properties' names, for the messages.

    Returns
    -------
    numpy.ndarray (n, d)
        Every value finite and > 0 (ValueError naming the property otherwise).
    """
    from scipy import special

    points = np.asarray(points, dtype=float)
    distributions, nominal = list(distributions), np.asarray(nominal, dtype=float)
    d = len(distributions)
    names = list(properties) if properties is not None else [f"property {k}" for k in range(d)]
    if points.ndim != 2 or points.shape[1] != d or nominal.shape != (d,) or len(names) != d:
        raise ValueError(f"points must be (n, {d}) for {d} distributions, nominal values and names, got points of "
                         f"shape {points.shape}, {nominal.size} nominal values and {len(names)} names")
    if not ((points >= 0) & (points <= 1)).all():
        raise ValueError("points must lie in the unit cube [0, 1]")
    for dist in distributions:
        if not isinstance(dist, PropertyDistribution):
            raise TypeError(f"distributions must be PropertyDistribution, got {type(dist).__name__}")
    uncertainty = check_fraction("uncertainty", uncertainty, high_open=True)
    if uncertainty == 0:
        return np.tile(nominal, (points.shape[0], 1))
    w = np.clip(points, _EDGE, 1 - _EDGE)
    if correlation is not None:
        corr = np.asarray(correlation, dtype=float)
        if corr.shape != (d, d) or not np.allclose(corr, corr.T) or not np.allclose(np.diag(corr), 1.0):
            raise ValueError(f"correlation must be a symmetric ({d}, {d}) matrix with a unit diagonal")
        try:
            lower = np.linalg.cholesky(corr)
        except np.linalg.LinAlgError:
            raise ValueError("correlation must be positive definite") from None
        w = np.clip(special.ndtr(special.ndtri(w) @ lower.T), _EDGE, 1 - _EDGE)
    values = np.empty_like(w)
    for k, (dist, p, name) in enumerate(zip(distributions, nominal, names)):
        try:
            values[:, k] = dist.frozen(p, uncertainty).ppf(w[:, k])
        except ValueError as exc:
            raise ValueError(f"{name}: {exc}") from None
        bad = ~(np.isfinite(values[:, k]) & (values[:, k] > 0))
        if bad.any():
            raise ValueError(f"{name}: drew {values[bad, k][0]!r}, not a finite value > 0 ({dist.distribution} of "
                             f"nominal {p:g} at uncertainty {uncertainty:g})")
    return values

"""A study's factors: study fields swept over lists of values, crossed with the uncertainty levels.

A ``[factors]`` table names study fields and the values each takes::

    [factors]
    noise = [0.01, 0.03, 0.10]
    speed_kmh = [80.0, 120.0, 160.0]
    track_class = [4, 6]
    method = ["least_squares", "ce", "double_integration"]
    zip = [["noise", "speed_kmh"]]      # optional: these vary together, not crossed
    common_draws = true                 # optional (default): every cell draws the same noise, properties, profile

Every combination of the factors' values is a *cell* (full factorial unless ``zip`` pairs
some), and each cell is a study of today's form (:class:`railmc.studies.spec.Study`) with
those values; a cell's cases are its levels' tests. Each factor is a dim of the store, so
``ds.sel(noise=0.05, speed_kmh=150)`` selects a cell; the factors of a ``zip`` group share
one dim, named by the group's first factor, the others coordinates along it with an index
of their own (``ds.sel(speed_kmh=120)`` works there too). ``method`` is not a dim of its own:
its values are the study's methods, the store's dim ``method`` as in any study.

Seeds. With ``common_draws`` (the default) a case's noise, property draws, CE seed and
profile (``[profile] vary = true``) derive from its level and test alone, so every cell sees
the same random numbers and a factor's effect is read pairwise, not through independent
noise; with ``common_draws = false`` the key also holds the cell's coordinates (a stable hash
of the factors' names and values, so adding a value to a factor leaves the other cells'
draws as they were).
"""
from __future__ import annotations

import hashlib
import itertools
import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

from ..params import TrackParams, VehicleParams

__all__ = ["STUDY_FACTORS", "PROFILE_FACTORS", "FACTOR_OPTIONS", "FactorDim", "factor_names", "parse_factors",
           "factor_dims", "cell_coordinates", "cell_overrides", "cell_seed_key", "coordinate_value"]

#: Top-level study fields a factor may sweep.
STUDY_FACTORS = ("noise", "speed_kmh", "channels", "evaluator", "method")
#: Fields of the ``[profile]`` table a factor may sweep, by their own names.
PROFILE_FACTORS = ("track_class", "length")
#: Keys of ``[factors]`` that are options, not factors.
FACTOR_OPTIONS = ("zip", "common_draws")


def factor_names() -> tuple[str, ...]:
    """Every name a factor may have: study fields, profile fields, vehicle and track fields."""
    return STUDY_FACTORS + PROFILE_FACTORS + tuple(VehicleParams.field_names()) + tuple(TrackParams.field_names())


@dataclass(frozen=True)
class FactorDim:
    """One dim of a factored store: its name, and each factor along it with its values (a zip group has several)."""

    name: str
    factors: tuple[tuple[str, tuple], ...]  #: (factor name, its values), the dim's own factor first

    @property
    def size(self) -> int:
        return len(self.factors[0][1])


def coordinate_value(name: str, value):
    """A factor's value as a store coordinate: a channel list is its names joined by ``+``."""
    if name == "channels":
        return "+".join(value)
    return value


def parse_factors(table: Mapping[str, Any]) -> tuple[dict[str, list], list[list[str]], bool]:
    """Check a ``[factors]`` table; returns (factor -> values, zip groups, common_draws).

    Raises ValueError naming the key and what it allows.
    """
    table = dict(table)
    zips = table.pop("zip", [])
    common = table.pop("common_draws", True)
    if not isinstance(common, bool):
        raise ValueError(f"factors.common_draws must be true or false, got {common!r}")
    allowed = factor_names()
    factors: dict[str, list] = {}
    for name, values in table.items():
        if name not in allowed:
            raise ValueError(f"factors.{name}: not a factor; a factor is one of {list(allowed)} "
                             f"(options: {list(FACTOR_OPTIONS)})")
        if not isinstance(values, list) or not values:
            raise ValueError(f"factors.{name} must be a non-empty list of values, got {values!r}")
        keys = [json.dumps(v, sort_keys=True) for v in values]
        if len(set(keys)) != len(keys):
            raise ValueError(f"factors.{name}: values repeat: {values}")
        factors[name] = list(values)
    if not isinstance(zips, list) or not all(isinstance(g, list) for g in zips):
        raise ValueError(f"factors.zip must be a list of lists of factor names, got {zips!r}")
    seen: set[str] = set()
    for group in zips:
        if len(group) < 2:
            raise ValueError(f"factors.zip: a group pairs two or more factors, got {group}")
        for name in group:
            if name not in factors:
                raise ValueError(f"factors.zip: {name!r} is not one of the factors {list(factors)}")
            if name == "method":
                raise ValueError("factors.zip: method is the store's dim method, crossed with every cell; "
                                 "it cannot be zipped")
            if name in seen:
                raise ValueError(f"factors.zip: {name!r} is in two groups")
            seen.add(name)
        sizes = {name: len(factors[name]) for name in group}
        if len(set(sizes.values())) != 1:
            raise ValueError(f"factors.zip: the factors of a group need as many values each, got {sizes}")
    return factors, [list(g) for g in zips], common


def factor_dims(factors: Mapping[str, list], zips: Sequence[Sequence[str]]) -> list[FactorDim]:
    """The store's factor dims in the order the factors are written (``method`` is not one)."""
    grouped = {name: group for group in zips for name in group}
    dims: list[FactorDim] = []
    done: set[str] = set()
    for name in factors:
        if name == "method" or name in done:
            continue
        group = grouped.get(name, [name])
        dims.append(FactorDim(group[0], tuple((g, tuple(factors[g])) for g in group)))
        done.update(group)
    return dims


def cell_coordinates(dims: Sequence[FactorDim]) -> list[tuple[tuple[int, ...], dict[str, Any]]]:
    """Every cell: its index along each factor dim, and each factor's value there."""
    cells = []
    for index in itertools.product(*(range(d.size) for d in dims)):
        values: dict[str, Any] = {}
        for d, k in zip(dims, index):
            for name, vals in d.factors:
                values[name] = vals[k]
        cells.append((tuple(index), values))
    return cells


def cell_overrides(data: dict[str, Any], values: Mapping[str, Any]) -> dict[str, Any]:
    """A study's data (a dict as the file gives it) with a cell's factor values set, ``[factors]`` dropped."""
    out = {k: v for k, v in data.items() if k != "factors"}
    vehicle, track = set(VehicleParams.field_names()), set(TrackParams.field_names())
    for name, value in values.items():
        if name in STUDY_FACTORS:
            out[name] = value
        elif name in PROFILE_FACTORS:
            out["profile"] = {**out.get("profile", {}), name: value}
        elif name in vehicle:
            out["vehicle"] = {**out.get("vehicle", {}), name: value}
        elif name in track:
            out["track"] = {**out.get("track", {}), name: value}
        else:  # parse_factors refuses it first
            raise ValueError(f"factors.{name}: not a factor")
    return out


def cell_seed_key(values: Mapping[str, Any]) -> tuple[int, ...]:
    """The seed key of a cell's draws when they are not common: a stable hash of its factors' names and values."""
    text = json.dumps({k: coordinate_value(k, v) for k, v in values.items() if k != "method"}, sort_keys=True)
    return (int.from_bytes(hashlib.sha256(text.encode()).digest()[:4], "little"),)

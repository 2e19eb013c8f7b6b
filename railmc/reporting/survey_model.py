"""The vehicle and track a surveyed line was inferred with: the section of ``survey.md`` that names them.

A line store (:func:`railmc.infer_line`) keeps the parameter sets its segments were
inferred with in its attrs (``vehicle`` and ``track``, JSON of
:class:`~railmc.VehicleParams` and :class:`~railmc.TrackParams`), and
:func:`railmc.line_profile` passes them on to the line. Least squares takes them as exact:
the inferred profile is the one under which this car on this track gives the recorded
acceleration, so a survey is only as good as the car and track it assumes. The store
records the values, not the file they were read from: the section says whether they are
railmc's defaults (the paper's car and track) and, where not, which fields differ.
"""
from __future__ import annotations

import json
import math
from dataclasses import fields

import numpy as np
import pandas as pd

from ..inference.observability import DEFAULT_NOISE, SEEN_RATIO, barely_seen, format_spans, observability
from ..inference.problem import LS_CHANNEL
from ..params import SimulationParams, TrackParams, VehicleParams
from .document import Block

__all__ = ["MODEL_SETS", "assumed_model", "model_blocks", "line_channels", "observability_text"]

#: The parameter sets the section names: the line's attr, the class, what its defaults are and the flag that
#: gives it.
MODEL_SETS = (("vehicle", VehicleParams, "the paper's car (its Table 2)", "--vehicle"),
              ("track", TrackParams, "the paper's track (its Table 3)", "--track"))


def assumed_model(line) -> dict | None:
    """The line's vehicle and track (``{"vehicle": VehicleParams, "track": TrackParams}``), or None when its attrs
    do not hold them (a line not read from a line store)."""
    attrs = getattr(line, "attrs", {})
    if not all(name in attrs for name, *_ in MODEL_SETS):
        return None
    try:
        return {name: cls.from_dict(json.loads(attrs[name])) for name, cls, *_ in MODEL_SETS}
    except (TypeError, ValueError) as exc:
        raise ValueError(f"line's vehicle or track attr is not a railmc parameter set: {exc}") from None


def line_channels(line) -> tuple[str, ...]:
    """The channels a line was inferred from: its ``channels`` attr (comma-separated), else the leading bogie's
    bounce (the only channel a line store's segments are inferred from without it)."""
    names = str(getattr(line, "attrs", {}).get("channels", "") or "")
    return tuple(n.strip() for n in names.split(",") if n.strip()) or (LS_CHANNEL,)


def _median_speed(line, model_sim: SimulationParams) -> float:
    """The line's median speed (m/s), else its model's (lowest) speed."""
    if "speed" in getattr(line, "variables", {}):
        speed = np.asarray(line["speed"].values, dtype=float)
        speed = speed[np.isfinite(speed) & (speed > 0)]
        if speed.size:
            return float(np.median(speed))
    return float(model_sim.reference_speed)


def observability_text(line) -> str:
    """One sentence: the wavelengths the line's channels barely see (posterior std above half the prior's).

    :func:`railmc.observability` with the line's vehicle and track, its channels
    (:func:`line_channels`), its median speed and the noise its segments estimated (the
    ``noise_level_estimate`` attr; 3 % without it). A line without its vehicle and track
    gets a sentence saying so.
    """
    model = assumed_model(line)
    if model is None:
        return ("Wavelengths the channels barely see: unknown (the line holds no vehicle and track to compute them "
                "with, railmc.observability).")
    attrs = line.attrs
    sim = SimulationParams.from_dict(json.loads(attrs["sim"])) if "sim" in attrs else SimulationParams()
    channels = line_channels(line)
    speed = _median_speed(line, sim)
    noise = float(attrs.get("noise_level_estimate", DEFAULT_NOISE))
    noise = noise if math.isfinite(noise) and 0 < noise <= 1 else DEFAULT_NOISE
    ds = observability(channels, model["vehicle"], model["track"], sim=sim, speed=speed, noise=noise)
    return (f"Wavelengths the channels barely see (posterior std above {SEEN_RATIO:g} of the prior's, "
            f"railmc.observability of {', '.join(channels)} at {3.6 * speed:.0f} km/h, the line's median speed, "
            f"noise {100 * noise:.3g} % of the signal's std): {format_spans(barely_seen(ds))}.")


def _number(value) -> str:
    return f"{value:.6g}"


def model_blocks(line) -> list[Block]:
    """The ``Assumed vehicle and track`` section of ``survey.md``: where each set comes from, and every field.

    Returns
    -------
    list of blocks
        A heading, a paragraph naming each set's source (railmc's defaults, or given, with
        the fields that differ from the defaults) and a table of every field: its set, name,
        meaning, value, unit and, where it differs, railmc's default; then
        :func:`observability_text`.
    """
    blocks: list[Block] = [("h2", "Assumed vehicle and track")]
    model = assumed_model(line)
    if model is None:
        return blocks + [("p", "Unknown: the line holds no vehicle and track (it was not read from a line store, "
                               "which records those its segments were inferred with).")]
    sources, rows = [], []
    for name, cls, what, option in MODEL_SETS:
        params, default = model[name], cls()
        differ = [f.name for f in fields(cls) if getattr(params, f.name) != getattr(default, f.name)]
        if differ:
            sources.append(f"{name.capitalize()}: given with the inference ({option} FILE, or a line study's "
                           f"[{name}] table), which differs from railmc's defaults in {', '.join(differ)}.")
        else:
            sources.append(f"{name.capitalize()}: railmc's defaults, {what}: `{cls.__name__}()`.")
        for f in fields(cls):
            value, unit = getattr(params, f.name), f.metadata["unit"]
            rows.append({"set": name, "field": f.name, "meaning": f.metadata["doc"], "value": _number(value),
                         "unit": "" if unit == "-" else unit,
                         "railmc's default": _number(getattr(default, f.name)) if f.name in differ else ""})
    text = ("Each segment was inferred as the response of this car on this track, taken as exact: a car or "
            "track that differs from them moves the inferred profile. The line records the values, not the files "
            "they were read from.")
    return blocks + [("p", text), ("list", sources), ("table", pd.DataFrame(rows), False),
                     ("p", observability_text(line))]

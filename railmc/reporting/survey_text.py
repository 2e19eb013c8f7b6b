"""The survey's sentences read from a stitched line's attrs: its solves' convergence, the axle comb's alignment,
the logger its segments modelled (:mod:`~railmc.reporting.survey_report` writes them into ``survey.md``)."""
from __future__ import annotations

__all__ = ["convergence_text", "comb_text", "logger_text"]


def convergence_text(line) -> str:
    """Which inference segments' solves stopped short of convergence, from the line's attrs (see
    :func:`railmc.line_profile`), or that none did."""
    attrs = line.attrs
    if "segments_stopped_short" not in attrs:
        return "The line does not record whether its inference converged (it was not read from a line store)."
    short = str(attrs["segments_stopped_short"])
    unknown = str(attrs.get("segments_convergence_unknown", ""))
    if short:
        text = (f"The solve of inference segment(s) {short} stopped short of convergence (a solver stage at its "
                "iteration cap): the line there may be less accurate than elsewhere.")
    else:
        text = "No inference segment's solve stopped short of convergence."
    if unknown:
        text += f" Not recorded for segment(s) {unknown}."
    return text


def comb_text(line) -> str | None:
    """Whether the stitched line aligned its segments' axle comb, and the sigmas it found, from the line's attrs (see
    :func:`railmc.line_profile`); None for a line not read from a line store."""
    attrs = line.attrs
    if "comb_alignment" not in attrs:
        return None
    if attrs["comb_alignment"] == "map":
        return (f"The inference segments' errors at the axle comb's wavelengths (2 Lb / (2k+1), which the bogie's "
                f"bounce does not see) were aligned across {int(attrs['comb_overlaps'])} overlaps of consecutive "
                f"segments; estimated per coefficient, a segment's comb error "
                f"{1e3 * float(attrs['comb_sigma_segment']):.3g} mm (sigma_c) and an overlap's noise "
                f"{1e3 * float(attrs['comb_sigma_difference']):.3g} mm (sigma_d).")
    if not int(attrs.get("comb_blind", 1)):
        return (f"The inference segments' errors at the axle comb's wavelengths were not aligned across segments: "
                f"their channels ({attrs.get('channels', '')}) see the comb themselves.")
    if not attrs.get("align_comb", True):
        return ("The inference segments' errors at the axle comb's wavelengths were not aligned across segments "
                "(turned off).")
    return ("The inference segments' errors at the axle comb's wavelengths were not aligned across segments: no "
            "overlap of two inferred segments was long enough.")


def logger_text(line) -> str | None:
    """The logger the recording's channels passed through, which every segment's model passed its own through, from
    the line's ``logger`` attr (a :class:`railmc.LoggerParams` as JSON, see :func:`railmc.line_profile`); None for a
    recording of no stated logger."""
    import json

    from ..params import LoggerParams

    text = line.attrs.get("logger", "")
    if not text:
        return None
    logger = LoggerParams.from_dict(json.loads(text))
    if logger.filter == "none":
        path = "no anti-alias filter"
    else:
        path = (f"a {logger.phase} Butterworth low-pass of order {logger.order} at {logger.cutoff_hz:g} Hz")
    drift = ("bias and drift high-passed out of data and model alike below "
             f"{logger.drift_wavelength:g} m (longer waves are the prior's)" if logger.drift != "none"
             else "no treatment of bias and drift")
    return (f"The recording's logger, modelled in every inference segment: {path}; {drift}.")

"""The section of ``survey.md`` on a line's posterior draws (:mod:`~railmc.reporting.survey_draws` makes their
columns)."""
from __future__ import annotations

from .document import Block
from .survey import mm_table, segments_frame

__all__ = ["draw_blocks"]


def draw_blocks(segments) -> list[Block]:
    """The section on the posterior draws: what the probabilities are, the EN 13848-6 classes, the segments at
    risk."""
    if "P_alert" not in segments:
        return []
    attrs = segments.attrs
    blocks: list[Block] = [("h2", "Probabilities from the posterior draws"), (
        "p", f"Each segment graded in each of {int(attrs['samples'])} posterior draws of the profile (the inference's "
             "exact draws, with the vehicle and track drawn per draw when a property uncertainty was given): "
             "P_alert, P_intervention and P_immediate_action are the shares of draws at or past each class; "
             "D1_std_lo/hi and D1_max_lo/hi the 5 % and 95 % quantiles of the draws (a 90 % interval; shaded on the "
             "strip map). With few draws a probability is coarse: 1 / draws apart.")]
    if "en_13848_6_source" in attrs:
        blocks.append(("p", f"EN 13848-6 class A-E of the D1 standard deviation per segment (en_13848_6_class, "
                            f"with the share of draws in it): boundaries {attrs['en_13848_6_boundaries_mm']} mm for "
                            f"{attrs['en_13848_6_band_kmh']} km/h. Source: {attrs['en_13848_6_source']}."))
    else:
        blocks.append(("p", f"EN 13848-6 class left empty: {attrs.get('en_13848_6_note', '')}."))
    if "at_risk" in segments:
        df = segments_frame(segments)
        flagged = df[df["at_risk"]]
        rename = {"segment_start": "start (m)", "segment_end": "end (m)", "limit_class": "class",
                  "risk_class": "risk class", "P_alert": "P alert", "P_intervention": "P intervention",
                  "P_immediate_action": "P immediate action", "D1_std_lo": "D1 std 5 % (mm)",
                  "D1_std_hi": "D1 std 95 % (mm)", "D1_max_lo": "D1 max 5 % (mm)", "D1_max_hi": "D1 max 95 % (mm)"}
        text = (f"{len(flagged)} of {len(df)} segments at risk: the probability of a class (alert or worse) "
                f"reaches {float(attrs['risk']):g} (risk_class the worst such class; at_risk in segments.csv; "
                "marked on the strip map): better a visit than a miss.")
        blocks.append(("p", text))
        if len(flagged):
            blocks.append(("table", mm_table(flagged, rename), False))
    return blocks

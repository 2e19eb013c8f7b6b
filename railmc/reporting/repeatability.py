"""The repeatability section of a survey of repeated passes (``survey.md``) and its ``repeatability.csv``.

Reads :func:`railmc.quality.repeatability.pass_repeatability`'s table, never the inference.
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from ..quality.repeatability import REPEATABILITY_TOLERANCE
from .document import Block
from .survey import mm_table

__all__ = ["REPEATABILITY_FILE", "repeatability_blocks"]

#: The file of the per-segment table, beside the survey.
REPEATABILITY_FILE = "repeatability.csv"
_RENAME = {"segment_start": "start (m)", "segment_end": "end (m)", "passes": "passes",
           "D1_std_range": "D1 std range (mm)", "D1_max_range": "D1 max range (mm)",
           "max_difference": "largest difference (mm)", "within_tolerance": "within 3.2 mm",
           "coherence_D1": "coherence D1", "coherence_D2": "coherence D2"}


def repeatability_blocks(table: pd.DataFrame, worst: int = 10) -> list[Block]:
    """The section: how the passes' own profiles agree per segment, the ``worst`` segments by largest difference."""
    compared = table[table["passes"] >= 2]
    blocks: list[Block] = [("h2", "Repeatability between the passes")]
    if compared.empty:
        return blocks + [("p", "No segment is covered by two passes or more: nothing to compare.")]
    within = compared["within_tolerance"].astype(bool)
    coherence = {band: compared[f"coherence_{band}"].dropna() for band in ("D1", "D2")}
    median = {band: float(np.median(v)) if len(v) else float("nan") for band, v in coherence.items()}
    blocks.append(("p", f"Each pass inferred alone and laid on the first pass's frame, compared per segment where "
                        f"two passes or more cover it ({len(compared)} of {len(table)} segments), as EN 13848-2 "
                        "validates a measuring system by repeated runs: the range of the D1 standard deviation and of "
                        "the D1 mean-to-peak between the passes, the largest difference between two passes' D1-band "
                        f"profiles at one place against the {1e3 * REPEATABILITY_TOLERANCE:.1f} mm of 49 CFR 213.333 "
                        f"(within it in {int(within.sum())} of {len(compared)} segments), and the magnitude-squared "
                        f"coherence between the passes per band (median D1 {median['D1']:.3f}, D2 {median['D2']:.3f}). "
                        f"Every segment: [{REPEATABILITY_FILE}]({REPEATABILITY_FILE}) (lengths in mm)."))
    shown = compared.sort_values("max_difference", ascending=False, kind="stable").head(worst)
    blocks += [("p", f"The {len(shown)} segments of the largest difference:"),
               ("table", mm_table(shown, _RENAME), False)]
    return blocks

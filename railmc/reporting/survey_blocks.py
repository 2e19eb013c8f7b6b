"""The text of a line's ``survey.md`` (:func:`~railmc.reporting.survey_report.write_survey`): its blocks.

:func:`survey_blocks` gives the report's blocks (:mod:`railmc.reporting.document`): the line's
extent, speed and provenance, what its inference noted, the plausibility checks, the limits,
the model, the segments per class, the worst segments, the draws, the strip map, the detection
against the truth and the known defects, and the list of files.
"""
from __future__ import annotations

import numpy as np
import pandas as pd

from ..quality.limits import LIMIT_CLASSES
from ..recording.plausibility import survey_lines
from .document import Block
from .survey import MM_PER_M, class_rank, comb_text, convergence_text, logger_text, mm_table, segments_frame
from .survey_defects import DEFECT_MARGIN
from .survey_draw_report import draw_blocks
from .survey_files import SURVEY_FILES
from .survey_model import model_blocks

__all__ = ["survey_blocks"]


def survey_blocks(line, segments, limits, detection, defects, notes) -> list[Block]:
    """The blocks of ``survey.md``: ``segments`` (:func:`~railmc.reporting.survey.survey_segments`) of ``line``
    classified by ``limits``, the ``detection`` table and ``defects`` when the truth is known (else None), the
    ``notes`` said first; its last block the list of files."""
    x = np.asarray(line["x"].values, dtype=float)
    attrs = segments.attrs
    length = x[-1] - x[0]
    text = [f"Line from {x[0]:g} to {x[-1]:g} m ({length / 1e3:.3g} km, {x.size} samples every "
            f"{attrs['line_spacing']:.4g} m); inferred from {attrs['inferred_start']:g} to "
            f"{attrs['inferred_end']:g} m."]
    if "settling_length" in attrs:
        text.append(f"Settling length (not inferred): {attrs['settling_length']:g} m.")
    if "speed_min_kmh" in attrs:
        text.append(f"Speed {attrs['speed_min_kmh']:.1f} to {attrs['speed_max_kmh']:.1f} km/h.")
    else:
        text.append("The line holds no speed.")
    if "time" in line.coords:
        t = np.asarray(line["time"].values, dtype=float)
        t = t[np.isfinite(t)]
        if t.size:
            text.append(f"Recording time {t.max() - t.min():.1f} s.")
    if line.attrs.get("git_commit"):
        text.append(f"Inferred by railmc at commit `{line.attrs['git_commit']}`.")
    blocks: list[Block] = [("h1", "railmc survey: track quality of the line"), ("p", " ".join(text)),
                           ("p", convergence_text(line))]
    if comb_text(line):
        blocks.append(("p", comb_text(line)))
    if logger_text(line):
        blocks.append(("p", logger_text(line)))
    blocks += [("p", n) for n in notes]
    if survey_lines(line.attrs):  # what the recording's plausibility checks found, before the grades
        blocks += [("h2", "Plausibility"), ("list", survey_lines(line.attrs))]
    class_4, class_5 = limits.chord_class_4, limits.chord_class_5
    fra = class_4 is not None and class_5 is not None
    if class_4 is not None and class_5 is not None:
        chord = (f"62 ft chord mid-ordinate: FRA class 4 {MM_PER_M * class_4:g} mm, class 5 "
                 f"{MM_PER_M * class_5:g} mm (in segments.csv as chord_max; not classified)")
    else:
        chord = "62 ft chord mid-ordinate: no FRA limits in the limits file (in segments.csv as chord_max)"
    blocks += [("h2", "Limits"),
               ("p", f"EN 13848-5{' and 49 CFR 213.63' if fra else ''} limits {attrs['limits_origin']}; the "
                     f"{limits.bound} end of each range of the standard. Source: {limits.source}."),
               ("list", [f"D1 isolated defect (mean to peak): alert {MM_PER_M * limits.d1_alert:g} mm, "
                         f"intervention {MM_PER_M * limits.d1_intervention:g} mm, immediate action "
                         f"{MM_PER_M * limits.d1_immediate_action:g} mm",
                         f"D1 standard deviation per {limits.std_segment_length:g} m: alert "
                         f"{MM_PER_M * limits.d1_std_alert:g} mm",
                         chord]),
               ("p", "A segment is classified by limit_class: immediate action when D1_max reaches the immediate "
                     "action limit, else intervention when it reaches the intervention limit, else alert when D1_max "
                     "reaches the alert limit or D1_std the standard-deviation limit, else ok. "
                     f"D1 and D2: {attrs.get('band_filter', '')}.")]
    blocks += model_blocks(line)
    classes = [str(c) for c in np.asarray(segments["limit_class"].values)]
    lengths = np.asarray(segments["segment_end"].values) - np.asarray(segments["segment_start"].values)
    fraction = np.asarray(segments["inferred_fraction"].values, dtype=float)
    counts = pd.DataFrame({"limit_class": list(LIMIT_CLASSES),
                           "segments": [classes.count(c) for c in LIMIT_CLASSES],
                           "inferred length (km)": [float((lengths * fraction)[np.array(classes) == c].sum()) / 1e3
                                                    for c in LIMIT_CLASSES]})
    if "actual_limit_class" in segments:
        actual = [str(c) for c in np.asarray(segments["actual_limit_class"].values)]
        counts["segments by the actual profile"] = [actual.count(c) for c in LIMIT_CLASSES]
    partial = int((fraction < 1).sum())
    blocks += [("h2", "Segments per class"),
               ("p", f"{segments.sizes['segment']} segments of {attrs['segment_length']:g} m with an inferred sample "
                     f"({attrs['segments_not_inferred']} of the line's {attrs['segments_on_line']} left out, not "
                     f"inferred at all); {partial} only partly inferred, classified from their inferred part. "
                     "Every segment: [segments.csv](segments.csv) (positions in m, lengths in mm)."),
               ("table", counts, False)]
    df = segments_frame(segments)
    df["class_rank"] = class_rank(df["limit_class"])
    worst = df.sort_values(["class_rank", "D1_max", "D1_std"], ascending=False, kind="stable").head(10)
    rename = {"segment_start": "start (m)", "segment_end": "end (m)", "limit_class": "class",
              "D1_std": "D1 std (mm)", "D1_max": "D1 max (mm)", "chord_max": "chord (mm)",
              "profile_std": "posterior std (mm)", "inferred_fraction": "inferred",
              "actual_limit_class": "actual class", "actual_D1_max": "actual D1 max (mm)"}
    blocks += [("h2", f"The {len(worst)} worst segments"),
               ("p", "By class, then D1 mean to peak. The posterior std is the mean posterior standard deviation of "
                     "the elevations, the band of the inferred profile; no interval of D1 std is given (it needs "
                     "the posterior correlation between elevations, which the line does not hold)."),
               ("table", mm_table(worst, rename), False)]
    blocks += draw_blocks(segments)
    blocks += [("h2", "Strip map"), ("p", "![Track quality along the line](strip_map.png)"),
               ("p", "The same map to zoom into, each segment's row of segments.csv shown on hover: "
                     f"[{SURVEY_FILES['html']}]({SURVEY_FILES['html']}) (open it in a browser; it needs no network).")]
    if detection is not None:
        blocks += [("h2", "Detection against the actual profile"),
                   ("p", "Segments at or above each class by the actual and by the inferred profile; hits are at or "
                         "above by both, misses by the actual only, false alarms by the inferred only."),
                   ("table", detection, False)]
    if defects is not None:
        found = int(defects["found"].sum())
        blocks += [("h2", "Known defects"),
                   ("p", f"{found} of {len(defects)} defects found. Local D1 peak: mean to peak of D1 within "
                         f"{DEFECT_MARGIN:g} m of the defect; class by the isolated-defect limits alone. Found: the "
                         "inferred class is alert or above when the actual one is; for a defect below the alert "
                         "limit, the inferred peak is within 50 % of the actual one."),
                   ("table", defects, False)]
    files = [f"[{name}]({name})" for key, name in SURVEY_FILES.items() if key != "report"]
    blocks += [("h2", "Files"), ("list", files)]
    return blocks

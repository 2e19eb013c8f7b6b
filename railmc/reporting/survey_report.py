"""The strip map and the written survey of a line (:mod:`railmc.reporting.survey`).

:func:`fig_strip_map` draws the line's profile, its posterior band and the classes of its
segments along the line; :func:`write_survey` writes ``segments.csv``, ``strip_map.png``,
``survey.html`` (:mod:`~railmc.reporting.survey_html`) and ``survey.md`` into a directory,
atomically. Everything is computed from the line.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.figure import Figure
from matplotlib.patches import Patch

from ..io import atomic_output
from ..quality.limits import LIMIT_CLASSES
from .document import render_markdown
from .figures import PNG_DPI, new_figure
from .strip_profile import ENVELOPE_LENGTH, PLOT_BINS, draw_profile
from .survey import (
    MM_PER_M,
    check_line,
    check_new_files,
    detection_table,
    segments_frame,
    segments_limits,
    survey_segments,
)
from .survey_blocks import survey_blocks
from .survey_defects import DEFECT_KINDS, defect_detection, line_defects
from .survey_files import SURVEY_FILES

__all__ = ["SURVEY_FILES", "CLASS_COLOURS", "PLOT_BINS", "fig_strip_map", "strip_map", "save_png", "write_survey",
           "inferred_extent", "not_inferred_spans"]

#: Fixed colour of each limit class in the figures.
CLASS_COLOURS = {"ok": "#4daf4a", "alert": "#ffbf00", "intervention": "#ff7f00", "immediate_action": "#e41a1c"}


def _array(line, name) -> np.ndarray:
    return np.asarray(line[name].values, dtype=float)


def not_inferred_spans(x, finite) -> list[tuple[float, float]]:
    """(start, end) of every stretch of the line where nothing was inferred (m): ``x`` the line's positions,
    ``finite`` where its inferred profile is (the strip map and ``survey.html`` grey them)."""
    spans = []
    edges = np.flatnonzero(np.diff(np.concatenate([[0], (~finite).astype(int), [0]])))
    for lo, hi in zip(edges[::2], edges[1::2]):
        spans.append((float(x[lo - 1] if lo > 0 else x[0]), float(x[min(hi, x.size - 1)])))
    return spans


def inferred_extent(segments) -> tuple[np.ndarray, np.ndarray]:
    """Start and end (m) of each segment's inferred part (the bars of the strip map and of ``survey.html``)."""
    lo, hi = segments.attrs.get("inferred_start", -np.inf), segments.attrs.get("inferred_end", np.inf)
    return (np.maximum(np.asarray(segments["segment_start"].values, dtype=float), lo),
            np.minimum(np.asarray(segments["segment_end"].values, dtype=float), hi))


def _segment_bars(ax, segments, name, km, classes, long: bool = False):
    """Bars of the segments' ``name`` coloured by class; on a ``long`` line (narrow bars) without the white edges."""
    start, end = inferred_extent(segments)
    values = MM_PER_M * np.asarray(segments[name].values, dtype=float)
    ax.bar(km * start, np.nan_to_num(values), width=km * (end - start), align="edge",
           color=[CLASS_COLOURS[c] for c in classes], **({"linewidth": 0} if long else
                                                         {"edgecolor": "white", "linewidth": 0.3}))


def _actual_steps(ax, segments, name, km, long: bool = False):
    if f"actual_{name}" not in segments:
        return
    start, end = (km * v for v in inferred_extent(segments))
    values = MM_PER_M * np.asarray(segments[f"actual_{name}"].values, dtype=float)
    xs = np.column_stack([start, end]).ravel()
    ax.plot(xs, np.repeat(values, 2), color="k", lw=0.6 if long else 1.0, label="actual")


def _interval_shades(ax, segments, name, km):
    """The draws' 90 % interval of ``name`` per segment as a grey band over its bar (segments with draws only)."""
    if f"{name}_lo" not in segments:
        return
    start, end = (km * v for v in inferred_extent(segments))
    lo = MM_PER_M * np.asarray(segments[f"{name}_lo"].values, dtype=float)
    hi = MM_PER_M * np.asarray(segments[f"{name}_hi"].values, dtype=float)
    ax.bar(start, hi - lo, bottom=lo, width=end - start, align="edge", color="0.2", alpha=0.3, linewidth=0,
           label="90 % interval of the draws")


def _risk_marks(axes, segments, km):
    """A marker above each segment at risk (a class's probability at the risk level)."""
    if "at_risk" not in segments:
        return
    flagged = np.asarray(segments["at_risk"].values, dtype=bool)
    if not flagged.any():
        return
    start, end = inferred_extent(segments)
    centres = km * 0.5 * (start + end)[flagged]
    for ax in axes:
        ax.plot(centres, np.full(centres.size, 0.97), "v", color="k", ms=5, ls="none",
                transform=ax.get_xaxis_transform(), clip_on=False,
                label=f"at risk (P >= {float(segments.attrs['risk']):g})")


def fig_strip_map(line, segments, *, limits=None) -> Figure:
    """The strip map of a line: profile with its posterior band, D1 std and D1 peak per segment.

    Parameters
    ----------
    line : xarray.Dataset
        A line (see :mod:`railmc.reporting.survey`).
    segments : xarray.Dataset
        Its :func:`~railmc.reporting.survey.survey_segments`.
    limits : QualityLimits, optional
        By default the limits ``segments`` was classified with.

    Returns
    -------
    matplotlib.figure.Figure
        Three panels sharing x (km): a) the inferred profile (mm) with its +-2 sigma
        posterior band and the actual profile when known; b) D1 standard deviation per
        segment, bars coloured by limit class (:data:`CLASS_COLOURS`), with the alert limit;
        c) D1 mean to peak per segment with the isolated-defect limits (the actual values
        as black steps when known). With posterior draws, the 90 % interval of each as a
        dark band and the segments at risk marked by a triangle. Grey spans mark what was not inferred, dotted lines
        the defects. Profiles longer than ``2 PLOT_BINS`` samples are drawn as the min and
        max of :data:`PLOT_BINS` bins; a line longer than
        :data:`~railmc.reporting.strip_profile.ENVELOPE_LENGTH` (10 km) as its envelope, the
        min, max and mean per bin (see :mod:`~railmc.reporting.strip_profile`).
    """
    check_line(line)
    limits = segments_limits(segments) if limits is None else limits
    km = 1e-3
    x = _array(line, "x")
    inferred = _array(line, "inferred_profile")
    std = _array(line, "inferred_profile_std")
    finite = np.isfinite(inferred)
    classes = [str(c) for c in np.asarray(segments["limit_class"].values)]
    fig, axes = new_figure(3, 1, figsize=(12, 8.5), sharex=True, height_ratios=[1.3, 1, 1])
    ax_p, ax_s, ax_m = axes[:, 0]

    actual = _array(line, "actual_profile") if "actual_profile" in line.variables else None
    draw_profile(ax_p, x, inferred, std, actual, km=km)
    long = x[-1] - x[0] > ENVELOPE_LENGTH  # drawn as its envelope, its bars narrow

    _segment_bars(ax_s, segments, "D1_std", km, classes, long)
    _interval_shades(ax_s, segments, "D1_std", km)
    _actual_steps(ax_s, segments, "D1_std", km, long)
    ax_s.axhline(MM_PER_M * limits.d1_std_alert, color=CLASS_COLOURS["alert"], ls="--", lw=1.2,
                 label=f"alert limit {MM_PER_M * limits.d1_std_alert:g} mm")
    ax_s.set_ylabel("D1 std (mm)")
    ax_s.set_title(f"b) D1 (3-25 m) standard deviation per {segments.attrs.get('segment_length', 200):g} m segment",
                   loc="left", fontsize="medium")

    _segment_bars(ax_m, segments, "D1_max", km, classes, long)
    _interval_shades(ax_m, segments, "D1_max", km)
    _actual_steps(ax_m, segments, "D1_max", km, long)
    _risk_marks((ax_s, ax_m), segments, km)
    for name in ("alert", "intervention", "immediate_action"):
        value = MM_PER_M * getattr(limits, f"d1_{name}")
        ax_m.axhline(value, color=CLASS_COLOURS[name], ls="--", lw=1.2,
                     label=f"{name.replace('_', ' ')} limit {value:g} mm")
    ax_m.set_ylabel("D1 mean to peak (mm)")
    ax_m.set_xlabel("Position along the line (km)")
    ax_m.set_title("c) D1 mean to peak per segment, isolated-defect limits", loc="left", fontsize="medium")

    spans = not_inferred_spans(x, finite)
    defects = line_defects(line)
    for ax in (ax_p, ax_s, ax_m):
        for lo, hi in spans:
            ax.axvspan(km * lo, km * hi, color="0.85", zorder=0, label="not inferred" if ax is ax_p else None)
        for d in defects:
            ax.axvline(km * (d["start"] + d["length"] / 2), color="tab:purple", ls=":", lw=0.9,
                       label="defect" if ax is ax_p else None)
        ax.grid(alpha=0.3)
    markers = {"dip": "v", "hump": "^", "joint": "x"}
    for kind in DEFECT_KINDS:
        centres = [km * (d["start"] + d["length"] / 2) for d in defects if d["kind"] == kind]
        if centres:
            ax_p.plot(centres, np.full(len(centres), 1.0), markers[kind], color="tab:purple", ms=6, ls="none",
                      transform=ax_p.get_xaxis_transform(), label=f"{kind} ({len(centres)})", clip_on=False)
    outside = {"loc": "upper left", "bbox_to_anchor": (1.005, 1.0), "fontsize": "small", "borderaxespad": 0.0}
    handles, labels = ax_p.get_legend_handles_labels()
    unique = dict(zip(labels, handles))  # one entry per label
    ax_p.legend(unique.values(), unique.keys(), **outside)
    ax_s.legend(handles=[Patch(color=CLASS_COLOURS[c], label=c.replace("_", " ")) for c in LIMIT_CLASSES]
                + ax_s.get_legend_handles_labels()[0], title="class", **outside)
    ax_m.legend(**outside)
    for ax in (ax_s, ax_m):
        ax.set_ylim(bottom=0)
    ax_m.set_xlim(km * x[0], km * x[-1])
    fig.suptitle(f"Track quality along the line, {km * (x[-1] - x[0]):.3g} km: EN 13848-5 limits for "
                 f"{limits.speed_kmh:g} km/h ({limits.bound} bound)")
    return fig


def save_png(fig: Figure, path: Path) -> None:
    """Write a survey's figure as a PNG of :data:`PNG_DPI` whose metadata hold only the software (no date)."""
    import matplotlib

    fig.savefig(path, format="png", dpi=PNG_DPI, metadata={"Software": f"matplotlib {matplotlib.__version__}"})


def strip_map(line, segments, path, *, limits=None, overwrite: bool = False) -> Path:
    """Write :func:`fig_strip_map` as a PNG, atomically; an existing file needs ``overwrite``.

    Parameters
    ----------
    line, segments, limits
        See :func:`fig_strip_map`.
    path : str or path-like
        The PNG file.
    overwrite : bool
        Replace an existing file (else refused, naming ``--overwrite``).

    Returns
    -------
    Path
        The PNG.
    """
    path = Path(path)
    if not overwrite:
        check_new_files([path])
    fig = fig_strip_map(line, segments, limits=limits)
    with atomic_output(path, overwrite=overwrite) as target:
        save_png(fig, target)
    return path


# -- the report ---------------------------------------------------------------------------

def write_survey(line, out_dir, *, limits=None, speed_kmh=None, overwrite: bool = False, risk=None,
                 sections=(), files=()) -> dict:
    """Write the survey of a line: ``segments.csv``, ``strip_map.png``, ``survey.html`` and ``survey.md``.

    Parameters
    ----------
    line : xarray.Dataset
        A line (see :mod:`railmc.reporting.survey`).
    out_dir : str or path-like
        Directory, created if missing. The four files are written beside it first and
        moved in together once complete (:func:`railmc.io.atomic_output` with
        ``merge=True``); other files in it are left alone.
    limits, speed_kmh, risk
        See :func:`railmc.reporting.survey.survey_segments`.
    overwrite : bool
        Replace the survey's files when they exist (else refused before anything is
        written).
    sections : sequence of blocks, optional
        More of ``survey.md`` (:mod:`railmc.reporting.document` blocks, a heading first), put
        before its list of files: e.g. a survey of repeated passes' repeatability.
    files : sequence of str, optional
        Names of files written beside the survey by its caller, linked in its list of files.

    Returns
    -------
    dict
        Path of each file by key of :data:`SURVEY_FILES` (``segments``, ``strip_map``,
        ``html``, ``report``). ``survey.html`` is the page to zoom into of
        :mod:`~railmc.reporting.survey_html`. The report holds the line's extent and speed, the limits and their
        source, the assumed vehicle and track (:mod:`~railmc.reporting.survey_model`), the
        segments per class, the 10 worst segments and, when the line's truth
        is known, :func:`~railmc.reporting.survey.detection_table` and
        :func:`~railmc.reporting.survey_defects.defect_detection`.
    """
    out_dir = Path(out_dir)
    if out_dir.exists() and not out_dir.is_dir():
        raise FileExistsError(f"{out_dir} exists and is not a directory")
    paths = {key: out_dir / name for key, name in SURVEY_FILES.items()}
    if not overwrite:
        check_new_files(paths.values())
    segments = survey_segments(line, limits=limits, speed_kmh=speed_kmh, risk=risk)
    limits = segments_limits(segments)
    notes = []
    detection = defects = None
    if "actual_profile" in line.variables:
        detection = detection_table(segments)
        if line_defects(line):
            defects = defect_detection(line, segments, limits)
    elif line_defects(line):
        notes.append(f"The line lists {len(line_defects(line))} defects but holds no actual profile: they are "
                     "marked on the strip map, not judged.")
    from .survey_html import survey_page  # here: it imports this module's colours

    fig = fig_strip_map(line, segments, limits=limits)
    page = survey_page(line, segments, limits=limits)
    blocks = survey_blocks(line, segments, limits, detection, defects, notes)
    at = max(k for k, block in enumerate(blocks) if block == ("h2", "Files"))
    blocks[at:at] = list(sections)
    blocks[-1] = ("list", [*blocks[-1][1], *(f"[{name}]({name})" for name in files)])
    with atomic_output(out_dir, merge=True) as tmp:
        segments_frame(segments).to_csv(tmp / SURVEY_FILES["segments"], index=False, na_rep="")
        save_png(fig, tmp / SURVEY_FILES["strip_map"])
        (tmp / SURVEY_FILES["html"]).write_text(page, encoding="utf-8")
        (tmp / SURVEY_FILES["report"]).write_text(render_markdown(blocks), encoding="utf-8")
    return paths

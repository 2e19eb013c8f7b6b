"""The survey of a line as a page to zoom into: ``survey.html``, one self-contained Bokeh file.

:func:`survey_page` lays the line and its segments out as one HTML page (Bokeh's JavaScript
inlined, :data:`bokeh.resources.INLINE`: no server, no CDN, no network; it opens from a
disk); :func:`write_survey_html` writes it atomically; :func:`railmc.write_survey` writes it
beside ``segments.csv``, ``strip_map.png`` and ``survey.md``. Every panel shares one x range
(km along the line): an overview at the top whose box (Bokeh's range tool) pans and zooms
the others, and the wheel, box and pan tools along x in each panel. The overview draws the
whole line's profile (:data:`OVERVIEW_BINS`), the segments' classes as a strip and, with a
risk level, a triangle over each segment at risk: where to look first on a long line.

Panels
    a) the inferred profile (mm) with its +-2 sigma posterior band
    (``inferred_profile +- 2 inferred_profile_std``) and the actual profile when known;
    b) its D1 (the 3-25 m band of :func:`railmc.track_quality`, the level the segments are
    classified by) with the isolated-defect limits as +-mean-to-peak lines, the actual D1
    when known and, with posterior draws, the draws' band: per bin (see Decimation) from
    the 5 % quantile over the draws of each draw's min to the 95 % quantile of its max (per
    sample where the profile is drawn sample by sample); c) D1 standard deviation and d) D1
    mean to peak per segment as bars coloured by the limit class of :mod:`railmc.quality`
    (the colours of the strip map, :data:`~railmc.reporting.survey_report.CLASS_COLOURS`),
    with the posterior draws' 90 % interval as a whisker when the survey has draws, the
    actual values as black steps when known; e) the classes per segment in rows: the
    EN 13848-5 class, the actual class when known, and with draws the EN 13848-6 class A-E
    (:data:`QUALITY_CLASS_COLOURS`) and the risk class of the segments at risk; f) with draws,
    ``P_alert``, ``P_intervention`` and ``P_immediate_action`` per segment with the risk level.
    Hovering a segment in c) to f) shows its row of ``segments.csv``: every column, as the
    CSV's text, with its unit (m for the positions, mm for the lengths).

Decimation
    A profile of ``n`` samples is drawn from at most ``2 bins`` points (:data:`HTML_BINS`
    bins): each bin holds ``k = ceil(n / bins)`` consecutive samples (the last what is
    left) and is drawn as two points, its min and its max in the order they occur along
    the line, at the positions of the bin's first and last sample; a bin with no finite
    value is a gap (NaN). Every extreme of the profile is kept exactly (a peak's value, its
    position within one bin); between them the trace is a zigzag the eye reads as the
    profile's band at that bin width. The posterior band is drawn per bin from the min of
    its lower edge to the max of its upper edge. A profile of at most ``2 bins`` samples is
    drawn sample by sample. :data:`HTML_BINS` = 20 000 bins: at 10 km of 0.067 m samples,
    bins of 8 samples (0.53 m, so that D1's waves of 3 m and more are drawn wave by wave) and
    a page of 2.4 MB (1.27 MB of it Bokeh's own JavaScript, 1.15 MB the data); at 100 km,
    bins of 75 samples (5 m) and a page of 2.6 MB: the page's size hardly grows with the
    line, its bins do. Values are stored as 32-bit floats (mm, and km along the line: about
    1 cm at 100 km), which Bokeh embeds compressed.

Reproducible bytes
    Bokeh names its models by a counter that runs over the whole process and its document
    and the page's elements by random UUIDs; :func:`survey_page` renames both in order of
    first appearance (``p1000``, ``p1001``, ... and ``railmc-survey-0``, ...), so that the
    same line and segments give the same bytes in any process and run, for a given Bokeh
    (the page names its version): nothing else in it varies (the same bytes from processes
    of different hash seeds, and from one process twice). Defects the line lists are
    dotted lines, what was not inferred grey, in every panel.
"""
from __future__ import annotations

import re
from pathlib import Path
from typing import Any, cast

import numpy as np

from ..io import atomic_output
from ..quality.limits import LIMIT_CLASSES
from .survey import MM_PER_M, check_line, check_new_files, segments_limits
from .survey_defects import line_defects
from .survey_html_data import (
    HTML_BINS,
    KM_PER_M,
    QUALITY_CLASS_COLOURS,
    csv_text,
    csv_unit,
    float32,
    min_max_bins,
    profile_source,
    segment_source,
)

__all__ = ["HTML_BINS", "OVERVIEW_BINS", "X_RANGE_NAME", "QUALITY_CLASS_COLOURS", "min_max_bins", "survey_page",
           "write_survey_html"]

#: Bins of the overview's profile (the strip at the top that pans and zooms the panels).
OVERVIEW_BINS = 1_000
#: The name of the x range (km) every panel shares: ``Bokeh.documents[0].get_model_by_name`` finds it in the page.
X_RANGE_NAME = "line_km"

_KM = KM_PER_M
_EDGED_SEGMENTS = 100  # up to this many segments (20 km), the bars have white edges; beyond, they would be all edge
_PANEL = {"tools": "xpan,xwheel_zoom,xbox_zoom,reset,save", "sizing_mode": "stretch_width"}
_UUID = re.compile(r"[0-9a-f]{8}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{4}-[0-9a-f]{12}")
_MODEL_ID = re.compile(r'(?<=["\'])p\d+(?=["\'])')


def _stable_ids(page: str) -> str:
    """Bokeh's model ids and random UUIDs renamed in order of first appearance (see the module)."""
    body = page.rindex("</head>")  # after Bokeh's own JavaScript, left as it is
    head, rest = page[:body], page[body:]
    uuids: dict[str, str] = {}
    rest = _UUID.sub(lambda m: uuids.setdefault(m.group(0), f"railmc-survey-{len(uuids)}"), rest)
    models: dict[str, str] = {}
    rest = _MODEL_ID.sub(lambda m: models.setdefault(m.group(0), f"p{1000 + len(models)}"), rest)
    return head + rest


def survey_page(line, segments, *, limits=None, bins: int = HTML_BINS, title: str | None = None) -> str:
    """The survey of a line as one self-contained HTML page (see the module).

    Parameters
    ----------
    line : xarray.Dataset
        A line (see :mod:`railmc.reporting.survey`).
    segments : xarray.Dataset
        Its :func:`~railmc.reporting.survey.survey_segments`.
    limits : QualityLimits, optional
        By default the limits ``segments`` was classified with.
    bins : int
        Bins the profile and its D1 are drawn in at most (see the module's Decimation).
    title : str, optional
        The page's title; by default one naming the line's length and the limits.

    Returns
    -------
    str
        The page: Bokeh's JavaScript inlined, the data embedded (32-bit floats), the same
        text for the same line and segments.
    """
    from bokeh.core.properties import value as constant
    from bokeh.embed import file_html
    from bokeh.layouts import gridplot
    from bokeh.models import (  # type: ignore[attr-defined]  # (not in Bokeh's stubs)
        BooleanFilter,
        BoxAnnotation,
        CDSView,
        ColumnDataSource,
        FactorRange,
        HoverTool,
        PanTool,
        Range1d,
        RangeTool,
        Span,
        WheelZoomTool,
    )
    from bokeh.plotting import figure
    from bokeh.resources import INLINE

    from .survey_report import CLASS_COLOURS, not_inferred_spans

    check_line(line)
    limits = segments_limits(segments) if limits is None else limits
    x = np.asarray(line["x"].values, dtype=float)
    finite = np.isfinite(np.asarray(line["inferred_profile"].values, dtype=float))
    length_km = _KM * (x[-1] - x[0])
    if title is None:
        title = (f"railmc survey: track quality along the line, {length_km:.3g} km, EN 13848-5 limits for "
                 f"{limits.speed_kmh:g} km/h ({limits.bound} bound)")
    table = csv_text(segments)
    profile = ColumnDataSource(profile_source(line, bins), name="profile")
    seg = ColumnDataSource(segment_source(segments, table), name="segments")
    x_range = Range1d(start=_KM * x[0], end=_KM * x[-1], bounds=(_KM * x[0], _KM * x[-1]), name=X_RANGE_NAME)
    hover = [(name, f"@{{{name}}}{csv_unit(segments, name)}") for name in table.columns]
    spans = not_inferred_spans(x, finite)
    defects = line_defects(line)

    def panel(height, y_label, heading, **extra):
        p = figure(height=height, x_range=x_range, title=heading, y_axis_label=y_label, **_PANEL, **extra)
        cast(Any, p.title).text_font_size = "11pt"
        for lo, hi in spans:
            p.add_layout(BoxAnnotation(left=_KM * lo, right=_KM * hi, fill_color="#d9d9d9", fill_alpha=0.6,
                                       line_alpha=0))
        for d in defects:
            p.add_layout(Span(location=_KM * (d["start"] + d["length"] / 2), dimension="height",
                              line_color="purple", line_dash="dotted", line_width=1))
        return p

    def legend_inside(p):  # inside, at the top right, translucent; a click on an entry hides its glyphs
        legend = p.legend[0]
        legend.click_policy, legend.location, legend.background_fill_alpha = "hide", "top_right", 0.7
        legend.label_text_font_size, legend.spacing, legend.padding = "9pt", 0, 4

    def segment_hover(p, renderers):
        p.add_tools(HoverTool(renderers=renderers, tooltips=hover, point_policy="follow_mouse"))

    def limit_line(p, value, name):
        p.add_layout(Span(location=value, dimension="width", line_color=CLASS_COLOURS[name], line_dash="dashed",
                          line_width=1.5))

    # the overview: the whole line, its box drives every panel
    overview = figure(height=140, title=title, x_range=Range1d(start=_KM * x[0], end=_KM * x[-1]), tools="",
                      toolbar_location=None, sizing_mode="stretch_width", y_axis_label="mm",
                      x_axis_label="the whole line (km): drag the box or its edges to pan and zoom every panel below")
    ox, oy = min_max_bins(_KM * x, MM_PER_M * np.asarray(line["inferred_profile"].values, dtype=float),
                          OVERVIEW_BINS)
    overview.line(float32(ox), float32(oy), color="steelblue", line_width=1)
    overview.quad(left="_left", right="_right", bottom=0, top=0, source=seg, line_color="_colour_limit_class",
                  line_width=6)
    at_risk = [str(v) == "True" for v in table["at_risk"]] if "at_risk" in table else []
    if any(at_risk):  # where to look first on a long line: the segments at risk, marked above the profile
        top = float(np.nanmax(oy)) if np.isfinite(oy).any() else 0.0
        overview.scatter(x="_mid", y=top, source=seg, marker="inverted_triangle", size=9, color="black",
                         view=CDSView(filter=BooleanFilter(booleans=at_risk)),
                         legend_label=f"at risk (P ≥ {float(segments.attrs['risk']):g})")
        legend_inside(overview)
        cast(Any, overview.y_range).range_padding = 0.35  # the marks whole, above the profile
    box = RangeTool(x_range=x_range)
    box.overlay.fill_color = "navy"
    box.overlay.fill_alpha = 0.15
    overview.add_tools(box)
    cast(Any, overview.title).text_font_size = "10pt"

    # a) the profile
    p_a = panel(260, "Elevation (mm)", "a) Rail profile, inferred with its ±2σ posterior band")
    p_a.varea(x="x", y1="lower", y2="upper", source=profile, fill_color="steelblue", fill_alpha=0.25,
              legend_label="±2σ posterior")
    if "actual" in profile.data:
        p_a.line(x="x", y="actual", source=profile, color="black", line_width=0.8, legend_label="actual")
    p_a.line(x="x", y="inferred", source=profile, color="steelblue", line_width=1, legend_label="inferred")
    legend_inside(p_a)

    # b) D1 with the isolated-defect limits
    p_b = panel(200, "D1 (mm)", "b) D1, the 3-25 m band; dashed: the isolated-defect limits, ± mean to peak")
    if "actual_D1" in profile.data:
        p_b.line(x="x", y="actual_D1", source=profile, color="black", line_width=0.8, legend_label="actual")
    if "D1_draws_lower" in profile.data:
        p_b.varea(x="x", y1="D1_draws_lower", y2="D1_draws_upper", source=profile, fill_color="steelblue",
                  fill_alpha=0.25, legend_label="posterior draws, 90 %")
    p_b.line(x="x", y="D1", source=profile, color="steelblue", line_width=1, legend_label="inferred")
    for name in LIMIT_CLASSES[1:]:
        value = MM_PER_M * getattr(limits, f"d1_{name}")
        limit_line(p_b, value, name)
        limit_line(p_b, -value, name)
    legend_inside(p_b)

    # c) and d) the segments' D1 std and mean to peak, coloured by class
    length = segments.attrs.get("segment_length", limits.std_segment_length)
    edge = 0.5 if segments.sizes["segment"] <= _EDGED_SEGMENTS else 0.0  # narrow bars without white edges
    bars = {}
    for key, name, y_label, heading in (
            ("c", "D1_std", "D1 std (mm)", f"c) D1 standard deviation per {length:g} m segment, coloured by "
                                           "EN 13848-5 class; dashed: the alert limit"),
            ("d", "D1_max", "D1 max (mm)", "d) D1 mean to peak per segment; dashed: the isolated-defect limits")):
        p = panel(200, y_label, heading)
        bars[key] = p
        r = p.quad(left="_left", right="_right", bottom=0, top=f"_{name}", source=seg,
                   fill_color="_colour_limit_class", line_color="white", line_width=edge)
        renderers = [r]
        if f"_{name}_lo" in seg.data:
            p.segment(x0="_mid", x1="_mid", y0=f"_{name}_lo", y1=f"_{name}_hi", source=seg, color="black",
                      line_width=2, legend_label="90 % interval of the draws")
        if f"_actual_{name}" in seg.data:
            p.segment(x0="_left", x1="_right", y0=f"_actual_{name}", y1=f"_actual_{name}", source=seg,
                      color="black", line_width=1.5, legend_label="actual")
        if name == "D1_std":
            limit_line(p, MM_PER_M * limits.d1_std_alert, "alert")
        else:
            for cls in LIMIT_CLASSES[1:]:
                limit_line(p, MM_PER_M * getattr(limits, f"d1_{cls}"), cls)
        segment_hover(p, renderers)
        if p.legend:
            legend_inside(p)

    # e) the classes, row by row
    rows = ["EN 13848-5"]
    if "_colour_actual_limit_class" in seg.data:
        rows.append("EN 13848-5, actual")
    if "_colour_en" in seg.data:
        rows.append("EN 13848-6")
    if "_colour_risk_class" in seg.data:
        rows.append(f"at risk (P ≥ {float(segments.attrs['risk']):g})")
    p_e = panel(40 + 32 * len(rows), "", "e) Classes per segment (hover a segment for its row of segments.csv)",
                y_range=FactorRange(factors=rows[::-1]))
    colours = {"EN 13848-5": "_colour_limit_class", "EN 13848-5, actual": "_colour_actual_limit_class",
               "EN 13848-6": "_colour_en"}
    class_renderers = []
    for row in rows:
        if row in colours:
            r = p_e.rect(x="_mid", y=constant(row), width="_width", height=0.85, source=seg,
                         fill_color=colours[row], line_color="white", line_width=edge)
        else:  # the segments at risk alone, in their risk class's colour
            r = p_e.rect(x="_mid", y=constant(row), width="_width", height=0.85, source=seg,
                         fill_color="_colour_risk_class", line_color="white", line_width=edge,
                         view=CDSView(filter=BooleanFilter(booleans=at_risk)))
        class_renderers.append(r)
    segment_hover(p_e, class_renderers)
    panels = [overview, p_a, p_b, bars["c"], bars["d"], p_e]

    # f) the probabilities of the classes, with draws
    if "_P_alert" in seg.data:
        p_f = panel(180, "P", f"f) Share of the {segments.attrs.get('samples', '')} posterior draws at or past "
                              "each class" + (f"; dashed: the risk level {float(segments.attrs['risk']):g}"
                                              if "risk" in segments.attrs else ""),
                    y_range=Range1d(start=-0.03, end=1.03))
        lines = []
        for name in LIMIT_CLASSES[1:]:
            lines.append(p_f.segment(x0="_left", x1="_right", y0=f"_P_{name}", y1=f"_P_{name}", source=seg,
                                     color=CLASS_COLOURS[name], line_width=3,
                                     legend_label=f"P_{name}"))
        if "risk" in segments.attrs:
            p_f.add_layout(Span(location=float(segments.attrs["risk"]), dimension="width", line_color="black",
                                line_dash="dashed"))
        segment_hover(p_f, lines)
        legend_inside(p_f)
        panels.append(p_f)
    panels[-1].xaxis.axis_label = "Position along the line (km)"
    for p in panels:
        p.min_border_left = 80  # the frames one above the other, whatever their tick labels
    grid = gridplot([[p] for p in panels], sizing_mode="stretch_width", merge_tools=True, toolbar_location="right")
    for tool in grid.toolbar.tools:  # the wheel zooms along the line, a drag pans it
        kind = type(getattr(tool, "tools", [tool])[0])
        if kind is WheelZoomTool:
            grid.toolbar.active_scroll = cast(Any, tool)
        elif kind is PanTool:
            grid.toolbar.active_drag = cast(Any, tool)
    page = file_html(grid, INLINE, title)
    return _stable_ids(page)


def write_survey_html(line, segments, path, *, limits=None, overwrite: bool = False, bins: int = HTML_BINS) -> Path:
    """Write :func:`survey_page` to ``path``, atomically; an existing file needs ``overwrite``.

    Parameters
    ----------
    line, segments, limits, bins
        See :func:`survey_page`.
    path : str or path-like
        The HTML file (``survey.html`` in a survey's directory, :data:`~railmc.reporting.survey_files.SURVEY_FILES`).
    overwrite : bool
        Replace an existing file (else refused, naming ``--overwrite``).

    Returns
    -------
    Path
        The page.
    """
    path = Path(path)
    if not overwrite:
        check_new_files([path])
    page = survey_page(line, segments, limits=limits, bins=bins)
    with atomic_output(path, overwrite=overwrite) as target:
        target.write_text(page, encoding="utf-8")
    return path


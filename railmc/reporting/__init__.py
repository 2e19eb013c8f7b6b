"""Statistics, figures and written reports of a study's store (they read datasets only).

Modules:

- :mod:`~railmc.reporting.results`: reading a store: the results Dataset, its ok cases,
  levels and provenance;
- :mod:`~railmc.reporting.statistics`: SSD statistics with bootstrap intervals, the
  Kruskal-Wallis test, property correlations (Holm-corrected), errors by level, the tables;
- :mod:`~railmc.reporting.bands`: the profile and the error by wavelength band;
- :mod:`~railmc.reporting.reproducibility`: a store compared with its round-off twin;
- :mod:`~railmc.reporting.methods`: a study's methods side by side (table and figure);
- :mod:`~railmc.reporting.convergence`: the convergence of the Monte Carlo estimates (how
  many tests each level's answer needs: table, figure and section; not the solvers');
- :mod:`~railmc.reporting.figures`: the study's figures and the shared figure helpers;
- :mod:`~railmc.reporting.sensitivity_figures`: the figures of a sensitivity analysis;
- :mod:`~railmc.reporting.document`: Markdown and HTML rendering of a list of blocks;
- :mod:`~railmc.reporting.sections`: the sections of the written report;
- :mod:`~railmc.reporting.report`: :func:`~railmc.reporting.report.write_report`, which
  writes it all into a directory;
- :mod:`~railmc.reporting.factors`: the report of a study with factors or a profile per
  case (its cells side by side), which ``write_report`` writes for such a store, from
  :mod:`~railmc.reporting.factor_tables` (its tables), :mod:`~railmc.reporting.factor_figures`
  (its figures) and :mod:`~railmc.reporting.factor_sections` (its text);
- :mod:`~railmc.reporting.survey`: the track quality of a surveyed line (a stitched
  inferred profile over km) per segment: statistics, EN 13848-5 classes, the segment CSV,
  detection counts against the truth;
- :mod:`~railmc.reporting.survey_defects`: a line's known defects, found or not;
- :mod:`~railmc.reporting.survey_report`: the line's strip map, and
  :func:`~railmc.reporting.survey_report.write_survey`, which writes the survey into a
  directory;
- :mod:`~railmc.reporting.survey_blocks`: the text of ``survey.md``;
- :mod:`~railmc.reporting.survey_html`: ``survey.html``, the survey as one self-contained
  page to zoom into (Bokeh, no server), and
  :func:`~railmc.reporting.survey_html.write_survey_html`, which writes it alone, from
  :mod:`~railmc.reporting.survey_html_data` (the profile binned to its extremes, the
  segments' columns);
- :mod:`~railmc.reporting.repeatability`: the repeatability section of a survey of repeated
  passes;
- :mod:`~railmc.reporting.trends`: ``trends.csv`` and the figure of a history's trends;
- :mod:`~railmc.reporting.realism`: the report of a realism study (``realism.csv``,
  ``realism.md``);
- :mod:`~railmc.reporting.survey_model`: the vehicle and track a surveyed line was
  inferred with, as ``survey.md`` names them;
- :mod:`~railmc.reporting.strip_profile`: the strip map's profile panel, sample by sample
  or, on a long line, as its envelope per bin;
- :mod:`~railmc.reporting.survey_limits`: the limits a survey classifies by and the line
  speed they are looked up for;
- :mod:`~railmc.reporting.survey_files`: the names of the files a survey writes;
- :mod:`~railmc.reporting.survey_draws`: the columns of a line with posterior draws (class
  probabilities, intervals, the EN 13848-6 class, the risk flag), and
  :mod:`~railmc.reporting.survey_draw_report` their section of ``survey.md``;
- :mod:`~railmc.reporting.survey_text`: the survey's sentences on convergence, the axle comb and the
  logger, read from the stitched line's attrs;
- :mod:`~railmc.reporting.observability`: the figure of what the usual sensor sets see of
  each wavelength (:func:`railmc.observability`).

The survey's public functions are also importable from here (loaded on first use, so that
importing a light module of the package does not load matplotlib).
"""

#: Public functions of the survey importable from this package: name -> module.
_SURVEY_NAMES = {"survey_segments": "survey", "write_segments_csv": "survey", "detection_table": "survey",
                 "defect_detection": "survey_defects", "fig_strip_map": "survey_report", "strip_map": "survey_report",
                 "write_survey": "survey_report", "write_survey_html": "survey_html"}

__all__ = list(_SURVEY_NAMES)


def __getattr__(name):
    if name in _SURVEY_NAMES:
        from importlib import import_module

        return getattr(import_module(f".{_SURVEY_NAMES[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

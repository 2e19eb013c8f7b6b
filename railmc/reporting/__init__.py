"""Statistics, figures and written reports of a study's store (they read datasets only).

Modules:

- :mod:`~railmc.reporting.results`: reading a store: the results Dataset, its ok cases,
  levels and provenance;
- :mod:`~railmc.reporting.statistics`: SSD statistics with bootstrap intervals, the
  Kruskal-Wallis test, property correlations (Holm-corrected), errors by level, the tables;
- :mod:`~railmc.reporting.bands`: the profile and the error by wavelength band;
- :mod:`~railmc.reporting.reproducibility`: a store compared with its round-off twin;
- :mod:`~railmc.reporting.methods`: a study's methods side by side (table and figure);
- :mod:`~railmc.reporting.figures`: the study's figures and the shared figure helpers;
- :mod:`~railmc.reporting.sensitivity_figures`: the figures of a sensitivity analysis;
- :mod:`~railmc.reporting.document`: Markdown and HTML rendering of a list of blocks;
- :mod:`~railmc.reporting.sections`: the sections of the written report;
- :mod:`~railmc.reporting.report`: :func:`~railmc.reporting.report.write_report`, which
  writes it all into a directory.
"""

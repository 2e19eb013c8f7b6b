"""Helpers of the tests that write reports."""
from pathlib import Path


def write_placeholder_figures(monkeypatch) -> None:
    """Make the reports write each figure as a small placeholder PNG and SVG instead of drawing it.

    For tests that read a report's text and files, not its figures: drawing them is about
    85 % of a report's time. The figures are still built (their data and axes); the tests of
    the figures themselves draw them.
    """
    import railmc.reporting.figures as figures

    def placeholder(fig, directory, stem):
        paths = [Path(directory) / f"{stem}.png", Path(directory) / f"{stem}.svg"]
        for path in paths:
            path.write_bytes(f"placeholder of the figure {stem}".encode())
        return paths

    monkeypatch.setattr(figures, "save_figure", placeholder)


def write_placeholder_survey_figures(monkeypatch) -> None:
    """Make the surveys write the strip map and survey.html as small placeholders instead of drawing them.

    For tests that read a survey's tables and text, not its figures: the strip map's PNG and
    the Bokeh page cost about 2 s of a survey's time. The strip map's figure is still built;
    the tests of the strip map and of survey.html (tests/reporting/test_survey.py,
    test_strip_map.py, test_survey_html.py) and the survey and report of tests/studies/test_line.py
    draw them.
    """
    import railmc.reporting.survey_html as survey_html
    import railmc.reporting.survey_report as survey_report

    def placeholder_png(fig, path):
        Path(path).write_bytes(b"placeholder of the strip map")

    monkeypatch.setattr(survey_report, "save_png", placeholder_png)
    monkeypatch.setattr(survey_html, "survey_page", lambda *args, **kwargs: "<!DOCTYPE html><p>placeholder</p>\n")

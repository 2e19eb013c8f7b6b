"""The files a survey writes, by key: a light module, so that the command line checks them before any work."""
from __future__ import annotations

__all__ = ["SURVEY_FILES"]

#: The files :func:`railmc.write_survey` writes into its directory, by key.
SURVEY_FILES = {"segments": "segments.csv", "strip_map": "strip_map.png", "html": "survey.html", "report": "survey.md"}

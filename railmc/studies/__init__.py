"""Monte Carlo studies on Dask: study files, the runner, the store, the sensitivity analysis.

- :mod:`.spec`: study files, validated with pydantic;
- :mod:`.methods`: the methods a study runs on each case (``method`` and ``[methods.<label>]``);
- :mod:`.runner`: :func:`run_study`, the cases of a study as Dask tasks;
- :mod:`.schema`: the layout of the study store and the line store (names, dims, units, versions) and
  their one record writer;
- :mod:`.store`: the study's Zarr store and :func:`open_results`;
- :mod:`.progress`: :data:`~railmc.studies.progress.Progress`, the progress callback of the long runs;
- :mod:`.convergence`: the convergence of the Monte Carlo estimates (not the solvers'): the
  running statistic of a metric over a study's tests, its bootstrap interval and the tests
  an answer needs (:func:`~railmc.studies.convergence.tests_needed`);
- :mod:`.sensitivity`: one-at-a-time and Sobol sensitivity of the bogie signal;
- :mod:`.cluster`: the Dask client, the worker set-up and the chunked map they share.
"""
from .runner import run_study
from .spec import Study, load_study, study_from_dict
from .store import open_results

__all__ = ["run_study", "Study", "load_study", "study_from_dict", "open_results"]

"""Monte-Carlo study of structure detection: the paper's Sec. VI protocol and its Fig. 3.

For every realization — one (SNR, data length N, run index) of a known-structure system — a task simulates
one record and runs **every** structure-detection method on it (paired comparison: all methods see the same
input and noise, and even share the regressor matrix).  Each method's selected model is classified against the
true structure (Sec. VI):

* ``exact`` — the selected terms are exactly the true terms;
* ``over`` — all true terms plus spurious ones;
* ``under`` — at least one true term missing (spurious terms may be present too);
* ``failed`` — the method raised an estimation error on this realization (e.g. ELS diverged); not a paper
  category, reported separately so that exact + over + under + failed = 100 %.

The summary gives these rates per method, SNR and N (:func:`summarize`), the per-term selection
frequencies, and for exact models the bias and RMSE of every true coefficient.

Reproducibility
---------------
Realization ``r`` at SNR index ``i`` and length index ``j`` draws everything from
``SeedSequence(seed).spawn(S)[i].spawn(N)[j].spawn(R)[r]`` (``TaskSeed(seed, (i, j, r))`` of
:mod:`narmax.studies.runner`); child 0 of that stream drives the simulation (input and noise), child 1 the
random draws of every method (the same stream for each method, so a method's result does not depend on which
other methods run).  Every realization is therefore unique, and a realization's stream depends neither on the
number of runs nor on the worker count, scheduler or completion order.  Inside a task the BLAS thread pool is
limited to one thread, so results are bit-identical in serial, joblib and Dask runs.  Everything in the summary
except ``elapsed_s`` and ``timing`` is reproducible (:func:`reproducible_part`).

Durability
----------
With a store (:class:`~narmax.studies.store.ResultStore`), each finished realization is committed as soon as
it arrives; rerunning the same configuration computes only what is missing, and a store written by another
configuration (system, grids, methods, levels, seed, candidates, …) is refused.  The number of runs is not part
of a store's identity (:meth:`MonteCarloConfig.store_identity`): realization ``r`` does not depend on it, so a
study can be extended with more runs, or summarised with fewer, from the same store.  Tasks are ordered run-major
(all cells of run 0, then run 1, …), so a study interrupted at any point — or limited with ``max_tasks`` —
holds about the same number of runs in every cell, and its partial summary is meaningful.

Modules
-------
* :mod:`~narmax.studies.montecarlo.config` — :class:`MonteCarloConfig`: the settings, their checks, the levels
  and the task list;
* :mod:`~narmax.studies.montecarlo.task` — :func:`realization_task`: one realization, every method;
* :mod:`~narmax.studies.montecarlo.driver` — :func:`run_montecarlo`, :func:`load_results`: the store, resuming;
* :mod:`~narmax.studies.montecarlo.summary` — :func:`summarize`, :func:`reproducible_part`: rates, intervals,
  frequencies, coefficient accuracy, timing;
* :mod:`~narmax.studies.montecarlo.report` — :func:`format_table`, :func:`rates_csv`, :func:`frequencies_csv`,
  :func:`plot_rates`;
* :mod:`~narmax.studies.montecarlo.fingerprint` — :func:`code_fingerprint`: the source a realization's result
  depends on, derived from the task's imports.
"""

from .config import DEFAULT_METHODS, ENGINE_VERSION, LEVELS, OUTCOMES, STUDY_KIND, MonteCarloConfig
from .driver import load_results, run_montecarlo
from .fingerprint import code_fingerprint, fingerprinted_files
from .report import format_table, frequencies_csv, plot_rates, rates_csv
from .summary import reproducible_part, summarize
from .task import realization_task

__all__ = [
    "STUDY_KIND",
    "ENGINE_VERSION",
    "OUTCOMES",
    "DEFAULT_METHODS",
    "LEVELS",
    "MonteCarloConfig",
    "realization_task",
    "run_montecarlo",
    "summarize",
    "reproducible_part",
    "format_table",
    "rates_csv",
    "frequencies_csv",
    "plot_rates",
    "load_results",
    "code_fingerprint",
    "fingerprinted_files",
]

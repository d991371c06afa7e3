"""The paper's scaled-tanh search with cross-validation (Kukreja, Sec. VII).

Structure detection is run once for every combination of the tanh scale factors ν of the input,
output and error terms of the additive candidate set (Eq. 22 with ``tanh[x, ν]`` = tanh(x/ν))::

    additive:nu=NU,nz=NZ,ne=NE,basis=tanh,su=ν_u,sz=ν_z,se=ν_e

The default grid is the paper's: ν ∈ {0.1, 0.2, …, 1.0} for each of the three signals, i.e.
1,000 candidate sets.  Every combination is one independent task of
:func:`narmax.studies.runner.run_tasks` (serial, joblib processes or a Dask cluster; resumable
through a :class:`~narmax.studies.store.ResultStore`).  A task detects the structure on the
identification records and then measures the cross-validated percent fit (VAF, one-step and
free-run) of the detected model on the validation records.  The winner is the model with the
highest validation VAF of the kind named by ``select``.

Decisions
---------
``select`` defaults to ``"free_run"``.
    The paper only says "the highest cross-validation percent fit".  On data sampled well above
    the system's bandwidth (200 Hz for 3–35 Hz excitation; the F-16 record even more so) the
    one-step VAF is close to 100 % for almost every candidate set, because ``z(n-1)`` alone nearly
    predicts ``z(n)``; it hardly discriminates between models.  The free-run VAF (the model fed with
    its own past outputs and ``e = 0``) is what Fig. 5 shows — a model reproducing the measured
    record from the input alone — and it exposes models that are unstable or have wrong dynamics.
    ``select="one_step"`` is available; both figures are stored for every model, so re-ranking a
    finished search by the other figure needs no recomputation.
Ties
    are broken by fewer terms, then by the other validation VAF, then by the smaller scales.
Seeds
    The task of the combination ``(ν_u, ν_z, ν_e)`` draws from
    ``numpy.random.SeedSequence(seed, spawn_key=(round(1e6·ν_u), round(1e6·ν_z), round(1e6·ν_e)))``,
    turned into the integer seed of :class:`~narmax.estimator.NarmaxRegressor`.  The seed of a
    model therefore depends only on the study seed and its own scales — not on the grid it is part
    of, the number of workers or the order of completion — and the winner's ``seed`` in the result
    JSON reproduces it with ``narmax fit --seed``.
Store
    The store's configuration holds the data fingerprints and every setting that changes a task's
    result (lags, method, α, B, seed, ELS settings), but not the grid and not ``select``.  Results
    are keyed by their scales, so a store can be extended with more scale values, or re-ranked by
    the other VAF, without recomputing anything; other settings are refused with a one-line
    :class:`~narmax.errors.StoreError`.
Collapsed axes
    With ``nz = 0`` (``ne = 0``) no output (error) term is a candidate and ``sz`` (``se``) changes
    nothing; the axis is collapsed to its first value instead of fitting identical models.
Failures
    A combination whose estimation fails (rank-deficient regressors, diverging extended least
    squares) is stored with ``ok = False`` and its one-line message and takes no part in the
    ranking; the search goes on.

Examples
--------
>>> from narmax.systems.aeroelastic import flight_test_scenario
>>> sc = flight_test_scenario(seed=1)
>>> res = scale_search(sc.identification, sc.validation, su="0.1:1.0:0.1", jobs=2,
...                    store="search.db")  # doctest: +SKIP
>>> res.best_model().equation()  # doctest: +SKIP
"""

from .driver import STORE_KIND, record_fingerprint, scale_search, store_config
from .grid import DEFAULT_SCALES, candidate_spec, combination_seed, parse_scales, scale_grid, scale_key
from .ranking import SELECT_OPTIONS, rank_results
from .result import ScaleSearchResult
from .task import run_combination

__all__ = [
    "DEFAULT_SCALES",
    "SELECT_OPTIONS",
    "STORE_KIND",
    "parse_scales",
    "scale_grid",
    "scale_key",
    "candidate_spec",
    "record_fingerprint",
    "combination_seed",
    "run_combination",
    "rank_results",
    "store_config",
    "ScaleSearchResult",
    "scale_search",
]

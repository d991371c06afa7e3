"""Running a study: compute the missing realizations into the result store, then summarise.

:func:`run_montecarlo` resumes from a :class:`~narmax.studies.store.ResultStore` (or runs without one),
submits the pending realizations in run-major order to :func:`~narmax.studies.runner.run_tasks` and returns
:func:`~narmax.studies.montecarlo.summary.summarize` of everything stored.  With ``max_tasks=0`` it only reads
the store, also one written by other narmax code.
"""

from __future__ import annotations

import time
from typing import Any

from ...errors import ParameterError, StoreError
from .._checks import check_int
from ..runner import DEFAULT_CONNECT_TIMEOUT_S, run_tasks
from ..store import ResultStore
from .config import STUDY_KIND, MonteCarloConfig
from .fingerprint import code_fingerprint
from .summary import summarize
from .task import realization_task

__all__ = ["run_montecarlo", "load_results"]


def run_montecarlo(
    config: MonteCarloConfig,
    *,
    jobs: int = 1,
    scheduler: str | None = None,
    store_path: str | None = None,
    progress: bool = True,
    max_tasks: int | None = None,
    connect_timeout: float = DEFAULT_CONNECT_TIMEOUT_S,
) -> dict[str, Any]:
    """Run (or resume) a Monte-Carlo study and summarise it.

    Parameters
    ----------
    config : MonteCarloConfig
        The study.
    jobs : int, default 1
        ``1``: serial; ``> 1``: that many joblib (loky) worker processes; ``-1``: one per CPU.  With
        ``scheduler="local"``, the number of Dask workers.
    scheduler : str, optional
        Dask distributed instead of joblib: ``"local"`` / ``"local:N"`` (a LocalCluster on 127.0.0.1 for the
        duration of the call), a scheduler address (``tcp://host:8786``) or a scheduler JSON file.
    store_path : str or path-like, optional
        SQLite result store.  Finished realizations are committed one by one; realizations already in it
        are not recomputed.  Without a store nothing survives an interruption.
    progress : bool, default True
        Progress bar with ETA on stderr (when stderr is a terminal).
    max_tasks : int, optional
        Compute at most this many missing realizations (in run-major order), then summarise what exists;
        ``0`` only summarises the store — read-only, and also when the store was written by other narmax code
        (same configuration otherwise; the summary then carries a warning).
    connect_timeout : float, default 8.0
        Seconds to wait for a remote Dask scheduler.

    Returns
    -------
    dict
        The summary (:func:`summarize`); ``elapsed_s`` is the wall time of this call and ``timing.tasks_run``
        the number of realizations computed by it.

    Raises
    ------
    ParameterError
        On invalid arguments.
    StoreError
        If the store cannot be opened or written, or belongs to another configuration.
    NarmaxError
        If a remote scheduler cannot be reached.
    """
    t0 = time.perf_counter()
    if not isinstance(config, MonteCarloConfig):
        raise ParameterError(f"config must be a MonteCarloConfig, got {type(config).__name__}")
    if max_tasks is not None:
        max_tasks = check_int(max_tasks, "max_tasks", 0)
    tasks = config.tasks()
    if max_tasks == 0 and store_path is not None:
        results, notes, stored_code = _read_only(store_path, config)
        summary = summarize(config, results, elapsed_s=time.perf_counter() - t0, tasks_run=0)
        summary["warnings"].extend(notes)
        summary["config"]["code"] = stored_code  # the code that computed the stored realizations
        return summary
    store = ResultStore(store_path, config.store_identity(), STUDY_KIND) if store_path is not None else None
    try:
        done = store.done_keys() if store is not None else set()
        pending = [(k, a) for k, a in tasks if k not in done]
        if max_tasks is not None:
            pending = pending[:max_tasks]
        label = f"montecarlo {config.system}"
        new = run_tasks(
            realization_task,
            pending,
            jobs=jobs,
            scheduler=scheduler,
            store=store,
            progress=progress,
            desc=label,
            connect_timeout=connect_timeout,
        )
        results = load_results(store, config) if store is not None else new
    finally:
        if store is not None:
            store.close()
    return summarize(config, results, elapsed_s=time.perf_counter() - t0, tasks_run=len(new))


def _read_only(store_path: Any, config: MonteCarloConfig) -> tuple[dict[str, dict[str, Any]], list[str], Any]:
    """Results of a store for a summary without computing: the code fingerprint may differ (with a note)."""
    with ResultStore(store_path) as store:
        if store.kind != STUDY_KIND:
            raise StoreError(f"result store {str(store_path)!r} holds {store.kind!r} results, not {STUDY_KIND!r}")
        stored, given = store.config, config.store_identity()
        differ = sorted(k for k in set(stored) | set(given) if k != "code" and stored.get(k) != given.get(k))
        if differ:
            raise StoreError(
                f"result store {str(store_path)!r} belongs to a different configuration (differs in: "
                f"{', '.join(differ)}); use another store path or the original settings"
            )
        notes = []
        if stored.get("code") != given.get("code"):
            old = str(stored.get("code", {}).get("fingerprint", "?"))[:12]
            new = code_fingerprint()[:12]
            notes.append(
                f"the stored realizations were computed by other narmax code (fingerprint {old}…, this is {new}…); "
                "summarised as stored, not extended"
            )
        return load_results(store, config), notes, stored.get("code")


def load_results(store: ResultStore, config: MonteCarloConfig) -> dict[str, dict[str, Any]]:
    """The stored realizations of ``config`` (in task order).

    Parameters
    ----------
    store : ResultStore
        An open store.
    config : MonteCarloConfig
        The study whose task keys are looked up.

    Returns
    -------
    dict
        ``{key: payload}`` for every realization of the study present in the store.
    """
    stored = dict(store.items())
    return {k: stored[k] for k, _ in config.tasks() if k in stored}

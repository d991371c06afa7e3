"""Running a scale search: check the settings, build one task per combination, run them resumably.

:func:`scale_search` fingerprints the data (:func:`record_fingerprint`), records every setting that changes a
model in the store configuration, runs :func:`~narmax.studies.scale_search.task.run_combination` for every
combination through :func:`~narmax.studies.runner.run_tasks` and returns a
:class:`~narmax.studies.scale_search.result.ScaleSearchResult`.
"""

from __future__ import annotations

import hashlib
import json
import math
import os
import time
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ...candidates import additive_candidates
from ...data import Record, as_records
from ...errors import DataError, ParameterError, StoreError
from ...estimation import check_alpha
from ...limits import check_design_memory, check_grid_size
from ...selection import method_names
from .._checks import check_int
from ..runner import run_tasks
from ..store import ResultStore, canonical_json
from .grid import DEFAULT_SCALES, candidate_spec, combination_seed, parse_scales, scale_grid, scale_key
from .ranking import _check_select
from .result import ScaleSearchResult
from .task import run_combination

__all__ = ["STORE_KIND", "record_fingerprint", "scale_search", "store_config"]

#: ``kind`` of the result store of a scale search.
STORE_KIND = "scale-search"
#: Version of the task payload; part of the store configuration.
PAYLOAD_VERSION = 1


def record_fingerprint(record: Record) -> dict[str, Any]:
    """A short identity of a record for the store configuration.

    Parameters
    ----------
    record : Record
        The record.

    Returns
    -------
    dict
        ``n_samples``, ``n_inputs``, ``fs``, column names and the SHA-256 of the samples.
    """
    h = hashlib.sha256()
    h.update(np.ascontiguousarray(record.u, dtype="<f8").tobytes())
    h.update(np.ascontiguousarray(record.z, dtype="<f8").tobytes())
    return {
        "n_samples": record.n_samples,
        "n_inputs": record.n_inputs,
        "fs": record.fs,
        "inputs": list(record.input_columns),
        "output": record.output_column,
        "sha256": h.hexdigest(),
    }


def _fingerprint(records: list[Record]) -> dict[str, Any]:
    if len(records) == 1:
        return record_fingerprint(records[0])
    prints = [record_fingerprint(r) for r in records]
    return {"n_records": len(records), "n_samples": sum(p["n_samples"] for p in prints), "records": prints}


def scale_search(
    identification: Record | Sequence[Record],
    validation: Record | Sequence[Record],
    *,
    nu: int = 4,
    nz: int = 4,
    ne: int = 4,
    su: str | float | Sequence[float] = DEFAULT_SCALES,
    sz: str | float | Sequence[float] = DEFAULT_SCALES,
    se: str | float | Sequence[float] = DEFAULT_SCALES,
    umin: int = 0,
    basis: str = "tanh",
    method: str = "bootstrap",
    select: str = "free_run",
    max_terms: int | None = None,
    alpha: float = 0.05,
    n_bootstrap: int = 100,
    seed: int = 0,
    max_iter: int = 50,
    tol: float = 1e-6,
    method_options: Mapping[str, Any] | None = None,
    jobs: int = 1,
    scheduler: str | None = None,
    store: str | os.PathLike[str] | ResultStore | None = None,
    progress: bool = True,
) -> ScaleSearchResult:
    """Scaled-tanh structure detection with cross-validation over a grid of scale factors (Sec. VII).

    Parameters
    ----------
    identification : Record or sequence of Record
        Data for structure detection (the "left-wing sensor").
    validation : Record or sequence of Record
        Cross-validation data (the "right-wing sensor"); same number of inputs.
    nu, nz, ne : int, default 4
        Largest input, output and error lags of the additive candidate set (4, 4, 4: the 27-term
        set of Eq. 22; with ``m`` inputs it has ``1 + 2·(m·(nu − umin + 1) + nz + ne)`` terms).
    su, sz, se : str, float or sequence of float, default "0.1:1.0:0.1"
        Scale factors ν of the input, output and error tanh terms (see :func:`parse_scales`).
    umin : int, default 0
        Smallest input lag.
    basis : str, default "tanh"
        Basis function of the images (any registered basis with a scale parameter).
    method : str, default "bootstrap"
        Structure-detection method (:func:`narmax.method_names`); the paper uses the bootstrap.
    select : {"free_run", "one_step"}, default "free_run"
        Which cross-validated VAF picks the winner (see the module notes for why free-run).
    max_terms : int, optional
        Only models with at most this many terms can win (they are all computed and stored anyway;
        not part of the store configuration).
    alpha : float, default 0.05
        Significance level of the detection.
    n_bootstrap : int, default 100
        Bootstrap replicates B.
    seed : int, default 0
        Study seed; each combination gets its own stream (:func:`combination_seed`).
    max_iter : int, default 50
        ELS iteration limit.
    tol : float, default 1e-6
        ELS convergence tolerance.
    method_options : mapping, optional
        Extra options of the method (JSON-able; part of the store configuration).
    jobs : int, default 1
        Worker processes (``-1``: one per CPU); see :func:`narmax.studies.runner.run_tasks`.
    scheduler : str, optional
        Dask scheduler (``"local"``, ``"local:N"``, an address or a scheduler file).
    store : path or ResultStore, optional
        Result store; combinations already in it are not recomputed, so an interrupted search is
        resumed by calling again with the same store.
    progress : bool, default True
        Progress bar on stderr (only when it is a terminal).

    Returns
    -------
    ScaleSearchResult
        All results, the ranking and the winner (:meth:`ScaleSearchResult.best_json`).

    Raises
    ------
    ParameterError
        For invalid lags, scales, ``select``, method or settings.
    DataError
        If the records do not fit together.
    StoreError
        If ``store`` belongs to another configuration or data.
    narmax.limits.LimitError
        If the grid has more models than the grid limit, or the regressor matrix exceeds the memory limit.
    """
    t0 = time.perf_counter()
    ident = as_records(identification)
    valid = as_records(validation)
    as_records([*ident, *valid])  # same number of inputs, same sampling rate
    nu = check_int(nu, "nu")
    nz = check_int(nz, "nz")
    ne = check_int(ne, "ne")
    umin = check_int(umin, "umin")
    if umin > nu:
        raise ParameterError(f"umin ({umin}) must not exceed nu ({nu})")
    lag = max(nu, nz, ne)
    for label, records in (("an identification", ident), ("a validation", valid)):
        short = [r.n_samples for r in records if r.n_samples <= lag]
        if short:
            raise DataError(f"{label} record has {short[0]} sample(s); the candidates reach back {lag} samples, so "
                            f"it needs more than {lag}")
    select = _check_select(select)
    if max_terms is not None:
        max_terms = check_int(max_terms, "max_terms", 1)
    if method not in method_names():
        raise ParameterError(
            f"unknown structure-detection method {method!r} (known: {', '.join(method_names())})"
        )
    alpha = check_alpha(alpha)
    n_bootstrap = check_int(n_bootstrap, "n_bootstrap", 1)
    seed = check_int(seed, "seed")
    max_iter = check_int(max_iter, "max_iter", 1)
    if not (isinstance(tol, (int, float)) and math.isfinite(tol) and tol > 0):
        raise ParameterError(f"tol must be a positive number, got {tol!r}")
    options = dict(method_options or {})
    axes = [parse_scales(s) for s in (su, sz, se)]
    if nz == 0:
        axes[1] = axes[1][:1]
    if ne == 0:
        axes[2] = axes[2][:1]
    check_grid_size(math.prod(len(a) for a in axes), "the scale grid (" + " x ".join(str(len(a)) for a in axes) + ")")
    grid = scale_grid(*axes)
    n_inputs = ident[0].n_inputs
    # validate the spec once here rather than in 1,000 workers
    cset = additive_candidates(nu, nz, ne, basis=basis, su=axes[0][0], sz=axes[1][0], se=axes[2][0], umin=umin,
                               n_inputs=n_inputs)
    check_design_memory(sum(r.n_samples for r in ident), len(cset))

    config: dict[str, Any] = {
        "payload_version": PAYLOAD_VERSION,
        "identification": _fingerprint(ident),
        "validation": _fingerprint(valid),
        "nu": nu,
        "nz": nz,
        "ne": ne,
        "umin": umin,
        "basis": basis,
        "method": method,
        "alpha": alpha,
        "n_bootstrap": n_bootstrap,
        "seed": seed,
        "max_iter": max_iter,
        "tol": float(tol),
        "method_options": options,
    }
    tasks = []
    for scales in grid:
        tasks.append(
            (
                scale_key(scales),
                {
                    "scales": scales,
                    "spec": candidate_spec(nu, nz, ne, scales, umin=umin, basis=basis),
                    "identification": ident,
                    "validation": valid,
                    "seed": combination_seed(seed, scales),
                    "method": method,
                    "alpha": alpha,
                    "n_bootstrap": n_bootstrap,
                    "max_iter": max_iter,
                    "tol": float(tol),
                    "method_options": options,
                },
            )
        )

    own_store = False
    if store is None or isinstance(store, ResultStore):
        db = store
    else:
        db = ResultStore(Path(store), config, STORE_KIND)
        own_store = True
    foreign = isinstance(store, ResultStore) and (
        store.kind != STORE_KIND or store.config != json.loads(canonical_json(config))
    )
    if foreign:
        raise ParameterError("the given ResultStore belongs to another study; open it with this search's config")
    try:
        before = len(db.done_keys() & {k for k, _ in tasks}) if db is not None else 0
        results = run_tasks(
            run_combination, tasks, jobs=jobs, scheduler=scheduler, store=db, progress=progress,
            desc="scale search",
        )
    finally:
        if own_store and db is not None:
            db.close()
    store_path = str(db.path) if db is not None else None
    return ScaleSearchResult(
        results=results,
        grid=grid,
        select=select,
        config=config,
        elapsed_s=time.perf_counter() - t0,
        jobs=int(jobs),
        scheduler=scheduler,
        n_computed=len(tasks) - before,
        store_path=store_path,
        max_terms=max_terms,
    )


def store_config(result_or_store: ResultStore | str | os.PathLike[str]) -> dict[str, Any]:
    """The configuration recorded in a scale-search store.

    Parameters
    ----------
    result_or_store : ResultStore or path
        An open store or its path.

    Returns
    -------
    dict
        The stored configuration.

    Raises
    ------
    StoreError
        If the file is not a scale-search store.
    """
    if isinstance(result_or_store, ResultStore):
        return result_or_store.config
    with ResultStore(result_or_store) as db:
        if db.kind != STORE_KIND:
            raise StoreError(f"result store {str(result_or_store)!r} holds {db.kind!r} results, not {STORE_KIND!r}")
        return db.config

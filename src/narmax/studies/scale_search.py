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

from __future__ import annotations

import hashlib
import math
import os
import re
import time
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..candidates import additive_candidates
from ..data import Record, as_records
from ..errors import NarmaxError, ParameterError, SpecError
from ..model import NarmaxModel
from ..parallel import single_threaded_blas
from .runner import TaskSeed, run_tasks
from .store import ResultStore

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

#: The paper's scale factors ν = 0.1, 0.2, …, 1.0 (start:stop:step, stop included).
DEFAULT_SCALES = "0.1:1.0:0.1"
#: Which cross-validated VAF ranks the models.
SELECT_OPTIONS = ("free_run", "one_step")
#: ``kind`` of the result store of a scale search.
STORE_KIND = "scale-search"
#: Version of the task payload; part of the store configuration.
PAYLOAD_VERSION = 1

_SCALE_RE = re.compile(r"^\s*([^:]+):([^:]+):([^:]+)\s*$")


# ----------------------------------------------------------------------------------------------------------
# the grid
# ----------------------------------------------------------------------------------------------------------


def _clean(value: float) -> float:
    """A float rounded to 10 significant digits, so that 0.1 + 2·0.1 prints as 0.3."""
    return float(f"{value:.10g}")


def _check_scale(value: Any, text: Any) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"scale {text!r} is not a number") from None
    if not (math.isfinite(v) and v > 0):
        raise ParameterError(f"scale factors must be positive and finite, got {text!r}")
    return _clean(v)


def parse_scales(scales: str | float | Sequence[float]) -> tuple[float, ...]:
    """Scale factors from ``start:stop:step`` text, a comma list, a number or a sequence.

    Parameters
    ----------
    scales : str, float or sequence of float
        ``"0.1:1.0:0.1"`` (``start`` to ``stop`` inclusive in steps of ``step``; a ``stop`` that is
        not reached exactly is not exceeded), ``"0.3"``, ``"0.1,0.5,0.9"``, ``0.3`` or ``[0.1, 0.5]``.

    Returns
    -------
    tuple of float
        Distinct positive scales in the given (for a range: increasing) order, each rounded to 10
        significant digits so that ``0.30000000000000004`` becomes ``0.3``.

    Raises
    ------
    ParameterError
        For malformed text, a non-positive step, ``stop < start``, a non-positive or non-finite scale,
        a repeated scale, or more than 10,000 values.
    """
    if isinstance(scales, str):
        text = scales.strip()
        if not text:
            raise ParameterError("no scale factors given")
        m = _SCALE_RE.match(text)
        if m:
            start, stop, step = (_parse_number(g, text) for g in m.groups())
            if not (step > 0):
                raise ParameterError(f"the step of scale range {text!r} must be positive")
            if stop < start:
                raise ParameterError(f"scale range {text!r} has stop < start")
            count = int(math.floor((stop - start) / step + 1e-9)) + 1
            if count > 10_000:
                raise ParameterError(f"scale range {text!r} has {count} values; at most 10,000 are allowed")
            values: list[Any] = [start + i * step for i in range(count)]
        elif ":" in text:
            raise ParameterError(f"malformed scale range {text!r}: expected start:stop:step, e.g. 0.1:1.0:0.1")
        else:
            values = [t.strip() for t in text.split(",")]
            if any(not t for t in values):
                raise ParameterError(f"malformed scale list {text!r}: empty entry")
    elif isinstance(scales, (int, float, np.integer, np.floating)) and not isinstance(scales, bool):
        values = [scales]
    else:
        try:
            values = list(scales)
        except TypeError:
            raise ParameterError(f"scale factors must be text, a number or a sequence, got {scales!r}") from None
        if not values:
            raise ParameterError("no scale factors given")
    out = tuple(_check_scale(v, v) for v in values)
    if len(set(out)) != len(out):
        raise ParameterError(f"scale factors repeat a value: {', '.join(repr(v) for v in out)}")
    return out


def _parse_number(token: str, text: str) -> float:
    try:
        v = float(token)
    except ValueError:
        raise ParameterError(f"malformed scale range {text!r}: {token.strip()!r} is not a number") from None
    if not math.isfinite(v):
        raise ParameterError(f"malformed scale range {text!r}: {token.strip()!r} is not finite")
    return v


def scale_grid(
    su: str | float | Sequence[float] = DEFAULT_SCALES,
    sz: str | float | Sequence[float] = DEFAULT_SCALES,
    se: str | float | Sequence[float] = DEFAULT_SCALES,
) -> list[tuple[float, float, float]]:
    """Every combination ``(ν_u, ν_z, ν_e)`` of the three scale axes.

    Parameters
    ----------
    su, sz, se : str, float or sequence of float, default "0.1:1.0:0.1"
        Scales of the input, output and error tanh terms (see :func:`parse_scales`).

    Returns
    -------
    list of (float, float, float)
        In lexicographic order (``ν_u`` slowest); the default grid has 1,000 combinations.
    """
    axes = [parse_scales(s) for s in (su, sz, se)]
    return [(u, z, e) for u in axes[0] for z in axes[1] for e in axes[2]]


def scale_key(scales: Sequence[float]) -> str:
    """Store key of a combination, e.g. ``"su=0.3,sz=1.0,se=0.7"``.

    Parameters
    ----------
    scales : (float, float, float)
        ``(ν_u, ν_z, ν_e)``.

    Returns
    -------
    str
        The key; the scales are written with ``repr`` after rounding to 10 digits.
    """
    su, sz, se = (_clean(float(s)) for s in scales)
    return f"su={su!r},sz={sz!r},se={se!r}"


def candidate_spec(
    nu: int, nz: int, ne: int, scales: Sequence[float], *, umin: int = 0, basis: str = "tanh"
) -> str:
    """The additive candidate-set spec (contract §2) of one combination.

    Parameters
    ----------
    nu, nz, ne : int
        Largest input, output and error lags.
    scales : (float, float, float)
        ``(ν_u, ν_z, ν_e)``.
    umin : int, default 0
        Smallest input lag (0: ``u(n)`` is a candidate, as in Eq. 23).
    basis : str, default "tanh"
        Basis function of the images.

    Returns
    -------
    str
        E.g. ``"additive:nu=4,nz=4,ne=4,basis=tanh,su=0.3,sz=1.0,se=0.7"`` (scales always written).
    """
    su, sz, se = (_clean(float(s)) for s in scales)
    text = f"additive:nu={int(nu)},nz={int(nz)},ne={int(ne)},basis={basis},su={su!r},sz={sz!r},se={se!r}"
    return text + (f",umin={int(umin)}" if umin else "")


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


def combination_seed(seed: int, scales: Sequence[float]) -> int:
    """Integer seed of the structure detection of one combination (see the module notes).

    Parameters
    ----------
    seed : int
        Study seed (non-negative).
    scales : (float, float, float)
        ``(ν_u, ν_z, ν_e)``.

    Returns
    -------
    int
        A 32-bit seed drawn from ``SeedSequence(seed, spawn_key=(round(1e6·ν) for each ν))``.
    """
    key = tuple(int(round(float(s) * 1e6)) for s in scales)
    state = TaskSeed(int(seed), key).seed_sequence().generate_state(1, np.uint32)
    return int(state[0])


# ----------------------------------------------------------------------------------------------------------
# one task
# ----------------------------------------------------------------------------------------------------------

def _vaf_of(result: Mapping[str, Any], select: str) -> float:
    v = (result.get("validation_fit") or {}).get(f"{select}_vaf")
    try:
        v = float(v)
    except (TypeError, ValueError):
        return -math.inf
    return v if math.isfinite(v) else -math.inf


def run_combination(task: Mapping[str, Any]) -> dict[str, Any]:
    """Structure detection and cross-validation of one scale combination (the task of :func:`scale_search`).

    Parameters
    ----------
    task : mapping
        ``scales`` (ν_u, ν_z, ν_e), ``spec`` (candidate spec), ``identification`` and ``validation``
        (lists of :class:`~narmax.data.Record`), ``seed`` (int) and the estimator settings
        ``method``, ``alpha``, ``n_bootstrap``, ``max_iter``, ``tol``, ``method_options``.

    Returns
    -------
    dict
        ``scales`` ``{u, z, e}``, ``spec``, ``seed``, ``ok``; when ``ok``: ``n_terms``, ``terms``,
        ``fit`` and ``validation_fit`` (VAF and NRMSE fit, one-step and free-run), ``warnings`` and
        ``result`` — the complete fit JSON of contract §4 (with ``validation_fit``); otherwise
        ``error`` (one line).  ``elapsed_s`` (wall) and ``cpu_s`` (CPU time of this process) in both
        cases.
    """
    from ..estimator import NarmaxRegressor, fit_result_dict

    t0 = time.perf_counter()
    c0 = time.process_time()
    su, sz, se = (float(s) for s in task["scales"])
    out: dict[str, Any] = {
        "scales": {"u": su, "z": sz, "e": se},
        "spec": task["spec"],
        "seed": int(task["seed"]),
    }
    ident = list(task["identification"])
    valid = list(task["validation"])
    est = NarmaxRegressor(
        candidates=task["spec"],
        method=task["method"],
        alpha=task["alpha"],
        n_bootstrap=task["n_bootstrap"],
        seed=int(task["seed"]),
        max_iter=task["max_iter"],
        tol=task["tol"],
        method_options=dict(task.get("method_options") or {}) or None,
    )
    with warnings.catch_warnings(record=True) as caught, single_threaded_blas():
        warnings.simplefilter("always")
        try:
            with np.errstate(all="ignore"):
                est.fit(ident)
                result = fit_result_dict(est, ident, valid)
        except (ParameterError, SpecError):
            raise  # a bad setting fails every combination: report it once, do not store it
        except (NarmaxError, np.linalg.LinAlgError, FloatingPointError) as exc:
            message = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            out.update(ok=False, error=f"{type(exc).__name__}: {message}", elapsed_s=time.perf_counter() - t0,
                       cpu_s=time.process_time() - c0)
            return out
    messages = sorted({str(w.message) for w in caught})
    elapsed = time.perf_counter() - t0
    result["elapsed_s"] = elapsed
    result["warnings"] = messages
    out.update(
        ok=True,
        n_terms=len(result["terms"]),
        terms=result["terms"],
        fit=result["fit"],
        validation_fit=result["validation_fit"],
        warnings=messages,
        result=result,
        elapsed_s=elapsed,
        cpu_s=time.process_time() - c0,
    )
    return out


# ----------------------------------------------------------------------------------------------------------
# ranking and results
# ----------------------------------------------------------------------------------------------------------


def _check_select(select: str) -> str:
    if select not in SELECT_OPTIONS:
        raise ParameterError(f"select must be one of {', '.join(SELECT_OPTIONS)}; got {select!r}")
    return select


def rank_results(
    results: Mapping[str, Mapping[str, Any]], select: str = "free_run", max_terms: int | None = None
) -> list[str]:
    """Keys of the successful results, best first.

    Parameters
    ----------
    results : mapping
        ``{key: task result}`` as returned by :func:`run_combination`.
    select : {"free_run", "one_step"}, default "free_run"
        The validation VAF that ranks the models.
    max_terms : int, optional
        Only models with at most this many terms take part (a parsimony constraint).

    Returns
    -------
    list of str
        Sorted by the selected validation VAF (descending; a diverged free run counts as −∞), then
        by fewer terms, then by the other validation VAF (descending), then by the scales.
    """
    select = _check_select(select)
    limit = None if max_terms is None else _check_int(max_terms, "max_terms", 1)
    other = "one_step" if select == "free_run" else "free_run"

    def order(key: str) -> tuple:
        r = results[key]
        s = r["scales"]
        return (-_vaf_of(r, select), int(r["n_terms"]), -_vaf_of(r, other), s["u"], s["z"], s["e"])

    eligible = (k for k, r in results.items() if r.get("ok") and (limit is None or int(r["n_terms"]) <= limit))
    return sorted(eligible, key=order)


def _ranking_entry(rank: int, key: str, r: Mapping[str, Any]) -> dict[str, Any]:
    vf = r["validation_fit"]
    return {
        "rank": rank,
        "key": key,
        "scales": dict(r["scales"]),
        "n_terms": int(r["n_terms"]),
        "validation_free_run_vaf": vf["free_run_vaf"],
        "validation_one_step_vaf": vf["one_step_vaf"],
        "identification_free_run_vaf": r["fit"]["free_run_vaf"],
        "terms": list(r["terms"]),
    }


@dataclass
class ScaleSearchResult:
    """Outcome of :func:`scale_search`.

    Attributes
    ----------
    results : dict
        ``{key: task result}`` for every combination of the grid (see :func:`run_combination`).
    grid : list of (float, float, float)
        The combinations, in grid order.
    select : str
        The validation VAF that ranks the models (``"free_run"`` or ``"one_step"``).
    config : dict
        The settings (also the store configuration).
    elapsed_s : float
        Wall time of the search (including results read from the store).
    jobs : int
        Number of workers.
    scheduler : str or None
        The Dask scheduler, if one was used.
    n_computed : int
        Combinations computed in this call (the others came from the store).
    store_path : str or None
        The result store.
    max_terms : int or None
        Parsimony constraint of the ranking: only models with at most this many terms can win.
    """

    results: dict[str, dict[str, Any]]
    grid: list[tuple[float, float, float]]
    select: str = "free_run"
    config: dict[str, Any] = field(default_factory=dict)
    elapsed_s: float = 0.0
    jobs: int = 1
    scheduler: str | None = None
    n_computed: int = 0
    store_path: str | None = None
    max_terms: int | None = None

    @property
    def keys(self) -> list[str]:
        """Task keys in grid order."""
        return [scale_key(s) for s in self.grid]

    @property
    def collapsed(self) -> list[str]:
        """Scale axes that change nothing (``"z"`` without output terms, ``"e"`` without error terms)."""
        return [axis for axis, lag in (("z", "nz"), ("e", "ne")) if self.config.get(lag) == 0]

    @property
    def n_failed(self) -> int:
        """Number of combinations whose estimation failed."""
        return sum(1 for r in self.results.values() if not r.get("ok"))

    def ranked(self, select: str | None = None) -> list[str]:
        """Keys of the successful models, best first (see :func:`rank_results`).

        Parameters
        ----------
        select : {"free_run", "one_step"}, optional
            Ranking criterion (default :attr:`select`).

        Returns
        -------
        list of str
            The ranked keys.
        """
        return rank_results(self.results, select or self.select, self.max_terms)

    @property
    def best_key(self) -> str:
        """Key of the winning combination.

        Raises
        ------
        NarmaxError
            If every combination failed.
        """
        ranked = self.ranked()
        if not ranked:
            if self.n_failed < len(self.results):
                raise NarmaxError(
                    f"no model has at most {self.max_terms} terms (the smallest has "
                    f"{min(int(r['n_terms']) for r in self.results.values() if r.get('ok'))})"
                )
            first = next(iter(self.results.values()), {})
            raise NarmaxError(
                f"all {len(self.results)} scale combinations failed (first error: {first.get('error', '?')})"
            )
        return ranked[0]

    @property
    def best(self) -> dict[str, Any]:
        """The task result of the winner."""
        return self.results[self.best_key]

    @property
    def best_scales(self) -> dict[str, float]:
        """``{u, z, e}`` scales of the winner."""
        return dict(self.best["scales"])

    def best_model(self) -> NarmaxModel:
        """The winning model (rebuilt from its stored fit JSON).

        Returns
        -------
        NarmaxModel
            Terms, coefficients, standard errors and intervals of the winner.
        """
        r = self.best["result"]
        model = NarmaxModel.from_dict(r)
        model.info.update({"method": r.get("method"), "n_samples": r.get("n_samples")})
        return model

    def ranking(self, top: int = 10, select: str | None = None) -> list[dict[str, Any]]:
        """The best ``top`` models: rank, scales, number of terms and validation VAFs.

        Parameters
        ----------
        top : int, default 10
            How many models to list.
        select : {"free_run", "one_step"}, optional
            Ranking criterion (default :attr:`select`).

        Returns
        -------
        list of dict
            ``rank``, ``key``, ``scales`` {u, z, e}, ``n_terms``, ``validation_free_run_vaf``,
            ``validation_one_step_vaf``, ``identification_free_run_vaf``, ``terms``.
        """
        if isinstance(top, bool) or not isinstance(top, (int, np.integer)) or top < 1:
            raise ParameterError(f"top must be a positive integer, got {top!r}")
        keys = self.ranked(select)[: int(top)]
        return [_ranking_entry(i + 1, k, self.results[k]) for i, k in enumerate(keys)]

    def frame(self) -> Any:
        """All combinations as a table.

        Returns
        -------
        pandas.DataFrame
            One row per combination (grid order): ``su``, ``sz``, ``se``, ``ok``, ``n_terms``, the
            identification and validation VAFs (free-run and one-step), ``elapsed_s``, ``error``.
        """
        import pandas as pd

        rows = []
        for key in self.keys:
            r = self.results[key]
            s = r["scales"]
            row = {"su": s["u"], "sz": s["z"], "se": s["e"], "ok": bool(r.get("ok"))}
            if r.get("ok"):
                row |= {
                    "n_terms": r["n_terms"],
                    "free_run_vaf": r["fit"]["free_run_vaf"],
                    "one_step_vaf": r["fit"]["one_step_vaf"],
                    "validation_free_run_vaf": r["validation_fit"]["free_run_vaf"],
                    "validation_one_step_vaf": r["validation_fit"]["one_step_vaf"],
                }
            row |= {"elapsed_s": r.get("elapsed_s"), "error": r.get("error")}
            rows.append(row)
        return pd.DataFrame(rows)

    def best_json(self, top: int = 10) -> dict[str, Any]:
        """BEST.json: the winner's fit JSON (contract §4) plus the search outcome.

        Parameters
        ----------
        top : int, default 10
            Length of ``ranking``.

        Returns
        -------
        dict
            The winner's ``narmax fit`` JSON (``method``, ``alpha``, ``n_bootstrap``, ``seed``,
            ``inputs``, ``output``, ``n_samples``, ``candidates``, ``terms``, ``coefficients``,
            ``std_errors``, ``ci_low``, ``ci_high``, ``fit``, ``validation_fit``, ``history``,
            ``elapsed_s`` …) plus ``scales`` {u, z, e}, ``select``, ``ranking`` (see :meth:`ranking`)
            and ``search`` (grid axes, counts, settings, wall time).
        """
        out = dict(self.best["result"])
        out["equation_latex"] = self.best_model().equation(latex=True)
        out["scales"] = self.best_scales
        out["select"] = self.select
        out["max_terms"] = self.max_terms
        out["ranking"] = self.ranking(top)
        axes = [sorted({g[i] for g in self.grid}) for i in range(3)]
        out["search"] = {
            "n_models": len(self.grid),
            "n_ok": len(self.grid) - self.n_failed,
            "n_failed": self.n_failed,
            "n_computed": self.n_computed,
            "grid": {"u": axes[0], "z": axes[1], "e": axes[2]},
            "collapsed": self.collapsed,
            "nu": self.config.get("nu"),
            "nz": self.config.get("nz"),
            "ne": self.config.get("ne"),
            "umin": self.config.get("umin"),
            "basis": self.config.get("basis"),
            "study_seed": self.config.get("seed"),
            "jobs": self.jobs,
            "scheduler": self.scheduler,
            "store": self.store_path,
            "elapsed_s": self.elapsed_s,
            "validation_n_samples": self.config.get("validation", {}).get("n_samples"),
        }
        return out


# ----------------------------------------------------------------------------------------------------------
# the search
# ----------------------------------------------------------------------------------------------------------


def _check_int(value: Any, name: str, low: int = 0) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
        raise ParameterError(f"{name} must be an integer >= {low}, got {value!r}")
    return int(value)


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
    """
    from .. import method_names
    from ..estimation import check_alpha

    t0 = time.perf_counter()
    ident = as_records(identification)
    valid = as_records(validation)
    as_records([*ident, *valid])  # same number of inputs, same sampling rate
    nu = _check_int(nu, "nu")
    nz = _check_int(nz, "nz")
    ne = _check_int(ne, "ne")
    umin = _check_int(umin, "umin")
    if umin > nu:
        raise ParameterError(f"umin ({umin}) must not exceed nu ({nu})")
    select = _check_select(select)
    if max_terms is not None:
        max_terms = _check_int(max_terms, "max_terms", 1)
    if method not in method_names():
        raise ParameterError(
            f"unknown structure-detection method {method!r} (known: {', '.join(method_names())})"
        )
    alpha = check_alpha(alpha)
    n_bootstrap = _check_int(n_bootstrap, "n_bootstrap", 1)
    seed = _check_int(seed, "seed")
    max_iter = _check_int(max_iter, "max_iter", 1)
    if not (isinstance(tol, (int, float)) and math.isfinite(tol) and tol > 0):
        raise ParameterError(f"tol must be a positive number, got {tol!r}")
    options = dict(method_options or {})
    axes = [parse_scales(s) for s in (su, sz, se)]
    if nz == 0:
        axes[1] = axes[1][:1]
    if ne == 0:
        axes[2] = axes[2][:1]
    grid = [(u, z, e) for u in axes[0] for z in axes[1] for e in axes[2]]
    n_inputs = ident[0].n_inputs
    # validate the spec once here rather than in 1,000 workers
    additive_candidates(nu, nz, ne, basis=basis, su=axes[0][0], sz=axes[1][0], se=axes[2][0], umin=umin,
                        n_inputs=n_inputs)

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
    if isinstance(store, ResultStore) and (store.kind != STORE_KIND or store.config != _json_round(config)):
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


def _json_round(obj: Any) -> Any:
    import json

    from ..io import to_jsonable

    return json.loads(json.dumps(to_jsonable(obj)))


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
            from ..errors import StoreError

            raise StoreError(f"result store {str(result_or_store)!r} holds {db.kind!r} results, not {STORE_KIND!r}")
        return db.config

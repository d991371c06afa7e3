"""The summary of a study: outcome rates with Wilson intervals, selection frequencies, coefficient accuracy.

:func:`summarize` turns stored realizations into the JSON summary (rates per method, SNR and N; per-term
selection frequencies; bias and RMSE of exact models; timing); :func:`reproducible_part` drops the timing,
which is the only part that depends on the machine and the execution mode.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from ..classify import classify_structure
from .config import OUTCOMES, STUDY_KIND, MonteCarloConfig

__all__ = ["summarize", "reproducible_part"]


def _wilson(k: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    if n == 0:
        return (math.nan, math.nan)
    p = k / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    lo = 0.0 if k == 0 else max(0.0, centre - half)
    hi = 1.0 if k == n else min(1.0, centre + half)
    return (100.0 * lo, 100.0 * hi)


def summarize(
    config: MonteCarloConfig,
    results: Mapping[str, Mapping[str, Any]],
    *,
    elapsed_s: float | None = None,
    tasks_run: int | None = None,
) -> dict[str, Any]:
    """Summarise realization results: rates, selection frequencies, coefficient accuracy, timing.

    Parameters
    ----------
    config : MonteCarloConfig
        The study.
    results : mapping
        ``{task key: payload of realization_task}``; keys that are not tasks of ``config`` are ignored, missing
        ones make the summary partial (``complete`` is false and each cell reports its own ``runs``).
    elapsed_s : float, optional
        Wall time to report.
    tasks_run : int, optional
        Number of realizations computed in this call (reported in ``timing``).

    Returns
    -------
    dict
        JSON-able summary with keys ``study``, ``config``, ``complete``, ``tasks`` (``total``, ``done``),
        ``truth`` (terms, coefficients), ``rates`` (list of ``{method, snr_db, n, runs, exact, over, under,
        failed, exact_ci_low, exact_ci_high, mean_terms}``, rates in percent, Wilson 95 % interval of the exact
        rate), ``term_frequencies`` (list of ``{method, snr_db, n, runs, selected}`` with ``selected`` the
        percentage of runs that kept each candidate), ``coefficients`` (for exact models: per true term
        ``true``, ``mean``, ``bias``, ``rmse`` and the number of exact runs), ``warnings``, ``elapsed_s`` and
        ``timing``.
    """
    truth = config.true_terms
    true_coef = dict(zip(truth, config.true_coefficients.tolist(), strict=True))
    cands = config.candidate_set.texts
    cells: dict[tuple[Any, int], list[Mapping[str, Any]]] = {cell: [] for cell in config.cells}
    for key, _ in config.tasks():
        payload = results.get(key)
        if payload is not None:
            cells[(payload["snr_db"], int(payload["n"]))].append(payload)

    rates, freqs, coefs = [], [], []
    for method in config.methods:
        for (snr, n), payloads in cells.items():
            runs = len(payloads)
            counts = dict.fromkeys(OUTCOMES, 0)
            selected = dict.fromkeys(cands, 0)
            n_terms = []
            exact_theta: list[dict[str, float]] = []
            for p in payloads:
                res = p["methods"][method]
                outcome = "failed" if res["outcome"] == "failed" else classify_structure(res["terms"], truth).verdict
                counts[outcome] += 1
                if outcome == "failed":
                    continue
                n_terms.append(len(res["terms"]))
                for t in res["terms"]:
                    selected[t] = selected.get(t, 0) + 1
                if outcome == "exact":
                    exact_theta.append(dict(zip(res["terms"], res["coefficients"], strict=True)))
            pct = {k: (100.0 * v / runs if runs else math.nan) for k, v in counts.items()}
            lo, hi = _wilson(counts["exact"], runs)
            rates.append(
                {
                    "method": method,
                    "snr_db": snr,
                    "n": n,
                    "runs": runs,
                    **pct,
                    "exact_ci_low": lo,
                    "exact_ci_high": hi,
                    "mean_terms": float(np.mean(n_terms)) if n_terms else math.nan,
                }
            )
            freqs.append(
                {
                    "method": method,
                    "snr_db": snr,
                    "n": n,
                    "runs": runs,
                    "selected": {t: (100.0 * c / runs if runs else math.nan) for t, c in selected.items()},
                }
            )
            per_term = []
            for t in truth:
                est = np.array([th[t] for th in exact_theta])
                err = est - true_coef[t]
                per_term.append(
                    {
                        "term": t,
                        "true": true_coef[t],
                        "mean": float(est.mean()) if est.size else math.nan,
                        "bias": float(err.mean()) if est.size else math.nan,
                        "rmse": float(np.sqrt(np.mean(err**2))) if est.size else math.nan,
                    }
                )
            coefs.append({"method": method, "snr_db": snr, "n": n, "exact_runs": len(exact_theta), "terms": per_term})

    done = sum(len(v) for v in cells.values())
    warn = []
    if config.missing_true_terms:
        warn.append(
            "the candidate set lacks the true term(s) "
            + ", ".join(config.missing_true_terms)
            + ": every model is undermodelled"
        )
    failed = sum(r["failed"] * r["runs"] / 100.0 for r in rates if r["runs"])
    if failed:
        warn.append(f"{int(round(failed))} method run(s) failed with an estimation error (counted as 'failed')")
    return {
        "study": STUDY_KIND,
        "config": config.to_dict(),
        "complete": done == config.n_tasks,
        "tasks": {"total": config.n_tasks, "done": done},
        "truth": {"terms": truth, "coefficients": [true_coef[t] for t in truth]},
        "rates": rates,
        "term_frequencies": freqs,
        "coefficients": coefs,
        "warnings": warn,
        "elapsed_s": elapsed_s,
        "timing": _timing(config, cells, tasks_run),
    }


def _timing(config: MonteCarloConfig, cells: Mapping[Any, list[Mapping[str, Any]]], tasks_run: int | None) -> dict:
    payloads = [p for ps in cells.values() for p in ps]
    timings = [p.get("timing", {}) for p in payloads]
    per_n: dict[str, dict[str, float]] = {}
    for n in config.n:
        ts = [p["timing"] for p in payloads if int(p["n"]) == n and "timing" in p]
        if not ts:
            continue
        entry = {
            "tasks": len(ts),
            "mean_total_s": float(np.mean([t["total_s"] for t in ts])),
            "mean_cpu_s": float(np.mean([t.get("cpu_s", math.nan) for t in ts])),
            "mean_simulate_s": float(np.mean([t["simulate_s"] for t in ts])),
            "mean_design_s": float(np.mean([t["design_s"] for t in ts])),
            "max_peak_rss_mb": float(np.max([t["peak_rss_mb"] for t in ts])),
        }
        for m in config.methods:
            entry[f"mean_{m}_s"] = float(np.mean([t["methods_s"][m] for t in ts]))
        per_n[str(n)] = entry
    return {
        "tasks_run": tasks_run,
        "compute_s": float(sum(t.get("total_s", 0.0) for t in timings)),
        "cpu_s": float(sum(t.get("cpu_s", 0.0) for t in timings)),
        "max_peak_rss_mb": float(max((t.get("peak_rss_mb", 0.0) for t in timings), default=0.0)),
        "per_n": per_n,
        "note": "compute_s (wall) and cpu_s (process CPU) sum task times over every stored realization, "
        "including those of earlier sessions",
    }


def reproducible_part(summary: Mapping[str, Any]) -> dict[str, Any]:
    """The summary without its timing (``elapsed_s``, ``timing``): identical for any jobs, scheduler, order.

    Parameters
    ----------
    summary : mapping
        A summary from :func:`run_montecarlo` or :func:`summarize`.

    Returns
    -------
    dict
        A shallow copy without the timing keys.
    """
    return {k: v for k, v in summary.items() if k not in ("elapsed_s", "timing")}

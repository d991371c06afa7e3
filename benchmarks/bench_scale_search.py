"""Speed of the scaled-tanh search (paper Sec. VII) and where its time goes.

Target (flight-test issue): the default 1,000-model grid (ν_u, ν_z, ν_e ∈ {0.1, …, 1.0}) with the 27-term
candidate set ``additive:nu=4,nz=4,ne=4,basis=tanh`` at N = 5,200 (identification and validation records of
:func:`narmax.systems.aeroelastic.flight_test_scenario`) in at most 60 s with 2 workers.

The benchmark

1. profiles one combination in this process (cProfile) and splits its time into extended least squares,
   bootstrap replicates, regressor matrices, the cross-validation metrics and the rest;
2. runs the whole grid with ``--jobs`` workers (no store) and reports the wall time, the mean time per
   model, the worker utilisation, ELS convergence statistics and the number of selected terms;
3. with ``--compare-max-iter K`` also runs one combination with the ELS iteration limit ``K``, to show how
   much of the time is spent in ELS iterations that do not converge.

Run::

    .venv/bin/python benchmarks/bench_scale_search.py                       # the target configuration
    .venv/bin/python benchmarks/bench_scale_search.py --grid 0.2:1.0:0.2    # 125 models, quicker
    .venv/bin/python benchmarks/bench_scale_search.py --method frols+bootstrap --json bench.json
"""

from __future__ import annotations

import argparse
import cProfile
import json
import os
import pstats
import statistics
import time
from collections.abc import Sequence
from typing import Any

from narmax.studies.scale_search import candidate_spec, combination_seed, run_combination, scale_search
from narmax.systems.aeroelastic import flight_test_scenario

TARGET_S = 60.0

# cProfile entries whose cumulative time is attributed to each phase (first match wins, most specific first)
_PHASES = (
    ("bootstrap replicates", ("bootstrap.py:", "replicates")),
    ("extended least squares", ("submodel.py:", "els"), ("els.py:", "extended_least_squares")),
    ("regressor matrix", ("regressors.py:", "__init__"),),
    ("cross-validation metrics", ("model.py:", "fit_metrics"),),
)


def _task(scenario: Any, scales: Sequence[float], args: argparse.Namespace, max_iter: int) -> dict[str, Any]:
    return {
        "scales": tuple(scales),
        "spec": candidate_spec(4, 4, 4, scales),
        "identification": [scenario.identification],
        "validation": [scenario.validation],
        "seed": combination_seed(args.seed, scales),
        "method": args.method,
        "alpha": 0.05,
        "n_bootstrap": args.n_bootstrap,
        "max_iter": max_iter,
        "tol": 1e-6,
        "method_options": {},
    }


def profile_one(scenario: Any, args: argparse.Namespace, scales: Sequence[float] = (0.3, 1.0, 1.0)) -> dict[str, Any]:
    """Profile one combination and attribute its time to phases.

    Parameters
    ----------
    scenario : FlightTestScenario
        The data.
    args : argparse.Namespace
        Benchmark settings.
    scales : (float, float, float)
        The combination to profile.

    Returns
    -------
    dict
        ``total_s``, ``phases`` {name: seconds}, ``n_terms``, ``els_iterations_total``.
    """
    task = _task(scenario, scales, args, args.max_iter)
    run_combination(task)  # warm-up: numba kernels, imports
    prof = cProfile.Profile()
    t0 = time.perf_counter()
    prof.enable()
    result = run_combination(task)
    prof.disable()
    total = time.perf_counter() - t0
    stats = pstats.Stats(prof)
    phases: dict[str, float] = {}
    for name, *patterns in _PHASES:
        best = 0.0
        for (filename, _line, func), (_cc, _nc, _tt, ct, _callers) in stats.stats.items():  # type: ignore[attr-defined]
            for file_part, func_name in patterns:
                if filename.endswith(file_part.rstrip(":")) and func == func_name:
                    best = max(best, ct)
        phases[name] = best
    # ELS time contains the least-squares fits of the bootstrap's base model; replicates are separate
    phases["other"] = max(0.0, total - sum(phases.values()))
    info = result.get("result", {}).get("selection_info", {}) if result.get("ok") else {}
    return {
        "scales": list(scales),
        "total_s": total,
        "phases": phases,
        "n_terms": result.get("n_terms"),
        "els_iterations_total": info.get("els_iterations_total"),
        "els_converged": info.get("els_converged"),
        "ok": result.get("ok"),
    }


def max_iter_effect(scenario: Any, args: argparse.Namespace, limit: int) -> dict[str, Any]:
    """Time and outcome of one combination with ELS limited to ``limit`` iterations.

    Parameters
    ----------
    scenario : FlightTestScenario
        The data.
    args : argparse.Namespace
        Benchmark settings.
    limit : int
        ELS iteration limit.

    Returns
    -------
    dict
        ``max_iter``, ``seconds``, ``n_terms``, ``validation_free_run_vaf``.
    """
    out = {}
    for k in (args.max_iter, limit):
        task = _task(scenario, (0.3, 1.0, 1.0), args, k)
        t0 = time.perf_counter()
        r = run_combination(task)
        out[str(k)] = {
            "seconds": time.perf_counter() - t0,
            "n_terms": r.get("n_terms"),
            "validation_free_run_vaf": (r.get("validation_fit") or {}).get("free_run_vaf"),
        }
    return out


def grid_run(scenario: Any, args: argparse.Namespace) -> dict[str, Any]:
    """Run the whole grid and summarise it.

    Parameters
    ----------
    scenario : FlightTestScenario
        The data.
    args : argparse.Namespace
        Benchmark settings.

    Returns
    -------
    dict
        Wall time, per-model times, utilisation, ELS statistics, terms and the winner.
    """
    t0 = time.perf_counter()
    res = scale_search(
        scenario.identification, scenario.validation, su=args.grid, sz=args.grid, se=args.grid,
        method=args.method, n_bootstrap=args.n_bootstrap, seed=args.seed, max_iter=args.max_iter,
        jobs=args.jobs, scheduler=args.scheduler, progress=True,
    )
    wall = time.perf_counter() - t0
    times = [r["elapsed_s"] for r in res.results.values()]
    cpu = [r.get("cpu_s", r["elapsed_s"]) for r in res.results.values()]
    ok = [r for r in res.results.values() if r.get("ok")]
    iters = [r["result"]["selection_info"].get("els_iterations_total", r["result"]["els"]["iterations"]) for r in ok]
    converged = [bool(r["result"]["els"]["converged"]) for r in ok]
    best = res.best
    workers = args.jobs if args.jobs > 0 else (os.cpu_count() or 1)
    return {
        "n_models": len(res.grid),
        "wall_s": wall,
        "target_s": TARGET_S,
        "meets_target": wall <= TARGET_S,
        "jobs": args.jobs,
        "scheduler": args.scheduler,
        "mean_model_s": statistics.fmean(times),
        "median_model_s": statistics.median(times),
        "max_model_s": max(times),
        "worker_utilisation": sum(times) / (wall * workers),
        "mean_model_cpu_s": statistics.fmean(cpu),
        # wall time on an otherwise idle machine: CPU seconds shared by the workers, plus the start-up
        "idle_machine_estimate_s": sum(cpu) / workers + max(0.0, wall - sum(times) / workers),
        "n_failed": res.n_failed,
        "els_iterations_total_mean": statistics.fmean(iters) if iters else None,
        "final_els_converged_fraction": sum(converged) / len(converged) if converged else None,
        "n_terms_median": statistics.median(r["n_terms"] for r in ok) if ok else None,
        "winner": {
            "scales": best["scales"],
            "n_terms": best["n_terms"],
            "validation_free_run_vaf": best["validation_fit"]["free_run_vaf"],
            "validation_one_step_vaf": best["validation_fit"]["one_step_vaf"],
            "terms": best["terms"],
        },
    }


def main(argv: Sequence[str] | None = None) -> int:
    """Run the benchmark and print (and optionally write) the figures.

    Parameters
    ----------
    argv : sequence of str, optional
        Command-line arguments (default ``sys.argv[1:]``).

    Returns
    -------
    int
        0.
    """
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=5200, help="samples per record")
    ap.add_argument("--seed", type=int, default=0, help="scenario and study seed")
    ap.add_argument("--grid", default="0.1:1.0:0.1", help="scales of every axis (start:stop:step)")
    ap.add_argument("--method", default="bootstrap")
    ap.add_argument("--n-bootstrap", type=int, default=100)
    ap.add_argument("--max-iter", type=int, default=50, help="ELS iteration limit")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--scheduler", default=None)
    ap.add_argument("--compare-max-iter", type=int, default=5, help="also time one model with this ELS limit")
    ap.add_argument("--no-grid", action="store_true", help="only profile one model")
    ap.add_argument("--json", default=None, help="write the figures here")
    args = ap.parse_args(argv)

    scenario = flight_test_scenario(seed=args.seed, n=args.n)
    report: dict[str, Any] = {"n": args.n, "method": args.method, "n_bootstrap": args.n_bootstrap,
                              "max_iter": args.max_iter, "cpu_count": os.cpu_count(),
                              "load_average_before": os.getloadavg()}
    prof = profile_one(scenario, args)
    report["profile_one_model"] = prof
    print(f"one model ({args.method}, scales {prof['scales']}): {prof['total_s']:.3f} s, {prof['n_terms']} terms, "
          f"{prof['els_iterations_total']} ELS iterations in total, final ELS converged: {prof['els_converged']}")
    for name, sec in prof["phases"].items():
        print(f"  {name:<26} {sec:7.3f} s  {100 * sec / prof['total_s']:5.1f} %")
    if args.compare_max_iter:
        eff = max_iter_effect(scenario, args, args.compare_max_iter)
        report["max_iter_effect"] = eff
        for k, v in eff.items():
            print(f"  ELS max_iter={k:>3}: {v['seconds']:.3f} s, {v['n_terms']} terms, "
                  f"validation free-run VAF {v['validation_free_run_vaf']:.2f} %")
    if not args.no_grid:
        g = grid_run(scenario, args)
        report["grid"] = g
        print(f"grid: {g['n_models']} models in {g['wall_s']:.1f} s with jobs={args.jobs} "
              f"(target {TARGET_S:.0f} s: {'met' if g['meets_target'] else 'NOT met'}); "
              f"per model mean {g['mean_model_s']:.3f} s, median {g['median_model_s']:.3f} s, "
              f"max {g['max_model_s']:.3f} s; utilisation {100 * g['worker_utilisation']:.0f} %")
        print(f"  CPU per model {g['mean_model_cpu_s']:.3f} s: on an idle machine about "
              f"{g['idle_machine_estimate_s']:.0f} s")
        print(f"  ELS iterations per model (mean) {g['els_iterations_total_mean']}, final ELS converged in "
              f"{100 * (g['final_els_converged_fraction'] or 0):.0f} % of the models; "
              f"median {g['n_terms_median']} terms")
        w = g["winner"]
        print(f"  winner {w['scales']}: {w['n_terms']} terms, validation VAF free-run "
              f"{w['validation_free_run_vaf']:.2f} %, one-step {w['validation_one_step_vaf']:.2f} %")
    report["load_average_after"] = os.getloadavg()
    if args.json:
        with open(args.json, "w", encoding="utf-8") as f:
            json.dump(report, f, indent=2, allow_nan=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

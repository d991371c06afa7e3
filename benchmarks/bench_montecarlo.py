"""Speed and memory of the Monte-Carlo study engine (issue 5), measured on the paper's protocol.

Speed
    Runs ``--runs R`` realizations of *every* cell of the full protocol (4 SNR x 8 N, all methods) with
    ``--jobs`` workers, i.e. ``32 R`` of the protocol's 3,200 realizations with exactly the protocol's mix of
    data lengths and SNRs (tasks are ordered run-major, so run r covers every cell).  The wall time of the full
    protocol is extrapolated linearly in the number of runs, ``T_full = T_subset * 100 / R`` (an upper bound:
    the one-off start-up of the worker pool is counted 100/R times).  Because the subset is a uniform sample of
    the task mix, no per-N model is needed; the per-N task times are printed too.

Memory
    The peak resident set size (``resource.getrusage(RUSAGE_SELF).ru_maxrss``) of a fresh worker process that
    imports narmax and runs one N = 80,000 realization with every method, reported beside the RSS of a process
    that only imported narmax.  The engine also records each worker's peak RSS in every realization's timing,
    and the subset run reports the maximum.

Baseline
    ``--baseline-ref REF`` first runs the same subset under the code of git revision ``REF``
    (``benchmarks/_baseline.py``: its ``src/`` exported to a temporary directory, this script re-run with it on
    ``PYTHONPATH``) and then prints the per-N task times and the extrapolations of both side by side, with the
    load average of each run — the baseline measured in the same session, on the same shared machine.  With
    ``--n`` / ``--snr-db`` the subset is limited to those cells (e.g. ``--n 80000`` for the per-realization
    time at the longest records).

Usage::

    .venv/bin/python benchmarks/bench_montecarlo.py --runs 1 --jobs 2 --json bench.json [--store /tmp/s.db]
    .venv/bin/python benchmarks/bench_montecarlo.py --runs 1 --jobs 1 --skip-memory --baseline-ref 026cebf

A ``--store`` can be the store of the real study (same seed and methods): the realizations computed here are
then reused by it (the number of runs is not part of a store's identity).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from typing import Any

_PROBE = r"""
import json, resource, sys, time
t0 = time.perf_counter()
import numpy as np
import narmax
from narmax.studies.montecarlo import MonteCarloConfig, realization_task
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
methods = sys.argv[1].split(",")
cfg = MonteCarloConfig(snr_db=[float(sys.argv[2])], n=[int(sys.argv[3])], runs=1, methods=methods)
(key, arg), = cfg.tasks()
t1 = time.perf_counter()
res = realization_task(arg)
print(json.dumps({
    "import_rss_mb": base,
    "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
    "task_s": time.perf_counter() - t1,
    "timing": res["timing"],
    "outcomes": {m: r["outcome"] for m, r in res["methods"].items()},
}))
"""


def memory_probe(methods: str, snr_db: float, n: int) -> dict[str, Any]:
    """Peak RSS of a fresh process running one realization (the worst case of a worker)."""
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1")
    out = subprocess.run(
        [sys.executable, "-c", _PROBE, methods, str(snr_db), str(n)],
        check=True,
        capture_output=True,
        text=True,
        env=env,
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    from narmax.studies.montecarlo import DEFAULT_METHODS, MonteCarloConfig, format_table, run_montecarlo

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--runs", type=int, default=1, help="Runs per cell in the measured subset.")
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--methods", default=",".join(DEFAULT_METHODS))
    ap.add_argument("--scheduler", default=None)
    ap.add_argument("--store", default=None, help="Result store (e.g. the real study's, to reuse the work).")
    ap.add_argument("--json", default=None, help="Write the measurements here.")
    ap.add_argument("--skip-memory", action="store_true")
    ap.add_argument("--n", default=None, help="Only these data lengths (comma list); default the protocol's.")
    ap.add_argument("--snr-db", default=None, help="Only these SNRs (comma list); default the protocol's.")
    ap.add_argument("--baseline-ref", default=None, help="git revision measured first, as the baseline.")
    args = ap.parse_args()
    methods = args.methods.split(",")
    baseline = None
    if args.baseline_ref:
        from _baseline import run_baseline, strip_option

        argv = strip_option(strip_option(strip_option(sys.argv[1:], "--baseline-ref"), "--json"), "--store")
        baseline = run_baseline(args.baseline_ref, __file__, argv)

    report: dict[str, Any] = {"machine": {"cpus": os.cpu_count(), "load_avg_start": os.getloadavg()}}
    if not args.skip_memory:
        probe = memory_probe(args.methods, 5.0, 80_000)
        report["memory_n80000"] = probe
        print(
            f"memory: one N=80,000 realization ({args.methods}) in a fresh process: peak RSS "
            f"{probe['peak_rss_mb']:.0f} MB (after imports {probe['import_rss_mb']:.0f} MB), "
            f"{probe['task_s']:.1f} s"
        )

    grid: dict[str, Any] = {}
    if args.n:
        grid["n"] = [int(v) for v in args.n.split(",")]
    if args.snr_db:
        grid["snr_db"] = [float(v) for v in args.snr_db.split(",")]
    full = MonteCarloConfig(methods=methods, **grid)
    subset = MonteCarloConfig(methods=methods, runs=args.runs, **grid)
    t0 = time.perf_counter()
    summary = run_montecarlo(subset, jobs=args.jobs, scheduler=args.scheduler, store_path=args.store, progress=True)
    wall = time.perf_counter() - t0
    timing = summary["timing"]
    ran = timing["tasks_run"]
    scale = full.n_tasks / subset.n_tasks
    report["subset"] = {
        "realizations": subset.n_tasks,
        "identifications": subset.n_tasks * len(methods),
        "computed_now": ran,
        "jobs": args.jobs,
        "scheduler": args.scheduler,
        "wall_s": wall,
        "compute_s": timing["compute_s"],
        "cpu_s": timing["cpu_s"],
        "max_worker_peak_rss_mb": timing["max_peak_rss_mb"],
        "per_n": timing["per_n"],
    }
    extrap = {
        "full_realizations": full.n_tasks,
        "full_identifications": full.n_tasks * len(methods),
        "scale": scale,
        "method": "T_full = T_subset * (3200 / realizations in subset); subset = R runs of every cell",
    }
    if ran == subset.n_tasks:
        extrap["wall_s"] = wall * scale
        extrap["ideal_s"] = timing["compute_s"] / max(1, args.jobs) * scale
        extrap["cpu_bound_s"] = timing["cpu_s"] / max(1, args.jobs) * scale
    report["extrapolation"] = extrap
    report["machine"]["load_avg_end"] = os.getloadavg()
    print(format_table(summary))
    print(f"subset: {subset.n_tasks} realizations x {len(methods)} methods on {args.jobs} worker(s): "
          f"{wall:.1f} s wall, {timing['compute_s']:.1f} s compute, "
          f"max worker peak RSS {timing['max_peak_rss_mb']:.0f} MB")
    for n, t in timing["per_n"].items():
        per_m = ", ".join(f"{m} {t[f'mean_{m}_s']:.2f} s" for m in methods)
        print(f"  N={n:>6}: mean task {t['mean_total_s']:.2f} s wall, {t['mean_cpu_s']:.2f} s CPU "
              f"({per_m}; simulate {t['mean_simulate_s']:.3f} s, "
              f"design {t['mean_design_s']:.3f} s), peak RSS {t['max_peak_rss_mb']:.0f} MB")
    if "wall_s" in extrap:
        print(f"extrapolated full protocol (3,200 realizations, {full.n_tasks * len(methods)} identifications): "
              f"{extrap['wall_s'] / 60:.1f} min wall as measured; {extrap['cpu_bound_s'] / 60:.1f} min if the "
              f"{args.jobs} workers had the cores to themselves (task CPU time / {args.jobs})")
    else:
        print(f"(only {ran} of {subset.n_tasks} realizations were computed now - the rest came from the store; "
              "no extrapolation)")
    protocol = MonteCarloConfig(methods=methods)
    per_cell = {int(n): t for n, t in timing["per_n"].items()}
    # the full protocol from the per-N task times: every N has len(SNR) x runs realizations
    if all(n in per_cell for n in protocol.n):
        count = len(protocol.snr_db) * protocol.runs
        cpu_total = sum(per_cell[n]["mean_cpu_s"] * count for n in protocol.n)
        report["protocol_from_per_n"] = {"cpu_s": cpu_total, "two_workers_min": cpu_total / 2 / 60}
        print(f"full protocol from the per-N mean task CPU times: {cpu_total:.0f} s CPU, "
              f"{cpu_total / 2 / 60:.1f} min on 2 workers with a core each")
    if baseline is not None:
        report["baseline_ref"] = args.baseline_ref
        report["baseline"] = baseline
        print(f"\nagainst the baseline {args.baseline_ref} measured just before "
              f"(load {baseline['machine']['load_avg_start']} -> {baseline['machine']['load_avg_end']}; "
              f"now {report['machine']['load_avg_start']} -> {report['machine']['load_avg_end']}):")
        print(f"{'N':>7s} {'CPU/task base':>14s} {'CPU/task now':>13s} {'speed-up':>9s}  "
              + "  ".join(f"{m} base/now" for m in methods))
        for n, t in timing["per_n"].items():
            b = baseline["subset"]["per_n"].get(str(n)) or baseline["subset"]["per_n"].get(n)
            if b is None:
                continue
            per_m = "  ".join(f"{b[f'mean_{m}_s']:.2f}/{t[f'mean_{m}_s']:.2f}" for m in methods)
            print(f"{int(n):7d} {b['mean_cpu_s']:14.2f} {t['mean_cpu_s']:13.2f} "
                  f"{b['mean_cpu_s'] / t['mean_cpu_s']:8.2f}x  {per_m}")
        bp = baseline.get("protocol_from_per_n")
        if bp and "protocol_from_per_n" in report:
            print(f"full protocol (2 workers, CPU-bound): {bp['two_workers_min']:.1f} min baseline, "
                  f"{report['protocol_from_per_n']['two_workers_min']:.1f} min now")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as f:
            json.dump(report, f, indent=2)


if __name__ == "__main__":
    main()

"""Where the time of one Monte-Carlo realization goes (issue 15): a cProfile of one N = 80,000 task.

Runs one realization of the paper protocol (aeroelastic preset, 27 candidates) once to compile the numba
kernels, then again under cProfile with one BLAS thread, and prints the wall time per method, the time per
stage (own time of the functions of each stage, summed) and the top functions by own time.  Stages are
assigned by function name, so the table shows which parts of the code the remaining distance is in.

The profiler's clock is the process CPU time (``time.process_time``, all threads), so the table does not
depend on what else runs on a shared machine; the CPU time of the worker threads (bootstrap products, row
blocks of the noise-column compressions) shows up in the "waiting on worker threads" row, the main thread
waiting for them.  ``--wall`` profiles with the wall clock instead.

Usage::

    .venv/bin/python benchmarks/profile_realization.py [--n 80000] [--snr-db 10] [--top 25]
"""

from __future__ import annotations

import argparse
import cProfile
import os
import pstats
import time

#: Stage of a function, by the (file suffix, function name) of its own time; the first match wins.
STAGES: list[tuple[str, tuple[str, ...], tuple[str, ...]]] = [
    ("simulation of the record", ("systems/aeroelastic/",), ()),
    ("prediction errors and free runs (recursions)", ("recursion.py",), ()),
    ("prediction errors and free runs (recursions)", ("estimation/pem.py",), ("__call__", "_process_part")),
    ("regressor matrix Ψ and noise columns", ("regressors.py", "candidates.py", "terms.py"), ()),
    ("prediction-error gradient: filter passes", ("estimation/pem.py", "estimation/error_filter.py"),
     ("ar_filter", "filtered", "filter_coefficients", "lag_coefficients", "prediction_errors",
      "_gradient_matrix", "_fill_noise_columns", "_regressor_buffer", "_filtered_columns", "constant_filter",
      "_apply_transform", "filter_columns", "_transformed", "columns")),
    ("prediction-error gradient: filter passes", ("estimation/error_filter.py",), ("__call__",)),  # FilteredColumns
    ("Gram products and factorisations", (), ("_gram", "cholesky", "solve_triangular", "cho_solve", "qr", "safecall",
                                              "lstsq", "eigh", "_scaled_cholesky", "_solve", "inv", "pinv")),
    ("bootstrap products", ("bootstrap_kernel.py",), ()),
    ("score and F tests", (), ("partial_f", "score", "_sf", "_ppf")),
    ("waiting on worker threads", (), ("acquire",)),
]


def stage_of(filename: str, func: str) -> str:
    """The stage a function's own time is counted in (``"other"`` if none matches)."""
    for name, files, funcs in STAGES:
        if files and any(f in filename for f in files) and (not funcs or func in funcs):
            return name
        if not files and any(func == f or func.endswith(f) or f"'{f}'" in func for f in funcs):
            return name
    return "other"


def floors(n: int, k: int = 27, b: int = 100) -> None:
    """The floor of each kind of stage on this machine: one pass over N × k doubles, one QR, one k × N × B product."""
    import numpy as np

    rng = np.random.default_rng(0)
    x = rng.standard_normal((n, k))
    e = rng.standard_normal((n, b))

    def best(f, repeat: int = 5) -> float:
        out = []
        for _ in range(repeat):
            t = time.process_time()
            f()
            out.append(time.process_time() - t)
        return min(out)

    print(f"\nfloors (N = {n}, k = {k}, B = {b}, one thread, CPU time): one pass over N × k doubles "
          f"{1e3 * best(lambda: x.sum(axis=0)):.1f} ms; one QR {1e3 * best(lambda: np.linalg.qr(x)):.1f} ms; "
          f"one Gram XᵀX {1e3 * best(lambda: x.T @ x):.1f} ms; one k × N × B product "
          f"{1e3 * best(lambda: x.T @ e):.1f} ms")


def main() -> None:
    from threadpoolctl import threadpool_limits

    from narmax.studies.montecarlo import MonteCarloConfig, realization_task

    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=80000)
    ap.add_argument("--snr-db", type=float, default=10.0)
    ap.add_argument("--top", type=int, default=25)
    ap.add_argument("--wall", action="store_true", help="profile with the wall clock (default: CPU time)")
    args = ap.parse_args()
    cfg = MonteCarloConfig(snr_db=[args.snr_db], n=[args.n], runs=1)
    ((_, task),) = cfg.tasks()
    with threadpool_limits(1):
        t0 = time.perf_counter()
        realization_task(task)  # compiles the numba kernels and warms the caches of the process
        warm = time.perf_counter() - t0
        prof = cProfile.Profile() if args.wall else cProfile.Profile(timer=time.process_time)
        t0, c0 = time.perf_counter(), time.process_time()
        prof.enable()
        res = realization_task(task)
        prof.disable()
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    print(f"one realization, N = {args.n}, {args.snr_db:g} dB: {wall:.2f} s wall, {cpu:.2f} s CPU profiled "
          f"({warm:.2f} s first run); load average {os.getloadavg()}; profiler clock: "
          f"{'wall' if args.wall else 'CPU'}")
    print("timing recorded by the task:", {k: round(v, 3) if isinstance(v, float) else v
                                           for k, v in res["timing"].items()})
    stats = pstats.Stats(prof)
    per_stage: dict[str, float] = {}
    rows = []
    for (filename, _line, func), (_cc, ncalls, tottime, _ct, _callers) in stats.stats.items():
        stage = stage_of(filename.replace("\\", "/"), func)
        per_stage[stage] = per_stage.get(stage, 0.0) + tottime
        rows.append((tottime, ncalls, stage, f"{'/'.join(filename.rsplit('/', 2)[-2:])}:{func}"))
    total = sum(per_stage.values())
    print("\n| stage | own time s | share |\n|---|---:|---:|")
    for stage, t in sorted(per_stage.items(), key=lambda kv: -kv[1]):
        print(f"| {stage} | {t:.2f} | {100 * t / total:.0f} % |")
    floors(args.n)
    print(f"\ntop {args.top} functions by own time:")
    for tottime, ncalls, stage, name in sorted(rows, reverse=True)[: args.top]:
        print(f"  {tottime:7.3f} s {ncalls:7d} calls  {stage:46s} {name}")


if __name__ == "__main__":
    main()

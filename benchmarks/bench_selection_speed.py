"""Structure-detection speed: bootstrap (B = 100), t test and stepwise on N = 80,000 samples.

Data: ``additive-tanh`` of ``narmax.systems.benchmarks`` (a 4th-order linear system driven
through u and tanh u, coloured noise C(q)e), candidates ``additive:nu=4,nz=4,ne=4,basis=tanh``
(the paper's 27-term set).  Goals (issue 3): bootstrap detection ≤ 1 s, t test and stepwise
≤ 0.3 s on this 2-core machine.

The bootstrap is timed side by side with a *straightforward* implementation of the same
algorithm (same decisions, same resampling indices): every elimination step re-runs the core
``extended_least_squares`` (which rebuilds Ψ and refactorises it at every iteration) to full
tolerance, and the B replicates are B separate ``numpy.linalg.lstsq`` solves.

``--system aeroelastic --snr-db 10`` times the paper's system instead (prediction-error estimation; issue 15:
bootstrap detection ≤ 0.5 s).  ``--baseline-ref REF`` first runs the same measurement under the code of git
revision ``REF`` (``benchmarks/_baseline.py``) and prints both side by side — wall and CPU time
(``time.process_time``) of every method and the load average — so a speed-up is always measured against its
baseline in the same run, on the same (shared) machine.

Usage::

    .venv/bin/python benchmarks/bench_selection_speed.py             # + straightforward bootstrap
    .venv/bin/python benchmarks/bench_selection_speed.py --no-naive  # skip the (slow) straightforward run
    .venv/bin/python benchmarks/bench_selection_speed.py --repeat 5 --json speed.json
    .venv/bin/python benchmarks/bench_selection_speed.py --system aeroelastic --snr-db 10 --no-naive \
        --baseline-ref 026cebf
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time
import warnings

import numpy as np
from scipy import stats

from narmax import Design, parse_spec
from narmax.estimation import extended_least_squares
from narmax.selection import select_structure
from narmax.systems.benchmarks import get_system

GOALS = {"bootstrap": 1.0, "ttest": 0.3, "stepwise": 0.3}


def naive_bootstrap(
    design: Design,
    *,
    alpha: float = 0.05,
    n_bootstrap: int = 100,
    seed: int = 0,
    tol: float = 1e-6,
    max_iter: int = 50,
) -> tuple[list[int], int]:
    """The bootstrap detection of ``narmax`` written the straightforward way.

    Same decisions as ``select_structure(design, "bootstrap")`` with its defaults (Bonferroni
    level, ``normal`` decision with the Student-t critical value, least-significant removal,
    re-entry after every step, centred and rescaled residuals, the same resampling indices), but
    every ELS runs to full tolerance through the core :func:`extended_least_squares` (Ψ rebuilt
    and refactorised at every iteration) and every replicate is its own ``numpy.linalg.lstsq``.

    Returns
    -------
    selected : list of int
    lstsq_calls : int
        Number of least-squares solves.
    """
    n_rows = design.n_rows
    level = alpha / design.p
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    idx = rng.integers(0, n_rows, size=(n_rows, n_bootstrap), dtype=np.int32)
    nu_b = max(n_bootstrap - 1, 1)
    calls = 0

    def bootstrap_z(cols, eps):
        nonlocal calls
        els = extended_least_squares(design, cols, tol=tol, max_iter=max_iter, initial_errors=eps, warn=False)
        calls += els.iterations + 1
        psi, theta = els.psi, els.theta
        res = els.fit.residuals
        k = len(cols)
        e = (res - res.mean()) * np.sqrt(n_rows / (n_rows - k))
        fitted = psi @ theta
        reps = np.empty((k, n_bootstrap))
        for b in range(n_bootstrap):
            reps[:, b] = np.linalg.lstsq(psi, fitted + e[idx[:, b]], rcond=None)[0]
            calls += 1
        z = np.abs(theta) / reps.std(axis=1, ddof=1)
        nu = 1.0 / (1.0 / nu_b + 1.0 / (n_rows - k))
        return els, z, z > stats.t.isf(level / 2.0, nu)

    def partial_p(cols, j, eps):
        nonlocal calls
        trial = sorted([*cols, j])
        psi = design.matrix(eps, trial)
        coef, res, *_ = np.linalg.lstsq(psi, design.target, rcond=None)
        calls += 1
        r = design.target - psi @ coef
        s2 = r @ r / (n_rows - len(trial))
        cov = np.linalg.inv(psi.T @ psi) * s2
        i = trial.index(j)
        t = coef[i] / np.sqrt(cov[i, i])
        return 2 * stats.t.sf(abs(t), n_rows - len(trial))

    active = list(range(design.p))
    eps = None
    visited = set()
    removed_any = False
    while True:
        els, z, sig = bootstrap_z(active, eps)
        eps = els.residuals
        visited.add(frozenset(active))
        if removed_any:
            outside = [c for c in range(design.p) if c not in active]
            pvals = [partial_p(active, j, eps) for j in outside]
            best = int(np.argmin(pvals)) if pvals else -1
            if best >= 0 and pvals[best] < level and frozenset([*active, outside[best]]) not in visited:
                trial = sorted([*active, outside[best]])
                els_t, z_t, sig_t = bootstrap_z(trial, eps)
                if sig_t[trial.index(outside[best])]:
                    active, eps = trial, els_t.residuals
                    continue
        cand = [i for i in range(len(active)) if not sig[i]]
        if not cand:
            return active, calls
        drop = min(cand, key=lambda i: z[i])
        active = [c for i, c in enumerate(active) if i != drop]
        removed_any = True


def time_method(design: Design, method: str, repeat: int) -> tuple[float, list[float], object, list[float]]:
    """Best-of-``repeat`` wall time of ``select_structure`` (seconds), the wall and CPU times of every run."""
    times, cpu = [], []
    res = None
    for _ in range(repeat):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            t0, c0 = time.perf_counter(), time.process_time()
            res = select_structure(design, method, n_bootstrap=100, seed=0)
            times.append(time.perf_counter() - t0)
            cpu.append(time.process_time() - c0)
    return min(times), times, res, cpu


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=80_000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--no-naive", action="store_true", help="skip the straightforward implementation")
    ap.add_argument("--json", default=None)
    ap.add_argument("--system", default="additive-tanh", help="known system (e.g. aeroelastic)")
    ap.add_argument("--snr-db", type=float, default=None, help="SNR (default: the system's stated noise)")
    ap.add_argument("--baseline-ref", default=None, help="git revision to measure first, as the baseline")
    args = ap.parse_args(argv)
    baseline = None
    if args.baseline_ref:
        from _baseline import run_baseline, strip_option

        raw = list(sys.argv[1:] if argv is None else argv)
        raw = strip_option(strip_option(raw, "--baseline-ref"), "--json")
        baseline = run_baseline(args.baseline_ref, __file__, raw)
    load_start = os.getloadavg()

    system = get_system(args.system).simulate(args.n, args.snr_db, args.seed)
    cands = parse_spec(system.candidates)
    t0 = time.perf_counter()
    design = Design(cands.terms, system.record)
    t_design = time.perf_counter() - t0
    truth = set(system.terms)
    # warm-up: numba kernels and caches load once per process
    small = Design(cands.terms, system.record.slice(0, 2000))
    for m in ("bootstrap", "ttest", "stepwise"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            select_structure(small, m)
    print(
        f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
        f"OPENBLAS_NUM_THREADS={os.environ.get('OPENBLAS_NUM_THREADS', 'default')}"
    )
    print(
        f"data: {args.system} (SNR {args.snr_db}), N = {args.n}, {design.p} candidates ({system.candidates}), "
        f"{design.n_rows} rows; "
        f"building the design: {t_design:.3f} s (not included below)"
    )
    rows = {}
    for method in ("bootstrap", "ttest", "stepwise", "frols"):
        best, times, res, cpu = time_method(design, method, args.repeat)
        sel = {design.term_names[i] for i in res.selected}
        rows[method] = {
            "best_s": best,
            "times_s": times,
            "cpu_s": cpu,
            "best_cpu_s": min(cpu),
            "terms": sorted(sel),
            "exact": sel == truth,
            "n_terms": len(sel),
            "steps": len(res.history),
            "els_iterations_total": res.info.get("els_iterations_total"),
        }
        goal = GOALS.get(method)
        ok = "" if goal is None else f"  goal <= {goal:.1f} s: {'met' if best <= goal else 'MISSED'}"
        print(
            f"{method:10s} {best:7.3f} s  (runs {', '.join(f'{t:.3f}' for t in times)}; CPU best {min(cpu):.3f} s)  "
            f"exact={sel == truth} terms={len(sel)} steps={len(res.history)}{ok}"
        )
    if not args.no_naive:
        t0 = time.perf_counter()
        sel_naive, calls = naive_bootstrap(design, seed=0)
        t_naive = time.perf_counter() - t0
        same = sorted(sel_naive) == sorted(int(c) for c in rows_selected(design, "bootstrap"))
        ratio = t_naive / rows["bootstrap"]["best_s"]
        rows["bootstrap_naive"] = {"s": t_naive, "lstsq_calls": calls, "same_terms": same, "ratio": ratio}
        print(
            f"straightforward bootstrap: {t_naive:.1f} s ({calls} least-squares solves), same terms: {same}; "
            f"speed-up {ratio:.0f}x"
        )
    load = {"start": load_start, "end": os.getloadavg()}
    print(f"load average (1, 5, 15 min): {load['start']} at the start, {load['end']} at the end")
    if baseline is not None:
        print(f"\nagainst the baseline {args.baseline_ref} measured just before (best of {args.repeat}; "
              f"baseline load {baseline.get('load', {}).get('start')}):")
        print(f"{'method':10s} {'wall base':>10s} {'wall now':>9s} {'CPU base':>9s} {'CPU now':>8s} "
              f"{'speed-up CPU':>13s}  same terms")
        for method, now in rows.items():
            base = baseline["methods"].get(method)
            if base is None or "best_s" not in now:
                continue
            bc = base.get("best_cpu_s", float("nan"))
            print(f"{method:10s} {base['best_s']:10.3f} {now['best_s']:9.3f} {bc:9.3f} {now['best_cpu_s']:8.3f} "
                  f"{bc / now['best_cpu_s']:12.2f}x  {base.get('terms') == now['terms'] if 'terms' in base else '?'}")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"n": args.n, "system": args.system, "snr_db": args.snr_db, "design_s": t_design,
                       "methods": rows, "load": load, "baseline_ref": args.baseline_ref, "baseline": baseline},
                      fh, indent=1)
    return 0


def rows_selected(design: Design, method: str) -> list[int]:
    """Selected columns of one (untimed) run."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return [int(c) for c in select_structure(design, method, n_bootstrap=100, seed=0).selected]


if __name__ == "__main__":
    raise SystemExit(main())

"""Structure-detection accuracy: exact / over / under rates per method on systems of known structure.

Systems (``narmax.systems.benchmarks``; S1–S4 are their labels in docs/selection.md):

poly-a (S1)  z(n) = 0.2z(n−1) + 0.1z(n−1)u(n−1) + 0.9u(n−2) + e(n), u ~ U(−1,1), e ~ N(0, 0.05²),
             N = 1000, candidates ``poly:nu=2,nz=2,ne=0,degree=2,umin=1`` (15 terms)
poly-b (S2)  z(n) = −0.605z(n−1) − 0.163z(n−2)² + 0.588u(n−1) − 0.24u(n−2) + e(n), u ~ U(−1,1),
             e ~ N(0, 0.1²), N = 500, candidates ``poly:nu=2,nz=2,ne=0,degree=3,umin=1`` (35 terms)
billings (S3) Billings' NARMAX example (noise terms), N = 2000, ``poly:nu=2,nz=2,ne=2,degree=2,umin=1`` (28)
poly-d (S4)  z(n) = 0.5z(n−1) − 0.3z(n−3) + 0.6u(n−1) + 0.4u(n−2)z(n−2) − 0.35u(n−4)³ + e(n),
             u ~ U(−1,1), e ~ N(0, 0.1²), N = 500, ``poly:nu=4,nz=4,ne=0,degree=3,umin=1`` (165 terms,
             331 residual dof)
additive-tanh (S5, not in the default list) the selection speed system at N = 20,000, 27 candidates

Each system is simulated at its default N and stated noise level (``simulate(default_n[0], None, seed)``).
Every realization draws from its own ``SeedSequence(seed).spawn`` stream, so the table does not
depend on the number of workers.  Exact = exactly the true terms; over = all true terms plus
spurious ones; under = at least one true term missing (paper Sec. VI).

Usage::

    .venv/bin/python benchmarks/bench_selection_accuracy.py   # 100 realizations, default methods
    .venv/bin/python benchmarks/bench_selection_accuracy.py --n 200 --jobs 2
    .venv/bin/python benchmarks/bench_selection_accuracy.py --variants      # the decision measurements
    .venv/bin/python benchmarks/bench_selection_accuracy.py --ceiling 200   # billings: best possible threshold
    .venv/bin/python benchmarks/bench_selection_accuracy.py --systems billings --json out.json
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import warnings

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # one BLAS thread per worker: 2 workers on 2 cores

import numpy as np  # noqa: E402
from joblib import Parallel, delayed  # noqa: E402

from narmax import Design, parse_spec  # noqa: E402
from narmax.selection import select_structure  # noqa: E402
from narmax.studies.classify import classify_structure  # noqa: E402
from narmax.systems.benchmarks import Realization, get_system  # noqa: E402

# (label, method, options) — the default configuration of every method
METHODS: list[tuple[str, str, dict]] = [
    ("bootstrap", "bootstrap", {}),
    ("ttest", "ttest", {}),
    ("stepwise", "stepwise", {}),
    ("frols", "frols", {}),
    ("frols+bootstrap", "frols+bootstrap", {}),
]

# the measurements behind the defaults (docs/selection.md, "Decisions")
VARIANTS: list[tuple[str, str, dict]] = [
    ("bootstrap", "bootstrap", {}),
    ("boot removal=least", "bootstrap", {"removal": "least"}),
    ("boot removal=all reentry=never", "bootstrap", {"reentry": "never"}),
    ("boot removal=least reentry=never", "bootstrap", {"removal": "least", "reentry": "never"}),
    ("boot reentry=step", "bootstrap", {"reentry": "step"}),
    (
        "boot correction=none (paper)",
        "bootstrap",
        {"correction": "none", "interval": "percentile", "quantile_method": "linear"},
    ),
    ("boot corr=none normal", "bootstrap", {"correction": "none"}),
    ("boot corr=none pct weibull", "bootstrap", {"correction": "none", "interval": "percentile"}),
    ("boot residual_scale=raw", "bootstrap", {"residual_scale": "raw"}),
    ("boot noise_regressors=fixed", "bootstrap", {"noise_regressors": "fixed"}),
    ("boot preselect=never", "bootstrap", {"preselect": "never"}),
    ("ttest", "ttest", {}),
    ("ttest removal=least", "ttest", {"removal": "least"}),
    ("ttest reentry=never", "ttest", {"reentry": "never"}),
    ("ttest correction=none", "ttest", {"correction": "none"}),
    ("ttest covariance=ls", "ttest", {"covariance": "ls"}),
    ("ttest preselect=never", "ttest", {"preselect": "never"}),
    ("stepwise", "stepwise", {}),
    ("stepwise correction=none", "stepwise", {"correction": "none"}),
    ("frols", "frols", {}),
    ("frols bic", "frols", {"criterion": "bic"}),
    ("frols aic", "frols", {"criterion": "aic"}),
    ("frols err=1e-3", "frols", {"criterion": "err", "err_tol": 1e-3}),
    ("frols+bootstrap", "frols+bootstrap", {}),
    ("frols+bootstrap aic", "frols+bootstrap", {"preselect_criterion": "aic"}),
    ("frols+ttest", "frols+ttest", {}),
]

MASTER_SEED = 20_240_613
# benchmarks.py names; a system's position in this tuple is part of its realizations' seeds
SYSTEMS: tuple[str, ...] = ("poly-a", "poly-b", "billings", "poly-d", "additive-tanh")
DEFAULT_SYSTEMS = "poly-a,poly-b,billings,poly-d"


def realization(system: str, seed: np.random.SeedSequence | int) -> Realization:
    """One realization of ``system`` at its default length and stated noise level."""
    known = get_system(system)
    return known.simulate(known.default_n[0], None, seed)


def design_of(real: Realization) -> Design:
    """The system's candidate set on one realization."""
    return Design(parse_spec(real.candidates).terms, real.record)


def run_realization(system: str, seed: np.random.SeedSequence, methods) -> dict:
    """All methods on one realization of one system."""
    real = realization(system, seed)
    design = design_of(real)
    truth = set(real.terms)
    out = {}
    for label, method, options in methods:
        t0 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                res = select_structure(design, method, seed=seed.generate_state(1)[0].item(), **options)
                sel = {design.term_names[i] for i in res.selected}
                verdict = classify_structure(sel, truth)
                cls, extra, missing = verdict.verdict, list(verdict.spurious), list(verdict.missing)
            except Exception as exc:  # noqa: BLE001 - a failed detection counts as a failure
                cls, extra, missing = "error", [repr(exc)], []
        out[label] = {"class": cls, "extra": extra, "missing": missing, "time": time.perf_counter() - t0}
    return out


def run(systems: list[str], n: int, methods, jobs: int) -> dict:
    """Rates per system and method."""
    results: dict = {}
    for system in systems:
        seeds = np.random.SeedSequence([MASTER_SEED, SYSTEMS.index(system)]).spawn(n)
        t0 = time.perf_counter()
        rows = Parallel(n_jobs=jobs)(delayed(run_realization)(system, s, methods) for s in seeds)
        wall = time.perf_counter() - t0
        per = {}
        for label, _, _ in methods:
            classes = [r[label]["class"] for r in rows]
            spurious: dict[str, int] = {}
            missing: dict[str, int] = {}
            for r in rows:
                for t in r[label]["extra"]:
                    spurious[t] = spurious.get(t, 0) + 1
                for t in r[label]["missing"]:
                    missing[t] = missing.get(t, 0) + 1
            per[label] = {
                "exact": 100.0 * classes.count("exact") / n,
                "over": 100.0 * classes.count("over") / n,
                "under": 100.0 * classes.count("under") / n,
                "error": 100.0 * classes.count("error") / n,
                "mean_time_s": float(np.mean([r[label]["time"] for r in rows])),
                "top_spurious": sorted(spurious.items(), key=lambda kv: -kv[1])[:3],
                "top_missing": sorted(missing.items(), key=lambda kv: -kv[1])[:3],
            }
        results[system] = {"n": n, "wall_s": wall, "methods": per}
        print_table(system, per, n, wall)
    return results


def print_table(system: str, per: dict, n: int, wall: float) -> None:
    """One table per system."""
    known = get_system(system)
    print(
        f"\n{system}: {n} realizations, N = {known.default_n[0]}, "
        f"{len(parse_spec(known.default_candidates))} candidates ({wall:.0f} s wall)"
    )
    print(f"{'method':32s} {'exact':>6s} {'over':>6s} {'under':>6s} {'time/s':>7s}  most frequent errors")
    for label, r in per.items():
        err = r["top_missing"][:2] + r["top_spurious"][:2]
        note = ", ".join(f"{'-' if (t, c) in r['top_missing'] else '+'}{t} {c}" for t, c in err)
        if r["error"]:
            note = f"ERRORS {r['error']:.0f}% " + note
        print(
            f"{label:32s} {r['exact']:6.1f} {r['over']:6.1f} {r['under']:6.1f} "
            f"{r['mean_time_s']:7.3f}  {note}"
        )
    sys.stdout.flush()


# ----------------------------------------------------------------------------- NARMAX side-by-side (issue 12)

NARMAX_SYSTEMS: tuple[str, ...] = ("narmax-a", "narmax-b", "narmax-c", "narmax-d", "billings")
NARMAX_METHODS: list[tuple[str, str, dict]] = [
    *METHODS,
    ("frols+ttest", "frols+ttest", {}),
    ("bootstrap holm", "bootstrap", {"correction": "holm"}),
    ("ttest holm", "ttest", {"correction": "holm"}),
    ("frols holm", "frols", {"correction": "holm"}),
    ("bootstrap pem", "bootstrap", {"estimator": "pem"}),
    ("ttest pem", "ttest", {"estimator": "pem"}),
    ("frols+ttest pem", "frols+ttest", {"estimator": "pem"}),
    # the defaults before issue 12's second round (ELS decisions throughout, no exchange step)
    ("bootstrap before", "bootstrap", {"pem_margin": 0.0, "exchange": "never"}),
    ("ttest before", "ttest", {"pem_margin": 0.0, "exchange": "never"}),
    ("bootstrap no-exchange", "bootstrap", {"exchange": "never"}),
]
SYSIDENTPY_METHODS = ("sysidentpy-frols-bic", "sysidentpy-metamss")


def _sysidentpy_terms(codes: np.ndarray) -> set[str]:
    """SysIdentPy regressor codes (1000 + lag: y, 2000 + lag: x1) as canonical narmax terms."""
    from narmax.terms import Term

    out = set()
    for row in np.atleast_2d(codes):
        factors = []
        for c in (int(c) for c in row):
            if c == 0:
                continue
            if c // 1000 not in (1, 2):
                raise ValueError(f"unexpected SysIdentPy regressor code {c} (only y and x1 lags are candidates)")
            factors.append(f"{'z' if c // 1000 == 1 else 'u'}(n-{c % 1000})")
        out.add(str(Term.parse("*".join(factors))) if factors else "1")
    return out


def _run_sysidentpy(label: str, real: Realization, seed: int) -> set[str]:
    """SysIdentPy 0.9 FROLS (BIC) or MetaMSS on the NARX part of the candidate set (ylag = xlag = 4, cubic)."""
    from sysidentpy.basis_function import Polynomial
    from sysidentpy.model_structure_selection import FROLS, MetaMSS
    from sysidentpy.parameter_estimation import LeastSquares

    opts = dict(_candidate_lags(real.candidates))
    basis = Polynomial(degree=opts["degree"])
    if label == "sysidentpy-frols-bic":
        model = FROLS(
            ylag=opts["nz"], xlag=opts["nu"], order_selection=True, info_criteria="bic", n_info_values=30,
            estimator=LeastSquares(), basis_function=basis, model_type="NARMAX",
        )
    else:
        model = MetaMSS(
            ylag=opts["nz"], xlag=opts["nu"], estimator=LeastSquares(), basis_function=basis,
            random_state=int(seed % (2**31)),
        )
    model.fit(X=real.u[:, None], y=real.z[:, None])
    return _sysidentpy_terms(model.final_model)


def _candidate_lags(spec: str) -> dict[str, int]:
    body = spec.split(":", 1)[1]
    return {k: int(v) for k, v in (kv.split("=") for kv in body.split(","))}


def run_narmax_realization(system: str, n_samples: int, seed: np.random.SeedSequence, methods, sid) -> dict:
    """Every narmax method and the SysIdentPy methods on one realization; exact on all and on the process terms."""
    known = get_system(system)
    real = known.simulate(n_samples, None, seed)
    design = design_of(real)
    truth = set(real.terms)
    noise_free = {t for t in truth if "e(" not in t}
    out = {}
    int_seed = seed.generate_state(1)[0].item()
    jobs = [(label, method, options) for label, method, options in methods] + [(label, None, None) for label in sid]
    for label, method, options in jobs:
        t0 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            try:
                if method is None:
                    sel = _run_sysidentpy(label, real, int_seed)
                else:
                    res = select_structure(design, method, seed=int_seed, **options)
                    sel = {design.term_names[i] for i in res.selected}
                verdict = classify_structure(sel, truth)
                cls, extra, missing = verdict.verdict, list(verdict.spurious), list(verdict.missing)
                proc = {t for t in sel if "e(" not in t}
                proc_cls = classify_structure(proc, noise_free).verdict
            except Exception as exc:  # noqa: BLE001 - a failed detection counts as a failure
                cls, extra, missing, proc_cls = "error", [repr(exc)], [], "error"
        out[label] = {
            "class": cls, "process_class": proc_cls, "extra": extra, "missing": missing,
            "time": time.perf_counter() - t0,
        }
    return out


def run_narmax(systems: list[str], sizes: list[int], n: int, methods, sid, jobs: int) -> dict:
    """The side-by-side NARMAX table: rates per system, record length and method, with MC standard errors."""
    results: dict = {}
    for system in systems:
        lengths = get_system(system).default_n[:1] if system == "billings" else sizes
        for n_samples in lengths:
            seeds = np.random.SeedSequence([MASTER_SEED, 100 + NARMAX_SYSTEMS.index(system), n_samples]).spawn(n)
            t0 = time.perf_counter()
            rows = Parallel(n_jobs=jobs)(
                delayed(run_narmax_realization)(system, n_samples, s, methods, sid) for s in seeds
            )
            wall = time.perf_counter() - t0
            per = {}
            for label in [m[0] for m in methods] + list(sid):
                classes = [r[label]["class"] for r in rows]
                pclasses = [r[label]["process_class"] for r in rows]
                missing: dict[str, int] = {}
                spurious: dict[str, int] = {}
                for r in rows:
                    for t in r[label]["missing"]:
                        missing[t] = missing.get(t, 0) + 1
                    for t in r[label]["extra"]:
                        spurious[t] = spurious.get(t, 0) + 1
                p = classes.count("exact") / n
                per[label] = {
                    "exact": 100.0 * p,
                    "exact_se": 100.0 * float(np.sqrt(p * (1 - p) / n)),
                    "over": 100.0 * classes.count("over") / n,
                    "under": 100.0 * classes.count("under") / n,
                    "error": 100.0 * classes.count("error") / n,
                    "process_exact": 100.0 * pclasses.count("exact") / n,
                    "mean_time_s": float(np.mean([r[label]["time"] for r in rows])),
                    "top_spurious": sorted(spurious.items(), key=lambda kv: -kv[1])[:3],
                    "top_missing": sorted(missing.items(), key=lambda kv: -kv[1])[:3],
                    "classes": classes,  # per realization, for paired comparisons of methods
                }
            key = f"{system}@{n_samples}"
            results[key] = {"n": n, "N": n_samples, "wall_s": wall, "methods": per}
            print(f"\n{key}: {n} realizations, {len(parse_spec(get_system(system).default_candidates))} candidates, "
                  f"{wall:.0f} s wall")
            head = ("method", "exact", "+-se", "over", "under", "proc", "time/s")
            print(f"{head[0]:24s} " + " ".join(f"{h:>6s}" for h in head[1:]) + "  errors")
            for label, r in per.items():
                err = r["top_missing"][:2] + r["top_spurious"][:2]
                note = ", ".join(f"{'-' if (t, c) in r['top_missing'] else '+'}{t} {c}" for t, c in err)
                if r["error"]:
                    note = f"ERRORS {r['error']:.0f}% " + note
                print(f"{label:24s} {r['exact']:6.1f} {r['exact_se']:5.1f} {r['over']:6.1f} {r['under']:6.1f} "
                      f"{r['process_exact']:6.1f} {r['mean_time_s']:7.3f}  {note}")
            sys.stdout.flush()
    return results


def _calibration_one(i: int, with_refit: bool) -> dict:
    from narmax.selection import SubsetFitter
    from narmax.selection.bootstrap import BootstrapTester
    from narmax.selection.ttest import t_test_significance

    design = design_of(realization("billings", np.random.SeedSequence([MASTER_SEED, 99, i])))
    fitter = SubsetFitter(design)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fit = fitter.els(np.arange(design.p), tol=1e-6)
    out = {
        "t (LS covariance, Eq. 10)": t_test_significance(fit, 0.05, 0.05).extra["t"],
        "t (ELS covariance)": t_test_significance(fit, 0.05, 0.05, fitter, "els").extra["t"],
    }
    kinds = ["fixed", "linearized"] + (["refit"] if with_refit else [])
    for kind in kinds:
        tester = BootstrapTester(fitter, 100, i, 0.05 / design.p, 0.05, noise_regressors=kind)
        out[f"bootstrap z ({kind})"] = np.sign(fit.theta) * tester(fit).extra["boot_z"]
    return out


def calibration(n: int, jobs: int, with_refit: bool) -> dict:
    """Null-term statistics of the full billings (S3) model: their spread should be N(0, 1)."""
    rows = Parallel(n_jobs=jobs)(delayed(_calibration_one)(i, with_refit) for i in range(n))
    real = realization("billings", 0)
    design = design_of(real)
    null = [j for j, t in enumerate(design.term_names) if t not in real.terms]
    print(f"\nCalibration on billings (S3; full 28-term model, {n} realizations, {len(null)} null terms):")
    print(f"{'statistic':32s} {'mean sd':>8s} {'max sd':>7s} {'P(|.|>1.96)':>12s} {'P(|.|>2.58)':>12s}")
    result = {}
    for key in rows[0]:
        a = np.array([r[key] for r in rows])[:, null]
        sd = a.std(axis=0)
        r = {
            "mean_sd": float(sd.mean()),
            "max_sd": float(sd.max()),
            "p196": float(np.mean(np.abs(a) > 1.96)),
            "p258": float(np.mean(np.abs(a) > 2.58)),
        }
        result[key] = r
        print(f"{key:32s} {r['mean_sd']:8.3f} {r['max_sd']:7.2f} {r['p196']:12.3f} {r['p258']:12.4f}")
    print("(nominal: sd 1, 0.050, 0.0100)")
    return result


def _ceiling_one(seed: np.random.SeedSequence) -> tuple[np.ndarray, np.ndarray, list[str]]:
    from narmax.estimation import SubsetFitter
    from narmax.selection.ttest import t_test_significance

    real = realization("billings", seed)
    design = design_of(real)
    fitter = SubsetFitter(design)
    true_cols = sorted(design.term_names.index(t) for t in real.terms)

    def abs_t(cols: list[int]) -> np.ndarray:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            fit = fitter.els(np.array(cols), tol=1e-9, max_iter=200)
        return np.abs(t_test_significance(fit, 0.05, 0.05, fitter, "els").extra["t"])

    t_true = abs_t(true_cols)
    t_null = []
    for j in (j for j in range(design.p) if j not in true_cols):
        cols = sorted([*true_cols, j])
        t_null.append(abs_t(cols)[cols.index(j)])
    return t_true, np.array(t_null), [design.term_names[c] for c in true_cols]


def ceiling(n: int, jobs: int) -> dict:
    """Best exact rate any single |t| threshold could reach on billings (S3), on the table's realizations.

    A threshold c gives the exact structure on a realization when every true term's |t| in the true
    model exceeds c and every null term, added alone to the true model, has |t| below c (ELS fits, ELS
    covariance).  The best c over the realizations bounds what a t-threshold elimination can reach.
    """
    seeds = np.random.SeedSequence([MASTER_SEED, SYSTEMS.index("billings")]).spawn(n)
    rows = Parallel(n_jobs=jobs)(delayed(_ceiling_one)(s) for s in seeds)
    names = rows[0][2]
    lo = np.array([r[1].max() for r in rows])  # largest null |t|
    hi = np.array([r[0].min() for r in rows])  # smallest true |t|
    grid = np.unique(np.concatenate([lo, hi]))
    mids = (grid[:-1] + grid[1:]) / 2 if grid.size > 1 else grid
    rates = np.array([np.mean((lo < c) & (c < hi)) for c in mids])
    best = int(np.argmax(rates))
    t_true = np.array([r[0] for r in rows])
    print(f"\nCeiling on billings (S3): {n} realizations (the accuracy table's), true model + each null alone")
    for k, name in enumerate(names):
        print(f"  |t| of {name:16s} in the true model: {t_true[:, k].mean():5.2f} +- {t_true[:, k].std():4.2f}")
    print(f"  best single threshold |t| = {mids[best]:.2f}: {100 * rates[best]:.1f} % exact")
    print(f"  realizations where no threshold works (max null |t| >= min true |t|): {100 * np.mean(lo >= hi):.1f} %")
    return {
        "n": n,
        "best_threshold": float(mids[best]),
        "best_exact": float(rates[best]),
        "t_true_mean": dict(zip(names, t_true.mean(axis=0).tolist(), strict=True)),
        "t_true_sd": dict(zip(names, t_true.std(axis=0).tolist(), strict=True)),
    }


def main(argv: list[str] | None = None) -> int:
    """Command-line entry point."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--n", type=int, default=100, help="realizations per system (default 100)")
    ap.add_argument("--jobs", type=int, default=2, help="joblib workers (default 2)")
    ap.add_argument(
        "--systems", default=DEFAULT_SYSTEMS, help=f"comma-separated names of {', '.join(SYSTEMS)}"
    )
    ap.add_argument(
        "--variants", action="store_true", help="run the decision variants instead of the defaults"
    )
    ap.add_argument("--methods", default=None, help="comma-separated labels to keep")
    ap.add_argument("--json", default=None, help="write the results as JSON")
    ap.add_argument(
        "--calibration",
        type=int,
        default=0,
        metavar="R",
        help="instead: null-term calibration of the t / bootstrap statistics on billings (R realizations)",
    )
    ap.add_argument(
        "--with-refit", action="store_true", help="include the (slow) model-based refit bootstrap"
    )
    ap.add_argument(
        "--ceiling",
        type=int,
        default=0,
        metavar="R",
        help="instead: the best exact rate a single |t| threshold reaches on billings (R realizations)",
    )
    ap.add_argument(
        "--narmax", action="store_true",
        help="the NARMAX side-by-side table (narmax-a..d at --lengths, billings; narmax methods and SysIdentPy)",
    )
    ap.add_argument("--lengths", default="500,2000", help="record lengths of --narmax (default 500,2000)")
    ap.add_argument(
        "--no-sysidentpy", action="store_true", help="--narmax without the SysIdentPy methods"
    )
    args = ap.parse_args(argv)
    if args.narmax:
        methods = NARMAX_METHODS
        if args.methods:
            keep = set(args.methods.split(","))
            methods = [m for m in methods if m[0] in keep]
            sid = tuple(m for m in SYSIDENTPY_METHODS if m in keep)
        else:
            sid = () if args.no_sysidentpy else SYSIDENTPY_METHODS
        systems = list(NARMAX_SYSTEMS) if args.systems == DEFAULT_SYSTEMS else args.systems.split(",")
        unknown = sorted(set(systems) - set(NARMAX_SYSTEMS))
        if unknown:
            ap.error(f"unknown system(s) {', '.join(unknown)}; known: {', '.join(NARMAX_SYSTEMS)}")
        res = run_narmax(systems, [int(x) for x in args.lengths.split(",")], args.n, methods, sid, args.jobs)
        if args.json:
            with open(args.json, "w") as fh:
                json.dump(res, fh, indent=1)
        return 0
    if args.ceiling:
        res = ceiling(args.ceiling, args.jobs)
        if args.json:
            with open(args.json, "w") as fh:
                json.dump(res, fh, indent=1)
        return 0
    if args.calibration:
        res = calibration(args.calibration, args.jobs, args.with_refit)
        if args.json:
            with open(args.json, "w") as fh:
                json.dump(res, fh, indent=1)
        return 0
    methods = VARIANTS if args.variants else METHODS
    if args.methods:
        keep = set(args.methods.split(","))
        methods = [m for m in methods if m[0] in keep]
    systems = args.systems.split(",")
    unknown = sorted(set(systems) - set(SYSTEMS))
    if unknown:
        ap.error(f"unknown system(s) {', '.join(unknown)}; known: {', '.join(SYSTEMS)}")
    results = run(systems, args.n, methods, args.jobs)
    if not args.variants:
        print(
            "\nGoal: best method >= 95 % exact on every system, "
            "default (bootstrap) within 5 points of the best"
        )
        for system, r in results.items():
            best = max(r["methods"].items(), key=lambda kv: kv[1]["exact"])
            boot = r["methods"].get("bootstrap", {}).get("exact", float("nan"))
            print(
                f"  {system}: best {best[0]} {best[1]['exact']:.1f} %, bootstrap {boot:.1f} % "
                f"(gap {best[1]['exact'] - boot:.1f})"
            )
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(results, fh, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

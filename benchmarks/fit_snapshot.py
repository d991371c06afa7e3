"""Behaviour snapshot: a fixed-seed set of fits, written term by term and coefficient by coefficient.

Used to show that a refactoring does not change what the library computes: run it with ``--out``
before the change and with ``--compare`` after; every selected term list must be identical and every
number (coefficients, standard errors, interval bounds, sigma^2) must agree to ``--rtol``.

Usage::

    .venv/bin/python benchmarks/fit_snapshot.py --out /tmp/before.json
    .venv/bin/python benchmarks/fit_snapshot.py --compare /tmp/before.json [--rtol 1e-9]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import warnings

import numpy as np

import narmax
from narmax import Design, parse_spec
from narmax.selection import select_structure
from narmax.systems.benchmarks import get_system

# (system, n, snr_db, seeds, candidate spec or None for the system's default, methods and options)
CASES: list[tuple[str, int, float | None, tuple[int, ...], str | None, list[tuple[str, dict]]]] = [
    ("poly-a", 1000, None, (0, 1, 2), None,
     [("bootstrap", {}), ("ttest", {}), ("stepwise", {}), ("frols", {}), ("frols+bootstrap", {}),
      ("frols+ttest", {}), ("none", {}), ("bootstrap", {"removal": "least"}), ("ttest", {"correction": "none"})]),
    ("poly-b", 500, None, (0, 1), None,
     [("bootstrap", {}), ("ttest", {}), ("stepwise", {}), ("frols", {"criterion": "bic"})]),
    ("billings", 2000, None, (0, 1, 2), None,
     [("bootstrap", {}), ("ttest", {}), ("stepwise", {}), ("frols", {}), ("frols+bootstrap", {}),
      ("none", {}), ("none", {"estimator": "pem"}), ("bootstrap", {"estimator": "pem"}),
      ("ttest", {"estimator": "els"}), ("bootstrap", {"residuals": "recursive"})]),
    ("billings", 300, None, (0,), "poly:nu=4,nz=4,ne=2,degree=2,umin=1",
     [("bootstrap", {}), ("ttest", {}), ("stepwise", {})]),
    ("aeroelastic", 20000, 10.0, (0, 1), None,
     [("bootstrap", {}), ("ttest", {}), ("stepwise", {}), ("none", {}), ("bootstrap", {"estimator": "els"}),
      ("bootstrap", {"correction": "none"})]),
    ("aeroelastic", 50000, 15.0, (3,), None, [("bootstrap", {}), ("ttest", {}), ("stepwise", {})]),
]


def _floats(a) -> list[float]:
    return [float(x) for x in np.asarray(a, dtype=float).ravel()]


def run() -> dict[str, dict]:
    """Every case's result, keyed by a readable label."""
    out: dict[str, dict] = {}
    for name, n, snr, seeds, spec, methods in CASES:
        system = get_system(name)
        spec = spec or system.default_candidates
        for seed in seeds:
            record, _terms, _coefs = system.simulate(n, snr, seed)
            cset = parse_spec(spec, record.n_inputs)
            for method, opts in methods:
                label = f"{name}/n={n}/snr={snr}/seed={seed}/{spec}/{method}/{json.dumps(opts, sort_keys=True)}"
                design = Design(cset.terms, [record])
                t0 = time.perf_counter()
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    sel = select_structure(design, method, seed=seed, **opts)
                fit = sel.fit
                out[label] = {
                    "terms": [design.term_names[c] for c in sel.selected],
                    "theta": _floats(fit.theta),
                    "std_errors": _floats(sel.std_errors),
                    "ci_low": _floats(sel.ci_low),
                    "ci_high": _floats(sel.ci_high),
                    "sigma2": float(fit.sigma2),
                    "dof": int(fit.dof),
                    "history": [(h.get("action"), list(h.get("removed", [])), list(h.get("added", [])))
                                for h in (s if isinstance(s, dict) else s.to_dict() for s in sel.history)],
                    "elapsed_s": time.perf_counter() - t0,
                }
                print(f"{out[label]['elapsed_s']:6.2f} s  {label}: {len(sel.selected)} terms", flush=True)
    # the core ELS entry point, directly
    system = get_system("billings")
    record, *_ = system.simulate(2000, None, 5)
    design = Design(parse_spec(system.default_candidates).terms, [record])
    for kw in ({}, {"residuals": "recursive"}, {"refine": "pem"}, {"refine": "auto"}):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = narmax.extended_least_squares(design, **kw)
        out[f"extended_least_squares/billings/{json.dumps(kw, sort_keys=True)}"] = {
            "terms": design.term_names,
            "theta": _floats(res.theta),
            "std_errors": _floats(np.sqrt(np.diag(res.covariance()))),
            "ci_low": [],
            "ci_high": [],
            "sigma2": float(res.sigma2),
            "dof": int(res.dof),
            "history": [],
        }
    return out


def compare(before: dict[str, dict], after: dict[str, dict], rtol: float) -> int:
    """Print every difference; return the number of differing cases."""
    bad = 0
    for label, b in before.items():
        a = after.get(label)
        if a is None:
            print(f"MISSING  {label}")
            bad += 1
            continue
        problems = []
        if a["terms"] != b["terms"]:
            problems.append(f"terms {b['terms']} -> {a['terms']}")
        elif a["history"] != b["history"]:
            problems.append("history differs")
        else:
            for key in ("theta", "std_errors", "ci_low", "ci_high", "sigma2"):
                x, y = np.atleast_1d(b[key]), np.atleast_1d(a[key])
                if x.shape != y.shape or not np.allclose(x, y, rtol=rtol, atol=0.0):
                    worst = float(np.max(np.abs(x - y) / np.maximum(np.abs(x), 1e-300))) if x.shape == y.shape else 1
                    problems.append(f"{key} differs (max relative {worst:.2e})")
        if problems:
            bad += 1
            print(f"DIFF     {label}: {'; '.join(problems)}")
    print(f"{len(before) - bad} of {len(before)} cases identical (rtol {rtol:g})")
    return bad


def main() -> int:
    """Command line: ``--out PATH`` writes a snapshot, ``--compare PATH`` checks against one."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out")
    ap.add_argument("--compare")
    ap.add_argument("--rtol", type=float, default=1e-9)
    args = ap.parse_args()
    result = json.loads(json.dumps(run()))  # the JSON form, as a snapshot file holds it
    if args.out:
        with open(args.out, "w") as fh:
            json.dump(result, fh, indent=1)
    if args.compare:
        with open(args.compare) as fh:
            return 1 if compare(json.load(fh), result, args.rtol) else 0
    return 0


if __name__ == "__main__":
    sys.exit(main())

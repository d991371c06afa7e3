"""Recompute a random sample of Monte-Carlo realizations and compare them with another code base.

A refactoring or a speed-up must not change what a stored study says.  Run this script once with the
code under test and once with the reference code (``PYTHONPATH=OLD/src``), each writing the selected
terms and coefficients of every method for the same sampled realizations, then compare::

    PYTHONPATH=/path/to/old/src .venv/bin/python benchmarks/compare_realizations.py --dump /tmp/old.json
    .venv/bin/python benchmarks/compare_realizations.py --dump /tmp/new.json --compare /tmp/old.json

The sample is drawn (seeded) from the tasks of the paper's full protocol (``MonteCarloConfig()``, or
``--levels library``), limited to ``--max-n`` samples per record so that it runs in minutes.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

from narmax.studies.montecarlo import MonteCarloConfig, realization_task


def sample_tasks(levels: str, count: int, max_n: int, seed: int) -> list[tuple[str, dict]]:
    """``count`` tasks of the full protocol with at most ``max_n`` samples, drawn with ``seed``."""
    tasks = [(k, a) for k, a in MonteCarloConfig(levels=levels).tasks() if a["n"] <= max_n]
    pick = np.random.default_rng(seed).choice(len(tasks), size=min(count, len(tasks)), replace=False)
    return [tasks[i] for i in sorted(pick)]


def run(tasks: list[tuple[str, dict]]) -> dict[str, dict]:
    """Terms and coefficients of every method on every task (code checks and timings left out)."""
    out: dict[str, dict] = {}
    for key, arg in tasks:
        t0 = time.perf_counter()
        res = realization_task({k: v for k, v in arg.items() if k != "code"})  # no code check: comparing codes
        out[key] = {m: {"outcome": r["outcome"], "terms": r["terms"], "coefficients": r["coefficients"]}
                    for m, r in res["methods"].items()}
        print(f"{time.perf_counter() - t0:6.1f} s  {key}: " + ", ".join(
            f"{m} {r['outcome']} ({len(r['terms'])})" for m, r in out[key].items()), flush=True)
    return out


def compare(a: dict, b: dict) -> int:
    """Number of (task, method) pairs whose selected terms differ (every difference printed).

    Pairs with the same terms but other coefficient bits are listed with the largest relative coefficient
    difference; the summary counts identical bits, identical terms and identical outcomes.
    """
    bad = total = same_bits = same_outcome = 0
    for key, methods in b.items():
        for m, r in methods.items():
            total += 1
            other = a.get(key, {}).get(m)
            if other is None:
                bad += 1
                print(f"MISSING {key} {m}")
                continue
            same_outcome += other["outcome"] == r["outcome"]
            if other["terms"] != r["terms"]:
                bad += 1
                gone = sorted(set(other["terms"]) - set(r["terms"]))
                new = sorted(set(r["terms"]) - set(other["terms"]))
                print(f"TERMS {key} {m}: {other['outcome']} -> {r['outcome']}; dropped {gone}, added {new}")
            elif other["coefficients"] != r["coefficients"]:
                x, y = np.asarray(other["coefficients"], float), np.asarray(r["coefficients"], float)
                rel = float(np.max(np.abs(x - y) / np.maximum(np.abs(x), 1e-300))) if x.size else 0.0
                print(f"COEF  {key} {m}: same terms, coefficients differ (max relative {rel:.1e})")
            else:
                same_bits += 1
    print(f"{same_bits} of {total} (realization, method) results identical bit for bit, "
          f"{total - bad} with identical terms, {same_outcome} with the same outcome")
    return bad


def main() -> int:
    """Command line (see the module docstring)."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--levels", default="paper", choices=("paper", "library"))
    ap.add_argument("--count", type=int, default=12)
    ap.add_argument("--max-n", type=int, default=50_000)
    ap.add_argument("--seed", type=int, default=2026)
    ap.add_argument("--dump", required=True)
    ap.add_argument("--compare")
    args = ap.parse_args()
    result = run(sample_tasks(args.levels, args.count, args.max_n, args.seed))
    with open(args.dump, "w") as fh:
        json.dump(result, fh, indent=1)
    if args.compare:
        with open(args.compare) as fh:
            return 1 if compare(json.load(fh), result) else 0
    return 0


if __name__ == "__main__":
    sys.exit(main())

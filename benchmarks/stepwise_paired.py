"""Paired outcome rates of one method under two code bases, on the paper protocol's own realizations.

A change that may move decisions (issue 15: the extrapolated Gauss-Newton steps of stepwise's screening fits)
is judged on the exact / over / under rates of the study cells: run the same realizations (runs
``0 … R-1`` of the chosen cells of ``MonteCarloConfig()``, so the realizations of the committed study) under
each code base, then compare cell by cell, with the binomial standard error of the pooled rates and every
realization whose selected terms differ::

    PYTHONPATH=/tmp/old/src .venv/bin/python benchmarks/stepwise_paired.py --dump old.json --runs 40
    .venv/bin/python benchmarks/stepwise_paired.py --dump new.json --runs 40 --compare old.json
"""

from __future__ import annotations

import argparse
import collections
import json
import math
import time

from narmax.studies.montecarlo import MonteCarloConfig, realization_task


def dump(path: str, method: str, runs: int, ns: list[int], snrs: list[float], levels: str = "paper") -> None:
    """Outcome, terms and CPU time of ``method`` on every selected realization, written to ``path``."""
    tasks = [(k, a) for k, a in MonteCarloConfig(methods=[method], levels=levels).tasks()
             if a["n"] in ns and a["snr_db"] in snrs and a["run"] < runs]
    out = {}
    for i, (key, arg) in enumerate(tasks):
        c = time.process_time()
        res = realization_task({k: v for k, v in arg.items() if k != "code"})
        r = res["methods"][method]
        out[key] = {"outcome": r["outcome"], "terms": r["terms"], "cpu_s": time.process_time() - c,
                    "method_s": res["timing"]["methods_s"][method], "n": arg["n"], "snr": arg["snr_db"]}
        if i % 10 == 0:
            print(i, len(tasks), key, r["outcome"], flush=True)
    with open(path, "w", encoding="utf-8") as fh:
        json.dump(out, fh)


def compare(old: dict, new: dict) -> None:
    """Print the per-cell rates of both, the pooled rates with their binomial SE, and every difference."""
    keys = sorted(set(old) & set(new))
    cells = collections.defaultdict(list)
    for k in keys:
        cells[(old[k]["snr"], old[k]["n"])].append(k)
    print("| SNR | N | runs | exact old | exact new | over old/new | under old/new | same terms | CPU s old → new |")
    print("|---|---|---|---|---|---|---|---|---|")
    tot: collections.Counter = collections.Counter()
    for (snr, n), ks in sorted(cells.items(), key=lambda kv: (-kv[0][0], kv[0][1])):
        def count(d: dict, oc: str, ks=ks) -> int:
            return sum(d[k]["outcome"] == oc for k in ks)

        same = sum(old[k]["terms"] == new[k]["terms"] for k in ks)
        co = sum(old[k]["cpu_s"] for k in ks) / len(ks)
        cn = sum(new[k]["cpu_s"] for k in ks) / len(ks)
        print(f"| {snr:g} | {n} | {len(ks)} | {count(old, 'exact')} | {count(new, 'exact')} | "
              f"{count(old, 'over')}/{count(new, 'over')} | {count(old, 'under')}/{count(new, 'under')} | {same} | "
              f"{co:.2f} → {cn:.2f} |")
        for oc in ("exact", "over", "under"):
            tot["old", oc] += count(old, oc)
            tot["new", oc] += count(new, oc)
        tot["same"] += same
    r = len(keys)
    print(f"{r} realizations, {tot['same']} with identical terms")
    for oc in ("exact", "over", "under"):
        po, pn = tot["old", oc] / r, tot["new", oc] / r
        se = 100 * math.sqrt(po * (1 - po) / r)
        print(f"{oc}: {100 * po:.1f} % -> {100 * pn:.1f} % (binomial SE of the rate {se:.1f} points)")
    for k in keys:
        if old[k]["terms"] != new[k]["terms"]:
            print(f"{k}: {old[k]['outcome']} -> {new[k]['outcome']}; dropped "
                  f"{sorted(set(old[k]['terms']) - set(new[k]['terms']))}, added "
                  f"{sorted(set(new[k]['terms']) - set(old[k]['terms']))}")


def main() -> None:
    """Command line (see the module docstring)."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--method", default="stepwise")
    ap.add_argument("--runs", type=int, default=40)
    ap.add_argument("--n", default="40000,80000")
    ap.add_argument("--snr-db", default="10,15,20")
    ap.add_argument("--levels", default="paper", choices=("paper", "library"))
    ap.add_argument("--dump")
    ap.add_argument("--compare")
    args = ap.parse_args()
    if args.dump:
        dump(args.dump, args.method, args.runs, [int(v) for v in args.n.split(",")],
             [float(v) for v in args.snr_db.split(",")], args.levels)
    if args.compare and args.dump:
        with open(args.compare, encoding="utf-8") as a, open(args.dump, encoding="utf-8") as b:
            compare(json.load(a), json.load(b))


if __name__ == "__main__":
    main()

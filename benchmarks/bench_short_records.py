"""Short aeroelastic records: validation free-run VAF of detected models against the noise ceiling.

The issue's records (issue 11): the paper's aeroelastic system (``narmax simulate aeroelastic`` defaults),
10 dB, identification records of N = 2,000 and 5,000 samples, seeds 0–4, each validated on the next 5,000
samples (what ``narmax fit --split N`` does with an (N + 5,000)-sample record).  Candidates: the demo's
``additive:nu=4,nz=4,ne=4,basis=tanh``.  For every record the script prints the validation free-run VAF
(initial state estimated, the library's reported figure) of

* ``ceiling``: the true terms with the true coefficients (the noise ceiling);
* ``default``: ``NarmaxRegressor`` with its defaults (bootstrap; ``select="auto"`` where the library has it:
  free-run selection without validation data — blocked cross-validation of the identification record
  where the library has it, else its hold-out);
* for every method of ``--methods``, when the library has free-run selection (issue 11 item 2):
  ``significance`` — the method's own choice;
  ``free-run/split`` — ``select="free_run"`` choosing on the validation part, as ``narmax fit --split N
  --select free-run`` does (the figure is then measured on the data that chose the model), and
  ``free-run/holdout`` — choosing on the last 25 % of the identification record (``holdout=0.25``), so that
  the 5,000 validation samples stay unseen, and ``free-run/blocked`` — choosing by blocked
  cross-validation of the identification record (the default without validation data, where the library
  has it);

and the gap to the ceiling.  The target of the issue: within 3 points on every record.

Usage::

    .venv/bin/python benchmarks/bench_short_records.py
    .venv/bin/python benchmarks/bench_short_records.py --n 2000 --seeds 0,1 --methods bootstrap --json /tmp/s.json
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import warnings
from typing import Any

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from narmax import NarmaxModel, NarmaxRegressor, Record  # noqa: E402
from narmax.errors import NarmaxError  # noqa: E402
from narmax.systems.aeroelastic import AeroelasticSystem  # noqa: E402

VALIDATION = 5000
SPEC = "additive:nu=4,nz=4,ne=4,basis=tanh"


def has_select() -> bool:
    """Whether this narmax has free-run selection (``NarmaxRegressor(select=...)``)."""
    return "select" in NarmaxRegressor._param_names()


def has_folds() -> bool:
    """Whether free-run selection cross-validates blocks of the identification record by default."""
    try:
        from narmax.selection.free_run import DEFAULT_VALIDATION
    except ImportError:
        return False
    return DEFAULT_VALIDATION == "blocked"


def _fit(ident: Record, valid: Record, kw: dict[str, Any], validation: Record | None) -> dict[str, Any]:
    t0 = time.perf_counter()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            est = NarmaxRegressor(candidates=SPEC, seed=0, **kw)
            est = est.fit([ident]) if validation is None else est.fit([ident], validation=[validation])
    except NarmaxError as exc:
        return {"error": f"{type(exc).__name__}: {exc}", "time_s": time.perf_counter() - t0}
    fit = est.model_.fit_metrics(valid, initial="estimate")
    return {"vaf": fit["free_run_vaf"], "terms": len(est.model_.terms), "time_s": time.perf_counter() - t0,
            "terms_list": est.model_.term_names}


def run(ns: list[int], seeds: list[int], snr_db: float, methods: list[str]) -> list[dict[str, Any]]:
    """Every record and configuration."""
    system = AeroelasticSystem()
    truth = system.narmax_truth()
    select = has_select()
    rows = []
    for n in ns:
        for seed in seeds:
            sim = system.simulate(n + VALIDATION, snr_db, seed)
            rec = Record(sim.u, sim.z)
            ident, valid = rec.slice(0, n), rec.slice(n)
            ceiling = NarmaxModel(list(truth.terms), truth.coefficients).fit_metrics(valid, initial="estimate")
            row: dict[str, Any] = {"n": n, "seed": seed, "ceiling": ceiling["free_run_vaf"], "configs": {}}
            configs: list[tuple[str, dict[str, Any], Record | None]] = [("default", {}, None)]
            if select:
                for m in methods:
                    configs.append((f"{m} significance", {"method": m, "select": "significance"}, None))
                    configs.append((f"{m} free-run/split", {"method": m, "select": "free_run"}, valid))
                    configs.append((f"{m} free-run/holdout", {"method": m, "select": "free_run", "holdout": 0.25},
                                    None))
                    if has_folds():
                        configs.append((f"{m} free-run/blocked", {"method": m, "select": "free_run"}, None))
            for label, kw, validation in configs:
                row["configs"][label] = res = _fit(ident, valid, kw, validation)
                if "error" in res:
                    print(f"N={n} seed={seed} {label:28s} failed: {res['error']}", flush=True)
                else:
                    print(f"N={n} seed={seed} {label:28s} {res['terms']:3d} terms  VAF {res['vaf']:7.2f} %  "
                          f"ceiling {row['ceiling']:6.2f} %  gap {row['ceiling'] - res['vaf']:6.2f}  "
                          f"{res['time_s']:.1f} s", flush=True)
            rows.append(row)
    return rows


def summary(rows: list[dict[str, Any]]) -> str:
    """Markdown: per configuration the gaps to the ceiling (points) and the term counts."""
    labels = list(rows[0]["configs"])
    lines = ["| configuration | records within 3 points | largest gap | median gap | terms (min–max) | time s (mean) |",
             "|---|---:|---:|---:|---|---:|"]
    for label in labels:
        res = [(r["ceiling"], r["configs"][label]) for r in rows]
        ok = [(c, x) for c, x in res if "error" not in x]
        gaps = sorted(c - x["vaf"] for c, x in ok)
        terms = [x["terms"] for _, x in ok]
        within = sum(g <= 3 for g in gaps)
        median = gaps[len(gaps) // 2] if gaps else float("nan")
        lines.append(f"| {label} | {within} of {len(res)} | {max(gaps):.2f} | {median:.2f} | "
                     f"{min(terms)}–{max(terms)} | {sum(x['time_s'] for _, x in res) / len(res):.1f} |")
    return "\n".join(lines)


def main() -> int:
    """Command line (see the module docstring)."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", default="2000,5000")
    ap.add_argument("--seeds", default="0,1,2,3,4")
    ap.add_argument("--snr-db", type=float, default=10.0)
    ap.add_argument("--methods", default="bootstrap,frols", help="methods run with select='free_run'")
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    rows = run([int(v) for v in args.n.split(",")], [int(v) for v in args.seeds.split(",")], args.snr_db,
               [m for m in args.methods.split(",") if m])
    print("\n" + summary(rows))
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())

"""Short segments of the measured records: does every default fit give a model that simulates?

The F-16 ground-vibration record and the Cascaded Tanks estimation record (``../shared/data``; a record whose
file is absent is skipped) are cut into segments of 256 to 4,000 samples at several offsets, as a user with a
short test would have them.  Every segment is identified with ``NarmaxRegressor`` at its defaults, with and
without the record's validation data (F-16: its last 4,096 samples, which no segment touches; Tanks: the
``uVal``/``yVal`` record), and with a few other settings on some segments: a polynomial set, one input only
(F-16 ``x1``), every structure-detection method, the ELS and simulation-error estimators.  Each fit prints
whether it raised (the one-line error), its size, the validation free-run and one-step VAF, and flags a model
whose free run on its own identification input is unbounded, that is constant-only, or that has no input term.
The summary counts them.  What it checks is that a short measured record gets a model that simulates, not the
accuracy on the test record: with 256 samples and a cubic polynomial set, a model may diverge on a validation
record that drives the tanks into overflow, which the identification segment never does.

Usage::

    .venv/bin/python benchmarks/bench_real_segments.py [--records f16,tanks] [--quick] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
import warnings
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from scipy import signal  # noqa: E402

from narmax import NarmaxError, NarmaxRegressor, Record  # noqa: E402

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
METHOD_OPTIONS = [{"method": m} for m in ("ttest", "stepwise", "frols", "frols+bootstrap")] + [
    {"method_options": {"estimator": "simulation"}}, {"method_options": {"estimator": "els"}},
    {"candidates": "poly:nu=2,nz=2,ne=2,degree=2"}]


def fit_one(label: str, ident: Record, valid: Record, options: dict, with_validation: bool) -> dict:
    """One fit with ``options``, scored on ``valid`` (given to the fit only when ``with_validation``)."""
    est = NarmaxRegressor(**options)
    out: dict = {"case": label, "options": json.dumps(options), "n": ident.n_samples,
                 "validation_given": with_validation}
    t0 = time.perf_counter()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            est.fit(ident, validation=valid if with_validation else None)
    except NarmaxError as exc:
        out.update(error=str(exc))
        return out
    except Exception as exc:  # noqa: BLE001 - what the sweep is for: anything that is not a clear error
        out.update(error=f"UNEXPECTED {type(exc).__name__}: {exc}")
        return out
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        fit = est.model_.fit_metrics(valid)
    terms = [str(t) for t in est.model_.terms]
    out.update(n_terms=len(terms), terms=terms, free_run_vaf=fit["free_run_vaf"], one_step_vaf=fit["one_step_vaf"],
               bounded=bool(est.stability_.bounded), constant_only=terms in ([], ["1"]),
               no_input=not any(sig.startswith("u") for t in est.model_.terms for sig in t.signals),
               time_s=time.perf_counter() - t0)
    return out


def f16_cases(quick: bool) -> list[tuple[str, Record, Record, dict, bool]]:
    path = DATA / "f16_gvt" / "f-16.txt"
    if not path.is_file():
        return []
    a = np.loadtxt(path, delimiter=",")
    out = []
    for dec in (1, 4):
        b = a if dec == 1 else signal.decimate(a, dec, axis=0, zero_phase=True)
        n = b.shape[0]
        lo = n - n // 8
        valid = Record(b[lo:, :2], b[lo:, 2])
        for length in (300, 1000, 4000):
            for off in ((0,) if quick else (0, n // 4, n // 2)):
                s = b[off:off + length]
                ident = Record(s[:, :2], s[:, 2])
                tag = f"F-16 /{dec} @{off}"
                out += [(tag, ident, valid, {}, True), (tag, ident, valid, {}, False)]
                if off == 0:
                    out += [(tag, ident, valid, {"candidates": "poly:nu=2,nz=2,ne=0,degree=2"}, True),
                            (tag + " x1", Record(s[:, :1], s[:, 2]), Record(valid.u[:, :1], valid.z), {}, True)]
    if not quick:
        for lo, hi in ((2000, 2600), (9000, 11000)):
            ident = Record(a[lo:hi, :2], a[lo:hi, 2])
            valid = Record(a[-4096:, :2], a[-4096:, 2])
            out += [(f"F-16 @{lo}", ident, valid, o, v) for o in METHOD_OPTIONS for v in (True, False)]
    return out


def tanks_cases(quick: bool) -> list[tuple[str, Record, Record, dict, bool]]:
    path = DATA / "cascaded_tanks" / "dataBenchmark.csv"
    if not path.is_file():
        return []
    t = pd.read_csv(path)
    valid = Record(t.uVal.values[:, None], t.yVal.values)
    out = []
    for options in ({}, {"candidates": "poly:nu=2,nz=2,ne=0,degree=3"}):
        for length, offs in ((256, (0, 256, 512, 768)), (512, (0, 512)), (1024, (0,))):
            for off in (offs[:1] if quick else offs):
                ident = Record(t.uEst.values[off:off + length, None], t.yEst.values[off:off + length])
                out += [(f"Tanks @{off}", ident, valid, options, v) for v in (True, False)]
    if not quick:
        for lo, hi in ((100, 500), (0, 1024)):
            ident = Record(t.uEst.values[lo:hi, None], t.yEst.values[lo:hi])
            out += [(f"Tanks @{lo}", ident, valid, o, v) for o in METHOD_OPTIONS for v in (True, False)]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--records", default="f16,tanks")
    ap.add_argument("--quick", action="store_true", help="one offset per length, no method matrix")
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    cases = []
    if "f16" in args.records:
        cases += f16_cases(args.quick)
    if "tanks" in args.records:
        cases += tanks_cases(args.quick)
    if not cases:
        print(f"no records under {DATA}")
        return
    rows = []
    t0 = time.perf_counter()
    for label, ident, valid, options, given in cases:
        r = fit_one(label, ident, valid, options, given)
        rows.append(r)
        head = f"{label:16s} N={r['n']:5d} {r['options'][:44]:44s} {'val' if given else 'no val'}"
        if "error" in r:
            print(f"{head} ERROR {r['error']}", flush=True)
            continue
        flags = (("" if r["bounded"] else " UNBOUNDED") + (" CONSTANT-ONLY" if r["constant_only"] else "")
                 + (" NO-INPUT" if r["no_input"] else ""))
        print(f"{head} {r['n_terms']:3d} terms  free run {r['free_run_vaf']:9.2f} %  one step "
              f"{r['one_step_vaf']:8.2f} %  {r['time_s']:5.1f} s{flags}", flush=True)
    ok = [r for r in rows if "error" not in r]
    flagged = [r for r in ok if not r["bounded"] or r["constant_only"] or r["no_input"]]
    vafs = [r["free_run_vaf"] for r in ok if np.isfinite(r["free_run_vaf"])]
    print(f"\n{len(rows)} fits in {time.perf_counter() - t0:.0f} s: {len(rows) - len(ok)} raised "
          f"({sum('UNEXPECTED' in r['error'] for r in rows if 'error' in r)} not as a NarmaxError), "
          f"{len(flagged)} unbounded / constant-only / without an input term; validation free-run VAF median "
          f"{statistics.median(vafs):.2f} %, {sum(v < 50 for v in vafs)} below 50 %, "
          f"{len(ok) - len(vafs)} not finite (diverged on the validation record)")
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump(rows, fh, indent=1)


if __name__ == "__main__":
    main()

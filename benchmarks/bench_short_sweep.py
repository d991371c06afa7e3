"""Short measured segments with and without validation data: how many default fits do not simulate?

A denser sweep than ``bench_real_segments.py`` over the short records where ``select="auto"`` cannot hold data
out (under 800 samples): Cascaded Tanks estimation-record segments of 200, 300, 500 and 700 samples at offsets
0, 150 and 300 with four candidate sets (the default additive tanh set, degree-2 and degree-3 polynomials without
noise terms, degree 2 with noise terms); F-16 decimated by 2 and by 8, both inputs, the force alone and the voltage
alone, 300 and 700 samples at two offsets.  Every segment is fitted with ``NarmaxRegressor`` defaults, without
and with the record's validation data (Tanks: ``uVal``/``yVal``; F-16: the last eighth of the decimated record),
and scored on that validation record.  A fit is flagged ``NOINPUT`` (no input term), ``BAD`` (validation
free-run VAF not finite or below 30 %), ``ERROR`` (a one-line NarmaxError) or ``UNEXPECTED`` (anything else).

Usage::

    .venv/bin/python benchmarks/bench_short_sweep.py [--records tanks,f16]
"""

from __future__ import annotations

import argparse
import json
import os
import time
import warnings
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from scipy import signal  # noqa: E402

from narmax import NarmaxError, NarmaxRegressor, Record  # noqa: E402

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
TANKS_SETS = ({}, {"candidates": "poly:nu=2,nz=2,ne=0,degree=2"}, {"candidates": "poly:nu=2,nz=2,ne=0,degree=3"},
              {"candidates": "poly:nu=2,nz=2,ne=2,degree=2"})


def fit_one(tag: str, ident: Record, valid: Record, opts: dict, given: bool) -> str:
    """One fit, scored on ``valid``: its printed line with the flag (empty when the model simulates)."""
    est = NarmaxRegressor(**opts)
    t0 = time.perf_counter()
    head = f"{tag:24s} {json.dumps(opts)[16:48] or 'default':32s} {'val' if given else 'noval':5s}"
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            est.fit(ident, validation=valid if given else None)
    except NarmaxError as exc:
        return f"{head} ERROR {str(exc)[:100]}"
    except Exception as exc:  # noqa: BLE001 - what the sweep is for: anything that is not a clear error
        return f"{head} UNEXPECTED {type(exc).__name__}: {str(exc)[:100]}"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        v = est.model_.fit_metrics(valid)["free_run_vaf"]
    no_input = not any(s.startswith("u") for t in est.model_.terms for s in t.signals)
    flag = "NOINPUT" if no_input else ("BAD" if not np.isfinite(v) or v < 30 else "")
    return f"{head} {len(est.model_.terms):3d} terms {v:10.2f} % {time.perf_counter() - t0:5.1f} s {flag}"


def tanks_cases() -> list[tuple[str, Record, Record, dict, bool]]:
    path = DATA / "cascaded_tanks" / "dataBenchmark.csv"
    if not path.is_file():
        return []
    t = pd.read_csv(path)
    valid = Record(t.uVal.values[:, None], t.yVal.values)
    return [(f"Tanks @{off} N={n}", Record(t.uEst.values[off:off + n, None], t.yEst.values[off:off + n]), valid, o, g)
            for o in TANKS_SETS for n in (200, 300, 500, 700) for off in (0, 150, 300) for g in (False, True)]


def f16_cases() -> list[tuple[str, Record, Record, dict, bool]]:
    path = DATA / "f16_gvt" / "f-16.txt"
    if not path.is_file():
        return []
    a = np.loadtxt(path, delimiter=",")
    out = []
    for dec in (2, 8):
        b = signal.decimate(a, dec, axis=0, zero_phase=True)
        n = b.shape[0]
        lo = n - n // 8
        for name, ch in (("both", slice(0, 2)), ("force", slice(0, 1)), ("voltage", slice(1, 2))):
            valid = Record(b[lo:, ch], b[lo:, 2])
            for length in (300, 700):
                for off in (0, n // 3):
                    s = b[off:off + length]
                    out += [(f"F-16/{dec} {name} @{off} N={length}", Record(s[:, ch], s[:, 2]), valid, {}, g)
                            for g in (False, True)]
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--records", default="tanks,f16")
    args = ap.parse_args()
    cases = (tanks_cases() if "tanks" in args.records else []) + (f16_cases() if "f16" in args.records else [])
    if not cases:
        print(f"no records under {DATA}")
        return
    t0 = time.perf_counter()
    lines = []
    for case in cases:
        lines.append(fit_one(*case))
        print(lines[-1], flush=True)
    flagged = [x for x in lines if x.rstrip().endswith(("BAD", "NOINPUT")) or " ERROR " in x or "UNEXPECTED" in x]
    print(f"\n{len(lines)} fits in {time.perf_counter() - t0:.0f} s: {len(flagged)} flagged "
          f"({sum(' noval ' in x for x in flagged)} without validation data)")


if __name__ == "__main__":
    main()

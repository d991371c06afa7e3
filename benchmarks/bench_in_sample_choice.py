"""Records too short to hold out: the significance choice against the in-sample free-run choice.

``NarmaxRegressor(select="auto")`` on a record under 800 samples cannot score the method's path on held-out
data.  For every short record below and every method this script fits the significance choice
(``select="significance"``) and the in-sample free-run choice (``select="free_run"`` scored on the
identification record itself, what ``select="auto"`` computes beside it), and prints each one's size, in-sample
free-run VAF and free-run VAF on an unseen validation record.  Records: 600 and 300 F-16 samples (and the last
4,096 for validation), 256 Cascaded Tanks samples (validated on ``uVal``/``yVal``; both skipped when
``../shared/data`` is absent), 400 samples of a simulated Wiener–Hammerstein system (validated on 2,000 fresh
ones).

Usage::

    .venv/bin/python benchmarks/bench_in_sample_choice.py
"""

from __future__ import annotations

import os
import statistics
import warnings
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from scipy import signal  # noqa: E402

from narmax import NarmaxRegressor, Record  # noqa: E402

DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"
METHODS = ("bootstrap", "ttest", "stepwise", "frols")


def wiener_hammerstein(n: int, seed: int) -> Record:
    """Chebyshev I filter, tanh plus square, Chebyshev II filter; white input, small output noise."""
    rng = np.random.default_rng(seed)
    u = rng.normal(size=n)
    b1, a1 = signal.cheby1(3, 0.5, 0.2)
    b2, a2 = signal.cheby2(3, 40, 0.3)
    x = signal.lfilter(b1, a1, u)
    y = signal.lfilter(b2, a2, x + 0.3 * np.tanh(2 * x) - 0.1 * x**2)
    return Record(u, y + 0.01 * rng.normal(size=n))


def cases() -> list[tuple[str, Record, Record]]:
    out = [("WH 400", wiener_hammerstein(400, 1), wiener_hammerstein(2000, 2))]
    f16 = DATA / "f16_gvt" / "f-16.txt"
    if f16.is_file():
        a = np.loadtxt(f16, delimiter=",")
        valid = Record(a[-4096:, :2], a[-4096:, 2])
        out += [("F-16 600", Record(a[2000:2600, :2], a[2000:2600, 2]), valid),
                ("F-16 300", Record(a[8192:8492, :2], a[8192:8492, 2]), valid)]
    tanks = DATA / "cascaded_tanks" / "dataBenchmark.csv"
    if tanks.is_file():
        t = pd.read_csv(tanks)
        out.append(("Tanks 256", Record(t.uEst.values[:256, None], t.yEst.values[:256]),
                    Record(t.uVal.values[:, None], t.yVal.values)))
    return out


def fit(rec: Record, valid: Record, method: str, in_sample: bool) -> tuple[int, float, float]:
    est = NarmaxRegressor(method=method, select="free_run" if in_sample else "significance")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        est.fit(rec, validation=rec if in_sample else None)
        return (est.model_.n_terms, est.model_.fit_metrics(rec)["free_run_vaf"],
                est.model_.fit_metrics(valid)["free_run_vaf"])


def main() -> None:
    sig_val, ins_val, better = [], [], 0
    for name, rec, valid in cases():
        for method in METHODS:
            s = fit(rec, valid, method, False)
            i = fit(rec, valid, method, True)
            sig_val.append(s[2])
            ins_val.append(i[2])
            better += i[2] > s[2]
            print(f"{name:10s} {method:9s} significance {s[0]:3d} terms, in-sample {s[1]:6.1f} %, validation "
                  f"{s[2]:6.1f} %   in-sample choice {i[0]:3d} terms, in-sample {i[1]:6.1f} %, "
                  f"validation {i[2]:6.1f} %")
    print(f"\n{len(sig_val)} fits: the in-sample choice simulates the validation record better in {better}; median "
          f"validation free-run VAF {statistics.median(sig_val):.1f} % (significance) against "
          f"{statistics.median(ins_val):.1f} % (in-sample choice)")


if __name__ == "__main__":
    main()

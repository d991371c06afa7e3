"""Robustness sweep: record kinds not used for tuning, short to medium length, the library's defaults.

Every system below is identified on 300, 1,000 and 4,000 samples (seed 1) and validated on a fresh record
(seed 2, at least 1,000 samples), as ``narmax fit ID --validation VAL`` does: ``NarmaxRegressor`` with every
option at its default (free-run selection on the validation record), once with the default additive tanh set
and once with ``poly:nu=2,nz=2,ne=2,degree=2``.  Per fit the script prints whether it raised (the one-line
error), the number of terms, the validation free-run and one-step VAF, whether the free run on the
identification input is bounded, and whether the model is constant-only; then min / median / max of the
free-run VAF.  What it checks is that a measured-like record gets a model that simulates — no exception, no
diverging or constant-only model — not accuracy against a truth (the candidate sets cannot represent every
system: an even nonlinearity is outside the additive tanh set, a saturation outside a degree-2 polynomial).

Systems: ``wiener`` (linear filter, tanh plus square), ``miso`` (two inputs with a u1·u2 product),
``collinear`` (u2 = u1 + 1e-4 noise), ``multisine`` (three lines), ``oversampled`` (first-order lag with
time constant 50 samples around 5 V), ``held`` (input held for 10 samples around 100, output quantised to
0.01 around 300: lag products alias exactly), ``satfb`` (lightly damped feedback, saturating input, MA noise).

Usage::

    .venv/bin/python benchmarks/bench_robustness.py [--n 300,1000,4000] [--systems wiener,held] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import time
import warnings
from collections.abc import Callable

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from scipy import signal  # noqa: E402

from narmax import NarmaxError, NarmaxRegressor, Record  # noqa: E402

SPECS = {"additive (default)": None, "poly degree 2": "poly:nu=2,nz=2,ne=2,degree=2"}


def wiener(n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    u = rng.uniform(-1, 1, n)
    x = signal.lfilter([0, 0.3, 0.2], [1, -1.2, 0.5], u)
    return u, np.tanh(1.5 * x) + 0.2 * x**2 + rng.normal(0, 0.02, n)


def miso(n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    u = rng.normal(0, 1, (n, 2))
    e = rng.normal(0, 0.05, n)
    y = np.zeros(n)
    for k in range(2, n):
        y[k] = (0.6 * y[k - 1] - 0.1 * y[k - 2] + 0.5 * u[k - 1, 0] + 0.3 * np.tanh(u[k - 1, 1])
                - 0.2 * u[k - 1, 0] * u[k - 2, 1] + e[k])
    return u, y


def collinear(n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    a = rng.normal(0, 1, n)
    x = signal.lfilter([0, 0.5], [1, -0.7], a)
    return np.column_stack([a, a + rng.normal(0, 1e-4, n)]), x + 0.1 * x**2 + rng.normal(0, 0.02, n)


def multisine(n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(n)
    u = sum(np.sin(2 * np.pi * f * t + rng.uniform(0, 2 * np.pi)) for f in (0.01, 0.023, 0.047)) / 2
    x = signal.lfilter([0, 0.2], [1, -0.8], u)
    return u, x + 0.5 * x**3 + rng.normal(0, 0.01, n)


def oversampled(n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    b, a = signal.butter(2, 0.02)
    u = signal.lfilter(b, a, rng.normal(0, 1, n + 300))[300:]
    u /= u.std()
    x = signal.lfilter([0, 0.02], [1, -0.98], u + 0.3 * u**2)
    return u, 5.0 + x + rng.normal(0, 0.005, n)


def held(n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    u = 100 + 10 * np.repeat(rng.uniform(-1, 1, n // 10 + 1), 10)[:n]
    y = np.zeros(n)
    for k in range(1, n):
        y[k] = 0.9 * y[k - 1] + 0.1 * (u[k - 1] - 100) - 0.002 * (u[k - 1] - 100) ** 2
    return u, np.round(300 + y + rng.normal(0, 0.01, n), 2)


def satfb(n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    u = rng.normal(0, 1, n)
    e = rng.normal(0, 0.05, n)
    y = np.zeros(n)
    for k in range(2, n):
        y[k] = 1.5 * y[k - 1] - 0.7 * y[k - 2] + 0.4 * np.clip(u[k - 1], -0.8, 0.8) + e[k] + 0.3 * e[k - 1]
    return u, y


SYSTEMS: dict[str, Callable[[int, np.random.Generator], tuple[np.ndarray, np.ndarray]]] = {
    "wiener": wiener, "miso": miso, "collinear": collinear, "multisine": multisine,
    "oversampled": oversampled, "held": held, "satfb": satfb,
}


def record(system: str, n: int, seed: int) -> Record:
    """A record of ``system`` with ``n`` samples from ``seed``."""
    u, y = SYSTEMS[system](n, np.random.default_rng(seed))
    return Record(u.reshape(n, -1), y)


def run_one(system: str, n: int, spec: str | None) -> dict:
    """Identify ``system`` on ``n`` samples with the defaults (and ``spec``), score it on a fresh record."""
    ident, valid = record(system, n, 1), record(system, max(n, 1000), 2)
    est = NarmaxRegressor() if spec is None else NarmaxRegressor(candidates=spec)
    t0 = time.perf_counter()
    out: dict = {"system": system, "n": n, "spec": spec or "default"}
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            est.fit(ident, validation=valid)
    except NarmaxError as exc:
        out.update(error=str(exc), time_s=time.perf_counter() - t0)
        return out
    fit = est.model_.fit_metrics(valid)
    terms = [str(t) for t in est.model_.terms]
    out.update(terms=terms, n_terms=len(terms), free_run_vaf=fit["free_run_vaf"], one_step_vaf=fit["one_step_vaf"],
               bounded=bool(est.stability_.bounded), constant_only=terms in ([], ["1"]),
               time_s=time.perf_counter() - t0)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", default="300,1000,4000")
    ap.add_argument("--systems", default=",".join(SYSTEMS))
    ap.add_argument("--json", default=None)
    args = ap.parse_args()
    rows = []
    for system in args.systems.split(","):
        for n in (int(v) for v in args.n.split(",")):
            for label, spec in SPECS.items():
                r = run_one(system, n, spec)
                rows.append(r)
                if "error" in r:
                    print(f"{system:12s} N={n:5d} {label:20s} ERROR {r['error']}")
                else:
                    flags = ("" if r["bounded"] else " UNBOUNDED") + (" CONSTANT-ONLY" if r["constant_only"] else "")
                    print(f"{system:12s} N={n:5d} {label:20s} {r['n_terms']:3d} terms  free-run VAF "
                          f"{r['free_run_vaf']:7.2f} %  one-step {r['one_step_vaf']:8.2f} %  "
                          f"{r['time_s']:5.1f} s{flags}")
    ok = [r for r in rows if "error" not in r]
    bad = [r for r in ok if not r["bounded"] or r["constant_only"] or not np.isfinite(r["free_run_vaf"])]
    vafs = [r["free_run_vaf"] for r in ok]
    print(f"\n{len(rows)} fits: {len(rows) - len(ok)} raised, {len(bad)} unbounded / constant-only / non-finite; "
          f"validation free-run VAF min {min(vafs):.2f} median {statistics.median(vafs):.2f} max {max(vafs):.2f} %")
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=1)


if __name__ == "__main__":
    main()

"""Free-run figures of short aeroelastic records: measured vs estimated initial state, and the estimator.

The issue's table (issue 11): the paper's aeroelastic system at 20 Hz (``narmax simulate aeroelastic``
defaults), 10 dB, identification records of N = 2,000 and 5,000 samples, seeds 0–4, each validated on
the next 5,000 samples (``narmax fit --split N`` of an (N + 5,000)-sample record).  The 16 true terms
are estimated (``method="none"``, the default estimator ``auto``); the noise ceiling is the figure of
the true coefficients.  For every record the script prints the validation free-run VAF of

* the estimated model with the measured initial state (``initial="measured"``, the old figure),
* the same with the first 500 validation samples left out (the issue's reference),
* the estimated model with an estimated initial state fitted to the first W samples, for every W of
  ``--windows`` (``all`` = the whole record),
* the true coefficients under the same rules (the ceiling),

and, with ``--estimators``, the same models re-estimated by simulation error
(:func:`narmax.estimation.simulation.simulation_refit`, what ``estimator="simulation"`` runs):
``simulation`` with the library's default (initial state estimated jointly with θ, two starts),
``simulation/measured`` with the measured initial state during the fit.

Usage::

    .venv/bin/python benchmarks/bench_initial_state.py                       # the issue's 10 records
    .venv/bin/python benchmarks/bench_initial_state.py --windows 50,1000,all --estimators auto,simulation
    .venv/bin/python benchmarks/bench_initial_state.py --json /tmp/initial.json
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
import warnings

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")



from narmax import NarmaxModel, NarmaxRegressor, Record  # noqa: E402
from narmax.estimation.simulation import simulation_refit  # noqa: E402
from narmax.metrics import vaf  # noqa: E402
from narmax.systems.aeroelastic import AeroelasticSystem  # noqa: E402

VALIDATION = 5000
LEFT_OUT = 500


def _window(text: str) -> int | None:
    return None if text == "all" else int(text)


def figures(model: NarmaxModel, valid: Record, windows: list[str]) -> dict[str, float]:
    """Validation free-run VAF of ``model`` under every initial-state rule."""
    out: dict[str, float] = {}
    measured = model.simulate(valid, initial="measured")
    out["measured"] = vaf(valid.z, measured)
    out[f"left out {LEFT_OUT}"] = vaf(valid.z[LEFT_OUT:], measured[LEFT_OUT:])
    for w in windows:
        out[f"estimate W={w}"] = model.fit_metrics(valid, initial="estimate", window=_window(w))["free_run_vaf"]
    return out


def run(ns: list[int], seeds: list[int], snr_db: float, windows: list[str], estimators: list[str]) -> list[dict]:
    system = AeroelasticSystem()
    truth = system.narmax_truth()
    terms = list(truth.terms)
    rows = []
    for n in ns:
        for seed in seeds:
            t0 = time.perf_counter()
            sim = system.simulate(n + VALIDATION, snr_db, seed)
            rec = Record(sim.u, sim.z)
            ident, valid = rec.slice(0, n), rec.slice(n)
            row: dict = {"n": n, "seed": seed, "ceiling": figures(NarmaxModel(terms, truth.coefficients), valid,
                                                                   windows)}
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                est = NarmaxRegressor(candidates="terms:" + ";".join(terms), method="none").fit([ident])
            model = est.model_
            for name in estimators:
                if name == "auto":
                    fitted = model
                else:
                    initial = "measured" if name == "simulation/measured" else "estimate"
                    with warnings.catch_warnings():
                        warnings.simplefilter("ignore")
                        res = simulation_refit(est.design_, est.selection_.fit, initial=initial)
                    fitted = NarmaxModel(model.terms, res.theta)
                row[name] = figures(fitted, valid, windows)
            row["elapsed_s"] = time.perf_counter() - t0
            rows.append(row)
            print(f"N={n} seed={seed} ({row['elapsed_s']:.1f} s): ceiling " + ", ".join(
                f"{k} {v:.1f}" for k, v in row["ceiling"].items()), flush=True)
            for name in estimators:
                print(f"    {name:14s}" + ", ".join(f"{k} {v:.1f}" for k, v in row[name].items()), flush=True)
    return rows


def summary(rows: list[dict], estimators: list[str]) -> None:
    """Worst gap to the ceiling (under the same rule) per estimator and rule."""
    rules = list(rows[0]["ceiling"])
    print("\nlargest shortfall below the ceiling (points of VAF; same initial-state rule for both):")
    print(f"{'':16s}" + "".join(f"{r:>18s}" for r in rules))
    for name in estimators:
        gaps = [max(row["ceiling"][r] - row[name][r] for row in rows) for r in rules]
        print(f"{name:16s}" + "".join(f"{g:18.2f}" for g in gaps))
    print(f"{'ceiling range':16s}" + "".join(
        f"{min(row['ceiling'][r] for row in rows):8.1f}-{max(row['ceiling'][r] for row in rows):<9.1f}"
        for r in rules))


def main() -> int:
    """Command line (see the module docstring)."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", default="2000,5000", help="identification lengths (default 2000,5000)")
    ap.add_argument("--seeds", default="0,1,2,3,4")
    ap.add_argument("--snr-db", type=float, default=10.0)
    ap.add_argument("--windows", default="50,100,200,500,1000,2000,all",
                    help="initial-state windows W (samples; 'all' = the whole record)")
    ap.add_argument("--estimators", default="auto", help="auto, simulation, simulation/measured (comma separated)")
    ap.add_argument("--json", default=None, help="write the rows as JSON")
    args = ap.parse_args()
    ns = [int(v) for v in args.n.split(",")]
    seeds = [int(v) for v in args.seeds.split(",")]
    windows = args.windows.split(",")
    estimators = args.estimators.split(",")
    rows = run(ns, seeds, args.snr_db, windows, estimators)
    summary(rows, estimators)
    if args.json:
        with open(args.json, "w") as fh:
            json.dump(rows, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())

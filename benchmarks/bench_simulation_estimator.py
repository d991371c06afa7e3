"""The simulation-error estimator on Cascaded Tanks: FROLS path models estimated one-step vs by free-run error.

Data: ``../shared/data/cascaded_tanks/dataBenchmark.csv`` (identify on uEst/yEst, test on uVal/yVal; the
test record drives both tanks into overflow, outside the identification range).  Candidates
``poly:nu=4,nz=4,ne=0,degree=3,umin=1`` (165 terms) around the operating point the estimator's ``"auto"``
rule takes out (both signals are offset-dominated).  The models are the nested models of one FROLS
forward pass (the first k terms by error-reduction ratio, k from ``--sizes``); every model is estimated

* by least squares (the one-step estimate FROLS itself makes),
* by simulation error, the library's default (:func:`narmax.estimation.simulation.simulation_refit`:
  initial state estimated jointly, starts at the one-step estimate and least squares),
* by simulation error with the measured initial state during the fit,

and scored by its free-run RMSE (V) on the test record, with the estimated initial state (the library's
reported figure) and with the measured one (the benchmark's customary figure).  The sizes are
*not* chosen here, and looking at test RMSE per size is no way to choose one: this is the evidence that
the estimator is the lever, not a result (selection by free run is :mod:`narmax.selection`'s job).

Usage::

    .venv/bin/python benchmarks/bench_simulation_estimator.py
    .venv/bin/python benchmarks/bench_simulation_estimator.py --sizes 8,12,18,22 --data /path/to/dataBenchmark.csv
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import warnings
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from narmax import Design, NarmaxModel, Record, extended_least_squares, parse_spec  # noqa: E402
from narmax.errors import NarmaxError  # noqa: E402
from narmax.estimation import SubsetFitter  # noqa: E402
from narmax.estimation.simulation import simulation_refit  # noqa: E402
from narmax.estimator import operating_point  # noqa: E402
from narmax.selection.forward import forward_path  # noqa: E402

DATA = Path(__file__).resolve().parents[2] / "shared" / "data" / "cascaded_tanks" / "dataBenchmark.csv"
SPEC = "poly:nu=4,nz=4,ne=0,degree=3,umin=1"


def rmse(model: NarmaxModel, rec: Record, initial: str) -> float:
    """Free-run RMSE on the simulated samples (inf when the free run is not finite)."""
    with np.errstate(all="ignore"):
        y = model.simulate(rec, initial=initial)
        e = (rec.z - y)[model.max_lag :]
        v = float(np.sqrt(np.mean(e * e)))
    return v if np.isfinite(v) else float("inf")


def main() -> int:
    """Command line (see the module docstring)."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", default=str(DATA))
    ap.add_argument("--sizes", default="5,8,10,12,15,18,20,22,25")
    args = ap.parse_args()
    import pandas as pd

    df = pd.read_csv(args.data)
    ident = Record(df["uEst"].to_numpy(), df["yEst"].to_numpy())
    test = Record(df["uVal"].to_numpy(), df["yVal"].to_numpy())
    u0, z0 = operating_point([ident], "auto")
    centred = Record(ident.u - u0, ident.z - z0)
    design = Design(parse_spec(SPEC, 1).terms, [centred])
    fitter = SubsetFitter(design)
    t, b, rho2, _ = fitter.compressed(np.arange(design.p), None)
    sizes = [int(k) for k in args.sizes.split(",")]
    path = forward_path(t, b, rho2, list(range(design.p)), max_terms=max(sizes), yy=fitter.yy)
    print(f"operating point u0 = {u0[0]:.4f} V, z0 = {z0:.4f} V; {design.p} candidates, {design.n_rows} rows")
    print(f"{'k':>3} {'one-step':>9} {'simulation':>11} {'(measured x0)':>14} {'sim, measured-x0 fit':>21} "
          f"{'iters':>6} {'start':>6} {'time/s':>7}")
    for k in sizes:
        cols = sorted(path.order[:k])
        terms = [design.terms[c] for c in cols]
        ls = extended_least_squares(design, cols)
        row = [rmse(NarmaxModel(terms, ls.theta, input_offsets=u0, output_offset=z0), test, "estimate")]
        info = ("", "", "")
        for initial in ("estimate", "measured"):
            t0 = time.perf_counter()
            try:
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    res = simulation_refit(design, ls, initial=initial)
            except NarmaxError as exc:
                print(f"{k:3d} simulation ({initial}) failed: {exc}")
                row += [float("nan")] * (2 if initial == "estimate" else 1)
                continue
            model = NarmaxModel(terms, res.theta, input_offsets=u0, output_offset=z0)
            if initial == "estimate":
                row += [rmse(model, test, "estimate"), rmse(model, test, "measured")]
                info = (str(res.iterations) + ("" if res.converged else "*"), "ls" if res.start_index else "1-step",
                        f"{time.perf_counter() - t0:.2f}")
            else:
                row.append(rmse(model, test, "estimate"))
        print(f"{k:3d} {row[0]:9.3f} {row[1]:11.3f} {row[2]:14.3f} {row[3]:21.3f} {info[0]:>6} {info[1]:>6} "
              f"{info[2]:>7}", flush=True)
    print("RMSE in V on the test record (inf: the free run diverges); * = iteration limit reached")
    return 0


if __name__ == "__main__":
    sys.exit(main())

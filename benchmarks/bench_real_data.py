"""Real data, side by side: narmax (defaults and every method) and SysIdentPy 0.9 on F-16 and Cascaded Tanks.

Records (``../shared/data``, see its README; the script skips a record whose file is absent):

* **Cascaded Tanks** (``cascaded_tanks/dataBenchmark.csv``): identify on ``uEst``/``yEst``, test on
  ``uVal``/``yVal`` (1,024 samples each, Ts = 4 s; the test record drives both tanks into overflow).
* **F-16 GVT** (``f16_gvt/f-16.txt``, no header, columns ``x1,x2,y``): identify on the first 16,384 rows,
  test on the remaining 16,384; inputs ``x1`` and ``x2`` (both are needed: they are almost perfectly
  anti-correlated and the structure responds to their sum, docs/flight_test.md §6), output ``y``.

Every model of a record is scored on its test record by the same code (:func:`score`): free run and
one-step prediction, RMSE (in the data's units) and VAF over the samples from the candidate set's largest
lag L on (the same samples for every model of the record), with two initial conditions of the free run:

* ``estimate``: narmax's reported figure — the initial state fitted to the test record's first samples
  (``NarmaxModel.simulate(initial="estimate")``, as MATLAB ``compare``);
* ``measured``: the free run starts from the first L measured test outputs — the benchmark's customary
  figure and what SysIdentPy's ``predict`` does (its free run is seeded with ``y[:max_lag]``).

SysIdentPy models are scored with ``measured`` only, through their own ``predict`` (free run:
``steps_ahead=None``; one step: ``steps_ahead=1``).  SysIdentPy's candidate set is made the same as
narmax's: its polynomial basis of the same degree on the same output lags; its input lags start at 1, so
where narmax's set has lag 0 on the inputs (F-16) SysIdentPy gets the input advanced by one sample
(x'(k) = x(k+1): its lags 1..nu+1 of x' are lags 0..nu of x; the test record loses its last sample for
both).  Its estimator is ``LeastSquares`` (its tutorials' choice; the class default is recursive least
squares).  FROLS with BIC and AIC (``n_info_values`` = ``--sysid-max-terms``), with an ERR tolerance
(``err_tol``), and MetaMSS (its defaults, ``random_state=0``) within ``--metamss-budget`` seconds.

narmax runs ``NarmaxRegressor()`` as it comes (``default``: the additive tanh candidate set), with the
record's candidate set and otherwise default options (``defaults``: method bootstrap, estimator auto,
operating point auto, and, where the library has it, ``select="auto"``), every method of ``--methods`` with the
one-step estimator and with ``estimator="simulation"``, and, when the library has it (issue 11 item 2),
``select="free_run"`` for every method (scored by blocked cross-validation of the identification record —
the default where the library has it — and, as ``…, hold-out``, on its last 25 %: the test record is never
seen by any fit or choice).

Usage::

    .venv/bin/python benchmarks/bench_real_data.py                              # both records, ~10 min
    .venv/bin/python benchmarks/bench_real_data.py --records tanks --json /tmp/rd.json --figures /tmp/fig
    .venv/bin/python benchmarks/bench_real_data.py --records f16 --methods frols,ttest --no-sysidentpy
"""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import sys
import time
import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from narmax import NarmaxModel, NarmaxRegressor, Record, parse_spec  # noqa: E402
from narmax.errors import NarmaxError  # noqa: E402
from narmax.metrics import vaf  # noqa: E402

DATA = Path(__file__).resolve().parents[2] / "shared" / "data"
METHODS = ("frols", "ttest", "bootstrap", "stepwise", "frols+bootstrap")


@dataclass
class Bench:
    """One record of the benchmark: identification and test records, candidate sets."""

    name: str
    ident: Record
    test: Record
    specs: list[str]
    unit: str
    default_spec: str = "additive:nu=4,nz=4,ne=4,basis=tanh"
    #: First scored sample of the test record: the largest lag of all its candidate sets (set by main).
    start: int = 0
    notes: list[str] = field(default_factory=list)


def load_tanks(root: Path) -> Bench | None:
    """Cascaded Tanks: uEst/yEst identify, uVal/yVal test."""
    path = root / "cascaded_tanks" / "dataBenchmark.csv"
    if not path.exists():
        return None
    import pandas as pd

    df = pd.read_csv(path)
    ident = Record(df["uEst"].to_numpy(), df["yEst"].to_numpy(), None, ("u",), "y")
    test = Record(df["uVal"].to_numpy(), df["yVal"].to_numpy(), None, ("u",), "y")
    return Bench("cascaded_tanks", ident, test, ["poly:nu=4,nz=4,ne=0,degree=3,umin=1",
                                                "poly:nu=2,nz=2,ne=0,degree=3,umin=1"], "V")


def load_f16(root: Path) -> Bench | None:
    """F-16 GVT: first 16,384 rows identify, the rest test; inputs x1, x2, output y."""
    path = root / "f16_gvt" / "f-16.txt"
    if not path.exists():
        return None
    a = np.loadtxt(path, delimiter=",")
    n = 16384
    ident = Record(a[:n, :2], a[:n, 2], None, ("x1", "x2"), "y")
    test = Record(a[n:, :2], a[n:, 2], None, ("x1", "x2"), "y")
    return Bench("f16", ident, test, ["poly:nu=3,nz=3,ne=0,degree=2", "poly:nu=2,nz=2,ne=0,degree=3"], "",
                 default_spec="additive:nu=4,nz=4,ne=4,basis=tanh")


# ---------------------------------------------------------------------------------------------- scoring
def _figures(z: np.ndarray, yhat: np.ndarray, start: int) -> tuple[float, float]:
    """RMSE and VAF (%) of ``yhat`` against ``z`` from sample ``start`` on (inf / -inf when not finite)."""
    e = z[start:] - yhat[start:]
    with np.errstate(all="ignore"):
        r = float(np.sqrt(np.mean(e * e)))
    if not np.isfinite(r):
        return float("inf"), float("-inf")
    return r, float(vaf(z[start:], yhat[start:]))


def score(free: dict[str, np.ndarray], one_step: np.ndarray, z: np.ndarray, start: int) -> dict[str, Any]:
    """Test figures of the free runs (by initial condition) and the one-step prediction."""
    out: dict[str, Any] = {}
    for how, y in free.items():
        out[f"free_run_rmse_{how}"], out[f"free_run_vaf_{how}"] = _figures(z, y, start)
    out["one_step_rmse"], out["one_step_vaf"] = _figures(z, one_step, start)
    return out


def score_narmax(model: NarmaxModel, test: Record, start: int) -> dict[str, Any]:
    """Test figures of a narmax model: free run from the estimated and from the measured initial state."""
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        free = {how: model.simulate(test, initial=how) for how in ("estimate", "measured")}
        one = model.predict(test)
    return score(free, one, test.z, start)


# ---------------------------------------------------------------------------------------------- narmax
def has_select() -> bool:
    """Whether this narmax has free-run selection (``NarmaxRegressor(select=...)``, issue 11 item 2)."""
    return "select" in NarmaxRegressor._param_names()


def narmax_runs(b: Bench, spec: str, methods: list[str], select: bool,
                sim_select: list[str] | None = None) -> list[dict[str, Any]]:
    """Every narmax configuration on one candidate set (free-run selection with the simulation estimator
    only for the methods of ``sim_select``, all when None: it re-estimates every path model)."""
    configs: list[tuple[str, dict[str, Any]]] = [("defaults", {})]  # every option at its default but the spec
    folds = select and "folds" in NarmaxRegressor._param_names()
    if folds:  # the default before blocked cross-validation: the last 25 % held out
        configs.append(("defaults, hold-out", {"holdout": 0.25}))
    sig = {"select": "significance"} if select else {}
    for method in methods:
        configs.append((method, {"method": method, **sig}))
        configs.append((f"{method}, simulation", {"method": method, "method_options": {"estimator": "simulation"},
                                                   **sig}))
        if select:
            configs.append((f"{method}, select free-run", {"method": method, "select": "free_run"}))
            if folds:
                configs.append((f"{method}, select free-run, hold-out",
                                {"method": method, "select": "free_run", "holdout": 0.25}))
            if sim_select is None or method in sim_select:
                    configs.append((f"{method}, select free-run, simulation",
                                {"method": method, "select": "free_run",
                                 "method_options": {"estimator": "simulation"}}))
    rows = []
    for label, kw in configs:
        rows.append(run_narmax(b, spec, label, kw))
    return rows


def run_narmax(b: Bench, spec: str, label: str, kw: dict[str, Any]) -> dict[str, Any]:
    """Fit one narmax configuration on the identification record and score it on the test record."""
    start = b.start
    row: dict[str, Any] = {"tool": "narmax", "config": label, "spec": spec, "options": kw}
    t0 = time.perf_counter()
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            est = NarmaxRegressor(candidates=spec, seed=0, **kw).fit([b.ident])
    except NarmaxError as exc:
        row.update(error=f"{type(exc).__name__}: {exc}", time_s=time.perf_counter() - t0)
        print(f"  narmax {label:36s} failed: {row['error']}", flush=True)
        return row
    row["time_s"] = time.perf_counter() - t0
    model = est.model_
    row.update(terms=len(model.terms), equation=model.equation(), term_names=model.term_names,
               stability=est.stability_.to_dict(), warnings=sorted({str(w.message) for w in caught}),
               estimator=model.estimator, start=start)
    row.update(score_narmax(model, b.test, start))
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ident_fit = model.fit_metrics([b.ident], initial="estimate")
    row["ident_free_run_vaf"] = ident_fit["free_run_vaf"]
    row["_model"] = model
    _print_row(row)
    return row


# ---------------------------------------------------------------------------------------------- SysIdentPy
class _Timeout(Exception):
    pass


def _with_budget(seconds: float, work: Callable[[], Any]) -> Any:
    """Run ``work`` and raise _Timeout after ``seconds`` (SIGALRM; the main thread of a POSIX process)."""
    def handler(signum: int, frame: Any) -> None:
        raise _Timeout

    old = signal.signal(signal.SIGALRM, handler)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        return work()
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)


def _spec_lags(spec: str) -> dict[str, int]:
    body = spec.split(":", 1)[1]
    vals = dict(kv.split("=") for kv in body.split(","))
    return {k: int(v) for k, v in vals.items() if k in ("nu", "nz", "ne", "degree", "umin")}


def sysidentpy_runs(b: Bench, spec: str, max_terms: int, err_tols: list[float], metamss_budget: float,
                    metamss_max_n: int) -> list[dict[str, Any]]:
    """SysIdentPy FROLS (BIC, AIC, ERR tolerance) and MetaMSS on the candidate set of ``spec``."""
    try:
        from sysidentpy.basis_function import Polynomial
        from sysidentpy.model_structure_selection import FROLS, MetaMSS
        from sysidentpy.parameter_estimation import LeastSquares
    except ImportError:
        print("  SysIdentPy is not installed (pip install -e '.[bench]'); skipped", flush=True)
        return []
    lags = _spec_lags(spec)
    umin = lags.get("umin", 0)
    shift = 1 - umin  # SysIdentPy's input lags start at 1: advance the input by 1 - umin samples
    m = b.ident.n_inputs

    def arrays(rec: Record) -> tuple[np.ndarray, np.ndarray]:
        n = rec.n_samples - shift
        return rec.u[shift : shift + n], rec.z[:n, None]

    xi, yi = arrays(b.ident)
    xt, yt = arrays(b.test)
    xlag_one = list(range(1, lags["nu"] - umin + 2))
    xlag: Any = xlag_one if m == 1 else [xlag_one] * m
    if m == 1 and len(xlag_one) == 1:
        xlag = 1
    ylag = lags["nz"]
    start = b.start
    common = {"ylag": ylag, "xlag": xlag, "basis_function": Polynomial(degree=lags["degree"])}
    configs: list[tuple[str, Callable[[], Any]]] = [
        ("FROLS BIC", lambda: FROLS(order_selection=True, info_criteria="bic", n_info_values=max_terms,
                                     estimator=LeastSquares(), **common)),
        ("FROLS AIC", lambda: FROLS(order_selection=True, info_criteria="aic", n_info_values=max_terms,
                                     estimator=LeastSquares(), **common)),
    ]
    for tol in err_tols:
        configs.append((f"FROLS ERR {tol:g}", lambda tol=tol: FROLS(order_selection=False, n_terms=max_terms,
                                                                     err_tol=tol, estimator=LeastSquares(),
                                                                     **common)))
    if metamss_budget > 0 and b.ident.n_samples <= metamss_max_n:
        configs.append(("MetaMSS", lambda: MetaMSS(random_state=0, estimator=LeastSquares(), **common)))
    elif metamss_budget > 0:
        print(f"  SysIdentPy MetaMSS skipped: {b.ident.n_samples} identification samples > --metamss-max-n "
              f"{metamss_max_n}", flush=True)
    rows = []
    for label, make in configs:
        row: dict[str, Any] = {"tool": "sysidentpy", "config": label, "spec": spec, "start": start,
                               "input_shift": shift}
        t0 = time.perf_counter()
        try:
            model = make()
            budget = metamss_budget if label == "MetaMSS" else 3600.0
            with warnings.catch_warnings(), np.errstate(all="ignore"):
                warnings.simplefilter("ignore")
                _with_budget(budget, lambda model=model: model.fit(X=xi, y=yi))
                row["time_s"] = time.perf_counter() - t0
                free = model.predict(X=xt, y=yt)[:, 0]
                one = model.predict(X=xt, y=yt, steps_ahead=1)[:, 0]
        except _Timeout:
            row.update(error=f"did not finish within {metamss_budget:g} s", time_s=time.perf_counter() - t0)
            print(f"  sysidentpy {label:32s} {row['error']}", flush=True)
            rows.append(row)
            continue
        except Exception as exc:  # noqa: BLE001 - a failing reference is reported, not fatal
            row.update(error=f"{type(exc).__name__}: {exc}", time_s=time.perf_counter() - t0)
            print(f"  sysidentpy {label:32s} failed: {row['error']}", flush=True)
            rows.append(row)
            continue
        n_terms = int(len(model.final_model))
        row.update(terms=n_terms, **score({"measured": free}, one, yt[:, 0], start))
        try:
            from sysidentpy.utils.display_results import results

            row["term_names"] = [r[0] for r in results(model.final_model, model.theta, model.err, n_terms,
                                                        err_precision=6, dtype="sci")]
        except Exception:  # noqa: BLE001 - names are informative only
            pass
        row["_free"] = free
        rows.append(row)
        _print_row(row)
    return rows


# ---------------------------------------------------------------------------------------------- output
def _f(v: Any, digits: int = 3) -> str:
    if v is None:
        return "—"
    v = float(v)
    if math.isinf(v):
        return "diverged"
    return f"{v:.{digits}f}" if math.isfinite(v) else "nan"


def _print_row(r: dict[str, Any]) -> None:
    print(f"  {r['tool']:10s} {r['config']:36s} {r.get('terms', '-'):>4} terms  free-run RMSE "
          f"{_f(r.get('free_run_rmse_estimate'))} (est.) {_f(r.get('free_run_rmse_measured'))} (meas.)  VAF "
          f"{_f(r.get('free_run_vaf_estimate'), 2)} / {_f(r.get('free_run_vaf_measured'), 2)} %  one-step VAF "
          f"{_f(r.get('one_step_vaf'), 2)} %  {r.get('time_s', 0):.1f} s", flush=True)


def markdown(rows: list[dict[str, Any]], unit: str) -> str:
    """The markdown table of one record's rows (every figure on the test record; the JSON has more)."""
    u = f" ({unit})" if unit else ""
    lines = [f"| configuration | candidates | terms | free-run RMSE{u}, est. x0 | free-run RMSE{u}, meas. x0 "
             f"| free-run VAF %, est. x0 | free-run VAF %, meas. x0 | one-step VAF % | bounded on ident. | time s |",
             "|---|---|---:|---:|---:|---:|---:|---:|---|---:|"]
    for r in rows:
        name = ("SysIdentPy " if r["tool"] == "sysidentpy" else "") + r["config"]
        spec = f"`{r['spec'].split(':', 1)[1]}`" if r["spec"].startswith("poly:") else f"`{r['spec']}`"
        if "error" in r:
            msg = r["error"] if len(r["error"]) < 90 else r["error"][:87] + "..."
            lines.append(f"| {name} | {spec} | — | {msg} | | | | | | {r['time_s']:.1f} |")
            continue
        bounded = r.get("stability", {}).get("bounded")
        lines.append(
            f"| {name} | {spec} | {r['terms']} | {_f(r.get('free_run_rmse_estimate'))} | "
            f"{_f(r.get('free_run_rmse_measured'))} | {_f(r.get('free_run_vaf_estimate'), 2)} | "
            f"{_f(r.get('free_run_vaf_measured'), 2)} | {_f(r.get('one_step_vaf'), 2)} | "
            f"{'—' if bounded is None else ('yes' if bounded else 'NO')} | {r['time_s']:.1f} |")
    return "\n".join(lines)


def plot(b: Bench, rows: list[dict[str, Any]], path: Path, windows: list[tuple[int, int]] | None) -> None:
    """The measured test output against the free runs of the chosen models (one panel per sample window)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    chosen = _plotted(rows)
    windows = windows or [(0, b.test.n_samples)]
    fig, axes = plt.subplots(len(windows), 1, figsize=(9, 3.2 * len(windows)), squeeze=False)
    t = np.arange(b.test.n_samples)
    for k, ax in enumerate(axes[:, 0]):
        sl = slice(*windows[k])
        ax.plot(t[sl], b.test.z[sl], color="black", lw=1.4, label="measured test output")
        for r, style in zip(chosen, ("-", "--", "-.", ":", (0, (5, 1, 1, 1))), strict=False):
            y = _free_run(r, b)
            if y is None:
                continue
            how = "est. x0" if r["tool"] == "narmax" else "meas. x0"
            rm = r.get("free_run_rmse_estimate") if r["tool"] == "narmax" else r.get("free_run_rmse_measured")
            ax.plot(t[sl], y[sl], linestyle=style, lw=1.0,
                    label=f"{r['tool']} {r['config']} ({r['terms']} terms, RMSE {_f(rm)}, {how})")
        ax.set_xlabel("sample of the test record")
        ax.set_ylabel(b.test.output_column + (f" ({b.unit})" if b.unit else ""))
        if k == 0:
            ax.set_title(f"{b.name}: free run on the test record (samples {windows[k][0]}-{windows[k][1]})")
            ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)


def _plotted(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The narmax default, narmax's free-run selection with the default method (if any), SysIdentPy BIC."""
    ok = [r for r in rows if "error" not in r]
    pick = []
    for want in (("narmax", "default"), ("narmax", "defaults"), ("narmax", "bootstrap, simulation"),
                 ("narmax", "bootstrap, select free-run, simulation"), ("sysidentpy", "FROLS BIC")):
        pick += [r for r in ok if (r["tool"], r["config"]) == want and r.get("primary", True)][:1]
    return pick


def _free_run(r: dict[str, Any], b: Bench) -> np.ndarray | None:
    if r["tool"] == "narmax":
        with np.errstate(all="ignore"):
            y = r["_model"].simulate(b.test, initial="estimate")
    else:
        y = np.full(b.test.n_samples, np.nan)
        f = r["_free"]
        y[: len(f)] = f
    return np.where(np.abs(y - b.test.z.mean()) > 10 * np.ptp(b.test.z), np.nan, y)


# ---------------------------------------------------------------------------------------------- main
def main() -> int:
    """Command line (see the module docstring)."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", default=str(DATA), help="the shared data folder")
    ap.add_argument("--records", default="tanks,f16", help="tanks, f16 or both (comma separated)")
    ap.add_argument("--methods", default=",".join(METHODS))
    ap.add_argument("--sim-select-methods", default="bootstrap,frols",
                    help="methods run with select='free_run' and the simulation estimator on records longer than "
                         "5,000 samples, on the record's first candidate set only (every path model is "
                         "re-estimated: minutes on F-16); 'all' for every method and set")
    ap.add_argument("--specs", default=None, help="candidate specs (';' separated) instead of each record's own")
    ap.add_argument("--no-sysidentpy", action="store_true")
    ap.add_argument("--sysid-max-terms", type=int, default=40, help="n_info_values / n_terms of SysIdentPy FROLS")
    ap.add_argument("--err-tol", default="0.99,0.999,0.9999,0.99999",
                    help="ERR tolerances of SysIdentPy FROLS (comma separated)")
    ap.add_argument("--metamss-budget", type=float, default=240.0,
                    help="seconds for MetaMSS, run on each record's first candidate set (0: skip)")
    ap.add_argument("--metamss-max-n", type=int, default=20000, help="skip MetaMSS on longer records")
    ap.add_argument("--json", default=None, help="write every row here")
    ap.add_argument("--figures", default=None, help="folder for the free-run figures (PNG)")
    ap.add_argument("--from-json", default=None, help="only print the tables of an earlier --json file")
    args = ap.parse_args()
    if args.from_json:
        saved = json.loads(Path(args.from_json).read_text())
        for name, rec in saved["records"].items():
            print(f"\n## {name}\n\n" + markdown(rec["rows"], rec["unit"]))
        return 0
    root = Path(args.data)
    loaders = {"tanks": load_tanks, "f16": load_f16}
    methods = [m for m in args.methods.split(",") if m]
    select = has_select()
    print(f"narmax free-run selection available: {select}", flush=True)
    out: dict[str, Any] = {"select_free_run_available": select, "records": {}}
    for key in args.records.split(","):
        b = loaders[key](root)
        if b is None:
            print(f"{key}: data not found under {root}; skipped", flush=True)
            continue
        specs = args.specs.split(";") if args.specs else b.specs
        b.start = max(parse_spec(s, b.ident.n_inputs).max_lag() for s in [b.default_spec, *specs])
        print(f"\n## {b.name}: identification {b.ident.n_samples} samples, test {b.test.n_samples}", flush=True)
        rows = [run_narmax(b, b.default_spec, "default", {})]
        for i, spec in enumerate(specs):
            print(f"- candidates {spec}", flush=True)
            sim_select = None if (args.sim_select_methods == "all" or b.ident.n_samples <= 5000) else \
                (args.sim_select_methods.split(",") if i == 0 else [])
            spec_rows = narmax_runs(b, spec, methods, select, sim_select)
            if not args.no_sysidentpy:
                spec_rows += sysidentpy_runs(b, spec, args.sysid_max_terms,
                                             [float(v) for v in args.err_tol.split(",") if v],
                                             args.metamss_budget if i == 0 else 0.0, args.metamss_max_n)
            for r in spec_rows:
                r["primary"] = i == 0
            rows += spec_rows
        print("\n" + markdown(rows, b.unit), flush=True)
        if args.figures:
            folder = Path(args.figures)
            folder.mkdir(parents=True, exist_ok=True)
            windows = [(0, 600), (8000, 8600)] if b.test.n_samples > 5000 else None
            plot(b, rows, folder / f"real_data_{b.name}.png", windows)
        out["records"][b.name] = {
            "ident_samples": b.ident.n_samples, "test_samples": b.test.n_samples, "unit": b.unit,
            "rows": [{k: v for k, v in r.items() if not k.startswith("_")} for r in rows]}
    if args.json:
        Path(args.json).write_text(json.dumps(out, indent=1, default=str))
    return 0


if __name__ == "__main__":
    sys.exit(main())

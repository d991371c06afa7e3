"""``narmax predict``: apply a saved model to new records (free run or one-step prediction)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import click

from .data_options import DataOptions, data_options
from .model_data import load_model, load_records
from .output import Outputs, echo_warnings, figure_suffixes

__all__ = ["predict"]


@click.command("predict")
@click.argument("model_path", metavar="MODEL.json", type=click.Path(dir_okay=False))
@click.argument("paths", metavar="DATA...", nargs=-1, required=True, type=click.Path(dir_okay=False))
@data_options(columns_required=False, validation=False)
@click.option("--mode", type=click.Choice(["free-run", "one-step"]), default="free-run", show_default=True,
              help="free-run: the model's own past outputs, e = 0 (simulation); one-step: measured past outputs "
                   "and the model's own past prediction errors (needs --output).")
@click.option("--initial", type=click.Choice(["measured", "estimate"]), default=None,
              help="Initial state of the free run: the measured outputs before the first predicted sample, or the "
                   "state fitted to the record's first samples (as MATLAB compare).  [default: estimate with "
                   "--output; without it the free run starts at the model's operating point]")
@click.option("--out", "out_path", required=True, type=click.Path(dir_okay=False),
              help="Write the predictions here (CSV: record, sample, inputs, measured output, prediction, residual).")
@click.option("--json", "json_path", type=click.Path(dir_okay=False),
              help="Write the percent fits and residual correlation tests here (needs --output).")
@click.option("--plot", "plot_path", type=click.Path(dir_okay=False), help="Write a figure of the predictions here.")
def predict(model_path: str, paths: tuple[str, ...], data: DataOptions, mode: str, initial: str | None,
            out_path: str, json_path: str | None, plot_path: str | None) -> None:
    """Apply a saved model (--model-out or fit --json) to new records: free run or one-step prediction.

    Each DATA file (CSV, MAT or Parquet) is one record.  With --output the measured output is compared: the
    percent fits (VAF and NRMSE fit, as in narmax fit) and the residual correlation tests are printed and
    written to --json.
    """
    inputs = {"MODEL.json": model_path} | {f"DATA {i + 1}" if i else "DATA": p for i, p in enumerate(paths)}
    outputs = Outputs(inputs=inputs)
    outputs.file("--out", out_path, suffixes=(".csv",))
    outputs.file("--json", json_path)
    outputs.file("--plot", plot_path, suffixes=figure_suffixes() if plot_path else None)
    if json_path and data.output is None:
        raise click.ClickException("--json holds the fits to the measured output: give --output COL")
    kind = mode.replace("-", "_")
    outputs.check()
    model = load_model(model_path)
    records = load_records(model, paths, data, need_output=kind == "one_step" or initial is not None)
    has_output = data.output is not None
    how = initial or ("estimate" if has_output else "measured")
    if has_output:
        for path, r in zip(paths, records, strict=True):
            if r.n_samples - model.max_lag < 2:
                raise click.ClickException(f"DATA {path!r} leaves {r.n_samples - model.max_lag} sample(s) after the "
                                           f"model's warm-up of {model.max_lag}: too short to score")
    import numpy as np

    with np.errstate(all="ignore"):  # a diverging prediction is named once below, not by numpy's overflow warnings
        frame, predictions = _prediction_table(model, records, kind, how, has_output)
        result = _metrics(model, paths, records, kind, how, model_path) if has_output else None
    for line in _summary_lines(result, paths):
        click.echo(line)
    if result is not None:
        echo_warnings(result["warnings"])
    fig = _figure(model, records, predictions, kind, paths, has_output) if plot_path else None
    with outputs:
        outputs.text("--out", frame.to_csv(index=False))
        outputs.json("--json", result)
        if fig is not None:
            fig.savefig(outputs.stage("--plot"), dpi=120)


def _prediction_table(model: Any, records: list[Any], kind: str, how: str, has_output: bool) -> tuple[Any, list]:
    """The CSV table of the predictions and the prediction of every record."""
    import numpy as np
    import pandas as pd

    parts, predictions = [], []
    for i, r in enumerate(records):
        if kind == "one_step":
            zhat = model.predict(r)
        else:
            zhat = model.simulate(r, initial=how)
        predictions.append(zhat)
        table: dict[str, Any] = {"record": np.full(r.n_samples, i + 1), "sample": np.arange(r.n_samples)}
        for j, name in enumerate(r.input_columns):
            table[name] = r.u[:, j]
        if has_output:
            table[r.output_column] = r.z
        table[kind] = zhat
        if has_output:
            table["residual"] = r.z - zhat
        parts.append(pd.DataFrame(table))
    return pd.concat(parts, ignore_index=True), predictions


def _tests_json(tests: list[Any]) -> list[dict[str, Any]]:
    return [{"name": t.name, "band": float(t.band), "fraction_outside": t.fraction_outside, "passed": t.passed,
             "lags": [int(k) for k in t.lags], "values": [float(v) for v in t.values]} for t in tests]


def _metrics(model: Any, paths: tuple[str, ...], records: list[Any], kind: str, how: str,
             model_path: str) -> dict[str, Any]:
    """The --json result: labelled percent fits, the RMSE of --mode, residual tests; all records and per record."""
    import numpy as np

    from .._version import __version__
    from ..metrics import Stability

    per_record = []
    warnings: list[str] = []
    squares, count = 0.0, 0
    for path, r in zip(paths, records, strict=True):
        pred = model.evaluate(r, initial=how)
        predicted = pred.free_run if kind == "free_run" else pred.one_step
        # a diverging prediction shows as -inf % or an enormous RMSE; name where it leaves the band
        where = Stability.of([predicted], [r.z], [model.max_lag]).sample
        if where is not None:
            warnings.append(f"the {kind.replace('_', '-')} prediction of {path!r} diverges: it leaves the bounded band "
                            f"of the measured output at sample {where}")
        err = r.z - predicted
        err = err[np.isfinite(err)]
        squares, count = squares + float(err @ err), count + err.size
        per_record.append({"file": path, "n_samples": r.n_samples, "fit": pred.fit(),
                           "rmse": float(np.sqrt(err @ err / err.size)),
                           "residual_tests": _tests_json(model.residual_tests(r))})
    return {"model": model_path, "terms": model.term_names, "mode": kind, "initial": how,
            "n_records": len(records), "fit": model.fit_metrics(records, initial=how),
            "rmse": float(np.sqrt(squares / count)),
            "residual_tests": _tests_json(model.residual_tests(records)), "records": per_record,
            "warnings": warnings, "narmax_version": __version__}


def _summary_lines(result: dict[str, Any] | None, paths: tuple[str, ...]) -> list[str]:
    from .fit import fit_line

    if result is None:
        return []
    lines = []
    what = result["mode"].replace("_", "-")
    if len(paths) > 1:
        for rec in result["records"]:
            lines.append(f"{rec['file']}: {fit_line(rec['fit'])}; {what} RMSE {rec['rmse']:.4g}")
    prefix = "all records: " if len(paths) > 1 else ""
    lines.append(f"{prefix}{fit_line(result['fit'])}; {what} RMSE {result['rmse']:.4g}")
    tests = result["residual_tests"]
    passed = [t["name"] for t in tests if t["passed"]]
    failed = [t["name"] for t in tests if not t["passed"]]
    text = f"residual correlation tests (95 % band): {len(passed)} of {len(tests)} pass"
    if failed:
        text += f" (outside the band: {', '.join(failed)})"
    lines.append(text)
    return lines


def _figure(model: Any, records: list[Any], predictions: list[Any], kind: str, paths: tuple[str, ...],
            has_output: bool) -> Any:
    import numpy as np

    from ..figures import prediction_figure
    from ..metrics import nrmse_fit, vaf

    panels = []
    for path, r, zhat in zip(paths, records, predictions, strict=True):
        t, xlabel = np.arange(r.n_samples, dtype=float), "sample"
        if r.fs:
            t, xlabel = t / float(r.fs), "time (s)"
        fit = {"vaf": vaf(r.z, zhat), "nrmse_fit": nrmse_fit(r.z, zhat)} if has_output else None
        panels.append({"t": t, "measured": r.z if has_output else None, "predicted": zhat, "label": Path(path).name,
                       "xlabel": xlabel, "fit": fit})
    return prediction_figure(panels, kind=kind, ylabel=records[0].output_column)

"""``narmax report``: one self-contained HTML report of a fit JSON or a model file (and ``fit --report``)."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Any

import click

from .data_options import DataOptions, data_options
from .output import Outputs, echo_warnings

__all__ = ["report", "fit_report_html", "data_options_dict"]

REPORT_SUFFIXES = (".html", ".htm")


def data_options_dict(data: DataOptions) -> dict[str, Any]:
    """The data options of a fit as recorded in its provenance (enough to read the records again).

    Parameters
    ----------
    data : DataOptions
        The options.

    Returns
    -------
    dict
    """
    return {"inputs": data.inputs, "output": data.output, "columns": data.columns, "split": data.split,
            "decimate": data.decimate, "remove_mean": data.remove_mean,
            "validation_inputs": data.validation_inputs, "validation_output": data.validation_output}


def fit_report_html(result: dict[str, Any], model: Any, identification: list[Any], validation: list[Any] | None,
                    paths: tuple[str, ...], data: DataOptions, offset: int) -> str:
    """The report of a fit just made by ``narmax fit`` (its records are in memory).

    Parameters
    ----------
    result : dict
        The fit JSON.
    model : NarmaxModel
        The fitted model.
    identification : list of Record
        The identification records, one per DATA file.
    validation : list of Record or None
        The validation records (one per --validation file, or the part of each DATA file after --split).
    paths : tuple of str
        The identification data files.
    data : DataOptions
        The data options.
    offset : int
        First sample of the validation records in their files (``--split``), else 0.

    Returns
    -------
    str
    """
    from ..report import DataSet, build_report

    ident = DataSet("identification", list(identification), list(paths))
    val = []
    if validation:
        names = list(data.validation) if data.validation else [f"{p} (after --split {offset})" for p in paths]
        val = [DataSet("validation", list(validation), names, [offset] * len(validation))]
    files = [dict(f, state="read") for f in result.get("provenance", {}).get("data", [])]
    return build_report(model, fit=result, identification=ident, validation=val, files=files)


def _reload(fit: dict[str, Any]) -> tuple[Any, list[Any], list[dict[str, Any]], list[str], list[str]]:
    """The identification (and recorded validation) records of a fit JSON, read again where they still are.

    Returns the identification DataSet (or None), the validation DataSets, the files with their state, what is
    missing and the warnings.
    """
    from ..errors import NarmaxError
    from ..report import DataSet, check_data_file

    prov = fit.get("provenance")
    if not isinstance(prov, dict) or not prov.get("data"):
        return None, [], [], ["The identification data: this fit JSON does not record its data files (written by an "
                              "older narmax, or by the Python API); give them with --data to see plots and tests."], []
    options = dict(prov.get("data_options") or {})
    files, missing, warnings = [], [], []
    located: dict[str, list[str]] = {"identification": [], "validation": []}
    for entry in prov["data"]:
        where, state = check_data_file(entry)
        files.append(dict(entry, state=state))
        role = entry.get("role", "identification")
        if state == "missing":
            missing.append(f"The {role} data: {entry.get('path')!r} is no longer there (its plots, fits and "
                           f"residual tests are left out).")
            continue
        if state == "changed":
            warnings.append(f"{role} data {entry.get('path')!r} changed since the fit (SHA-256 differs); the report "
                            "shows its current contents")
        located.setdefault(role, []).append(where)
    try:
        data = DataOptions(inputs=options.get("inputs"), output=options.get("output"), columns=options.get("columns"),
                           split=options.get("split"), decimate=int(options.get("decimate") or 1),
                           remove_mean=bool(options.get("remove_mean")))
    except TypeError:
        return None, [], files, ["The data: the fit JSON's data options cannot be read."], warnings
    ident, val = None, []
    try:
        if located["identification"]:
            paths = located["identification"]
            if data.split is not None:
                loaded = data.load(paths)
                ident = DataSet("identification", list(loaded.identification), list(paths))
                val.append(DataSet("validation", list(loaded.validation or []),
                                   [f"{p} (after --split {data.split})" for p in paths], [data.split] * len(paths)))
            else:
                plain = dataclasses.replace(data, split=None)
                ident = DataSet("identification", [plain.load(p).identification[0] for p in paths], list(paths))
        plain = dataclasses.replace(data, split=None,
                                    inputs=options.get("validation_inputs") or data.inputs,
                                    output=options.get("validation_output") or data.output)
        for p in located["validation"]:
            val.append(DataSet("validation", [plain.load(p).identification[0]], [p]))
    except (NarmaxError, click.ClickException, OSError) as exc:
        text = exc.format_message() if isinstance(exc, click.ClickException) else str(exc)
        missing.append(f"The recorded data could not be read again ({text}).")
        return None, [], files, missing, warnings
    return ident, val, files, missing, warnings


@click.command("report")
@click.argument("source", metavar="FIT_OR_MODEL.json", type=click.Path(dir_okay=False))
@click.option("--data", "data_paths", multiple=True, type=click.Path(dir_okay=False), metavar="VAL",
              help="Validation data file (repeat for several records); --input/--output default to the model's "
                   "columns.")
@data_options(columns_required=False, validation=False)
@click.option("--out", "out_path", required=True, type=click.Path(dir_okay=False), help="Write the HTML report here.")
def report(source: str, data_paths: tuple[str, ...], data: DataOptions, out_path: str) -> None:
    """Write one self-contained HTML report of a fit JSON (narmax fit --json) or a model file.

    The report holds the equation, the coefficient table, the detection history, free-run and one-step plots
    against the measured output on the identification data (read again from the files the fit JSON records,
    checked by SHA-256) and on every --data file, the residual correlation tests, the bootstrap distributions of
    a bootstrap fit and the provenance.  Figures are embedded: the file needs no network access.  What cannot be
    shown (a data file that is gone) is listed at the top of the report.
    """
    from ..model import NarmaxModel
    from ..report import DataSet, build_report

    outputs = Outputs(inputs={"FIT_OR_MODEL.json": source} | {f"--data {p}": p for p in data_paths})
    outputs.file("--out", out_path, suffixes=REPORT_SUFFIXES)
    outputs.check()
    model = NarmaxModel.load(source)
    payload = json.loads(Path(source).read_text(encoding="utf-8"))
    fit = payload if "format" not in payload else None
    ident, validation, files, missing, warnings = _reload(fit) if fit is not None else (None, [], [], [], [])
    if data_paths:
        from .model_data import load_records

        options = dataclasses.replace(data, inputs=data.inputs or ",".join(model.input_columns),
                                      output=data.output or model.output_column)
        records = load_records(model, data_paths, options, need_output=True)
        for p, r in zip(data_paths, records, strict=True):
            if r.n_samples - model.max_lag < 2:
                raise click.ClickException(f"--data {p!r} leaves {r.n_samples - model.max_lag} sample(s) after the "
                                           f"model's warm-up of {model.max_lag}: too short to plot and score")
        validation.append(DataSet("validation", records, list(data_paths)))
        files += [{"role": "validation (--data)", "path": p, "bytes": Path(p).stat().st_size,
                   "sha256": _sha(p), "state": "read"} for p in data_paths]
    elif fit is None:
        missing.append("Plots and residual tests: a model file records no data; give --data FILE to see them.")
    echo_warnings(warnings + [f"not shown: {m}" for m in missing])
    html = build_report(model, fit=fit, identification=ident, validation=validation, files=files,
                        missing=missing + [f"Warning: {w}." for w in warnings], source=source)
    with outputs:
        outputs.text("--out", html)
    click.echo(f"report: {out_path}")


def _sha(path: str) -> str:
    from ..report import file_sha256

    return file_sha256(path)

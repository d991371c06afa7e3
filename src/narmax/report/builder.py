"""The self-contained HTML report of a fit or a model (Jinja2 template, figures embedded as base64 PNG)."""

from __future__ import annotations

import base64
import datetime as _dt
import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cache
from typing import Any

import numpy as np

from .._version import __version__
from ..display import ESTIMATOR_NAMES, INTERVAL_NAMES, coefficient_rows, format_number, interval_labels
from ..figures import bootstrap_figure, figure_png, history_figure, prediction_figure, residual_tests_figure
from ..metrics import FIT_KEYS, nrmse_fit, vaf

__all__ = ["DataSet", "build_report"]

_FIT_LABELS = {
    "one_step_vaf": "one-step VAF",
    "free_run_vaf": "free-run VAF",
    "one_step_nrmse_fit": "one-step NRMSE fit",
    "free_run_nrmse_fit": "free-run NRMSE fit",
}

_TEST_NAMES = {
    "phi_ee": "φεε(τ) (τ ≠ 0)",
    "phi_ue": "φuε(τ)",
    "phi_u2e": "φu²'ε(τ)",
    "phi_u2e2": "φu²'ε²(τ)",
    "phi_e_eu": "φε(εu)(τ) (τ ≥ 0)",
}


@dataclass
class DataSet:
    """Records shown in the report under one heading.

    Parameters
    ----------
    role : str
        ``"identification"`` or ``"validation"`` (the heading).
    records : list of Record
        The records.
    files : list of str
        Where they came from (one per record; shown in the panel titles).
    offsets : list of int, optional
        Number of the first sample of each record in its file (e.g. the ``--split`` value).
    """

    role: str
    records: list[Any]
    files: list[str]
    offsets: list[int] = field(default_factory=list)


@cache
def _environment() -> Any:
    import jinja2

    return jinja2.Environment(
        loader=jinja2.PackageLoader("narmax.report", "templates"),
        autoescape=jinja2.select_autoescape(["html", "j2"]),
        undefined=jinja2.StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
    )


def _png(fig: Any) -> str:
    """A data URI of the figure as PNG."""
    return "data:image/png;base64," + base64.b64encode(figure_png(fig, dpi=100)).decode("ascii")


def _time(record: Any, offset: int) -> tuple[np.ndarray, str]:
    t = np.arange(offset, offset + record.n_samples, dtype=float)
    if record.fs:
        return t / float(record.fs), "time (s)"
    return t, "sample"


def _short(name: str) -> str:
    """A file name for a panel title: its last component (with a ``(after --split N)`` note kept)."""
    path, sep, note = name.partition(" (")
    return os.path.basename(path) + (sep + note if sep else "")


def _dataset_section(model: Any, ds: DataSet) -> dict[str, Any]:
    """Figures and tables of one data set: free run and one-step over measured, residual tests."""
    offsets = ds.offsets or [0] * len(ds.records)
    preds = [model.evaluate(r) for r in ds.records]
    figures = []
    kinds = (("free_run", "free-run simulation (initial state estimated)"), ("one_step", "one-step prediction"))
    for kind, what in kinds:
        panels = []
        for r, p, name, off in zip(ds.records, preds, ds.files, offsets, strict=True):
            zhat = p.free_run if kind == "free_run" else p.one_step
            t, xlabel = _time(r, off)
            panels.append({"t": t, "measured": r.z, "predicted": zhat, "label": _short(name), "xlabel": xlabel,
                           "fit": {"vaf": vaf(r.z, zhat), "nrmse_fit": nrmse_fit(r.z, zhat)}})
        longest = max(r.n_samples for r in ds.records)
        fig = prediction_figure(panels, kind=kind, ylabel=ds.records[0].output_column, max_panels=6,
                                zoom=min(400, longest // 5) if longest > 1200 else None,
                                title=f"{ds.role} data: {what} over measured output")
        figures.append({"src": _png(fig), "alt": f"{ds.role}: {what} over measured output"})
    tests = model.residual_tests(ds.records)
    fig = residual_tests_figure(tests, title=f"{ds.role} data: residual correlation tests (shaded: 95 % band)")
    fit = model.fit_metrics(ds.records)
    return {
        "role": ds.role,
        "files": ds.files,
        "n_samples": int(sum(r.n_samples for r in ds.records)),
        "fit_rows": [{"label": _FIT_LABELS[k], "value": format_number(fit[k], 4)} for k in FIT_KEYS],
        "figures": figures,
        "tests_figure": {"src": _png(fig), "alt": f"{ds.role}: residual correlation tests"},
        "tests": [{"name": _TEST_NAMES.get(t.name, t.name), "outside": f"{100 * t.fraction_outside:.0f} %",
                   "band": format_number(t.band, 3), "verdict": "pass" if t.passed else "fail"} for t in tests],
        "tests_passed": sum(t.passed for t in tests),
        "first_input": model.input_columns[0] if model.n_inputs > 1 else "",
        "n_tests": len(tests),
    }


def _history_rows(history: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    rows = []
    for h in history:
        action = str(h.get("action", ""))
        terms = h.get("removed") if action == "remove" else h.get("added")
        stat = h.get("statistic")
        if isinstance(stat, list):
            stat_text = ", ".join(format_number(v, 4) for v in stat)
        else:
            stat_text = format_number(stat, 4) if stat is not None else "—"
        threshold = h.get("threshold")
        rows.append({"step": h.get("step", ""), "action": action, "terms": ", ".join(terms or []) or "—",
                     "statistic_name": h.get("statistic_name") or "—", "statistic": stat_text,
                     "threshold": format_number(threshold, 4) if threshold is not None else "",
                     "n_terms": h.get("n_terms", "")})
    return rows


def _settings(fit: dict[str, Any]) -> list[tuple[str, str]]:
    """The detection's settings as (name, value) rows."""
    rows = [("method", str(fit.get("method"))), ("significance level α", format_number(fit.get("alpha")))]
    if str(fit.get("method", "")).endswith("bootstrap"):
        rows.append(("bootstrap replicates B", str(fit.get("n_bootstrap"))))
    rows.append(("seed", str(fit.get("seed"))))
    rows.append(("candidate spec", str(fit.get("candidates_spec", "—"))))
    if fit.get("candidates") is not None:
        rows.append(("candidate terms", str(len(fit["candidates"]))))
    info = fit.get("selection_info") or {}
    for key in sorted(info):
        if key in ("method", "alpha", "warnings", "seed"):
            continue
        value = info[key]
        if isinstance(value, float):
            value = format_number(value)
        elif isinstance(value, list):
            value = ", ".join(str(v) for v in value) or "—"
        rows.append((_SETTING_LABELS.get(key, key.replace("_", " ")), str(value)))
    return rows


#: Clearer names of some selection_info keys in the settings table.
_SETTING_LABELS = {
    "interval": "bootstrap decision rule",
    "n_tested": "candidates tested",
    "per_term_alpha": "per-term level",
    "per_term_alpha_in": "per-term level to enter",
    "per_term_alpha_out": "per-term level to stay",
    "correction": "multiple-testing correction",
    "estimator": "estimator of the final model",
}


def _stored_fits(fit: dict[str, Any]) -> list[dict[str, Any]]:
    rows = []
    for key, role in (("fit", "identification"), ("validation_fit", "validation")):
        stored = fit.get(key)
        if isinstance(stored, dict):
            rows.append({"role": role, "figures": [format_number(stored.get(k), 4) for k in FIT_KEYS],
                         "initial": stored.get("initial", "—")})
    return rows


def _bootstrap_section(model: Any, fit: dict[str, Any] | None) -> dict[str, Any] | None:
    boot = (fit or {}).get("bootstrap_replicates")
    if not isinstance(boot, dict) or not boot.get("values"):
        return None
    values = np.array([[np.nan if v is None else v for v in row] for row in boot["values"]], dtype=float)
    terms = list(boot.get("terms") or model.term_names)
    if values.shape[0] != len(terms) or terms != model.term_names:
        return None
    theta = model.coefficients
    note = ""
    if model.interval != "bootstrap_percentile":
        note = (f"The model was re-estimated ({model.estimator}) after the detection; the replicates are those of "
                f"the {boot.get('estimator', 'one-step')} fit the decisions were taken on, and the intervals of the "
                "table are t intervals of the re-estimate.")
    lo = model.ci_low if model.interval == "bootstrap_percentile" else None
    hi = model.ci_high if model.interval == "bootstrap_percentile" else None
    centre = np.nanmean(values, axis=1) if note else theta
    fig = bootstrap_figure(terms, values, centre, ci_low=lo, ci_high=hi)
    return {"figure": {"src": _png(fig), "alt": "bootstrap distributions of the kept coefficients"},
            "n_bootstrap": values.shape[1], "note": note}


def build_report(
    model: Any,
    *,
    fit: dict[str, Any] | None = None,
    identification: DataSet | None = None,
    validation: Sequence[DataSet] = (),
    files: Sequence[dict[str, Any]] = (),
    missing: Sequence[str] = (),
    source: str | None = None,
) -> str:
    """The HTML report of a model and (optionally) its fit: one self-contained file.

    Parameters
    ----------
    model : NarmaxModel
        The model.
    fit : dict, optional
        The ``narmax fit --json`` result (method, settings, history, stored fits, replicates, provenance).
    identification : DataSet, optional
        The identification records (when they could be read).
    validation : sequence of DataSet
        Validation records.
    files : sequence of dict
        The data files of the provenance with their state: ``role``, ``path``, ``sha256``, ``bytes``, ``state``
        (``unchanged``, ``changed``, ``missing`` or ``read``).
    missing : sequence of str
        What could not be shown, and why (one sentence each).
    source : str, optional
        The file the report was made from.

    Returns
    -------
    str
        The HTML text (figures embedded as base64 PNG; no external resource).
    """
    n_boot = (fit or {}).get("n_bootstrap") if str((fit or {}).get("method", "")).endswith("bootstrap") else None
    rows, names = coefficient_rows(model.term_names, model.coefficients, model.std_errors, model.ci_low,
                                   model.ci_high, _statistics(model), n_boot or model.info.get("n_bootstrap"))
    lo, hi = interval_labels(model.alpha)
    fit = fit or None
    missing = list(missing)
    detection = None
    if fit is not None:
        history = list(fit.get("history") or [])
        n_cand = len(fit["candidates"]) if fit.get("candidates") is not None else None
        fig = history_figure(history, n_candidates=n_cand, title=f"{fit.get('method')}: structure detection history")
        detection = {"settings": _settings(fit), "history": _history_rows(history),
                     "figure": {"src": _png(fig), "alt": "structure detection history"},
                     "stored_fits": _stored_fits(fit), "warnings": list(fit.get("warnings") or []),
                     "stability": fit.get("stability"), "elapsed_s": fit.get("elapsed_s")}
    else:
        missing.append("The detection history and settings: a model file does not hold them (make the report from "
                       "the `narmax fit --json` file to see them).")
    sections = []
    if identification is not None:
        sections.append(_dataset_section(model, identification))
    for ds in validation:
        sections.append(_dataset_section(model, ds))
    bootstrap = _bootstrap_section(model, fit)
    if bootstrap is None and fit is not None and str(fit.get("method", "")).endswith("bootstrap"):
        missing.append("The bootstrap distributions: this fit JSON holds no replicates (written by an older narmax).")
    provenance = (fit or {}).get("provenance") or {}
    info = model.info or {}
    return _environment().get_template("report.html.j2").render(
        title=f"NARMAX model of {model.output_column}",
        generated=_dt.datetime.now(_dt.UTC).strftime("%Y-%m-%d %H:%M UTC"),
        version=__version__,
        source=source,
        model={
            "n_terms": model.n_terms, "output": model.output_column, "inputs": ", ".join(model.input_columns),
            "symbolic": model.equation(symbolic=True).split(" "), "numeric": model.equation().split(" "),
            "symbols": [{"symbol": f"θ{i}", "term": t, "value": format_number(c, 6)}
                        for i, (t, c) in enumerate(zip(model.term_names, model.coefficients, strict=True))],
            "estimator": ESTIMATOR_NAMES.get(model.estimator or "", model.estimator or "unknown"),
            "interval": INTERVAL_NAMES.get(model.interval, model.interval),
            "level": f"{100 * (1 - model.alpha):g}", "sigma2": format_number(model.sigma2), "dof": model.dof,
            "method": (fit or {}).get("method") or info.get("method") or "unknown",
            "max_lag": model.max_lag,
        },
        rows=rows, stat_names=names, lo_label=lo, hi_label=hi,
        detection=detection, sections=sections, bootstrap=bootstrap,
        provenance={"files": list(files), "candidates_spec": provenance.get("candidates_spec")
                    or (fit or {}).get("candidates_spec"), "seed": provenance.get("seed", (fit or {}).get("seed")),
                    "version": provenance.get("narmax_version"), "options": provenance.get("data_options")},
        missing=missing,
    )


def _statistics(model: Any) -> dict[str, Any]:
    st = model.stats()
    if st is not None:
        return {"t": st.t_values, "p": st.p_values}
    return dict(model.statistics or {})

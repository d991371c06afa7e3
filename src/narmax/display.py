"""HTML display of models and selection results in notebooks (``_repr_html_``), from Jinja2 templates.

:func:`model_html` renders a :class:`~narmax.NarmaxModel` (the equation as the paper's Eq. 23, the numeric
equation, the coefficient table with the estimator and the kind of interval), :func:`selection_html` a
:class:`~narmax.selection.SelectionResult` (the same table and its detection history).  Both take the
objects duck-typed, so this module sits below the model and the selection in the layers.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from functools import cache
from typing import Any

__all__ = ["model_html", "selection_html", "coefficient_rows", "format_number", "INTERVAL_NAMES", "environment"]

#: How each kind of interval is named in reports.
INTERVAL_NAMES = {"t": "Student t", "bootstrap_percentile": "bootstrap percentile"}

#: How each estimator is named in reports.
ESTIMATOR_NAMES = {
    "ls": "least squares (no noise terms)",
    "els": "extended least squares",
    "pem": "prediction error (Gauss-Newton)",
    "simulation": "simulation error (Levenberg-Marquardt)",
}

_STYLE = """
.narmax-display table { border-collapse: collapse; font-size: 0.9em; }
.narmax-display th, .narmax-display td { padding: 2px 8px; text-align: right; border-bottom: 1px solid #ddd; }
.narmax-display td.term, .narmax-display th.term { text-align: left; font-family: monospace; }
.narmax-display code { white-space: pre-wrap; }
"""

_TABLE = """
<table class="narmax-coefficients">
<thead><tr><th class="term">term</th><th>estimate</th><th>std. error</th>
<th>{{ lo_label }}</th><th>{{ hi_label }}</th>{% for name in stat_names %}<th>{{ name }}</th>{% endfor %}</tr></thead>
<tbody>
{% for row in rows %}<tr><td class="term">{{ row.term }}</td><td>{{ row.estimate }}</td><td>{{ row.std_error }}</td>
<td>{{ row.ci_low }}</td><td>{{ row.ci_high }}</td>{% for v in row.stats %}<td>{{ v }}</td>{% endfor %}</tr>
{% endfor %}</tbody>
</table>
"""

_MODEL = """<div class="narmax-display"><style>{{ style }}</style>
<p><b>NARMAX model</b>: {{ n_terms }} term(s); output {{ output }}, input(s) {{ inputs }};
estimator: {{ estimator }}; intervals: {{ level }} % {{ interval }}{% if method %}; method {{ method }}{% endif %}.</p>
<p>Structure (the paper's Eq. 23): <code>{{ symbolic }}</code></p>
<p>Estimated: <code>{{ numeric }}</code></p>
""" + _TABLE + """
<p>σ̂² = {{ sigma2 }}, residual degrees of freedom {{ dof }}.</p></div>"""

_SELECTION = """<div class="narmax-display"><style>{{ style }}</style>
<p><b>Structure detection</b>: method {{ method }}, {{ n_terms }} term(s) kept{% if n_candidates %} of
{{ n_candidates }} candidates{% endif %}; estimator: {{ estimator }}; intervals: {{ interval }}.</p>
""" + _TABLE + """
{% if history %}<table class="narmax-history"><thead><tr><th>step</th><th class="term">action</th>
<th class="term">terms</th><th class="term">statistic</th><th>terms left</th></tr></thead><tbody>
{% for h in history %}<tr><td>{{ h.step }}</td><td class="term">{{ h.action }}</td><td class="term">{{ h.terms }}</td>
<td class="term">{{ h.statistic }}</td><td>{{ h.n_terms }}</td></tr>
{% endfor %}</tbody></table>{% endif %}</div>"""


@cache
def environment() -> Any:
    """The Jinja2 environment of the notebook HTML (autoescaping on).

    Returns
    -------
    jinja2.Environment
    """
    import jinja2

    return jinja2.Environment(
        loader=jinja2.DictLoader({"model.html.j2": _MODEL, "selection.html.j2": _SELECTION}),
        autoescape=True,
        undefined=jinja2.StrictUndefined,
        trim_blocks=True,
        lstrip_blocks=True,
    )


def format_number(value: Any, digits: int = 5) -> str:
    """A number for a table: ``digits`` significant digits, ``—`` for None or NaN.

    Parameters
    ----------
    value : float or None
        The number.
    digits : int, default 5
        Significant digits.

    Returns
    -------
    str
    """
    if value is None:
        return "—"
    try:
        v = float(value)
    except (TypeError, ValueError):
        return str(value)
    if math.isnan(v):
        return "—"
    return f"{v:.{digits}g}"


def coefficient_rows(
    terms: Sequence[str],
    coefficients: Sequence[float],
    std_errors: Sequence[float] | None,
    ci_low: Sequence[float] | None,
    ci_high: Sequence[float] | None,
    statistics: dict[str, Sequence[Any]] | None,
    n_bootstrap: int | None = None,
) -> tuple[list[dict[str, Any]], list[str]]:
    """Rows of the coefficient table and the names of the statistic columns.

    Parameters
    ----------
    terms : sequence of str
        Term names.
    coefficients, std_errors, ci_low, ci_high : sequences of float
        Per term (the last three may be None).
    statistics : dict of str to sequence, optional
        Per-term statistics of the detection (``t``, ``p_value``, ``boot_z``, ``asl`` …; ``order`` and
        ``boot_mean`` are left out).
    n_bootstrap : int, optional
        Replicates B of a bootstrap fit: an achieved significance level of 0 (no replicate crossed zero) is
        shown as ``< 1/B``.

    Returns
    -------
    rows : list of dict
        ``term``, ``estimate``, ``std_error``, ``ci_low``, ``ci_high`` (formatted text) and ``stats``.
    names : list of str
        The statistic columns.
    """
    stats = {k: v for k, v in (statistics or {}).items() if k not in ("order", "boot_mean")}
    names = list(stats)
    rows = []
    for i, term in enumerate(terms):
        rows.append({
            "term": str(term),
            "estimate": format_number(coefficients[i], 6),
            "std_error": format_number(None if std_errors is None else std_errors[i]),
            "ci_low": format_number(None if ci_low is None else ci_low[i]),
            "ci_high": format_number(None if ci_high is None else ci_high[i]),
            "stats": [_stat_text(k, stats[k][i], n_bootstrap) for k in names],
        })
    return rows, names


def _stat_text(name: str, value: Any, n_bootstrap: int | None) -> str:
    if name == "asl" and n_bootstrap and value is not None and float(value) == 0.0:
        return f"< {format_number(1 / n_bootstrap, 2)}"
    return format_number(value, 4)


def interval_labels(alpha: float) -> tuple[str, str]:
    """Column headers of the interval bounds (``2.5 %``, ``97.5 %`` for alpha = 0.05).

    Parameters
    ----------
    alpha : float
        Level of the interval.

    Returns
    -------
    tuple of str
    """
    return f"{100 * alpha / 2:g} %", f"{100 * (1 - alpha / 2):g} %"


def model_html(model: Any) -> str:
    """The notebook HTML of a :class:`~narmax.NarmaxModel`.

    Parameters
    ----------
    model : NarmaxModel
        The model.

    Returns
    -------
    str
    """
    rows, names = coefficient_rows(model.term_names, model.coefficients, model.std_errors, model.ci_low,
                                   model.ci_high, _model_statistics(model), model.info.get("n_bootstrap"))
    lo, hi = interval_labels(model.alpha)
    return environment().get_template("model.html.j2").render(
        style=_STYLE, n_terms=model.n_terms, output=model.output_column, inputs=", ".join(model.input_columns),
        estimator=ESTIMATOR_NAMES.get(model.estimator or "", model.estimator or "unknown"),
        level=f"{100 * (1 - model.alpha):g}", interval=INTERVAL_NAMES.get(model.interval, model.interval),
        method=model.info.get("method"), symbolic=model.equation(symbolic=True), numeric=model.equation(),
        rows=rows, stat_names=names, lo_label=lo, hi_label=hi, sigma2=format_number(model.sigma2), dof=model.dof,
    )


def _model_statistics(model: Any) -> dict[str, Any]:
    """t and p of a t-interval model, else the detection's own statistics."""
    st = model.stats()
    if st is not None:
        return {"t": st.t_values, "p": st.p_values}
    return dict(model.statistics or {})


def selection_html(result: Any) -> str:
    """The notebook HTML of a :class:`~narmax.selection.SelectionResult`.

    Parameters
    ----------
    result : SelectionResult
        The result.

    Returns
    -------
    str
    """
    alpha = result.info.alpha if result.info.alpha is not None else 0.05
    rows, names = coefficient_rows(result._names(), result.fit.theta, result.std_errors, result.ci_low,
                                   result.ci_high, result.statistics, result.info.details.get("n_bootstrap"))
    lo, hi = interval_labels(alpha)
    history = []
    for h in result.history:
        terms = h.removed if h.action == "remove" else h.added
        stat = h.statistic
        if isinstance(stat, list):
            stat_text = ", ".join(format_number(v, 4) for v in stat)
        else:
            stat_text = format_number(stat, 4) if stat is not None else "—"
        history.append({"step": h.step, "action": h.action, "terms": ", ".join(terms),
                        "statistic": f"{h.statistic_name} {stat_text}" if h.statistic_name else stat_text,
                        "n_terms": h.n_terms})
    return environment().get_template("selection.html.j2").render(
        style=_STYLE, method=result.method, n_terms=result.n_terms, n_candidates=result.n_candidates,
        estimator=ESTIMATOR_NAMES.get(result.estimator, result.estimator),
        interval=INTERVAL_NAMES.get(result.interval, result.interval), rows=rows, stat_names=names,
        lo_label=lo, hi_label=hi, history=history,
    )

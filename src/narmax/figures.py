"""Figures as matplotlib :class:`~matplotlib.figure.Figure` objects (for notebooks, the HTML report, the CLI).

Every function draws on its own figure with the Agg canvas (pyplot and the global backend are never
touched) and returns it; :mod:`narmax.plots` writes figures to files, :mod:`narmax.report` embeds them in
HTML.  The functions take plain arrays and sequences, so that the model and the selection result (lower
layers than :mod:`narmax.plots`) can draw themselves with them.

====================================  ===================================================================
:func:`new_figure`                     an empty figure on the Agg canvas
:func:`prediction_figure`              model output over measured output, one panel per record
:func:`residual_tests_figure`          Billings' correlation tests with their 95 % bands
:func:`history_figure`                 model size and decision statistic over the detection's steps
:func:`bootstrap_figure`               bootstrap distributions of the kept coefficients
:func:`figure_png`                     a figure as PNG bytes
====================================  ===================================================================
"""

from __future__ import annotations

import io
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from .errors import ParameterError

__all__ = [
    "new_figure",
    "prediction_figure",
    "residual_tests_figure",
    "history_figure",
    "bootstrap_figure",
    "figure_png",
    "TEST_TITLES",
]

MEASURED = {"color": "0.25", "lw": 0.8}
PREDICTED = {"color": "tab:red", "lw": 0.9}

#: Mathtext titles of the residual correlation tests of :func:`narmax.metrics.correlation_tests`.
TEST_TITLES = {
    "phi_ee": r"$\phi_{\varepsilon\varepsilon}(\tau)$",
    "phi_ue": r"$\phi_{u\varepsilon}(\tau)$",
    "phi_u2e": r"$\phi_{u^{2\prime}\varepsilon}(\tau)$",
    "phi_u2e2": r"$\phi_{u^{2\prime}\varepsilon^{2}}(\tau)$",
    "phi_e_eu": r"$\phi_{\varepsilon(\varepsilon u)}(\tau)$",
}

_KIND_LABELS = {"free_run": "free-run simulation", "one_step": "one-step prediction"}


def new_figure(width: float, height: float, layout: str | None = "constrained") -> Any:
    """An empty figure of ``width`` × ``height`` inches on the Agg canvas.

    Parameters
    ----------
    width, height : float
        Size in inches.
    layout : str or None, default "constrained"
        Matplotlib layout engine (None: place the axes with ``subplots_adjust``; much faster for many panels).

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), layout=layout)
    FigureCanvasAgg(fig)
    return fig


def figure_png(fig: Any, dpi: int = 110) -> bytes:
    """The figure as PNG bytes.

    Parameters
    ----------
    fig : matplotlib.figure.Figure
        The figure.
    dpi : int, default 110
        Resolution.

    Returns
    -------
    bytes
    """
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi)
    return buf.getvalue()


def prediction_figure(
    panels: Sequence[Mapping[str, Any]],
    *,
    kind: str = "free_run",
    title: str | None = None,
    ylabel: str = "output",
    max_panels: int = 4,
    zoom: int | None = None,
) -> Any:
    """Model output over measured output, one panel per record.

    Parameters
    ----------
    panels : sequence of mapping
        One per record: ``t`` (time axis), ``measured`` (may be None: no measured output), ``predicted``,
        and optionally ``label`` (panel title), ``xlabel`` and ``fit`` (a dict of the labelled percent
        fits, shown in the panel title: ``vaf`` and ``nrmse_fit`` of this kind).
    kind : {"free_run", "one_step"}, default "free_run"
        What ``predicted`` is, for the legend.
    title : str, optional
        Figure title.
    ylabel : str, default "output"
        Label of the y axes.
    max_panels : int, default 4
        Records drawn at most (the rest are named in the title).
    zoom : int, optional
        Also draw, right of each record, its middle ``zoom`` samples (for records much longer than that).

    Returns
    -------
    matplotlib.figure.Figure
    """
    panels = list(panels)
    if not panels:
        raise ParameterError("no records to plot")
    shown = panels[:max_panels]
    fig = new_figure(10, 2.2 + 2.0 * len(shown))
    if zoom:
        grid = np.atleast_2d(fig.subplots(len(shown), 2, gridspec_kw={"width_ratios": [2.2, 1]}))
        axes, zooms = grid[:, 0], grid[:, 1]
    else:
        axes, zooms = np.atleast_1d(fig.subplots(len(shown), 1)).ravel(), [None] * len(shown)
    for ax, ax_zoom, p in zip(axes, zooms, shown, strict=True):
        t = np.asarray(p["t"], dtype=float)
        measured = None if p.get("measured") is None else np.asarray(p["measured"], dtype=float)
        predicted = np.asarray(p["predicted"], dtype=float)
        if measured is not None:
            ax.plot(t, measured, label="measured", **MEASURED)
        ax.plot(t, predicted, label=_KIND_LABELS.get(kind, kind), **PREDICTED)
        if ax_zoom is not None:
            width = max(2, min(int(zoom), t.size))
            w = slice((t.size - width) // 2, (t.size - width) // 2 + width)
            ax.axvspan(t[w][0], t[w][-1], color="tab:orange", alpha=0.15, lw=0)
            if measured is not None:
                ax_zoom.plot(t[w], measured[w], **MEASURED)
            ax_zoom.plot(t[w], predicted[w], **PREDICTED)
            ax_zoom.set(xlabel=p.get("xlabel", "sample"), title=f"middle {width} samples (shaded)")
            ax_zoom.set_xlim(t[w][0], t[w][-1])
            ax_zoom.grid(alpha=0.3)
        text = str(p.get("label") or "")
        fit = p.get("fit")
        if fit:
            figures = [f"{name} {fit[key]:.1f} %" for key, name in (("vaf", "VAF"), ("nrmse_fit", "NRMSE fit"))
                       if key in fit and fit[key] is not None and math.isfinite(fit[key])]
            if figures:
                text = f"{text} ({', '.join(figures)})" if text else ", ".join(figures)
        ax.set(xlabel=p.get("xlabel", "sample"), ylabel=ylabel, title=text)
        if t.size > 1:
            ax.set_xlim(t[0], t[-1])
        ax.grid(alpha=0.3)
        ax.legend(loc="upper right", fontsize="small")
    heading = title or f"{_KIND_LABELS.get(kind, kind)} over measured output"
    if len(panels) > len(shown):
        heading += f" (first {len(shown)} of {len(panels)} records)"
    fig.suptitle(heading)
    return fig


def residual_tests_figure(tests: Sequence[Any], *, title: str | None = None) -> Any:
    """Billings' residual correlation tests, one panel each, with their confidence bands.

    Parameters
    ----------
    tests : sequence of CorrelationTest
        From :func:`narmax.metrics.correlation_tests` (attributes ``name``, ``lags``, ``values``, ``band``,
        ``passed``, ``fraction_outside``, ``ignore_zero_lag``).
    title : str, optional
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
    """
    tests = list(tests)
    if not tests:
        raise ParameterError("no correlation tests to plot")
    n = len(tests)
    cols = min(3, n)
    rows = math.ceil(n / cols)
    fig = new_figure(4.0 * cols, 2.9 * rows)
    axes = np.atleast_1d(fig.subplots(rows, cols)).ravel()
    for ax, test in zip(axes, tests, strict=False):
        lags = np.asarray(test.lags)
        vals = np.asarray(test.values, dtype=float)
        shown = vals.copy()
        if getattr(test, "ignore_zero_lag", False):
            shown[lags == 0] = np.nan  # φ_εε(0) = 1 by definition
        ax.vlines(lags, 0, np.nan_to_num(shown), color="tab:blue", lw=1.2)
        ax.plot(lags, shown, "o", ms=2.5, color="tab:blue")
        ax.axhspan(-test.band, test.band, color="tab:orange", alpha=0.18, lw=0)
        ax.axhline(test.band, color="tab:orange", lw=0.9, ls="--")
        ax.axhline(-test.band, color="tab:orange", lw=0.9, ls="--")
        ax.axhline(0, color="0.3", lw=0.6)
        verdict = "pass" if test.passed else "fail"
        ax.set_title(
            f"{TEST_TITLES.get(test.name, test.name)}: {verdict} ({100 * test.fraction_outside:.0f} % outside)",
            fontsize="medium",
        )
        limit = max(1.2 * float(np.nanmax(np.abs(shown))) if np.isfinite(shown).any() else 0.0, 2.5 * test.band)
        ax.set_ylim(-limit, limit)
        ax.set_xlabel(r"lag $\tau$")
        ax.grid(alpha=0.3)
    for ax in axes[n:]:
        ax.set_visible(False)
    fig.suptitle(title or "residual validity tests (shaded: 95 % confidence band)")
    return fig


def history_figure(history: Sequence[Mapping[str, Any]], *, n_candidates: int | None = None,
                   title: str | None = None) -> Any:
    """The structure detection step by step: model size (upper) and the statistic of each decision (lower).

    Parameters
    ----------
    history : sequence of mapping
        Steps as in the ``history`` of ``narmax fit --json`` (``step``, ``action``, ``removed``, ``added``,
        ``statistic``, ``statistic_name``, ``n_terms``).
    n_candidates : int, optional
        Size of the candidate set, drawn when the history is empty (otherwise the size before the first step
        follows from it: the candidates for a backward method, none for a forward one).
    title : str, optional
        Figure title.

    Returns
    -------
    matplotlib.figure.Figure
    """
    steps = [dict(h) for h in history]
    fig = new_figure(10, 5.0)
    ax_size, ax_stat = fig.subplots(2, 1, sharex=True)
    xs: list[float] = []
    sizes: list[float] = []
    first = steps[0] if steps else None
    if first is None:
        if n_candidates is not None:
            xs.append(0)
            sizes.append(n_candidates)
    elif first.get("action") != "preselect" and first.get("n_terms") is not None:
        # the size before the first step: backward methods start from the candidates, forward ones from none
        xs.append(float(first.get("step", 1)) - 1)
        sizes.append(float(first["n_terms"]) - len(first.get("added") or []) + len(first.get("removed") or []))
    for h in steps:
        xs.append(float(h.get("step", len(xs))))
        sizes.append(float(h.get("n_terms", np.nan)))
    if xs:
        ax_size.step(xs, sizes, where="post", color="tab:blue")
        ax_size.plot(xs, sizes, "o", color="tab:blue", ms=4)
    ax_size.set(ylabel="terms in the model", title="model size after each step")
    ax_size.grid(alpha=0.3)
    names = sorted({str(h.get("statistic_name") or "") for h in steps if h.get("statistic") is not None})
    colours = {"remove": "tab:red", "add": "tab:green"}
    for h in steps:
        stat = h.get("statistic")
        if stat is None:
            continue
        values = [v for v in (stat if isinstance(stat, list) else [stat]) if v is not None]
        x = float(h.get("step", 0))
        ax_stat.plot([x] * len(values), values, "o", ms=4, color=colours.get(str(h.get("action")), "0.4"),
                     alpha=0.8)
    ax_stat.set(xlabel="step", ylabel=" / ".join(names) or "statistic",
                title="statistic of each decision (red: removed terms, green: added)")
    ax_stat.grid(alpha=0.3)
    if not steps:
        ax_stat.text(0.5, 0.5, "no steps (the method made no decisions)", ha="center", va="center",
                     transform=ax_stat.transAxes)
    fig.suptitle(title or "structure detection history")
    return fig


def bootstrap_figure(terms: Sequence[str], replicates: Any, estimates: Sequence[float], *,
                     ci_low: Sequence[float] | None = None, ci_high: Sequence[float] | None = None,
                     title: str | None = None, max_panels: int = 30) -> Any:
    """Histograms of the bootstrap estimates of the kept coefficients with the estimate and the interval.

    Parameters
    ----------
    terms : sequence of str
        Term names, one per row of ``replicates``.
    replicates : array (k, B)
        Bootstrap estimates (NaN: a failed replicate, left out).
    estimates : sequence of float
        The model's coefficients (vertical line).
    ci_low, ci_high : sequence of float, optional
        Interval bounds (shaded).
    title : str, optional
        Figure title.
    max_panels : int, default 30
        Terms drawn at most.

    Returns
    -------
    matplotlib.figure.Figure
    """
    reps = np.asarray(replicates, dtype=float)
    if reps.ndim != 2 or reps.shape[0] != len(terms) or reps.shape[0] == 0:
        raise ParameterError(f"replicates must have one row per term ({len(terms)}), got shape {reps.shape}")
    k = min(reps.shape[0], max_panels)
    cols = min(4, k)
    rows = math.ceil(k / cols)
    height = 2.3 * rows + 0.6
    fig = new_figure(3.1 * cols, height, layout=None)
    fig.subplots_adjust(left=0.05, right=0.98, bottom=0.35 / height, top=1 - 0.6 / height, wspace=0.3,
                        hspace=0.55)
    axes = np.atleast_1d(fig.subplots(rows, cols)).ravel()
    for i, ax in enumerate(axes[:k]):
        row = reps[i][np.isfinite(reps[i])]
        if ci_low is not None and ci_high is not None and np.isfinite(ci_low[i]) and np.isfinite(ci_high[i]):
            ax.axvspan(ci_low[i], ci_high[i], color="tab:orange", alpha=0.2, lw=0)
        if row.size:
            ax.hist(row, bins=max(5, min(30, row.size // 4)), color="tab:blue", alpha=0.75)
        ax.axvline(estimates[i], color="tab:red", lw=1.2)
        span = [v for v in (*row, estimates[i]) if np.isfinite(v)]
        if span and min(span) <= 0.0 <= max(span):  # zero only where it falls among the replicates
            ax.axvline(0.0, color="0.3", lw=0.7, ls=":")
        ax.set_title(str(terms[i]), fontsize="small")
        ax.tick_params(labelsize="x-small")
    for ax in axes[k:]:
        ax.set_visible(False)
    more = f"; first {k} of {reps.shape[0]} terms" if reps.shape[0] > k else ""
    fig.suptitle(title or f"bootstrap distributions (B = {reps.shape[1]}; red: estimate, shaded: interval{more})")
    return fig

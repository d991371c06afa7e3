"""Reports of a study summary: the text table, the CSV tables and the Fig. 3-style figure."""

from __future__ import annotations

import io
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from ...io import atomic_open

__all__ = ["format_table", "rates_csv", "frequencies_csv", "plot_rates"]


def _fmt_pct(x: float) -> str:
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.0f}"


def format_table(summary: Mapping[str, Any]) -> str:
    """Plain-text table: per method, one row per SNR, one ``exact/over/under`` column per N (percent).

    Parameters
    ----------
    summary : mapping
        A study summary.

    Returns
    -------
    str
        The table (ends with a newline).
    """
    cfg = summary["config"]
    ns = cfg["n"]
    out = io.StringIO()
    runs = [r["runs"] for r in summary["rates"]]
    status = "complete" if summary["complete"] else "PARTIAL"
    out.write(
        f"Monte-Carlo study: system {cfg['system']['name']}, {len(cfg['candidates']['terms'])} candidates, "
        f"{len(summary['truth']['terms'])} true terms, alpha {cfg['alpha']:g} ({cfg.get('levels', 'paper')} "
        f"levels), B {cfg['n_bootstrap']}, seed {cfg['seed']}\n"
    )
    out.write(
        f"{summary['tasks']['done']}/{summary['tasks']['total']} realizations ({status}); "
        f"runs per cell {min(runs, default=0)}-{max(runs, default=0)}\n"
    )
    out.write("cells: exact/over/under in % (failed runs, if any, in brackets)\n")
    width = max(10, *(len(f"{n}") + 1 for n in ns))
    head = f"{'method':<11}{'SNR':>7}  " + "".join(f"{n:>{width}}" for n in ns)
    by_key = {(r["method"], r["snr_db"], r["n"]): r for r in summary["rates"]}
    for method in cfg["methods"]:
        out.write(head + "\n")
        for snr in cfg["snr_db"]:
            label = "stated" if snr is None else f"{snr:g} dB"
            cells = []
            for n in ns:
                r = by_key[(method, snr, n)]
                text = f"{_fmt_pct(r['exact'])}/{_fmt_pct(r['over'])}/{_fmt_pct(r['under'])}"
                if r["runs"] and r["failed"]:
                    text += f"[{_fmt_pct(r['failed'])}]"
                cells.append(f"{text:>{width}}")
            out.write(f"{method:<11}{label:>7}  " + "".join(cells) + "\n")
    for w in summary.get("warnings", []):
        out.write(f"warning: {w}\n")
    return out.getvalue()


def _csv_value(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return "" if math.isnan(v) else repr(v)
    return str(v)


def rates_csv(summary: Mapping[str, Any]) -> str:
    """The ``rates`` table as CSV text (header ``method,snr_db,n,runs,exact,over,under,failed,...``).

    Parameters
    ----------
    summary : mapping
        A study summary.

    Returns
    -------
    str
        CSV with one row per method, SNR and N; empty ``snr_db`` means the system's stated noise level.
    """
    cols = ["method", "snr_db", "n", "runs", "exact", "over", "under", "failed", "exact_ci_low", "exact_ci_high",
            "mean_terms"]
    lines = [",".join(cols)]
    for r in summary["rates"]:
        lines.append(",".join(_csv_value(r[c]) for c in cols))
    return "\n".join(lines) + "\n"


def frequencies_csv(summary: Mapping[str, Any]) -> str:
    """Per-term selection frequencies as CSV text (``method,snr_db,n,runs,term,true_term,selected``).

    Parameters
    ----------
    summary : mapping
        A study summary.

    Returns
    -------
    str
        CSV with one row per method, SNR, N and candidate term; ``selected`` in percent of the runs.
    """
    truth = set(summary["truth"]["terms"])
    lines = ["method,snr_db,n,runs,term,true_term,selected"]
    for f in summary["term_frequencies"]:
        for term, pct in f["selected"].items():
            row = [f["method"], f["snr_db"], f["n"], f["runs"], f'"{term}"', int(term in truth), pct]
            lines.append(",".join(_csv_value(v) if not isinstance(v, str) else v for v in row))
    return "\n".join(lines) + "\n"


def plot_rates(summary: Mapping[str, Any], path: str | None = None) -> Any:
    """Fig. 3-style figure: rows exact / over / under, a column per method, a line per SNR, N on the x axis.

    Parameters
    ----------
    summary : mapping
        A study summary.
    path : str or path-like, optional
        Write the figure here (PNG, or any format matplotlib infers from the suffix), atomically.

    Returns
    -------
    matplotlib.figure.Figure
        The figure.
    """
    from matplotlib.figure import Figure

    cfg = summary["config"]
    methods = cfg["methods"]
    fig = Figure(figsize=(3.3 * len(methods) + 0.8, 7.6), layout="constrained")
    axes = fig.subplots(3, len(methods), sharex=True, sharey=True, squeeze=False)
    by_key = {(r["method"], r["snr_db"], r["n"]): r for r in summary["rates"]}
    markers = "osD^vP*X"
    ns = np.array(cfg["n"], dtype=float)
    scale, unit = (1000.0, " (thousands)") if ns.max() >= 5000 else (1.0, "")
    for col, method in enumerate(methods):
        for row, outcome in enumerate(("exact", "over", "under")):
            ax = axes[row][col]
            for k, snr in enumerate(cfg["snr_db"]):
                cell = [by_key[(method, snr, n)] for n in cfg["n"]]
                pts = [(r["n"] / scale, r[outcome]) for r in cell if r["runs"]]
                if not pts:
                    continue
                x, y = zip(*sorted(pts), strict=True)
                label = "stated noise" if snr is None else f"{snr:g} dB"
                ax.plot(x, y, marker=markers[k % len(markers)], ms=4, lw=1.2, label=label)
            ax.set_ylim(-4, 104)
            ax.grid(alpha=0.3)
            if row == 0:
                ax.set_title(method)
            if col == 0:
                ax.set_ylabel(f"{outcome} (%)")
            if row == 2:
                ax.set_xlabel(f"data length N{unit}")
    axes[0][0].legend(title="SNR", fontsize=8, title_fontsize=8)
    runs = [r["runs"] for r in summary["rates"]]
    lo, hi = min(runs, default=0), max(runs, default=0)
    count = f"{lo}" if lo == hi else f"{lo}-{hi}"
    fig.suptitle(
        f"Structure detection on {cfg['system']['name']}: {count} realizations per point, alpha {cfg['alpha']:g} "
        f"({cfg.get('levels', 'paper')} levels), B {cfg['n_bootstrap']}",
        fontsize=10,
    )
    if path is not None:
        fmt = str(path).rsplit(".", 1)[-1].lower() if "." in str(path) else "png"
        with atomic_open(path, "wb") as f:
            fig.savefig(f, format=fmt, dpi=120)
    return fig

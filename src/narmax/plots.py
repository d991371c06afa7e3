"""Figures in the manner of the paper's Figs. 2, 4 and 5, and the residual validity tests.

Every function draws on its own :class:`matplotlib.figure.Figure` with the Agg canvas — pyplot and
the global backend are never touched, so the functions work headless, in threads and inside
notebooks alike — and writes the file atomically (:func:`narmax.io.atomic_open`); the format
follows the suffix (``.png``, ``.pdf``, ``.svg``, …).  Each returns the path it wrote.

========================================  =====================================================
:func:`plot_io_slice`                      Fig. 2: input (left), noisy output over noise-free (right)
:func:`plot_records`                       Fig. 4: input record(s) (upper), output record (lower)
:func:`plot_validation`                    Fig. 5: validation record full length (upper) and a
                                           10-s slice, predicted over measured (lower)
:func:`plot_measured_vs_predicted`         one panel, predicted over measured
:func:`plot_residual_tests`                Billings' correlation tests with their confidence bands
:func:`plot_scale_search`                  validation VAF over the scale grid (Sec. VII search)
========================================  =====================================================
"""

from __future__ import annotations

import io
import math
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .errors import DataError, ParameterError
from .figures import MEASURED as _MEASURED
from .figures import PREDICTED as _PREDICTED

__all__ = [
    "record_time",
    "plot_io_slice",
    "plot_records",
    "plot_validation",
    "plot_measured_vs_predicted",
    "plot_residual_tests",
    "plot_scale_search",
]

_INPUT = {"color": "tab:blue", "lw": 0.7}



# ----------------------------------------------------------------------------------------------------------
# helpers
# ----------------------------------------------------------------------------------------------------------


def _figure(width: float, height: float):
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig, path: str | os.PathLike[str], dpi: int) -> Path:
    from .io import atomic_open

    dest = Path(path)
    fmt = dest.suffix.lower().lstrip(".")
    if not fmt:
        raise ParameterError(f"figure path {str(dest)!r} needs a suffix such as .png, .pdf or .svg")
    supported = fig.canvas.get_supported_filetypes()
    if fmt not in supported:
        raise ParameterError(
            f"cannot write figures of type .{fmt} ({str(dest)!r}); use one of "
            + ", ".join(f".{k}" for k in sorted(supported))
        )
    buf = io.BytesIO()
    fig.savefig(buf, format=fmt, dpi=dpi)
    with atomic_open(dest, "wb") as f:
        f.write(buf.getvalue())
    return dest


def _vector(x: Any, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=float)
    if a.ndim != 1:
        raise DataError(f"{name} must be one-dimensional, got shape {a.shape}")
    if a.size < 2:
        raise DataError(f"{name} needs at least 2 samples, got {a.size}")
    return a


def _same_length(t: np.ndarray, **arrays: np.ndarray) -> None:
    for name, a in arrays.items():
        if a.shape[0] != t.shape[0]:
            raise DataError(f"{name} has {a.shape[0]} samples but t has {t.shape[0]}")


def _window(t: np.ndarray, length: float, start: float | None) -> slice:
    """Index slice of the samples with ``start <= t < start + length`` (default: the first ``length``)."""
    if not (isinstance(length, (int, float, np.integer, np.floating)) and math.isfinite(length) and length > 0):
        raise ParameterError(f"the slice length must be a positive number, got {length!r}")
    t0 = float(t[0]) if start is None else float(start)
    i0 = int(np.searchsorted(t, t0, side="left"))
    i1 = int(np.searchsorted(t, t0 + float(length), side="left"))
    if i1 - i0 < 2:
        raise ParameterError(
            f"the slice [{t0:g}, {t0 + float(length):g}) holds fewer than 2 samples of t = {t[0]:g} … {t[-1]:g}"
        )
    return slice(i0, i1)


def record_time(record: Any, *, start: int = 0) -> tuple[np.ndarray, str]:
    """Time axis of a record: seconds if its sampling rate is known, else sample numbers.

    Parameters
    ----------
    record : Record
        The record (``fs`` may be ``None``).
    start : int, default 0
        Number of the first sample (e.g. the offset of a validation part).

    Returns
    -------
    t : ndarray
        ``(start + arange(N)) / fs`` or ``start + arange(N)``.
    label : str
        ``"time (s)"`` or ``"sample"``.
    """
    n = record.n_samples
    idx = np.arange(start, start + n, dtype=float)
    if record.fs:
        return idx / float(record.fs), "time (s)"
    return idx, "sample"


def _prediction_label(kind: str) -> str:
    return {"free_run": "free-run simulation", "one_step": "one-step prediction"}.get(kind, kind)


# ----------------------------------------------------------------------------------------------------------
# Fig. 2
# ----------------------------------------------------------------------------------------------------------


def plot_io_slice(
    t: Any,
    u: Any,
    z: Any,
    y: Any,
    path: str | os.PathLike[str],
    seconds: float = 50,
    *,
    start: float | None = None,
    input_label: str = "control surface deflection u",
    output_label: str = "plunge acceleration",
    xlabel: str = "time (s)",
    title: str | None = None,
    dpi: int = 130,
) -> Path:
    """Fig. 2 style: a slice of the input (left) and the noisy output over the noise-free one (right).

    Parameters
    ----------
    t : array (N,)
        Time stamps (increasing).
    u : array (N,)
        Input.
    z : array (N,)
        Measured (noisy) output.
    y : array (N,)
        Noise-free output.
    path : str or path-like
        Output file (``.png``, ``.pdf``, ``.svg``, …).
    seconds : float, default 50
        Length of the slice, in the units of ``t``.
    start : float, optional
        Start of the slice (default ``t[0]``).
    input_label, output_label, xlabel : str
        Axis labels.
    title : str, optional
        Figure title.
    dpi : int, default 130
        Resolution of raster formats.

    Returns
    -------
    Path
        ``path``.

    Raises
    ------
    DataError
        If the arrays are not one-dimensional or differ in length.
    ParameterError
        If the slice is empty or the suffix is not a figure format.
    """
    t = _vector(t, "t")
    u, z, y = _vector(u, "u"), _vector(z, "z"), _vector(y, "y")
    _same_length(t, u=u, z=z, y=y)
    w = _window(t, seconds, start)
    fig = _figure(11, 3.6)
    ax_u, ax_y = fig.subplots(1, 2)
    ax_u.plot(t[w], u[w], **_INPUT)
    ax_u.set(xlabel=xlabel, ylabel=input_label, title="input")
    ax_y.plot(t[w], z[w], label="measured (noisy)", color="0.6", lw=0.7)
    ax_y.plot(t[w], y[w], label="noise-free", color="tab:red", lw=0.9)
    ax_y.set(xlabel=xlabel, ylabel=output_label, title="output")
    ax_y.legend(loc="upper right", fontsize="small")
    for ax in (ax_u, ax_y):
        ax.set_xlim(t[w][0], t[w][-1])
        ax.grid(alpha=0.3)
    if title:
        fig.suptitle(title)
    return _save(fig, path, dpi)


# ----------------------------------------------------------------------------------------------------------
# Fig. 4
# ----------------------------------------------------------------------------------------------------------


def plot_records(
    record: Any,
    path: str | os.PathLike[str],
    *,
    t: Any = None,
    xlabel: str | None = None,
    input_labels: Sequence[str] | None = None,
    output_label: str | None = None,
    title: str | None = None,
    dpi: int = 130,
) -> Path:
    """Fig. 4 style: the input record(s) (upper panel) and the output record (lower panel).

    Parameters
    ----------
    record : Record
        The identification record; every input channel is drawn in the upper panel.
    path : str or path-like
        Output file.
    t : array (N,), optional
        Time axis (default :func:`record_time`).
    xlabel : str, optional
        Label of the time axis (default from :func:`record_time`).
    input_labels : sequence of str, optional
        One label per input channel (default the record's column names).
    output_label : str, optional
        Label of the output (default the record's output column).
    title : str, optional
        Figure title.
    dpi : int, default 130
        Resolution of raster formats.

    Returns
    -------
    Path
        ``path``.
    """
    if t is None:
        t, auto_label = record_time(record)
    else:
        t, auto_label = _vector(t, "t"), "time"
    if t.shape[0] != record.n_samples:
        raise DataError(f"t has {t.shape[0]} samples but the record has {record.n_samples}")
    labels = list(input_labels) if input_labels is not None else list(record.input_columns)
    if len(labels) != record.n_inputs:
        raise ParameterError(f"{len(labels)} input labels given for {record.n_inputs} input channels")
    fig = _figure(10, 5.2)
    ax_u, ax_z = fig.subplots(2, 1, sharex=True)
    colours = ["tab:blue", "tab:orange", "tab:green", "tab:purple"]
    for j, label in enumerate(labels):
        ax_u.plot(t, record.u[:, j], lw=0.6, color=colours[j % len(colours)], label=label)
    ax_u.set(ylabel="input", title="input record" + ("s" if record.n_inputs > 1 else ""))
    if record.n_inputs > 1:
        ax_u.legend(loc="upper right", fontsize="small")
    else:
        ax_u.set_ylabel(labels[0])
    ax_z.plot(t, record.z, **_MEASURED)
    ax_z.set(xlabel=xlabel or auto_label, ylabel=output_label or record.output_column, title="output record")
    for ax in (ax_u, ax_z):
        ax.set_xlim(t[0], t[-1])
        ax.grid(alpha=0.3)
    if title:
        fig.suptitle(title)
    return _save(fig, path, dpi)


# ----------------------------------------------------------------------------------------------------------
# Fig. 5
# ----------------------------------------------------------------------------------------------------------


def plot_validation(
    t: Any,
    z: Any,
    zhat: Any,
    path: str | os.PathLike[str],
    *,
    seconds: float = 10.0,
    start: float | None = None,
    kind: str = "free_run",
    vaf: float | None = None,
    xlabel: str = "time (s)",
    ylabel: str = "output",
    title: str | None = None,
    dpi: int = 130,
) -> Path:
    """Fig. 5 style: the validation record, full length (upper) and a slice predicted over measured (lower).

    Parameters
    ----------
    t : array (N,)
        Time stamps.
    z : array (N,)
        Measured validation output.
    zhat : array (N,)
        Model output (NaN during the warm-up is fine).
    path : str or path-like
        Output file.
    seconds : float, default 10.0
        Length of the lower panel's slice, in the units of ``t`` (pass a sample count with a sample
        axis).
    start : float, optional
        Start of the slice (default: the slice is centred in the record).
    kind : str, default "free_run"
        What ``zhat`` is (``"free_run"`` or ``"one_step"``), for the legend.
    vaf : float, optional
        Percent fit to print in the title of the lower panel.
    xlabel, ylabel : str
        Axis labels.
    title : str, optional
        Figure title.
    dpi : int, default 130
        Resolution of raster formats.

    Returns
    -------
    Path
        ``path``.
    """
    t = _vector(t, "t")
    z, zhat = _vector(z, "z"), _vector(zhat, "zhat")
    _same_length(t, z=z, zhat=zhat)
    if start is None:
        span = float(seconds)
        start = float(t[0]) + max(0.0, (float(t[-1]) - float(t[0]) - span) / 2) if span > 0 else None
    w = _window(t, seconds, start)
    fig = _figure(10, 5.6)
    ax_full, ax_slice = fig.subplots(2, 1)
    ax_full.plot(t, z, label="measured", **_MEASURED)
    ax_full.plot(t, zhat, label=_prediction_label(kind), alpha=0.7, **_PREDICTED)
    ax_full.axvspan(t[w][0], t[w][-1], color="tab:orange", alpha=0.12, lw=0)
    ax_full.set(xlabel=xlabel, ylabel=ylabel, title="validation record (full length)")
    ax_full.set_xlim(t[0], t[-1])
    ax_full.legend(loc="upper right", fontsize="small")
    ax_slice.plot(t[w], z[w], label="measured", **_MEASURED)
    ax_slice.plot(t[w], zhat[w], label=_prediction_label(kind), **_PREDICTED)
    sub = f"{seconds:g}-{'s' if xlabel.startswith('time') else 'sample'} slice, predicted over measured"
    if vaf is not None and math.isfinite(vaf):
        sub += f" (validation VAF {vaf:.1f} %)"
    ax_slice.set(xlabel=xlabel, ylabel=ylabel, title=sub)
    ax_slice.set_xlim(t[w][0], t[w][-1])
    ax_slice.legend(loc="upper right", fontsize="small")
    for ax in (ax_full, ax_slice):
        ax.grid(alpha=0.3)
    if title:
        fig.suptitle(title)
    return _save(fig, path, dpi)


def plot_measured_vs_predicted(
    t: Any,
    z: Any,
    zhat: Any,
    path: str | os.PathLike[str],
    *,
    kind: str = "free_run",
    vaf: float | None = None,
    xlabel: str = "time (s)",
    ylabel: str = "output",
    title: str | None = None,
    dpi: int = 130,
) -> Path:
    """One panel: the model output drawn over the measured output.

    Parameters
    ----------
    t : array (N,)
        Time stamps.
    z : array (N,)
        Measured output.
    zhat : array (N,)
        Predicted or simulated output (NaN during the warm-up is fine).
    path : str or path-like
        Output file.
    kind : str, default "free_run"
        What ``zhat`` is, for the legend.
    vaf : float, optional
        Percent fit to show in the title.
    xlabel, ylabel : str
        Axis labels.
    title : str, optional
        Title (default "measured and predicted output").
    dpi : int, default 130
        Resolution of raster formats.

    Returns
    -------
    Path
        ``path``.
    """
    t = _vector(t, "t")
    z, zhat = _vector(z, "z"), _vector(zhat, "zhat")
    _same_length(t, z=z, zhat=zhat)
    fig = _figure(10, 3.6)
    ax = fig.subplots()
    ax.plot(t, z, label="measured", **_MEASURED)
    ax.plot(t, zhat, label=_prediction_label(kind), **_PREDICTED)
    text = title or "measured and predicted output"
    if vaf is not None and math.isfinite(vaf):
        text += f" (VAF {vaf:.1f} %)"
    ax.set(xlabel=xlabel, ylabel=ylabel, title=text)
    ax.set_xlim(t[0], t[-1])
    ax.grid(alpha=0.3)
    ax.legend(loc="upper right", fontsize="small")
    return _save(fig, path, dpi)


# ----------------------------------------------------------------------------------------------------------
# residual validity tests
# ----------------------------------------------------------------------------------------------------------


def plot_residual_tests(
    tests: Sequence[Any], path: str | os.PathLike[str], *, title: str | None = None, dpi: int = 130
) -> Path:
    """Billings' residual correlation tests, one panel each, with their confidence bands.

    Parameters
    ----------
    tests : sequence of CorrelationTest
        From :func:`narmax.metrics.correlation_tests` or :meth:`narmax.NarmaxModel.residual_tests`
        (attributes ``name``, ``lags``, ``values``, ``band``, ``passed``, ``fraction_outside``).
    path : str or path-like
        Output file.
    title : str, optional
        Figure title.
    dpi : int, default 130
        Resolution of raster formats.

    Returns
    -------
    Path
        ``path``.
    """
    from .figures import residual_tests_figure

    return _save(residual_tests_figure(tests, title=title), path, dpi)


# ----------------------------------------------------------------------------------------------------------
# scale search overview
# ----------------------------------------------------------------------------------------------------------


def plot_scale_search(
    frame: Any,
    path: str | os.PathLike[str],
    *,
    select: str = "free_run",
    best: Mapping[str, float] | None = None,
    floor: float | None = None,
    collapsed: Sequence[str] = (),
    dpi: int = 130,
) -> Path:
    """Validation VAF over the scale grid: one map over (ν_u, ν_z) per error scale ν_e.

    Parameters
    ----------
    frame : pandas.DataFrame
        :meth:`narmax.studies.scale_search.ScaleSearchResult.frame`.
    path : str or path-like
        Output file.
    select : {"free_run", "one_step"}, default "free_run"
        Which validation VAF to show.
    best : mapping, optional
        Scales ``{u, z, e}`` of the winner, marked with a star.
    floor : float, optional
        Lower end of the colour scale (default: the 10th percentile, but at most 20 points below the
        best, so that a few diverged models do not wash out the map; lower values are clipped).
    collapsed : sequence of str, default ()
        Axes (``"z"``, ``"e"``) that had no terms in the candidate set; they are labelled as such.
    dpi : int, default 130
        Resolution of raster formats.

    Returns
    -------
    Path
        ``path``.
    """
    column = f"validation_{select}_vaf"
    if column not in frame.columns:
        raise ParameterError(f"the frame has no column {column!r} (did every combination fail?)")
    data = frame.copy()
    v = data[column].astype(float).replace([-np.inf, np.inf], np.nan)
    data[column] = v
    finite = v.dropna()
    if finite.empty:
        raise DataError("no finite validation VAF to plot")
    hi = float(finite.max())
    lo = max(float(np.percentile(finite, 10)), hi - 20.0) if floor is None else float(floor)
    lo = min(lo, hi - 1e-9)
    e_values = sorted(data["se"].unique())
    n = len(e_values)
    cols = min(5, n)
    rows = math.ceil(n / cols)
    fig = _figure(2.9 * cols + 1.0, 2.6 * rows + 0.6)
    axes = np.atleast_1d(fig.subplots(rows, cols, squeeze=False)).ravel()
    us = sorted(data["su"].unique())
    zs = sorted(data["sz"].unique())
    image = None
    for ax, e in zip(axes, e_values, strict=False):
        sub = data[data["se"] == e]
        grid = np.full((len(zs), len(us)), np.nan)
        for _, row in sub.iterrows():
            grid[zs.index(row["sz"]), us.index(row["su"])] = row[column]
        image = ax.imshow(
            np.clip(grid, lo, hi), origin="lower", aspect="auto", vmin=lo, vmax=hi, cmap="viridis",
            extent=(-0.5, len(us) - 0.5, -0.5, len(zs) - 0.5),
        )
        step_u = max(1, len(us) // 5)
        step_z = max(1, len(zs) // 5)
        ax.set_xticks(range(0, len(us), step_u), [f"{x:g}" for x in us[::step_u]])
        ax.set_yticks(range(0, len(zs), step_z), [f"{x:g}" for x in zs[::step_z]])
        ax.set_title("no error terms" if "e" in collapsed else rf"$\nu_e$ = {e:g}", fontsize="medium")
        ax.set_xlabel(r"$\nu_u$")
        ax.set_ylabel("no output terms" if "z" in collapsed else r"$\nu_z$")
        if best is not None and math.isclose(float(best["e"]), float(e)):
            ax.plot(us.index(best["u"]), zs.index(best["z"]), marker="*", ms=14, color="tab:red", mec="white")
    for ax in axes[n:]:
        ax.set_visible(False)
    if image is not None:
        fig.colorbar(image, ax=list(axes[:n]), label=f"validation {select.replace('_', '-')} VAF (%)", shrink=0.9)
    fig.suptitle("scaled-tanh search:\ncross-validated percent fit per scale combination" if cols < 3 else
                 "scaled-tanh search: cross-validated percent fit per scale combination", fontsize="medium")
    return _save(fig, path, dpi)

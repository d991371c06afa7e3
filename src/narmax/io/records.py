"""Records from tables: choosing, checking and conditioning columns, and splitting records.

:func:`load_record` selects the input and output columns of a file or table, checks them (numeric, finite,
inputs not constant), optionally slices, decimates (anti-aliased) and removes the mean, and returns a
:class:`~narmax.data.Record`.  :func:`load_records` does the same for several files and checks that they are
compatible; :func:`split_record` cuts a record into an identification part and a validation part.
"""

from __future__ import annotations

import math
import os
import re
from collections.abc import Sequence
from typing import Any

import numpy as np
import pandas as pd

from ..data import Record
from ..errors import DataError, ParameterError
from .tables import data_row_line, read_table

__all__ = ["load_record", "load_records", "split_record"]

_MAX_LISTED_COLUMNS = 30


def _source_name(df: pd.DataFrame) -> str:
    src = df.attrs.get("source")
    return repr(src) if src else "the data"


def _resolve_column(df: pd.DataFrame, name: str | int, source: str) -> Any:
    cols = list(df.columns)
    if isinstance(name, (int, np.integer)) and not isinstance(name, bool):
        idx = int(name)
        if 0 <= idx < len(cols):
            return cols[idx]
    else:
        text = str(name)
        if text in cols:
            return text
        if text.strip() in cols:
            return text.strip()
        if re.fullmatch(r"\d+", text.strip()) and int(text) < len(cols):
            return cols[int(text)]
    shown = ", ".join(str(c) for c in cols[:_MAX_LISTED_COLUMNS])
    if len(cols) > _MAX_LISTED_COLUMNS:
        shown += f", ... ({len(cols) - _MAX_LISTED_COLUMNS} more)"
    dropped = df.attrs.get("dropped") or {}
    if str(name) in dropped:
        raise DataError(
            f"variable {str(name)!r} in {source} has {dropped[str(name)]} samples, "
            f"not {len(df)} like the other columns ({shown})"
        )
    raise DataError(f"column {str(name)!r} not found in {source}; available columns: {shown}")


def _row(df: pd.DataFrame, position: int) -> str:
    """Data row ``position`` (0-based position in ``df``) in the messages' convention: counted from 1, with the
    file line for a text file (``row 18, line 19``) and the position for a DataFrame given directly."""
    row = position + 1
    line = data_row_line(df, row)
    if line is not None:
        return f"row {row} (line {line} of the file)"
    if df.attrs.get("source"):
        return f"row {row}"
    return f"row {row} (position {position})"


def _column_values(
    df: pd.DataFrame, col: Any, source: str, offset: int, table: pd.DataFrame | None = None
) -> np.ndarray:
    s = df[col]
    if isinstance(s, pd.DataFrame):
        raise DataError(f"column name {str(col)!r} appears more than once in {source}")
    if pd.api.types.is_bool_dtype(s) or pd.api.types.is_numeric_dtype(s):
        if pd.api.types.is_complex_dtype(s):
            raise DataError(f"column {str(col)!r} in {source} is complex; only real signals are supported")
        values = s.to_numpy(dtype=float, na_value=np.nan)
    else:
        conv = pd.to_numeric(s, errors="coerce")
        bad = conv.isna().to_numpy() & s.notna().to_numpy()
        if bad.any():
            i = int(np.argmax(bad))
            raise DataError(
                f"column {str(col)!r} in {source} has a non-numeric value {s.iloc[i]!r} "
                f"in {_row(df if table is None else table, offset + i)}"
            )
        values = conv.to_numpy(dtype=float, na_value=np.nan)
    finite = np.isfinite(values)
    if not finite.all():
        i = int(np.argmax(~finite))
        v = values[i]
        kind = "NaN (missing value)" if np.isnan(v) else ("+inf" if v > 0 else "-inf")
        raise DataError(
            f"column {str(col)!r} in {source} contains {kind} in {_row(df if table is None else table, offset + i)} "
            f"(the first of {int((~finite).sum())} non-finite values)"
        )
    return values


def _as_name_list(names: str | int | Sequence[str | int], what: str) -> list[str | int]:
    if isinstance(names, str):
        out: list[str | int] = [n.strip() for n in names.split(",")] if "," in names else [names]
    elif isinstance(names, (int, np.integer)):
        out = [int(names)]
    else:
        out = list(names)
    if not out or any(isinstance(n, str) and not n for n in out):
        raise DataError(f"no {what} column given")
    return out


def _check_index(value: int | None, what: str) -> int | None:
    if value is None:
        return None
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ParameterError(f"{what} must be an integer sample index or None, got {value!r}")
    return int(value)


def load_record(
    path_or_df: str | os.PathLike[str] | pd.DataFrame,
    inputs: str | int | Sequence[str | int],
    output: str | int,
    *,
    fs: float | None = None,
    time: str | int | None = None,
    decimate: int = 1,
    remove_mean: bool = False,
    start: int | None = None,
    stop: int | None = None,
    columns: Sequence[str] | None = None,
) -> Record:
    """Select, check and condition input/output columns of a data file.

    Parameters
    ----------
    path_or_df : str, path-like or pandas.DataFrame
        A file accepted by :func:`read_table`, or an already loaded table.
    inputs : str, int or sequence of str/int
        Input column(s), in the order ``u1, u2, ...``.  A string with commas (``"u1,u2"``) is split.
        A name that is not a column but a non-negative integer (``"0"``) selects a column by position.
    output : str or int
        The output column.
    fs : float, optional
        Sampling rate in Hz of the file (before decimation).
    time : str or int, optional
        A time-stamp column (seconds).  The sampling rate is derived from it (it must increase uniformly,
        within 1 % of the mean step); if ``fs`` is given as well, the two must agree within 0.1 %.
    decimate : int, default 1
        Down-sampling factor ``q``.  For ``q > 1`` inputs and output are low-pass filtered and down-sampled
        with :func:`scipy.signal.decimate` using ``ftype="fir"`` and ``zero_phase=True``: a linear-phase
        FIR filter of order ``20 q`` (Hamming window, cut-off at the new Nyquist frequency) applied without
        phase shift (polyphase, :func:`scipy.signal.resample_poly`).  The result has ``ceil(N / q)``
        samples and the sampling rate becomes ``fs / q``.
    remove_mean : bool, default False
        Subtract the mean of every input and of the output (after slicing and decimation).
    start, stop : int, optional
        Keep only the samples ``start:stop`` (Python slice semantics, applied before decimation).
    columns : sequence of str, optional
        Column names for :func:`read_table` (ignored if a DataFrame is given).

    Returns
    -------
    Record
        The conditioned record; ``input_columns`` and ``output_column`` hold the source column names.

    Raises
    ------
    DataError
        On a missing/unknown column (the message lists the available ones), a non-numeric or non-finite
        value (the message names the column and the first bad row: rows are counted from 1, the first data row
        below the header, and the line in a text file is given too), a constant input
        column, a column used twice, too few samples, or an inconsistent sampling rate.
    ParameterError
        If ``decimate``, ``start`` or ``stop`` is not a valid integer.
    """
    if isinstance(path_or_df, pd.DataFrame):
        df = path_or_df
    else:
        df = read_table(path_or_df, columns=columns)
    source = _source_name(df)
    if isinstance(decimate, bool) or not isinstance(decimate, (int, np.integer)) or decimate < 1:
        raise ParameterError(f"decimate must be an integer >= 1, got {decimate!r}")
    q = int(decimate)
    start_i, stop_i = _check_index(start, "start"), _check_index(stop, "stop")

    in_cols = [_resolve_column(df, n, source) for n in _as_name_list(inputs, "input")]
    out_col = _resolve_column(df, output, source)
    if len(set(in_cols)) != len(in_cols):
        raise DataError(f"an input column is given twice: {', '.join(str(c) for c in in_cols)}")
    if out_col in in_cols:
        raise DataError(f"column {str(out_col)!r} is used both as an input and as the output")

    rows = range(len(df))[slice(start_i, stop_i)]
    n = len(rows)
    if n < 2:
        raise DataError(
            f"start={start}, stop={stop} selects {n} sample(s) of {len(df)}; at least 2 are needed"
        )
    part = df.iloc[rows.start : rows.stop] if rows.step == 1 else df.iloc[list(rows)]
    offset = rows.start

    u = np.column_stack([_column_values(part, c, source, offset, df) for c in in_cols])
    z = _column_values(part, out_col, source, offset, df)
    for j, c in enumerate(in_cols):
        col = u[:, j]
        if np.all(col == col[0]):
            raise DataError(
                f"input column {str(c)!r} in {source} is constant (all {n} values are {col[0]:g}); "
                "it carries no information"
            )

    if fs is not None:
        if isinstance(fs, bool) or not isinstance(fs, (int, float, np.integer, np.floating)):
            raise DataError(f"sampling rate must be a number, got {fs!r}")
        fs = float(fs)
        if not (math.isfinite(fs) and fs > 0):
            raise DataError(f"sampling rate must be positive and finite, got {fs}")
    if time is not None:
        t = _column_values(part, _resolve_column(df, time, source), source, offset, df)
        dt = np.diff(t)
        mean_dt = (t[-1] - t[0]) / (n - 1)
        if not mean_dt > 0 or np.any(dt <= 0):
            raise DataError(f"time column {str(time)!r} in {source} is not strictly increasing")
        if np.max(np.abs(dt - mean_dt)) > 0.01 * mean_dt:
            i = int(np.argmax(np.abs(dt - mean_dt)))
            raise DataError(
                f"time column {str(time)!r} in {source} is not uniformly sampled "
                f"(step {dt[i]:g} s after {_row(df, offset + i)}, mean step {mean_dt:g} s)"
            )
        fs_t = 1.0 / mean_dt
        if fs is not None and abs(fs_t - fs) > 1e-3 * fs:
            raise DataError(f"fs={fs:g} Hz disagrees with the time column {str(time)!r} ({fs_t:g} Hz)")
        fs = fs if fs is not None else fs_t

    if q > 1:
        import scipy.signal

        n_out = -(-n // q)
        if n_out < 2:
            raise DataError(f"decimating {n} samples by {q} leaves fewer than 2 samples")
        u = scipy.signal.decimate(u, q, ftype="fir", axis=0, zero_phase=True)
        z = scipy.signal.decimate(z, q, ftype="fir", axis=0, zero_phase=True)
        if fs is not None:
            fs = fs / q
    if remove_mean:
        u = u - u.mean(axis=0)
        z = z - z.mean()
    return Record(u, z, fs, tuple(str(c) for c in in_cols), str(out_col))


def load_records(
    paths: str | os.PathLike[str] | pd.DataFrame | Sequence[str | os.PathLike[str] | pd.DataFrame],
    inputs: str | int | Sequence[str | int],
    output: str | int,
    *,
    fs: float | Sequence[float | None] | None = None,
    **kwargs: Any,
) -> list[Record]:
    """Load several records with the same column selection and check that they fit together.

    Parameters
    ----------
    paths : path, DataFrame or sequence of them
        The data files (or tables), one record each.
    inputs, output
        Column selection, as in :func:`load_record`.
    fs : float or sequence of float, optional
        One sampling rate for all files, or one per file.
    **kwargs
        Further keyword arguments of :func:`load_record` (``time``, ``decimate``, ``remove_mean``,
        ``start``, ``stop``, ``columns``).

    Returns
    -------
    list of Record
        One record per path, in order.

    Raises
    ------
    DataError
        If no path is given, a file fails to load, or the records have different numbers of input
        channels or different known sampling rates (the message names the files).
    """
    if isinstance(paths, (str, os.PathLike, pd.DataFrame)):
        items: list[Any] = [paths]
    else:
        items = list(paths)
    if not items:
        raise DataError("no data files given")
    if fs is None or isinstance(fs, (int, float, np.integer, np.floating)):
        rates: list[Any] = [fs] * len(items)
    else:
        rates = list(fs)
        if len(rates) != len(items):
            raise DataError(f"{len(rates)} sampling rates given for {len(items)} data files")
    records: list[Record] = []
    names: list[str] = []
    for item, rate in zip(items, rates, strict=True):
        name = _source_name(item) if isinstance(item, pd.DataFrame) else repr(str(item))
        records.append(load_record(item, inputs, output, fs=rate, **kwargs))
        names.append(name)
    m0 = records[0].n_inputs
    for r, name in zip(records[1:], names[1:], strict=True):
        if r.n_inputs != m0:
            raise DataError(f"{name} has {r.n_inputs} input channels but {names[0]} has {m0}")
    known = [(r.fs, name) for r, name in zip(records, names, strict=True) if r.fs is not None]
    for rate, name in known[1:]:
        if not math.isclose(rate, known[0][0], rel_tol=1e-9):
            raise DataError(
                f"records have different sampling rates: {known[0][1]} at {known[0][0]:g} Hz, "
                f"{name} at {rate:g} Hz"
            )
    return records


def split_record(record: Record, n_ident: int | float) -> tuple[Record, Record]:
    """Split a record into an identification part and a validation part.

    Parameters
    ----------
    record : Record
        The record to split.
    n_ident : int or float
        Number of samples of the identification part (``1 <= n_ident < N``), or, as a float in
        ``(0, 1)``, the fraction of the samples (rounded to the nearest sample).

    Returns
    -------
    (Record, Record)
        Samples ``0:n_ident`` and ``n_ident:N``.

    Raises
    ------
    ParameterError
        If ``n_ident`` leaves one of the parts empty or is not a number.
    """
    if not isinstance(record, Record):
        raise DataError(f"expected a Record, got {type(record).__name__}")
    n = record.n_samples
    if isinstance(n_ident, bool) or not isinstance(n_ident, (int, float, np.integer, np.floating)):
        raise ParameterError(f"n_ident must be an integer or a fraction in (0, 1), got {n_ident!r}")
    if isinstance(n_ident, (float, np.floating)) and not float(n_ident).is_integer():
        if not 0.0 < n_ident < 1.0:
            raise ParameterError(f"n_ident as a fraction must be in (0, 1), got {n_ident!r}")
        k = int(round(float(n_ident) * n))
    else:
        k = int(n_ident)
    if not 1 <= k < n:
        raise ParameterError(f"n_ident must be between 1 and {n - 1} for a record of {n} samples, got {k}")
    return record.slice(0, k), record.slice(k, None)

"""Reading measured data and writing results safely.

Reading
-------
:func:`read_table` reads a CSV / whitespace-separated text file, a MATLAB ``.mat`` file (v4 to v7) or a
Parquet file into a :class:`pandas.DataFrame`.  :func:`load_record` selects the input and output columns,
checks them (numeric, finite, inputs not constant), optionally slices, decimates (anti-aliased) and removes
the mean, and returns a :class:`~narmax.data.Record`.  :func:`load_records` does the same for several
files and checks that they are compatible; :func:`split_record` cuts a record into an identification part
and a validation part.

Writing
-------
Every writer here is *atomic*: the data goes to a temporary file in the destination directory, which is
flushed, ``fsync``-ed and then moved over the destination with :func:`os.replace`.  A reader therefore
sees either the old file or the complete new one, never a half-written file, even if the process is
killed; on an exception the temporary file is removed.  :func:`atomic_open` is the general context
manager, :func:`atomic_write_text`, :func:`atomic_write_json` and :func:`write_table` are built on it.
:func:`to_jsonable` converts NumPy scalars/arrays, tuples, paths and dataclasses to plain JSON types; it
is shared with the result store.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import os
import re
import tempfile
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import IO, Any

import numpy as np
import pandas as pd

from .data import Record
from .errors import DataError, NarmaxError, ParameterError

__all__ = [
    "TEXT_SUFFIXES",
    "MAT_SUFFIXES",
    "PARQUET_SUFFIXES",
    "read_table",
    "load_record",
    "load_records",
    "split_record",
    "write_table",
    "atomic_open",
    "atomic_write_text",
    "atomic_write_json",
    "to_jsonable",
]

#: File suffixes read as delimited text (comma, semicolon, tab or whitespace separated).
TEXT_SUFFIXES = (".csv", ".txt", ".tsv", ".dat")
#: File suffixes read with :func:`scipy.io.loadmat`.
MAT_SUFFIXES = (".mat",)
#: File suffixes read with pyarrow.
PARQUET_SUFFIXES = (".parquet", ".pq")

_MAX_LISTED_COLUMNS = 30


# ----------------------------------------------------------------------------------------------------------
# reading tables
# ----------------------------------------------------------------------------------------------------------


def read_table(path: str | os.PathLike[str], *, columns: Sequence[str] | None = None) -> pd.DataFrame:
    """Read a data file into a DataFrame.

    Parameters
    ----------
    path : str or path-like
        A ``.csv``/``.txt``/``.tsv``/``.dat`` text file, a MATLAB ``.mat`` file (format v4 to v7; v7.3/HDF5
        files are refused with a clear message) or a ``.parquet``/``.pq`` file.
    columns : sequence of str, optional
        Column names to use instead of the ones in the file (or instead of the default names of a
        header-less text file).  Must have one name per column.

    Returns
    -------
    pandas.DataFrame
        One column per signal.  Text files: the first non-comment line is a header unless every field in
        it is a number, in which case the columns are named ``c0, c1, ...``.  Lines starting with ``#``
        or ``%`` before the data are skipped.  The separator is detected from the first line
        (``;``, tab, ``,`` or whitespace; with ``;`` a decimal comma is accepted).  MAT files: every real
        numeric variable that is a vector becomes a column named after the variable, and an ``N x k``
        matrix becomes columns ``name_0 ... name_{k-1}``; only the variables with the largest common
        length are kept (the names of shorter ones are listed in ``df.attrs["dropped"]``) and scalar
        variables are reported in ``df.attrs["scalars"]``.

    Raises
    ------
    DataError
        If the file does not exist, has an unknown suffix, cannot be parsed, contains no data, or if
        ``columns`` has the wrong length.
    """
    p = Path(path)
    if not p.exists():
        raise DataError(f"data file {str(p)!r} does not exist")
    if p.is_dir():
        raise DataError(f"{str(p)!r} is a directory, not a data file")
    suffix = p.suffix.lower()
    if suffix in TEXT_SUFFIXES:
        df = _read_text(p)
    elif suffix in MAT_SUFFIXES:
        df = _read_mat(p)
    elif suffix in PARQUET_SUFFIXES:
        df = _read_parquet(p)
    else:
        known = ", ".join(TEXT_SUFFIXES + MAT_SUFFIXES + PARQUET_SUFFIXES)
        raise DataError(
            f"unknown data file type {suffix or '(no suffix)'!r} of {str(p)!r}; known types: {known}"
        )
    if df.shape[1] == 0 or df.shape[0] == 0:
        raise DataError(f"{str(p)!r} contains no data")
    if columns is not None:
        names = [str(c) for c in columns]
        if len(names) != df.shape[1]:
            raise DataError(f"{len(names)} column names given but {str(p)!r} has {df.shape[1]} columns")
        if len(set(names)) != len(names):
            raise DataError(f"duplicate column names given: {', '.join(names)}")
        df.columns = names
    else:
        df.columns = [str(c).strip() for c in df.columns]
    df.attrs.setdefault("source", str(p))
    return df


def _is_number(token: str, decimal: str = ".") -> bool:
    t = token.strip().strip("\"'")
    if decimal != ".":
        t = t.replace(decimal, ".")
    try:
        float(t)
    except ValueError:
        return False
    return True


def _read_text(p: Path) -> pd.DataFrame:
    skip = 0
    comment_chars: set[str] = set()
    lines: list[str] = []  # the first two non-comment lines (header or data)
    try:
        with open(p, encoding="utf-8-sig", errors="replace") as f:
            for line in f:
                s = line.strip()
                if not s or s[0] in "#%":
                    if not lines:
                        skip += 1
                        if s:
                            comment_chars.add(s[0])
                    continue
                lines.append(s)
                if len(lines) == 2:
                    break
    except OSError as exc:
        raise DataError(f"cannot read {str(p)!r}: {exc.strerror or exc}") from exc
    if not lines:
        raise DataError(f"{str(p)!r} contains no data")
    first = lines[0]
    decimal = "."
    sep: str
    if ";" in first:
        sep = ";"
        tokens = first.split(";")
        data = lines[-1].split(";")  # a data line, to detect a decimal comma
        if any("," in t for t in data) and all(_is_number(t, ",") for t in data):
            decimal = ","
    elif "\t" in first:
        sep, tokens = "\t", first.split("\t")
    elif "," in first:
        sep, tokens = ",", first.split(",")
    else:
        sep, tokens = r"\s+", first.split()
    header = None if all(_is_number(t, decimal) for t in tokens) else 0
    comment = next(iter(comment_chars)) if len(comment_chars) == 1 else None
    try:
        df = pd.read_csv(
            p,
            sep=sep,
            header=header,
            skiprows=skip,
            decimal=decimal,
            comment=comment,
            skipinitialspace=True,
            encoding="utf-8-sig",
        )
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError, ValueError) as exc:
        msg = str(exc).strip().splitlines()[-1] if str(exc).strip() else type(exc).__name__
        raise DataError(f"cannot parse {str(p)!r}: {msg}") from exc
    if header is None:
        df.columns = [f"c{i}" for i in range(df.shape[1])]
    return df


def _read_mat(p: Path) -> pd.DataFrame:
    import scipy.io

    with open(p, "rb") as f:
        head = f.read(128)
    if b"MATLAB 7.3" in head or head[:8] == b"\x89HDF\r\n\x1a\n":
        raise DataError(
            f"{str(p)!r} is a MATLAB v7.3 (HDF5) file, which is not supported; "
            "save it with save(..., '-v7') or convert it to CSV/Parquet"
        )
    try:
        contents = scipy.io.loadmat(p, squeeze_me=False, struct_as_record=True)
    except NotImplementedError as exc:  # scipy's message for v7.3 files
        raise DataError(
            f"{str(p)!r} is a MATLAB v7.3 (HDF5) file, which is not supported; "
            "save it with save(..., '-v7') or convert it to CSV/Parquet"
        ) from exc
    except Exception as exc:  # noqa: BLE001 - scipy raises many types for corrupt files
        raise DataError(f"cannot read MAT file {str(p)!r}: {exc}") from exc
    cols: dict[str, np.ndarray] = {}
    scalars: dict[str, float] = {}
    for name, value in contents.items():
        if name.startswith("__") or not isinstance(value, np.ndarray):
            continue
        if value.dtype.kind not in "biuf":
            continue  # cells, structs, strings, complex
        arr = np.asarray(value)
        if arr.size == 1:
            scalars[name] = float(arr.reshape(-1)[0])
            continue
        arr = arr.reshape([d for d in arr.shape if d > 1])  # drop singleton dimensions
        if arr.ndim == 1:
            cols[name] = arr.astype(float)
        elif arr.ndim == 2:
            if arr.shape[1] > arr.shape[0]:
                arr = arr.T  # channels stored as rows
            for j in range(arr.shape[1]):
                cols[f"{name}_{j}"] = arr[:, j].astype(float)
    if not cols:
        raise DataError(f"MAT file {str(p)!r} contains no numeric vector variables")
    n = max(len(v) for v in cols.values())
    kept = {k: v for k, v in cols.items() if len(v) == n}
    dropped = [k for k in cols if k not in kept]
    df = pd.DataFrame(kept)
    df.attrs["scalars"] = scalars
    df.attrs["dropped"] = {k: len(cols[k]) for k in dropped}
    return df


def _read_parquet(p: Path) -> pd.DataFrame:
    try:
        import pyarrow.parquet as pq
    except ImportError as exc:
        raise DataError("reading Parquet files needs pyarrow (pip install 'narmax[parquet]')") from exc
    try:
        table = pq.read_table(p)
    except Exception as exc:  # noqa: BLE001 - pyarrow raises ArrowInvalid, OSError, ...
        raise DataError(f"cannot read Parquet file {str(p)!r}: {exc}") from exc
    return table.to_pandas()


# ----------------------------------------------------------------------------------------------------------
# records
# ----------------------------------------------------------------------------------------------------------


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


def _column_values(df: pd.DataFrame, col: Any, source: str, offset: int) -> np.ndarray:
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
                f"at data row {offset + i}"
            )
        values = conv.to_numpy(dtype=float, na_value=np.nan)
    finite = np.isfinite(values)
    if not finite.all():
        i = int(np.argmax(~finite))
        v = values[i]
        kind = "NaN (missing value)" if np.isnan(v) else ("+inf" if v > 0 else "-inf")
        raise DataError(
            f"column {str(col)!r} in {source} contains {kind} at data row {offset + i} "
            f"(0-based, first of {int((~finite).sum())} non-finite values)"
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
        value (the message names the column and the first bad 0-based data row), a constant input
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

    u = np.column_stack([_column_values(part, c, source, offset) for c in in_cols])
    z = _column_values(part, out_col, source, offset)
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
        t = _column_values(part, _resolve_column(df, time, source), source, offset)
        dt = np.diff(t)
        mean_dt = (t[-1] - t[0]) / (n - 1)
        if not mean_dt > 0 or np.any(dt <= 0):
            raise DataError(f"time column {str(time)!r} in {source} is not strictly increasing")
        if np.max(np.abs(dt - mean_dt)) > 0.01 * mean_dt:
            i = int(np.argmax(np.abs(dt - mean_dt)))
            raise DataError(
                f"time column {str(time)!r} in {source} is not uniformly sampled "
                f"(step {dt[i]:g} s at data row {offset + i}, mean step {mean_dt:g} s)"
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


# ----------------------------------------------------------------------------------------------------------
# JSON conversion
# ----------------------------------------------------------------------------------------------------------


def to_jsonable(obj: Any, *, allow_nan: bool = True, where: str = "value") -> Any:
    """Convert an object tree to plain JSON types.

    Parameters
    ----------
    obj : object
        ``None``, bool, int, float, str, NumPy scalars and arrays, mappings (keys become strings),
        lists/tuples, sets (sorted), paths (strings), dataclass instances and objects with a
        ``to_dict()`` method, nested arbitrarily.
    allow_nan : bool, default True
        Keep non-finite floats (Python's ``json`` writes them as ``NaN``/``Infinity``).  With ``False``
        they become ``None`` (``null``), so that the output is strict JSON.
    where : str, default "value"
        Name of ``obj`` in error messages (nested positions are appended, e.g. ``value['k'][2]``).

    Returns
    -------
    object
        The converted tree, made of dict, list, str, int, float, bool and None only.

    Raises
    ------
    TypeError
        For an object that cannot be represented (the message says where in the tree it is).
    """
    if obj is None or isinstance(obj, (bool, str)):
        return obj
    if isinstance(obj, int):
        return int(obj)
    if isinstance(obj, float):
        return obj if (allow_nan or math.isfinite(obj)) else None
    if isinstance(obj, np.generic):
        if isinstance(obj, np.bool_):
            return bool(obj)
        if isinstance(obj, np.integer):
            return int(obj)
        if isinstance(obj, np.floating):
            return to_jsonable(float(obj), allow_nan=allow_nan)
        if isinstance(obj, np.str_):
            return str(obj)
        raise TypeError(f"{where} of type {type(obj).__name__} is not JSON-serialisable")
    if isinstance(obj, np.ndarray):
        if obj.dtype.kind not in "biufUO":
            raise TypeError(f"{where}: arrays of dtype {obj.dtype} are not JSON-serialisable")
        return to_jsonable(obj.tolist(), allow_nan=allow_nan, where=where)
    if isinstance(obj, Mapping):
        out: dict[str, Any] = {}
        for k, v in obj.items():
            if isinstance(k, str):
                key = k
            elif isinstance(k, (bool, np.bool_)) or not isinstance(k, (int, np.integer, float, np.floating)):
                raise TypeError(f"{where} has a key of type {type(k).__name__}; keys must be str or numbers")
            else:
                key = str(int(k)) if isinstance(k, (int, np.integer)) else repr(float(k))
            out[key] = to_jsonable(v, allow_nan=allow_nan, where=f"{where}[{key!r}]")
        return out
    if isinstance(obj, (list, tuple)):
        return [to_jsonable(v, allow_nan=allow_nan, where=f"{where}[{i}]") for i, v in enumerate(obj)]
    if isinstance(obj, (set, frozenset)):
        items = [to_jsonable(v, allow_nan=allow_nan, where=where) for v in obj]
        try:
            return sorted(items)
        except TypeError as exc:
            raise TypeError(f"{where}: a set of mixed types cannot be ordered for JSON") from exc
    if isinstance(obj, os.PathLike):
        return os.fspath(obj)
    if hasattr(obj, "to_dict") and callable(obj.to_dict):
        return to_jsonable(obj.to_dict(), allow_nan=allow_nan, where=where)
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {
            f.name: to_jsonable(getattr(obj, f.name), allow_nan=allow_nan, where=f"{where}.{f.name}")
            for f in dataclasses.fields(obj)
        }
    raise TypeError(f"{where} of type {type(obj).__name__} is not JSON-serialisable")


# ----------------------------------------------------------------------------------------------------------
# atomic writing
# ----------------------------------------------------------------------------------------------------------


def _umask() -> int:
    try:
        with open("/proc/self/status", encoding="ascii") as f:
            for line in f:
                if line.startswith("Umask:"):
                    return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    mask = os.umask(0o022)  # not thread-safe, only used where /proc is unavailable
    os.umask(mask)
    return mask


def _fsync_dir(directory: Path) -> None:
    if os.name != "posix":
        return
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


@contextlib.contextmanager
def atomic_open(
    path: str | os.PathLike[str], mode: str = "w", *, encoding: str = "utf-8", newline: str | None = None
) -> Iterator[IO[Any]]:
    """Open a file for writing so that it appears complete or not at all.

    The data is written to a temporary file in the same directory, flushed and ``fsync``-ed, then moved
    over ``path`` with :func:`os.replace` (atomic on POSIX and Windows).  If the ``with`` block raises
    (including ``KeyboardInterrupt``), the temporary file is removed and ``path`` is left untouched.
    The new file gets the mode of the file it replaces, or ``0o666 & ~umask`` for a new file.

    Parameters
    ----------
    path : str or path-like
        Destination file; its directory must exist.
    mode : {"w", "wt", "wb"}, default "w"
        Text or binary mode.
    encoding : str, default "utf-8"
        Encoding in text mode.
    newline : str, optional
        As in :func:`open` (text mode only).

    Yields
    ------
    file object
        The open temporary file.

    Raises
    ------
    NarmaxError
        If the directory does not exist or the file cannot be written (the original ``OSError`` is
        chained).
    """
    if mode not in ("w", "wt", "wb"):
        raise ParameterError(f"atomic_open mode must be 'w', 'wt' or 'wb', got {mode!r}")
    dest = Path(path)
    directory = dest.parent if str(dest.parent) else Path(".")
    if not directory.is_dir():
        raise NarmaxError(f"cannot write {str(dest)!r}: directory {str(directory)!r} does not exist")
    if dest.is_dir():
        raise NarmaxError(f"cannot write {str(dest)!r}: it is a directory")
    try:
        fd, tmp_name = tempfile.mkstemp(dir=directory, prefix=f".{dest.name}.", suffix=".tmp")
    except OSError as exc:
        raise NarmaxError(f"cannot write {str(dest)!r}: {exc.strerror or exc}") from exc
    tmp = Path(tmp_name)
    try:
        try:
            if "b" in mode:
                f: IO[Any] = os.fdopen(fd, "wb")
            else:
                f = os.fdopen(fd, "w", encoding=encoding, newline=newline)
        except BaseException:
            os.close(fd)
            raise
        with f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        try:
            mode_bits = dest.stat().st_mode & 0o7777
        except OSError:
            mode_bits = 0o666 & ~_umask()
        os.chmod(tmp, mode_bits)
        os.replace(tmp, dest)
    except OSError as exc:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise NarmaxError(f"cannot write {str(dest)!r}: {exc.strerror or exc}") from exc
    except BaseException:
        with contextlib.suppress(OSError):
            tmp.unlink()
        raise
    _fsync_dir(directory)


def atomic_write_text(path: str | os.PathLike[str], text: str, *, encoding: str = "utf-8") -> None:
    """Write a text file atomically (see :func:`atomic_open`).

    Parameters
    ----------
    path : str or path-like
        Destination file.
    text : str
        The complete contents.
    encoding : str, default "utf-8"
        Text encoding.
    """
    with atomic_open(path, "w", encoding=encoding) as f:
        f.write(text)


def atomic_write_json(path: str | os.PathLike[str], obj: Any, *, indent: int | None = 2) -> None:
    """Write an object as strict JSON, atomically.

    The object is converted with :func:`to_jsonable` (``allow_nan=False``: NaN and infinities are written
    as ``null``, so that every JSON parser accepts the file) and serialised completely before the file
    is opened, so a serialisation error never leaves a file behind.

    Parameters
    ----------
    path : str or path-like
        Destination file.
    obj : object
        Anything :func:`to_jsonable` accepts.
    indent : int or None, default 2
        Indentation; ``None`` writes one line.
    """
    text = json.dumps(to_jsonable(obj, allow_nan=False), indent=indent, allow_nan=False, ensure_ascii=False)
    atomic_write_text(path, text + "\n")


def write_table(df: pd.DataFrame, path: str | os.PathLike[str], *, index: bool = False) -> None:
    """Write a DataFrame to CSV or Parquet, atomically.

    Parameters
    ----------
    df : pandas.DataFrame
        The table.
    path : str or path-like
        ``.csv``/``.txt`` (comma separated), ``.tsv`` (tab separated) or ``.parquet``/``.pq``.  Floats are
        written with full precision, so that :func:`read_table` gives back the same numbers.
    index : bool, default False
        Also write the index.

    Raises
    ------
    DataError
        For an unsupported suffix.
    NarmaxError
        If the file cannot be written.
    """
    if not isinstance(df, pd.DataFrame):
        raise DataError(f"write_table expects a pandas DataFrame, got {type(df).__name__}")
    suffix = Path(path).suffix.lower()
    if suffix in (".csv", ".txt", ".tsv"):
        sep = "\t" if suffix == ".tsv" else ","
        with atomic_open(path, "w", newline="") as f:
            df.to_csv(f, sep=sep, index=index, lineterminator="\n")
    elif suffix in PARQUET_SUFFIXES:
        try:
            import pyarrow  # noqa: F401
        except ImportError as exc:
            raise DataError("writing Parquet files needs pyarrow (pip install 'narmax[parquet]')") from exc
        with atomic_open(path, "wb") as f:
            df.to_parquet(f, engine="pyarrow", index=index)
    else:
        raise DataError(
            f"cannot write tables of type {suffix or '(no suffix)'!r}; use .csv, .txt, .tsv, .parquet or .pq"
        )

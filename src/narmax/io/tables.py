"""Reading and writing tables: CSV / whitespace-separated text, MATLAB ``.mat`` (v4 to v7), Parquet.

:func:`read_table` reads a data file into a :class:`pandas.DataFrame` (header and separator detected);
:func:`write_table` writes one back atomically (:func:`~narmax.io.atomic.atomic_open`) with full float
precision, so that :func:`read_table` gives back the same numbers.
"""

from __future__ import annotations

import csv
import os
import warnings
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import NamedTuple

import numpy as np
import pandas as pd

from ..errors import DataError
from .atomic import atomic_open

__all__ = ["TEXT_SUFFIXES", "MAT_SUFFIXES", "PARQUET_SUFFIXES", "read_table", "write_table", "data_row_line",
           "TextLayout"]

#: File suffixes read as delimited text (comma, semicolon, tab or whitespace separated).
TEXT_SUFFIXES = (".csv", ".txt", ".tsv", ".dat")
#: File suffixes read with :func:`scipy.io.loadmat`.
MAT_SUFFIXES = (".mat",)
#: File suffixes read with pyarrow.
PARQUET_SUFFIXES = (".parquet", ".pq")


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
                lines.append(line.rstrip("\r\n"))
                if len(lines) == 2:
                    break
    except OSError as exc:
        raise DataError(f"cannot read {str(p)!r}: {exc.strerror or exc}") from exc
    if not lines:
        raise DataError(f"{str(p)!r} contains no data")
    first = lines[0]
    decimal = "."
    sep: str
    # the separator is the first line's; a one-field first line (a header of one name) does not show it,
    # so then the next line decides
    probe = first if any(c in first for c in ";\t,") or len(first.split()) > 1 else lines[-1]
    if ";" in probe:
        sep = ";"
        tokens = first.split(";")
        data = lines[-1].split(";")  # a data line, to detect a decimal comma
        if any("," in t for t in data) and all(_is_number(t, ",") for t in data):
            decimal = ","
    elif "\t" in probe:
        sep, tokens = "\t", first.split("\t")
    elif "," in probe:
        sep, tokens = ",", first.split(",")
    else:
        sep, tokens = r"\s+", first.split()
    header = None if all(_is_number(t, decimal) for t in tokens) else 0
    comment = next(iter(comment_chars)) if len(comment_chars) == 1 else None
    layout = TextLayout(sep, skip, header == 0, comment)
    if header == 0:
        _check_header(p, _fields(first, sep))
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", pd.errors.ParserWarning)
            df = pd.read_csv(
                p,
                sep=sep,
                header=header,
                skiprows=skip,
                decimal=decimal,
                comment=comment,
                skipinitialspace=True,
                encoding="utf-8-sig",
                index_col=False,  # never take a first column as the index because the header is shorter
            )
    except (pd.errors.ParserError, pd.errors.EmptyDataError, UnicodeDecodeError, ValueError) as exc:
        _check_field_counts(p, layout)  # names the row if a row has the wrong number of fields
        msg = str(exc).strip().splitlines()[-1] if str(exc).strip() else type(exc).__name__
        raise DataError(f"cannot parse {str(p)!r}: {msg}") from exc
    if any(issubclass(w.category, pd.errors.ParserWarning) for w in caught) or bool(df.isna().to_numpy().any()):
        _check_field_counts(p, layout)  # rows cut to the header's length, or short rows (read as NaN)
    if header is None:
        df.columns = [f"c{i}" for i in range(df.shape[1])]
    df.attrs["layout"] = layout
    return df


class TextLayout(NamedTuple):
    """How a text data file was read: enough to find the file line of a data row again."""

    #: Field separator (``","``, ``";"``, ``"\t"`` or ``r"\s+"``).
    sep: str
    #: Comment and blank lines before the header or the first data line.
    skip: int
    #: Whether the first line read is a header.
    header: bool
    #: The comment character, if any.
    comment: str | None


def _fields(line: str, sep: str) -> list[str]:
    """The fields of one line, as the CSV reader splits them (quotes removed, spaces stripped)."""
    if sep == r"\s+":
        return line.split()
    return [f.strip() for f in next(csv.reader([line], delimiter=sep, skipinitialspace=True), [])]


def _check_header(p: Path, names: list[str]) -> None:
    seen: dict[str, int] = {}
    for i, name in enumerate(names):
        if not name:
            continue  # an unnamed column (e.g. after a trailing separator)
        if name in seen:
            raise DataError(
                f"{str(p)!r} has two columns named {name!r} (columns {seen[name] + 1} and {i + 1}); "
                "rename one (column names must be unique)"
            )
        seen[name] = i


def _data_lines(p: Path, layout: TextLayout) -> Iterator[tuple[int, int, int]]:
    """``(row, line, fields)`` of every data line: rows counted from 1 below the header, lines from 1 in the file."""
    with open(p, encoding="utf-8-sig", errors="replace", newline="") as f:
        for _ in range(layout.skip):
            f.readline()
        line_no = layout.skip
        if layout.sep == r"\s+":
            rows: Iterator[tuple[int, list[str], str]] = (
                (layout.skip + i + 1, line.split(), line) for i, line in enumerate(f))
        else:
            reader = csv.reader(f, delimiter=layout.sep, skipinitialspace=True)
            rows = ((layout.skip + reader.line_num, fields, ",".join(fields)) for fields in reader)
        row = 0
        header_seen = not layout.header
        for line_no, fields, text in rows:
            stripped = text.strip()
            if not stripped or not any(f.strip() for f in fields) and len(fields) <= 1:
                continue  # a blank line
            if layout.comment and stripped.startswith(layout.comment):
                continue
            if not header_seen:
                header_seen = True
                yield 0, line_no, len(fields)
                continue
            row += 1
            yield row, line_no, len(fields)


def _check_field_counts(p: Path, layout: TextLayout) -> None:
    """Refuse the first data row whose number of fields differs from the header's (or the first row's)."""
    try:
        _check_counts(p, layout)
    except csv.Error as exc:
        raise DataError(f"cannot parse {str(p)!r}: {exc}") from None
    except OSError as exc:
        raise DataError(f"cannot read {str(p)!r}: {exc.strerror or exc}") from None


def _check_counts(p: Path, layout: TextLayout) -> None:
    expected: int | None = None
    for row, line_no, n_fields in _data_lines(p, layout):
        if expected is None:
            expected = n_fields
            what = "the header has" if row == 0 else "the first row has"
            continue
        if n_fields != expected:
            raise DataError(
                f"row {row} of {str(p)!r} (line {line_no}) has {n_fields} field(s), expected {expected} "
                f"({what} {expected})"
            )


def data_row_line(df: pd.DataFrame, row: int) -> int | None:
    """The line in its text file of data row ``row`` (1-based) of a table read by :func:`read_table`.

    Parameters
    ----------
    df : pandas.DataFrame
        A table read from a text file.
    row : int
        Data row, counted from 1 (the first row below the header).

    Returns
    -------
    int or None
        The 1-based line number, or None if the table was not read from a text file.
    """
    layout = df.attrs.get("layout")
    source = df.attrs.get("source")
    if not isinstance(layout, TextLayout) or not source:
        return None
    try:
        for r, line_no, _ in _data_lines(Path(source), layout):
            if r == row:
                return line_no
    except (OSError, csv.Error):
        return None
    return None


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

"""Input/output records: the data a NARMAX model is identified from.

A :class:`Record` holds one contiguous measurement: ``m`` input channels and one output channel,
sampled at the same instants.  Several records can be identified together (a list of records);
lags never reach across a record boundary.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from .errors import DataError

__all__ = ["Record", "as_records", "as_signal", "input_names_for"]


def input_names_for(n_inputs: int) -> list[str]:
    """Canonical input signal names: ``["u"]`` for one input, ``["u1", "u2", ...]`` for several."""
    if n_inputs < 1:
        raise DataError("a record needs at least one input column")
    return ["u"] if n_inputs == 1 else [f"u{i + 1}" for i in range(n_inputs)]


def as_signal(values: object, what: str) -> np.ndarray:
    """Samples of a signal as a float array; anything that is not real numbers is refused by name.

    Parameters
    ----------
    values : array-like
        The samples (a 1-D or 2-D array or nested list of real numbers).
    what : str
        The signal, for messages (``"input"``, ``"output"``).

    Returns
    -------
    ndarray
        The samples as float64 (not checked for finiteness or shape).

    Raises
    ------
    DataError
        For None, a scalar, text, complex numbers, ragged lists or other objects.
    """
    if values is None:
        raise DataError(f"the {what} is missing (got None)")
    if isinstance(values, str | bytes | dict | set):
        raise DataError(f"the {what} must be an array of numbers, got {type(values).__name__}")
    try:
        arr = np.asarray(values)
    except (ValueError, TypeError):
        raise DataError(f"the {what} must be an array of numbers (its rows have different lengths)") from None
    if arr.ndim == 0:
        raise DataError(f"the {what} must be an array of samples, got the single value {arr.item()!r}")
    if arr.dtype.kind == "c":
        raise DataError(f"the {what} is complex; only real signals are supported")
    if arr.dtype.kind in "US":
        flat = arr.reshape(-1).tolist()
        shown = next((v for v in flat if not _is_number_text(v)), flat[0] if flat else "")
        raise DataError(f"the {what} must be numbers, got text such as {str(shown)!r}")
    if arr.dtype.kind not in "biuf":
        for v in arr.reshape(-1).tolist():
            if isinstance(v, complex):
                raise DataError(f"the {what} is complex; only real signals are supported")
            if v is not None and (isinstance(v, bool) or not isinstance(v, int | float)):
                raise DataError(f"the {what} must be numbers, got {v!r}")
        try:
            arr = np.asarray(arr.tolist(), dtype=float)
        except (TypeError, ValueError, OverflowError):
            raise DataError(f"the {what} must be an array of numbers") from None
    arr = arr.astype(float, copy=False)
    if arr.size == 0:
        raise DataError(f"the {what} has no samples")
    return arr


def _is_number_text(text: object) -> bool:
    try:
        float(text)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        return False
    return True


@dataclass(frozen=True)
class Record:
    """One contiguous input/output record.

    Parameters
    ----------
    u : ndarray, shape (N,) or (N, m)
        Input samples (``m`` channels, in column order ``u1, u2, ...``).
    z : ndarray, shape (N,)
        Measured output samples.
    fs : float, optional
        Sampling rate in Hz (informative; checked for consistency between records).
    input_columns, output_column : str, optional
        Names of the source columns, kept for reports and JSON.
    """

    u: np.ndarray
    z: np.ndarray
    fs: float | None = None
    input_columns: tuple[str, ...] = field(default=())
    output_column: str = "z"

    def __post_init__(self) -> None:
        u = as_signal(self.u, "input")
        if u.ndim == 1:
            u = u[:, None]
        if u.ndim != 2:
            raise DataError(f"input must be a 1-D or 2-D array, got {u.ndim} dimensions")
        z = as_signal(self.z, "output")
        if z.ndim == 2 and z.shape[1] == 1:
            z = z[:, 0]
        if z.ndim != 1:
            raise DataError(f"output must be a single column, got shape {z.shape}")
        if u.shape[0] != z.shape[0]:
            raise DataError(f"inputs and output have different lengths ({u.shape[0]} vs {z.shape[0]} samples)")
        if not np.all(np.isfinite(u)):
            bad = int(np.argwhere(~np.isfinite(u))[0, 0])
            raise DataError(f"input contains a non-finite value (first at index {bad}, 0-based)")
        if not np.all(np.isfinite(z)):
            bad = int(np.flatnonzero(~np.isfinite(z))[0])
            raise DataError(f"output contains a non-finite value (first at index {bad}, 0-based)")
        if self.fs is not None and not (np.isfinite(self.fs) and self.fs > 0):
            raise DataError(f"sampling rate must be positive and finite, got {self.fs}")
        cols = tuple(self.input_columns) or tuple(input_names_for(u.shape[1]))
        if len(cols) != u.shape[1]:
            raise DataError(f"{len(cols)} input column names given for {u.shape[1]} input channels")
        u.setflags(write=False)
        z.setflags(write=False)
        object.__setattr__(self, "u", u)
        object.__setattr__(self, "z", z)
        object.__setattr__(self, "input_columns", cols)

    @property
    def n_samples(self) -> int:
        """Number of samples N."""
        return int(self.z.shape[0])

    @property
    def n_inputs(self) -> int:
        """Number of input channels m."""
        return int(self.u.shape[1])

    def signal(self, name: str) -> np.ndarray:
        """Return the samples of a canonical signal name (``u``, ``u1``…, ``z``)."""
        if name == "z":
            return self.z
        names = input_names_for(self.n_inputs)
        if name not in names:
            raise DataError(f"signal {name!r} is not in this record (inputs are {', '.join(names)})")
        return self.u[:, names.index(name)]

    def slice(self, start: int, stop: int | None = None) -> Record:
        """Samples ``start:stop`` as a new record."""
        return Record(self.u[start:stop], self.z[start:stop], self.fs, self.input_columns, self.output_column)


def as_records(data: Record | Sequence[Record] | tuple[np.ndarray, np.ndarray]) -> list[Record]:
    """Normalise a record, a list of records or a ``(u, z)`` pair to a non-empty list of records.

    Parameters
    ----------
    data : Record, sequence of Record, or (u, z) tuple
        The data; all records must have the same number of inputs and sampling rate.

    Returns
    -------
    list of Record
    """
    if isinstance(data, Record):
        return [data]
    if isinstance(data, tuple) and len(data) == 2 and not isinstance(data[0], Record):
        return [Record(data[0], data[1])]
    expected = f"expected a Record, a list of Records or a (u, z) pair, got {type(data).__name__}"
    if isinstance(data, np.ndarray | str | bytes | dict):
        raise DataError(expected)
    try:
        records = list(data)
    except TypeError:
        raise DataError(expected) from None
    if not records:
        raise DataError("no records given")
    for r in records:
        if not isinstance(r, Record):
            raise DataError(f"expected Record objects, got {type(r).__name__}")
    m = records[0].n_inputs
    if any(r.n_inputs != m for r in records):
        raise DataError("records have different numbers of input channels")
    rates = {r.fs for r in records if r.fs is not None}
    if len(rates) > 1:
        raise DataError(f"records have different sampling rates: {sorted(rates)}")
    return records

"""Reading measured data and writing results safely.

The package has one module per job; every name is importable from ``narmax.io``:

* :mod:`narmax.io.jsonable` — :func:`to_jsonable`: NumPy scalars/arrays, tuples, sets, paths and
  dataclasses to plain JSON types (no pandas);
* :mod:`narmax.io.atomic` — :func:`atomic_open`, :func:`atomic_write_text`, :func:`atomic_write_json`:
  files that appear complete or not at all (no pandas);
* :mod:`narmax.io.tables` — :func:`read_table` (CSV/TXT/TSV, MATLAB ``.mat`` v4 to v7, Parquet),
  :func:`write_table` and the suffix constants (pandas);
* :mod:`narmax.io.records` — :func:`load_record`, :func:`load_records` (choose, check and condition columns
  into a :class:`~narmax.data.Record`) and :func:`split_record` (pandas).

The writers and the JSON conversion do not import pandas, so the result store (:mod:`narmax.studies.store`)
and the task runner use them without paying for it.  The reading functions are loaded on first access
(:pep:`562`): ``import narmax.io`` or ``from narmax.io import atomic_write_json`` does not import pandas,
``from narmax.io import load_record`` does.
"""

from __future__ import annotations

import importlib
from typing import Any

from .atomic import atomic_open, atomic_write_json, atomic_write_text
from .jsonable import to_jsonable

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

#: Names loaded on first access, and the submodule that defines each (both import pandas).
_LAZY = {
    "TEXT_SUFFIXES": "tables",
    "MAT_SUFFIXES": "tables",
    "PARQUET_SUFFIXES": "tables",
    "read_table": "tables",
    "write_table": "tables",
    "load_record": "records",
    "load_records": "records",
    "split_record": "records",
}


def __getattr__(name: str) -> Any:
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    globals()[name] = value  # later look-ups bypass __getattr__
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))

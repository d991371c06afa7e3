"""Conversion of result trees to plain JSON types (shared by the writers and the result store).

:func:`to_jsonable` turns NumPy scalars and arrays, tuples, sets, paths, dataclasses and objects with a
``to_dict()`` method into dict / list / str / int / float / bool / None, so that a result can be written as
JSON and read back equal.  It needs NumPy only (no pandas).
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Mapping
from typing import Any

import numpy as np

__all__ = ["to_jsonable"]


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

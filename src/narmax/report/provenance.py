"""Provenance of a fit: the data files with their SHA-256, the data options, the narmax version."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path
from typing import Any

from .._version import __version__

__all__ = ["file_sha256", "data_file_entry", "fit_provenance", "check_data_file"]


def file_sha256(path: str | os.PathLike[str]) -> str:
    """SHA-256 of a file's bytes (hex).

    Parameters
    ----------
    path : str or path-like
        The file.

    Returns
    -------
    str
    """
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def data_file_entry(path: str | os.PathLike[str], role: str) -> dict[str, Any]:
    """One data file of the provenance: as given, absolute, its size and SHA-256.

    Parameters
    ----------
    path : str or path-like
        The file (it must exist).
    role : str
        ``"identification"`` or ``"validation"``.

    Returns
    -------
    dict
        ``role``, ``path``, ``absolute_path``, ``bytes``, ``sha256``.
    """
    p = Path(path)
    return {"role": role, "path": str(path), "absolute_path": str(p.resolve()), "bytes": p.stat().st_size,
            "sha256": file_sha256(p)}


def fit_provenance(identification: list[str], validation: list[str], options: dict[str, Any], *,
                   candidates_spec: str, seed: Any) -> dict[str, Any]:
    """The ``provenance`` entry of the fit JSON.

    Parameters
    ----------
    identification, validation : list of str
        The data files of the identification and validation records.
    options : dict
        The data options (``inputs``, ``output``, ``columns``, ``split``, ``decimate``, ``remove_mean``).
    candidates_spec : str
        The candidate spec.
    seed : int or None
        The seed of the random draws.

    Returns
    -------
    dict
        ``data`` (list of :func:`data_file_entry`), ``data_options``, ``candidates_spec``, ``seed``,
        ``narmax_version``.
    """
    files = [data_file_entry(p, "identification") for p in identification]
    files += [data_file_entry(p, "validation") for p in validation]
    return {"data": files, "data_options": dict(options), "candidates_spec": candidates_spec, "seed": seed,
            "narmax_version": __version__}


def check_data_file(entry: dict[str, Any]) -> tuple[str | None, str]:
    """Where a recorded data file is now, and its state.

    Parameters
    ----------
    entry : dict
        A :func:`data_file_entry`.

    Returns
    -------
    path : str or None
        The file to read (the absolute path, else the path as given), None when neither exists.
    state : {"unchanged", "changed", "missing"}
        Whether its SHA-256 is still the recorded one.
    """
    for candidate in (entry.get("absolute_path"), entry.get("path")):
        if candidate and Path(candidate).is_file():
            try:
                same = file_sha256(candidate) == entry.get("sha256")
            except OSError:
                continue
            return candidate, "unchanged" if same else "changed"
    return None, "missing"

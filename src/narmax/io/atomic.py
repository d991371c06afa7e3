"""Atomic writing: a file appears complete or not at all.

The data goes to a temporary file in the destination directory, which is flushed, ``fsync``-ed and then
moved over the destination with :func:`os.replace`.  A reader therefore sees either the old file or the
complete new one, never a half-written file, even if the process is killed; on an exception the temporary
file is removed.  :func:`atomic_open` is the general context manager; :func:`atomic_write_text` and
:func:`atomic_write_json` are built on it (so is :func:`narmax.io.write_table`).  No pandas is imported.
"""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

from ..errors import NarmaxError, ParameterError
from .jsonable import to_jsonable

__all__ = ["atomic_open", "atomic_write_text", "atomic_write_json"]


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

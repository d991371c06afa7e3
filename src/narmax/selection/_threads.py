"""Thread control that keeps structure detection bit-for-bit reproducible.

Multi-threaded BLAS splits reductions differently for different thread counts, which changes the
last bit of results (measured: 1 ulp in the coefficients between ``OPENBLAS_NUM_THREADS=1`` and
``2``).  Structure detection therefore runs its BLAS calls single-threaded
(:func:`single_threaded_blas`, the bundled OpenBLAS libraries of NumPy and SciPy are switched
through their ``*_set_num_threads`` entry points and restored afterwards), and parallelises the
one large operation — the bootstrap replicate product — itself, over fixed blocks of replicates
whose arithmetic does not depend on how many threads run them (:func:`worker_count`).
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import re
from collections.abc import Iterator

__all__ = ["single_threaded_blas", "worker_count"]

_SETTERS: list[tuple[object, object]] | None = None


def _find_setters() -> list[tuple[object, object]]:
    global _SETTERS
    if _SETTERS is not None:
        return _SETTERS
    found: list[tuple[object, object]] = []
    try:
        with open("/proc/self/maps") as fh:
            maps = fh.read()
    except OSError:  # pragma: no cover - non-Linux
        maps = ""
    for path in sorted(set(re.findall(r"(/\S*openblas\S*\.so\S*)", maps))):
        try:
            lib = ctypes.CDLL(path)
        except OSError:  # pragma: no cover
            continue
        for suffix in ("64_", ""):
            for stem in ("scipy_openblas", "openblas"):
                setter = getattr(lib, f"{stem}_set_num_threads{suffix}", None)
                getter = getattr(lib, f"{stem}_get_num_threads{suffix}", None)
                if setter is not None and getter is not None:
                    getter.restype = ctypes.c_int
                    found.append((setter, getter))
                    break
            else:
                continue
            break
    _SETTERS = found
    return found


@contextlib.contextmanager
def single_threaded_blas() -> Iterator[None]:
    """Run the block with every bundled OpenBLAS set to one thread (restored on exit)."""
    setters = _find_setters()
    saved = []
    for setter, getter in setters:
        try:
            saved.append((setter, int(getter())))
            setter(ctypes.c_int(1))
        except Exception:  # pragma: no cover - foreign BLAS builds
            continue
    try:
        yield
    finally:
        for setter, n in saved:
            setter(ctypes.c_int(n))


def worker_count() -> int:
    """Threads for the bootstrap product: ``NARMAX_NUM_THREADS`` or the number of CPUs (at most 8)."""
    env = os.environ.get("NARMAX_NUM_THREADS")
    if env:
        try:
            return max(1, int(env))
        except ValueError:
            pass
    return max(1, min(8, os.cpu_count() or 1))

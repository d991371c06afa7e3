"""Threads, worker counts and seeds: what keeps every result independent of how it was scheduled.

* **BLAS threads.**  Multi-threaded BLAS splits reductions differently for different thread counts,
  which changes the last bit of results (measured: 1 ulp in the coefficients between one and two
  OpenBLAS threads), and one small least-squares problem per task gains nothing from them while
  several workers on few cores spin against each other.  :func:`blas_threads` limits every BLAS
  library loaded in the process (NumPy's and SciPy's bundled OpenBLAS) through ``threadpoolctl``
  and restores the previous setting on exit; :func:`single_threaded_blas` is ``blas_threads(1)``.
* **Worker threads.**  The large operations of structure detection — the bootstrap replicate
  product and the O(N) projections of the sub-model fitter — are parallelised by the library itself
  over fixed blocks whose arithmetic does not depend on how many threads run them (:func:`row_chunks`,
  :func:`thread_map`); :func:`worker_count` says how many threads to use.
* **Seeds.**  Every random draw comes from an explicit :class:`numpy.random.SeedSequence`
  (:func:`as_seed_sequence`); studies spawn one child sequence per task, so the same seed gives
  the same result on any number of workers.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np

from .errors import ParameterError

__all__ = [
    "blas_threads",
    "single_threaded_blas",
    "worker_count",
    "as_seed_sequence",
    "row_chunks",
    "thread_map",
    "ROW_CHUNK",
]

_CONTROLLER: Any = None


def _controller() -> Any:
    """The process's :class:`threadpoolctl.ThreadpoolController`, built once after SciPy's BLAS is loaded.

    Building a controller inspects every loaded shared library (about 0.3 ms); reusing one makes a
    limit cost 10 µs, which matters for studies that fit thousands of small models.
    """
    global _CONTROLLER
    if _CONTROLLER is None:
        import scipy.linalg  # noqa: F401  - load SciPy's BLAS before the libraries are listed
        from threadpoolctl import ThreadpoolController

        _CONTROLLER = ThreadpoolController()
    return _CONTROLLER


@contextlib.contextmanager
def blas_threads(n: int) -> Iterator[None]:
    """Run the block with every loaded BLAS library limited to ``n`` threads (restored on exit).

    Parameters
    ----------
    n : int
        Thread limit (at least 1).
    """
    if isinstance(n, bool) or not isinstance(n, int | np.integer) or n < 1:
        raise ParameterError(f"BLAS thread limit must be a positive integer; got {n!r}")
    with _controller().limit(limits=int(n), user_api="blas"):
        yield


def single_threaded_blas() -> contextlib.AbstractContextManager[None]:
    """:func:`blas_threads` with one thread: results that do not depend on the machine's core count."""
    return blas_threads(1)


def worker_count() -> int:
    """Threads for the library's own parallel kernels: ``NARMAX_NUM_THREADS`` or the CPU count (at most 8)."""
    env = os.environ.get("NARMAX_NUM_THREADS")
    if env:
        try:
            return max(1, int(env))
        except ValueError:
            pass
    return max(1, min(8, os.cpu_count() or 1))


def as_seed_sequence(seed: Any) -> np.random.SeedSequence:
    """A :class:`numpy.random.SeedSequence` from a non-negative int, a SeedSequence or None (fresh entropy).

    Parameters
    ----------
    seed : int, SeedSequence or None
        The seed.  A SeedSequence is returned as it is (it is never consumed by drawing from it).

    Raises
    ------
    ParameterError
        For anything else (negative or non-integer numbers, booleans, strings).
    """
    if isinstance(seed, np.random.SeedSequence):
        return seed
    if seed is None:
        return np.random.SeedSequence()
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ParameterError(f"seed must be a non-negative integer, a SeedSequence or None; got {seed!r}")
    return np.random.SeedSequence(int(seed))


ROW_CHUNK = 16384
"""Rows per block of the threaded O(N) kernels (fixed, so results do not depend on the thread count)."""

_EXECUTOR: ThreadPoolExecutor | None = None


def row_chunks(n: int) -> list[slice]:
    """Fixed row blocks of ``n`` rows: one block up to 1.5 chunks, else :data:`ROW_CHUNK` rows (last one longer).

    Parameters
    ----------
    n : int
        Number of rows.
    """
    if n <= ROW_CHUNK * 3 // 2:
        return [slice(0, n)]
    edges = list(range(0, n - ROW_CHUNK // 2, ROW_CHUNK)) + [n]
    return [slice(a, b) for a, b in zip(edges[:-1], edges[1:], strict=True)]


def thread_map(fn: Callable[[Any], Any], items: list) -> list:
    """``[fn(x) for x in items]`` on the shared worker threads (:func:`worker_count`), in order.

    Parameters
    ----------
    fn : callable
        Applied to every item; it must release the GIL (BLAS, LAPACK, compiled loops) to gain anything.
    items : list
        Work items (fixed blocks, so the result does not depend on the number of threads).
    """
    global _EXECUTOR
    workers = worker_count()
    if workers <= 1 or len(items) <= 1:
        return [fn(x) for x in items]
    if _EXECUTOR is None:
        _EXECUTOR = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="narmax")
    return list(_EXECUTOR.map(fn, items))

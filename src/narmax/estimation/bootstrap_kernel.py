"""The bootstrap replicate kernel: all B re-estimates of a sub-model in one blocked product.

With a fitted sub-model Ψ_S = Q_S R_S, the replicate data Z* = Ψ_Sθ̂ + ε*_b (Eq. 14) re-estimate to
θ*_b = θ̂ + R_S⁻¹ Q_Sᵀ ε*_b, so all replicates need one ``(k × N)(N × B)`` product ``Q_Sᵀ E*`` with
``E*[n, b] = e[idx[n, b]]`` and one small solve.  :func:`blocked_product` forms ``Lᵀ E*`` for any left
factor L without ever storing E*: each block of rows is gathered by a compiled loop and enters one
BLAS product.  The replicates are split into fixed column blocks that worker threads process; the
arithmetic of every block is fixed, so the result does not depend on the number of threads.

Which left factor and which solve a fit needs is the fit's business
(``SubsetFit.resampled_product`` / ``replicate_deviations`` and their prediction-error counterparts in
:mod:`narmax.estimation.fits`); the resampling itself is the bootstrap tester's
(:mod:`narmax.selection.bootstrap`).
"""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import numba
import numpy as np

__all__ = ["blocked_product", "index_blocks"]

IndexBlocks = list[tuple[int, int, np.ndarray]]


def index_blocks(idx: np.ndarray | IndexBlocks) -> IndexBlocks:
    """Resampling indices as fixed column blocks ``(b0, b1, idx[:, b0:b1])`` (one block for a plain array).

    Parameters
    ----------
    idx : ndarray (N, B) or list of (int, int, ndarray)
        Indices, or blocks of them.
    """
    return [(0, idx.shape[1], idx)] if isinstance(idx, np.ndarray) else list(idx)


def blocked_product(
    left: np.ndarray, e: np.ndarray, blocks: IndexBlocks, block_rows: int = 4096, workers: int = 1
) -> np.ndarray:
    """``leftᵀ E*`` with ``E*[n, b] = e[idx[n, b]]``, accumulated over row blocks (shape (m, B)).

    Parameters
    ----------
    left : ndarray, shape (N, m)
        Left factor.
    e : ndarray, shape (N,)
        Values to resample (C-contiguous floats).
    blocks : list of (int, int, ndarray)
        Fixed column blocks of the resampling indices (:func:`index_blocks`).
    block_rows : int, default 4096
        Rows per gathered block.
    workers : int, default 1
        Threads; the result does not depend on it.

    Returns
    -------
    ndarray, shape (m, B)
    """
    n = left.shape[0]
    b = blocks[-1][1]
    out = np.zeros((left.shape[1], b))

    def run(block) -> None:
        b0, b1, ib = block
        buf = np.empty((min(block_rows, n), b1 - b0))
        acc = np.zeros((left.shape[1], b1 - b0))
        for s in range(0, n, block_rows):
            stop = min(s + block_rows, n)
            blk = buf[: stop - s]
            _gather(e, ib[s:stop], blk)
            acc += left[s:stop].T @ blk
        out[:, b0:b1] = acc

    if workers > 1 and len(blocks) > 1:
        with ThreadPoolExecutor(max_workers=min(workers, len(blocks))) as pool:
            list(pool.map(run, blocks))
    else:
        for blk in blocks:
            run(blk)
    return out


@numba.njit(cache=True, nogil=True)
def _gather(e, idx, out):  # pragma: no cover - compiled
    """out[i, j] = e[idx[i, j]]."""
    for i in range(idx.shape[0]):
        for j in range(idx.shape[1]):
            out[i, j] = e[idx[i, j]]

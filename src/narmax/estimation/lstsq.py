"""Least squares by column-pivoted QR, and the one numerical-rank test of the library.

Least squares never forms the normal equations: Ψ = QRPᵀ (column-pivoted Householder QR,
LAPACK ``geqp3``), θ = P R⁻¹ Qᵀ z.  The parameter covariance of Eqs. (9)-(10) is
P̂ = σ̂² (ΨᵀΨ)⁻¹ = σ̂² P R⁻¹ R⁻ᵀ Pᵀ with σ̂² = RSS / (N − p).

The rank of a pivoted triangular factor is decided here, and only here (:func:`numerical_rank`):
|R_kk| against ``max(N, p)·eps·|R_00|``.  :func:`lstsq_qr` and the sub-model solver of
:mod:`narmax.estimation.submodel` both use it, and both raise through :func:`raise_rank_deficient`,
which names the dependent terms.

Both factorise the *equilibrated* matrix (:func:`equilibrated_qr`): every column divided by its norm
before the pivoted QR, so that the pivot order and the rank decision do not depend on the units of the
data.  (A polynomial candidate set of a record in millivolts has columns 10⁹ times larger than the
constant; unscaled, a rank test relative to the largest pivot would call the constant dependent.)  The
factor handed on is scaled back, ``Ψ[:, perm] = Q·R``, so everything downstream sees an ordinary pivoted QR.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.linalg

from ..errors import RankDeficientError

__all__ = ["LSFit", "lstsq_qr", "equilibrated_qr", "numerical_rank", "check_full_rank", "raise_rank_deficient"]

_EPS = np.finfo(float).eps


@dataclass
class LSFit:
    """A least-squares fit through a pivoted QR factorisation.

    Attributes
    ----------
    theta : ndarray, shape (p,)
    residuals : ndarray, shape (N,)
    rss : float
        Residual sum of squares.
    dof : int
        Residual degrees of freedom N − p.
    sigma2 : float
        σ̂² = RSS / (N − p) (Eq. 10).
    q : ndarray, shape (N, p)
        Orthonormal factor (columns in pivoted order).
    r : ndarray, shape (p, p)
        Upper-triangular factor.
    perm : ndarray, shape (p,)
        Column pivoting: ``Psi[:, perm] = q @ r``.
    """

    theta: np.ndarray
    residuals: np.ndarray
    rss: float
    dof: int
    sigma2: float
    q: np.ndarray
    r: np.ndarray
    perm: np.ndarray

    @property
    def n_params(self) -> int:
        """Number of coefficients p."""
        return int(self.theta.shape[0])

    def unscaled_covariance(self) -> np.ndarray:
        """(ΨᵀΨ)⁻¹ from the triangular factor."""
        return unscaled_covariance(self.r, self.perm)

    def covariance(self) -> np.ndarray:
        """P̂ = σ̂² (ΨᵀΨ)⁻¹ (Eqs. 9-10)."""
        return self.sigma2 * self.unscaled_covariance()

    def solve_many(self, rhs: np.ndarray) -> np.ndarray:
        """Least-squares solutions for many right-hand sides at once: (p, B) for rhs of shape (N, B)."""
        coef_perm = scipy.linalg.solve_triangular(self.r, self.q.T @ rhs, check_finite=False)
        out = np.empty_like(coef_perm)
        out[self.perm] = coef_perm
        return out


def unscaled_covariance(r: np.ndarray, perm: np.ndarray) -> np.ndarray:
    """(ΨᵀΨ)⁻¹ = P R⁻¹R⁻ᵀ Pᵀ from the triangular factor ``r`` of ``Ψ[:, perm]``."""
    p = r.shape[0]
    if p == 0:
        return np.zeros((0, 0))
    rinv = scipy.linalg.solve_triangular(r, np.eye(p), check_finite=False)
    cov = np.empty((p, p))
    cov[np.ix_(perm, perm)] = rinv @ rinv.T
    return cov


def equilibrated_qr(a: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Column-pivoted QR of ``a`` with its columns scaled to unit norm first.

    Parameters
    ----------
    a : ndarray, shape (N, p)
        The matrix.

    Returns
    -------
    q : ndarray, shape (N, min(N, p))
        Orthonormal factor.
    r_scaled : ndarray
        Triangular factor of the equilibrated matrix: ``(a / d)[:, perm] = q @ r_scaled`` (its diagonal is
        what the rank test reads: invariant to the scaling of the columns).
    perm : ndarray of int
        Column pivoting.
    d : ndarray, shape (p,)
        Column norms (1 for a zero column); ``a[:, perm] = q @ (r_scaled * d[perm])``.
    """
    d = np.sqrt(np.einsum("ij,ij->j", a, a))
    d = np.where((d > 0) & np.isfinite(d), d, 1.0)
    q, r, perm = scipy.linalg.qr(a / d, mode="economic", pivoting=True, check_finite=False)
    return q, r, perm, d


def numerical_rank(diag: np.ndarray, n: int, rtol: float | None = None) -> int:
    """Numerical rank of a pivoted triangular factor from the moduli of its diagonal.

    Parameters
    ----------
    diag : ndarray
        |R_kk| in pivoted (non-increasing) order.
    n : int
        Rows of the factorised matrix.
    rtol : float, optional
        Relative tolerance on |R_kk| / |R_00| (default ``max(N, p) * eps``).

    Returns
    -------
    int
    """
    p = int(diag.shape[0])
    if p == 0:
        return 0
    tol = (max(n, p) * _EPS if rtol is None else rtol) * max(diag[0], np.finfo(float).tiny)
    return int(np.sum(diag > tol))


def check_full_rank(
    r: np.ndarray, perm: np.ndarray, n: int, names: Sequence[str] | None, rtol: float | None = None
) -> None:
    """Raise :class:`~narmax.errors.RankDeficientError` unless the pivoted factor ``r`` has full rank.

    Parameters
    ----------
    r : ndarray, shape (p, p)
        Triangular factor of ``Ψ[:, perm]``.
    perm : ndarray of int
        Column pivoting.
    n : int
        Rows of Ψ.
    names : sequence of str, optional
        Column names for the message.
    rtol : float, optional
        As for :func:`numerical_rank`.
    """
    diag = np.abs(np.diag(r))
    rank = numerical_rank(diag, n, rtol)
    if rank < r.shape[0] or not np.isfinite(diag).all():
        raise_rank_deficient(r, perm, rank, names)


def lstsq_qr(psi: np.ndarray, y: np.ndarray, names: Sequence[str] | None = None, rtol: float | None = None) -> LSFit:
    """Least squares ``min ‖y − Ψθ‖`` by column-pivoted QR, refusing rank-deficient Ψ.

    Parameters
    ----------
    psi : ndarray, shape (N, p)
        Regressor matrix.
    y : ndarray, shape (N,)
        Target.
    names : sequence of str, optional
        Column names, used to name linearly dependent terms in the error message.
    rtol : float, optional
        Relative rank tolerance on |R_kk| / |R_00| (default ``max(N, p) * eps``).

    Returns
    -------
    LSFit

    Raises
    ------
    RankDeficientError
        If Ψ is numerically rank deficient; the message names the dependent terms.
    """
    n, p = psi.shape
    if n <= p:
        raise RankDeficientError(f"least squares needs more rows than columns ({n} rows for {p} terms)")
    if p == 0:
        res = np.asarray(y, dtype=float).copy()
        rss = float(res @ res)
        return LSFit(np.zeros(0), res, rss, n, rss / n, np.zeros((n, 0)), np.zeros((0, 0)), np.zeros(0, int))
    q, r_scaled, perm, d = equilibrated_qr(psi)
    check_full_rank(r_scaled, perm, n, names, rtol)
    qty = q.T @ y
    coef_perm = scipy.linalg.solve_triangular(r_scaled, qty, check_finite=False) / d[perm]
    r = r_scaled * d[perm][None, :]
    theta = np.empty(p)
    theta[perm] = coef_perm
    residuals = y - psi @ theta
    rss = float(residuals @ residuals)
    dof = n - p
    return LSFit(theta, residuals, rss, dof, rss / dof, q, r, perm)


def raise_rank_deficient(r: np.ndarray, perm: np.ndarray, rank: int, names: Sequence[str] | None) -> None:
    """Raise :class:`~narmax.errors.RankDeficientError` naming the first dependent column and its partners.

    Parameters
    ----------
    r : ndarray, shape (p, p)
        Pivoted triangular factor.
    perm : ndarray of int
        Column pivoting.
    rank : int
        Numerical rank (:func:`numerical_rank`).
    names : sequence of str, optional
        Column names.
    """
    p = r.shape[0]
    label = (lambda j: repr(names[j])) if names is not None else (lambda j: f"column {j}")
    dependent = perm[rank:]
    first = int(dependent[0])
    if rank > 0:
        # coefficients expressing the first dependent column through the independent ones
        x = scipy.linalg.solve_triangular(r[:rank, :rank], r[:rank, rank], check_finite=False)
        scale = np.max(np.abs(x)) if x.size else 0.0
        partners = [int(perm[i]) for i in np.flatnonzero(np.abs(x) > 1e-6 * max(scale, 1e-300))]
    else:
        partners = []
    dep_names = [label(int(j)).strip("'") for j in dependent]
    if partners:
        msg = (
            f"regressor matrix is rank deficient ({rank} of {p} independent columns): {label(first)} is a "
            f"linear combination of {', '.join(label(j) for j in partners)}"
        )
    else:
        msg = f"regressor matrix is rank deficient ({rank} of {p} independent columns): {label(first)} is zero"
    if len(dependent) > 1:
        msg += f" (dependent columns: {', '.join(label(int(j)) for j in dependent)})"
    names_out = [names[j] for j in [first, *partners]] if names is not None else dep_names
    raise RankDeficientError(msg, names_out)

"""Fast least squares and ELS of *any subset* of a design's columns from one factorisation.

Every structure-detection method fits many sub-models of one candidate set.  Refactoring an
``N × k`` regressor matrix for every sub-model (and every ELS iteration) costs ``O(N k²)`` each
time; here the process (non-noise) candidate columns are factorised once, ``Ψ_p = Q₀R₀``
(column-pivoted Householder QR, LAPACK ``geqp3``), and every fit works in *compressed
coordinates*:

* the process columns of any subset are ``Q₀ R₀[:, S]`` — their coordinates in the basis ``Q₀``
  are just columns of ``R₀``;
* the noise columns (rebuilt from the current prediction errors at every ELS iteration) are
  projected out of ``span(Q₀)`` by block Gram–Schmidt with re-orthogonalisation
  (``W = X_e − Q₀(Q₀ᵀX_e)``), and ``[W | y⊥]`` is reduced to its triangular factor;
* the whole augmented problem ``[Ψ_S | y]`` then has an ``m × (k+1)`` representation
  (``m`` = number of process candidates + number of noise columns of the subset) with the same
  Gram matrix, so the least-squares solution, RSS, covariance and rank test of the sub-model
  come from a tiny pivoted QR — the same arithmetic as a QR of ``[Ψ_S | y]`` itself, never the
  normal equations.

Only three kinds of work remain ``O(N)``: building the noise columns, projecting them
(``O(N k₀ kₑ)``), and forming the residuals.  Models without noise terms need no ``O(N)`` work
at all except the residuals.  Bootstrap replicates use the same pieces:
``θ* − θ̂ = R_S⁻¹ Q_Sᵀ ε*`` with ``Q_S = [Q₀ | W R_W⁻¹] Q_A`` — one ``(m × N)(N × B)`` product
and small triangular solves (see :mod:`narmax.selection.bootstrap`).
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg

from ..errors import ELSDivergenceError, ParameterError, RankDeficientError
from ..estimation import ConvergenceWarning, ELSResult, LSFit
from ..regressors import Design

__all__ = ["SubsetFitter", "SubsetFit"]

_EPS = np.finfo(float).eps


@dataclass
class SubsetFit:
    """Least-squares fit of a subset of design columns, in compressed coordinates.

    Attributes
    ----------
    cols : ndarray of int
        Design columns of the sub-model, in the order of ``theta``.
    theta : ndarray
        Coefficients.
    residuals : ndarray, shape (n_rows,)
        Least-squares residuals ``y − Ψ_S θ`` of this fit.
    rss : float
    dof : int
    qa, ra, pa : ndarray
        Pivoted QR of the compressed regressor block: ``T[:, pa] = qa @ ra``.
    w, rw : ndarray or None
        Noise columns projected out of ``span(Q₀)`` (``n_rows × kₑ``) and the triangular factor of
        ``[w | y⊥]``; ``None`` without noise columns.
    eps_in : ndarray or None
        Prediction errors the noise columns were built from.
    errors : ndarray or None
        ELS prediction errors after this fit (the residuals, or the one-step errors of the
        recursive variant); ``None`` means the residuals.
    iterations, converged, changes
        ELS bookkeeping (0 / True / [] for a plain least-squares fit).
    """

    cols: np.ndarray
    theta: np.ndarray
    residuals: np.ndarray
    rss: float
    dof: int
    qa: np.ndarray
    ra: np.ndarray
    pa: np.ndarray
    w: np.ndarray | None = None
    rw: np.ndarray | None = None
    eps_in: np.ndarray | None = None
    errors: np.ndarray | None = None
    iterations: int = 0
    converged: bool = True
    changes: list[float] = field(default_factory=list)

    @property
    def k(self) -> int:
        """Number of coefficients."""
        return int(self.cols.shape[0])

    @property
    def prediction_errors(self) -> np.ndarray:
        """ELS prediction errors ε̂ (Eq. 5) after this fit."""
        return self.residuals if self.errors is None else self.errors

    @property
    def sigma2(self) -> float:
        """σ̂² = ε̂ᵀε̂ / (N − k) (Eq. 10), from the prediction errors."""
        e = self.prediction_errors
        return float(e @ e) / self.dof

    def unscaled_covariance(self) -> np.ndarray:
        """(Ψ_SᵀΨ_S)⁻¹ from the triangular factor."""
        k = self.k
        if k == 0:
            return np.zeros((0, 0))
        rinv = scipy.linalg.solve_triangular(self.ra, np.eye(k), check_finite=False)
        cov = np.empty((k, k))
        cov[np.ix_(self.pa, self.pa)] = rinv @ rinv.T
        return cov

    def std_errors(self) -> np.ndarray:
        """Standard errors √P̂_ii (Eqs. 9–10)."""
        return np.sqrt(np.clip(np.diag(self.unscaled_covariance()), 0.0, None) * self.sigma2)


class SubsetFitter:
    """Least squares / ELS of any subset of a :class:`~narmax.regressors.Design`'s columns.

    Parameters
    ----------
    design : Design
        Candidate terms and data.  The process (non-noise) columns are factorised once here.
    residuals : {"regression", "recursive"}, default "regression"
        How ELS forms each iteration's prediction errors (as in
        :func:`narmax.estimation.extended_least_squares`).
    """

    def __init__(self, design: Design, residuals: str = "regression") -> None:
        if residuals not in ("regression", "recursive"):
            raise ParameterError(f"residuals must be 'regression' or 'recursive', got {residuals!r}")
        self.design = design
        self.residual_mode = residuals
        self.y = design.target
        self.n = design.n_rows
        self.names = design.term_names
        self.noise_mask = design.noise_mask.copy()
        self.proc = np.flatnonzero(~self.noise_mask)
        self.pos = np.full(design.p, -1, dtype=int)
        self.pos[self.proc] = np.arange(self.proc.size)
        xp = design.matrix(None, self.proc)
        self.kp = int(self.proc.size)
        if self.kp:
            q, r, perm = scipy.linalg.qr(xp, mode="economic", pivoting=True, check_finite=False)
            self.q0 = np.ascontiguousarray(q)
            self.r0 = np.empty_like(r)
            self.r0[:, perm] = r
            self.r0_diag_perm = np.abs(np.diag(r))
            self.perm0 = perm
        else:
            self.q0 = np.zeros((self.n, 0))
            self.r0 = np.zeros((0, 0))
            self.r0_diag_perm = np.zeros(0)
            self.perm0 = np.zeros(0, dtype=int)
        self.qy = self.q0.T @ self.y
        yperp = self.y - self.q0 @ self.qy
        # re-orthogonalise y⊥ once ("twice is enough")
        c2 = self.q0.T @ yperp
        yperp -= self.q0 @ c2
        self.qy += c2
        self.yperp = yperp
        self.yy = float(self.y @ self.y)
        self.col_norms = np.zeros(design.p)
        self.col_norms[self.proc] = np.linalg.norm(xp, axis=0) if self.kp else 0.0
        self.n_ls = 0  # number of subset least-squares fits (diagnostics)

    # ------------------------------------------------------------------ full-set properties
    def process_rank(self, rtol: float | None = None) -> int:
        """Numerical rank of the process candidate columns (same rule as :func:`lstsq_qr`)."""
        if self.kp == 0:
            return 0
        d = self.r0_diag_perm
        tol = (max(self.n, self.kp) * _EPS if rtol is None else rtol) * max(d[0], np.finfo(float).tiny)
        return int(np.sum(d > tol))

    def noise_columns(self, eps: np.ndarray | None, cols: np.ndarray) -> np.ndarray:
        """Noise regressor columns ``cols`` built from prediction errors ``eps`` (zeros if None)."""
        return self.design.matrix(eps, cols)

    # ------------------------------------------------------------------ compressed problems
    def _compress_noise(self, xe: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Project noise columns out of span(Q₀); return (C, W, R of [W | y⊥])."""
        c = self.q0.T @ xe
        w = xe - self.q0 @ c
        norms_before = np.linalg.norm(xe, axis=0)
        norms_after = np.linalg.norm(w, axis=0)
        if self.kp and np.any(norms_after < 0.5 * norms_before):
            c2 = self.q0.T @ w
            w -= self.q0 @ c2
            c += c2
        rw = np.linalg.qr(np.column_stack([w, self.yperp]), mode="r")
        return c, w, rw

    def compressed(self, cols: np.ndarray, eps: np.ndarray | None):
        """Compressed representation of ``[Ψ_S | y]``.

        Returns
        -------
        t : ndarray, shape (m, k)
            Coordinates of the sub-model's columns.
        b : ndarray, shape (m,)
            Coordinates of the target.
        rho2 : float
            Squared norm of the target outside the coordinate space.
        w, rw, eps : as in :class:`SubsetFit`.
        """
        cols = np.asarray(cols, dtype=int)
        is_noise = self.noise_mask[cols]
        ncols = cols[is_noise]
        ke = int(ncols.size)
        m = self.kp + ke
        t = np.zeros((m, cols.size))
        pidx = np.flatnonzero(~is_noise)
        if pidx.size:
            t[: self.kp, pidx] = self.r0[:, self.pos[cols[pidx]]]
        if ke:
            xe = self.noise_columns(eps, ncols)
            c, w, rw = self._compress_noise(xe)
            nidx = np.flatnonzero(is_noise)
            t[: self.kp, nidx] = c
            t[self.kp :, nidx] = rw[:ke, :ke]
            b = np.concatenate([self.qy, rw[:ke, ke]])
            rho2 = float(rw[ke, ke] ** 2)
            return t, b, rho2, w, rw, xe
        rho2 = float(self.yperp @ self.yperp)
        return t, self.qy.copy(), rho2, None, None, None

    def ls(self, cols, eps: np.ndarray | None = None) -> SubsetFit:
        """Least squares of the columns ``cols`` (noise columns built from ``eps``).

        Raises
        ------
        RankDeficientError
            If the sub-model's regressor matrix is numerically rank deficient.
        """
        cols = np.asarray(cols, dtype=int)
        k = int(cols.size)
        self.n_ls += 1
        if self.n <= k:
            raise RankDeficientError(f"least squares needs more rows than columns ({self.n} rows for {k} terms)")
        t, b, rho2, w, rw, xe = self.compressed(cols, eps)
        if k == 0:
            res = self.y.copy()
            return SubsetFit(cols, np.zeros(0), res, float(res @ res), self.n, np.zeros((t.shape[0], 0)),
                             np.zeros((0, 0)), np.zeros(0, dtype=int), w, rw, eps)
        qa, ra, pa = scipy.linalg.qr(t, mode="economic", pivoting=True, check_finite=False)
        diag = np.abs(np.diag(ra))
        # rank rule of lstsq_qr: relative to the largest pivot, with tolerance max(N, k)·eps
        tol = max(self.n, k) * _EPS * max(diag[0], np.finfo(float).tiny)
        rank = int(np.sum(diag > tol))
        if rank < k or not np.isfinite(diag).all():
            _rank_error(ra, pa, rank, [self.names[c] for c in cols])
        coef = scipy.linalg.solve_triangular(ra, qa.T @ b, check_finite=False)
        theta = np.empty(k)
        theta[pa] = coef
        is_noise = self.noise_mask[cols]
        fitted = np.zeros(self.n)
        pidx = np.flatnonzero(~is_noise)
        if pidx.size:
            fitted = self.q0 @ (self.r0[:, self.pos[cols[pidx]]] @ theta[pidx])
        if xe is not None:
            fitted += xe @ theta[is_noise]
        res = self.y - fitted
        rss = float(res @ res)
        return SubsetFit(cols, theta, res, rss, self.n - k, qa, ra, pa, w, rw, eps)

    def rss_of(self, t: np.ndarray, b: np.ndarray, rho2: float) -> float:
        """RSS of the compressed problem (no rank test; for screening)."""
        if t.shape[1] == 0:
            return float(b @ b) + rho2
        q, r = np.linalg.qr(t)
        proj = q.T @ b
        return max(float(b @ b - proj @ proj), 0.0) + rho2

    # ------------------------------------------------------------------ ELS
    def els(
        self,
        cols,
        *,
        initial_errors: np.ndarray | None = None,
        max_iter: int = 50,
        tol: float = 1e-6,
        warn: bool = True,
    ) -> SubsetFit:
        """Extended least squares of the sub-model ``cols`` (same iteration as the core ELS).

        Parameters
        ----------
        cols : sequence of int
            Design columns.
        initial_errors : ndarray, optional
            Warm start (e.g. the previous elimination step's prediction errors); default: the
            residuals of least squares on the sub-model's process terms.
        max_iter : int, default 50
        tol : float, default 1e-6
            Convergence test ‖ε_k − ε_{k−1}‖ / ‖ε_k‖ < tol.
        warn : bool, default True
            Warn (:class:`~narmax.estimation.ConvergenceWarning`) at the iteration limit.

        Returns
        -------
        SubsetFit
        """
        cols = np.asarray(cols, dtype=int)
        if max_iter < 1:
            raise ParameterError(f"max_iter must be >= 1, got {max_iter}")
        noise = self.noise_mask[cols]
        if not noise.any():
            return self.ls(cols)
        if initial_errors is None:
            eps = self.ls(cols[~noise]).residuals
        else:
            eps = np.asarray(initial_errors, dtype=float)
        limit = 1e6 * max(self.yy, np.finfo(float).tiny)
        changes: list[float] = []
        converged = False
        fit = None
        for it in range(1, max_iter + 1):
            fit = self.ls(cols, eps)
            new_eps = fit.residuals if self.residual_mode == "regression" else self._recursive(cols, fit.theta)
            energy = float(new_eps @ new_eps)
            if not np.isfinite(energy) or energy > limit:
                raise ELSDivergenceError(
                    f"extended least squares diverged at iteration {it}: residual energy {energy:.3g} "
                    f"exceeds 1e6 times the output energy"
                )
            diff = new_eps - eps
            change = float(np.sqrt(diff @ diff / max(energy, np.finfo(float).tiny)))
            changes.append(change)
            eps = new_eps
            if change < tol:
                converged = True
                break
        assert fit is not None
        if not converged and warn:
            warnings.warn(
                f"extended least squares did not converge in {max_iter} iterations "
                f"(last relative residual change {changes[-1]:.2e} >= tol {tol:g})",
                ConvergenceWarning,
                stacklevel=2,
            )
        fit.iterations = it
        fit.converged = converged
        fit.changes = changes
        if self.residual_mode == "recursive":
            fit.errors = eps
        return fit

    def _recursive(self, cols: np.ndarray, theta: np.ndarray) -> np.ndarray:
        from ..recursion import one_step_record

        design = self.design
        terms = [design.terms[c] for c in cols]
        out = []
        for r in design.records:
            _, e = one_step_record(terms, theta, r, design.max_lag)
            out.append(e[design.max_lag :])
        return np.concatenate(out)

    # ------------------------------------------------------------------ bases for bootstrap
    def basis_product(self, fit: SubsetFit, rhs_rows) -> np.ndarray:
        """``Q_Sᵀ E`` for a stream of row blocks of ``E`` (shape (k, B)).

        Parameters
        ----------
        fit : SubsetFit
        rhs_rows : iterable of (slice, ndarray)
            Row blocks ``(rows, E[rows, :])`` covering all rows once.
        """
        f0 = None
        fw = None
        for rows, block in rhs_rows:
            a = self.q0[rows].T @ block
            f0 = a if f0 is None else f0 + a
            if fit.w is not None:
                c = fit.w[rows].T @ block
                fw = c if fw is None else fw + c
        assert f0 is not None
        if fit.w is not None:
            ke = fit.w.shape[1]
            fw = scipy.linalg.solve_triangular(fit.rw[:ke, :ke], fw, trans="T", check_finite=False)
            f0 = np.vstack([f0, fw])
        return fit.qa.T @ f0

    def deviations(self, fit: SubsetFit, qtf: np.ndarray) -> np.ndarray:
        """``R⁻¹ (Q_Sᵀ E)`` in the order of ``fit.cols`` (shape (k, B))."""
        coef = scipy.linalg.solve_triangular(fit.ra, qtf, check_finite=False)
        out = np.empty_like(coef)
        out[fit.pa] = coef
        return out

    def explicit_q(self, fit: SubsetFit) -> np.ndarray:
        """Orthonormal factor ``Q_S`` (n_rows × k) of the sub-model, in pivoted order."""
        q = self.q0 @ fit.qa[: self.kp]
        if fit.w is not None:
            ke = fit.w.shape[1]
            qw = scipy.linalg.solve_triangular(fit.rw[:ke, :ke], fit.w.T, trans="T", check_finite=False).T
            q += qw @ fit.qa[self.kp :]
        return q

    def to_els_result(self, fit: SubsetFit) -> ELSResult:
        """The core :class:`~narmax.estimation.ELSResult` of a sub-model fit."""
        psi = self.design.matrix(fit.eps_in, fit.cols)
        k = fit.k
        dof = self.n - k
        lsres = fit.residuals.copy()
        lsrss = float(lsres @ lsres)
        if k:
            q = self.explicit_q(fit)
            ls = LSFit(fit.theta.copy(), lsres, lsrss, dof, lsrss / dof, q, fit.ra.copy(), fit.pa.copy())
        else:
            ls = LSFit(np.zeros(0), lsres, lsrss, dof, lsrss / dof, np.zeros((self.n, 0)), np.zeros((0, 0)),
                       np.zeros(0, dtype=int))
        return ELSResult(fit.cols.copy(), fit.theta.copy(), fit.prediction_errors.copy(), ls, psi,
                         fit.iterations, fit.converged, list(fit.changes))


def _rank_error(r: np.ndarray, perm: np.ndarray, rank: int, names: list[str]) -> None:
    from ..estimation import _raise_rank_deficient

    _raise_rank_deficient(r, perm, rank, names)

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

import contextlib
import copy
import hashlib
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numba
import numpy as np
import scipy.linalg
from scipy.linalg.lapack import dgeqrf as _dgeqrf

from ..errors import NarmaxError, ParameterError, RankDeficientError
from ..estimation import (
    ELSResult,
    LSFit,
    divergence_error,
    relative_change,
    stalled,
    warn_not_converged,
)
from ..parallel import worker_count
from ..regressors import Design, _term_column, record_signals

__all__ = ["SubsetFitter", "SubsetFit", "PemFit", "ESTIMATORS"]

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
    xe, c, rw : ndarray or None
        Noise columns (``n_rows × kₑ``), their coordinates ``Q₀ᵀxe`` and the triangular factor of
        ``[W | y⊥]`` with ``W = xe − Q₀c``; ``None`` without noise columns.
    w : ndarray or None
        ``W`` itself when it had to be re-orthogonalised (otherwise recomputed on demand).
    t, t_cols, b, rho2 : compressed problem (coordinates of the design columns ``t_cols`` ⊇
        ``cols``, of the target, and the target's squared norm outside them).
    xe_cols : ndarray of int or None
        Design column of each column of ``xe`` (a superset of the fit's noise columns after a
        :meth:`SubsetFitter.refit`).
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
    xe: np.ndarray | None = None
    c: np.ndarray | None = None
    rw: np.ndarray | None = None
    w: np.ndarray | None = None
    t: np.ndarray | None = None
    b: np.ndarray | None = None
    rho2: float = 0.0
    t_cols: np.ndarray | None = None
    xe_cols: np.ndarray | None = None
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


@dataclass
class PemFit(SubsetFit):
    """Prediction-error (Gauss–Newton) fit of a sub-model (see :func:`narmax.selection._pem.pem_fit`).

    Same interface as :class:`SubsetFit` for the testers, with the gradient Ψ̃ = −∂ε/∂θ in the place of
    the regressors: ``residuals`` are the one-step prediction errors, ``ra`` is the Cholesky factor of
    Ψ̃ᵀΨ̃ (``pa`` the identity), so ``unscaled_covariance()`` is (Ψ̃ᵀΨ̃)⁻¹ and bootstrap deviations
    are the linearised re-estimates (Ψ̃ᵀΨ̃)⁻¹Ψ̃ᵀε*.  ``changes`` holds each step's size in
    standard errors.

    Attributes
    ----------
    g : ndarray, shape (n_rows, k)
        Ψ̃ at the estimate.
    lags, a : ndarray
        The error filter of Ψ̃ (:func:`narmax.pem.filter_coefficients`), reused by score tests.
    """

    g: np.ndarray | None = None
    lags: np.ndarray | None = None
    a: np.ndarray | None = None
    keep: np.ndarray | None = None

    def resampling_population(self) -> np.ndarray:
        """The prediction errors of the criterion's rows, laid out over all rows for resampling.

        Burn-in rows (outside ``keep``) carry no error; they are filled cyclically with the kept
        rows' errors so that uniform row indices draw (almost uniformly) from the kept errors only.
        """
        if self.keep is None or self.keep.all():
            return self.residuals
        kept = self.residuals[self.keep]
        return np.resize(kept, self.residuals.shape[0])


ESTIMATORS = ("auto", "els", "pem")
"""Estimators of sub-models with noise terms: ELS; prediction error (Gauss–Newton); or ELS that hands
over to prediction error when it does not converge (and then stays with it)."""

COARSE_ROWS = 10_000
"""Rows of the coarse fit that starts a cold prediction-error fit of longer data (see ``SubsetFitter._pem``)."""

AUTO_STALL_WINDOW = 4
"""Stall window of ELS under ``estimator="auto"``: it hands over to prediction error once the last 4
iterations made no progress on the 4 before (or at the iteration limit, or on divergence)."""


class SubsetFitter:
    """Least squares / ELS of any subset of a :class:`~narmax.regressors.Design`'s columns.

    Parameters
    ----------
    design : Design
        Candidate terms and data.  The process (non-noise) columns are factorised once here.
    residuals : {"regression", "recursive"}, default "regression"
        How ELS forms each iteration's prediction errors (as in
        :func:`narmax.estimation.extended_least_squares`).
    stall_window : int, default 8
        ELS stops early when it oscillates (:func:`narmax.estimation.stalled`).
    estimator : {"auto", "els", "pem"}, default "els"
        How sub-models with noise terms are estimated: ELS (the paper's); prediction error by
        Gauss–Newton (:func:`narmax.selection._pem.pem_fit`); or ``"auto"``: ELS, and prediction
        error from the first sub-model on which ELS stalls, diverges or hits its iteration limit
        (ELS's convergence condition is a property of the data's noise model, so one failure
        predicts the next).  A deliberately capped screening fit (stepwise's two iterations) that
        has not converged counts as a failure too: waiting for "ELS converged once" instead was
        tried and measured worse — on the aeroelastic system a one-noise-term model's ELS converges,
        the later capped fits then stay on non-converging ELS and 6 of 30 sampled realizations
        (N = 40,000–60,000) went from exact or over to under.
    """

    def __init__(
        self, design: Design, residuals: str = "regression", stall_window: int = 8, estimator: str = "els"
    ) -> None:
        if residuals not in ("regression", "recursive"):
            raise ParameterError(f"residuals must be 'regression' or 'recursive', got {residuals!r}")
        if estimator not in ESTIMATORS:
            raise ParameterError(f"estimator must be one of {', '.join(ESTIMATORS)}; got {estimator!r}")
        self.estimator = estimator
        self.use_pem = estimator == "pem"
        self.n_pem = 0  # number of prediction-error fits (diagnostics)
        self.pem_keep: np.ndarray | None = None  # criterion rows of PEM fits (pem_rows)
        self._coarse: SubsetFitter | None = None  # fitter of the first COARSE_ROWS rows
        self.design = design
        self.residual_mode = residuals
        self.stall_window = int(stall_window)  # ELS stops early when it oscillates (estimation.stalled)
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
        self.n_ls = 0  # number of subset least-squares fits (diagnostics)

    # ------------------------------------------------------------------ full-set properties
    def process_rank(self, rtol: float | None = None) -> int:
        """Numerical rank of the process candidate columns (same rule as :func:`lstsq_qr`)."""
        if self.kp == 0:
            return 0
        d = self.r0_diag_perm
        tol = (max(self.n, self.kp) * _EPS if rtol is None else rtol) * max(d[0], np.finfo(float).tiny)
        return int(np.sum(d > tol))

    def noise_columns(
        self, eps: np.ndarray | None, cols: np.ndarray, out: np.ndarray | None = None
    ) -> np.ndarray:
        """Noise regressor columns ``cols`` built from prediction errors ``eps`` (zeros if None).

        Same values as ``design.matrix(eps, cols)``, written column by column into ``out``
        (Fortran order; allocated when omitted) without copying the rest of the design.
        """
        cols = np.asarray(cols, dtype=int)
        design = self.design
        if out is None:
            out = np.empty((self.n, cols.size), order="F")
        if eps is None:
            out[:] = 0.0
            return out
        caches = getattr(design, "_caches", None)
        if caches is None:  # pragma: no cover - other Design implementations
            out[:] = design.matrix(eps, cols)
            return out
        padded = design.pad_errors(eps)
        for r, e_full, lo, hi, base in zip(
            design.records, padded, design.offsets[:-1], design.offsets[1:], caches, strict=True
        ):
            sig = record_signals(r, e_full)
            cache = dict(base)
            for k, c in enumerate(cols):
                out[lo:hi, k] = _term_column(design.terms[c], sig, design.max_lag, r.n_samples, cache)
        return out

    # ------------------------------------------------------------------ compressed problems
    def _compress_noise(self, xe: np.ndarray) -> tuple[np.ndarray, np.ndarray | None, np.ndarray]:
        """Project noise columns out of span(Q₀); return (C, W or None, R of [W | y⊥]).

        Block classical Gram–Schmidt ``W = xe − Q₀C`` followed by a TSQR of ``[W | y⊥]``, both over
        fixed row blocks that run on worker threads (the blocks and the order in which their
        contributions are summed depend only on N, so results do not depend on the thread
        count).  When a column loses more than 99.99 % of its squared norm one Gram–Schmidt pass
        is no longer accurate to working precision, and a second pass runs; ``W`` is returned
        only in that case (otherwise it is recomputed on demand from ``xe`` and ``C``).
        """
        ke = xe.shape[1]
        chunks = _row_chunks(self.n)
        wcopy = None
        if self.kp:
            parts = _pmap(lambda r: self.q0[r].T @ xe[r], chunks)
            c = parts[0]
            for part in parts[1:]:
                c = c + part
            before = np.einsum("ij,ij->j", xe, xe)
            after = np.maximum(before - np.einsum("ij,ij->j", c, c), 0.0)
            if np.any(after < 1e-4 * before):
                w = xe - self.q0 @ c
                c2 = self.q0.T @ w
                w -= self.q0 @ c2
                c += c2
                wcopy = np.asfortranarray(w)
        else:
            c = np.zeros((0, ke))

        def block(r: slice) -> np.ndarray:
            rows = r.stop - r.start
            a = np.empty((rows, ke + 1), order="F")
            if wcopy is not None:
                a[:, :ke] = wcopy[r]
            elif self.kp:
                np.subtract(xe[r], self.q0[r] @ c, out=a[:, :ke])
            else:
                a[:, :ke] = xe[r]
            a[:, ke] = self.yperp[r]
            if rows < ke + 1:
                return a
            qr, _tau, _work, info = _dgeqrf(a, overwrite_a=1)
            if info != 0:  # pragma: no cover - LAPACK argument errors only
                raise RuntimeError(f"LAPACK dgeqrf failed with info={info}")
            return np.triu(qr[: ke + 1, : ke + 1])

        rs = _pmap(block, chunks)
        if len(rs) == 1:
            return c, wcopy, rs[0]
        stacked = np.asfortranarray(np.vstack(rs))
        qr, _tau, _work, info = _dgeqrf(stacked, overwrite_a=1)
        if info != 0:  # pragma: no cover
            raise RuntimeError(f"LAPACK dgeqrf failed with info={info}")
        return c, wcopy, np.triu(qr[: ke + 1, : ke + 1])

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
        noise : tuple or None
            ``(xe, c, rw, w)`` as in :class:`SubsetFit`, None without noise columns.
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
            return t, b, rho2, (xe, c, rw, w)
        rho2 = float(self.yperp @ self.yperp)
        return t, self.qy.copy(), rho2, None

    def ls(self, cols, eps: np.ndarray | None = None, extra=()) -> SubsetFit:
        """Least squares of the columns ``cols`` (noise columns built from ``eps``).

        Parameters
        ----------
        cols : sequence of int
            Columns of the sub-model.
        eps : ndarray, optional
            Prediction errors for the noise columns.
        extra : sequence of int
            Further columns compressed along with ``cols`` (kept in ``fit.t`` so that sub-models
            of ``cols ∪ extra`` can later be solved by :meth:`refit` without O(N) work, and
            partial F statistics of the extra columns come for free).

        Raises
        ------
        RankDeficientError
            If the sub-model's regressor matrix is numerically rank deficient.
        """
        cols = np.asarray(cols, dtype=int)
        k = int(cols.size)
        if self.n <= k:
            raise RankDeficientError(
                f"least squares needs more rows than columns ({self.n} rows for {k} terms)"
            )
        in_cols = set(cols.tolist())
        ext = np.array([int(c) for c in extra if int(c) not in in_cols], dtype=int)
        all_cols = np.concatenate([cols, ext]).astype(int)
        t, b, rho2, noise = self.compressed(all_cols, eps)
        return self._solve(cols, t, all_cols, b, rho2, noise, eps, all_cols[self.noise_mask[all_cols]])

    def refit(self, fit: SubsetFit, cols) -> SubsetFit:
        """Least squares of ``cols`` ⊂ ``fit.t_cols`` with ``fit``'s noise regressors (no O(N) rebuild).

        The compressed coordinates of those columns are columns of ``fit.t``, so this is exact
        least squares of ``cols`` with the noise columns built from ``fit.eps_in``.
        """
        cols = np.asarray(cols, dtype=int)
        noise = None if fit.xe is None else (fit.xe, fit.c, fit.rw, fit.w)
        return self._solve(cols, fit.t, fit.t_cols, fit.b, fit.rho2, noise, fit.eps_in, fit.xe_cols)

    def _solve(self, cols, t_all, t_cols, b, rho2, noise, eps, xe_cols) -> SubsetFit:
        k = int(cols.size)
        self.n_ls += 1
        where_t = {int(c): i for i, c in enumerate(t_cols)}
        t = t_all[:, [where_t[int(c)] for c in cols]]
        xe, c, rw, w = noise if noise is not None else (None, None, None, None)
        extra = {
            "xe": xe,
            "c": c,
            "rw": rw,
            "w": w,
            "eps_in": eps,
            "t": t_all,
            "b": b,
            "rho2": rho2,
            "t_cols": np.asarray(t_cols, dtype=int),
            "xe_cols": None if xe_cols is None or xe is None else np.asarray(xe_cols, dtype=int),
        }
        if k == 0:
            res = self.y.copy()
            return SubsetFit(
                cols,
                np.zeros(0),
                res,
                float(res @ res),
                self.n,
                np.zeros((t.shape[0], 0)),
                np.zeros((0, 0)),
                np.zeros(0, dtype=int),
                **extra,
            )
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
        if is_noise.any():
            where = {int(cc): i for i, cc in enumerate(extra["xe_cols"])}
            coef = np.zeros(xe.shape[1])
            coef[[where[int(cc)] for cc in cols[is_noise]]] = theta[is_noise]
            fitted += xe @ coef
        res = self.y - fitted
        rss = float(res @ res)
        return SubsetFit(cols, theta, res, rss, self.n - k, qa, ra, pa, **extra)

    def partial_f(self, fit: SubsetFit, candidates) -> tuple[np.ndarray, int]:
        """Partial F of adding each candidate (⊂ ``fit.t_cols``) to the sub-model ``fit``.

        Returns
        -------
        F : ndarray
            One value per candidate (NaN for a candidate linearly dependent on the model).
        dof : int
            Denominator degrees of freedom N − k − 1.
        """
        if isinstance(fit, PemFit):
            from ._pem import score_f

            return score_f(self, fit, candidates)
        where_t = {int(c): i for i, c in enumerate(fit.t_cols)}
        a = fit.t[:, [where_t[int(c)] for c in fit.cols]]
        x = fit.t[:, [where_t[int(c)] for c in candidates]]
        k = fit.k
        q = np.linalg.qr(a)[0] if k else np.zeros((fit.t.shape[0], 0))
        r = fit.b - q @ (q.T @ fit.b)
        rss = float(r @ r) + fit.rho2
        w = x - q @ (q.T @ x)
        w -= q @ (q.T @ w)
        nrm2 = np.sum(w * w, axis=0)
        col2 = np.sum(x * x, axis=0)
        ok = nrm2 > 1e-20 * np.maximum(col2, np.finfo(float).tiny)
        g = w.T @ r
        drss = np.where(ok, g * g / np.where(ok, nrm2, 1.0), 0.0)
        dof = self.n - k - 1
        out = np.full(len(candidates), np.nan)
        new_rss = np.maximum(rss - drss, np.finfo(float).tiny)
        out[ok] = drss[ok] / (new_rss[ok] / dof)
        return out, dof

    # ------------------------------------------------------------------ ELS
    def els(
        self,
        cols,
        *,
        initial_errors: np.ndarray | None = None,
        start: SubsetFit | None = None,
        extra=(),
        max_iter: int = 50,
        tol: float = 1e-6,
        warn: bool = True,
        pem_step_tol: float | None = None,
    ) -> SubsetFit:
        """Extended least squares of the sub-model ``cols`` (same iteration as the core ELS).

        Parameters
        ----------
        cols : sequence of int
            Design columns.
        initial_errors : ndarray, optional
            Warm start (e.g. the previous elimination step's prediction errors); default: the
            residuals of least squares on the sub-model's process terms.
        start : SubsetFit, optional
            A fit of a super-model (e.g. the previous elimination step).  The first iteration is
            then the exact :meth:`refit` of ``start`` — least squares with ``start``'s noise
            regressors, no O(N) rebuild — tested for convergence like any ELS iteration (its
            input errors are ``start.eps_in``).  Any ``cols ⊂ start.t_cols`` qualifies.
        extra : sequence of int
            Columns compressed along with the sub-model at every iteration (see :meth:`ls`).
        max_iter : int, default 50
            Maximum number of least-squares refits.
        tol : float, default 1e-6
            Convergence test ‖ε_k − ε_{k−1}‖ / ‖ε_k‖ < tol.
        warn : bool, default True
            Warn (:class:`~narmax.estimation.ConvergenceWarning`) at the iteration limit.
        pem_step_tol : float, optional
            Convergence test of a prediction-error fit, in standard errors per step (default
            :data:`~narmax.selection._pem.PEM_STEP_TOL`; larger for screening fits).

        Returns
        -------
        SubsetFit
        """
        cols = np.asarray(cols, dtype=int)
        if max_iter < 1:
            raise ParameterError(f"max_iter must be >= 1, got {max_iter}")
        noise = self.noise_mask[cols]
        extra = [int(c) for c in extra]
        if not noise.any():
            fit = self.ls(cols, None, [c for c in extra if not self.noise_mask[c]])
            if any(self.noise_mask[c] for c in extra):
                fit = self.ls(cols, fit.residuals, extra)  # same θ; noise candidates from its residuals
            return fit
        if self.use_pem:
            return self._pem(cols, start, initial_errors, max_iter, pem_step_tol)
        auto = self.estimator == "auto"
        shared = auto and start is None and initial_errors is None and not extra
        if shared:
            # a cold "auto" fit is the same computation in every fitter of this design: share it
            cache = self.design.__dict__.setdefault("_auto_cold_fits", {})
            key = (self.residual_mode, tuple(int(c) for c in cols), max_iter, tol, pem_step_tol)
            if key in cache:
                fit = copy.copy(cache[key])
                self.use_pem = self.use_pem or isinstance(fit, PemFit)
                return fit
            fit = self._els_iterations(cols, None, None, extra, max_iter, tol, warn, pem_step_tol)
            cache[key] = fit
            return copy.copy(fit)
        return self._els_iterations(cols, start, initial_errors, extra, max_iter, tol, warn, pem_step_tol)

    def _els_iterations(self, cols, start, initial_errors, extra, max_iter, tol, warn, pem_step_tol) -> SubsetFit:
        """The ELS loop of :meth:`els` (handing over to prediction error under ``estimator="auto"``)."""
        noise = self.noise_mask[cols]
        first = None
        if (
            start is not None
            and not isinstance(start, PemFit)
            and start.eps_in is not None
            and start.t_cols is not None
            and set(cols.tolist()) <= set(start.t_cols.tolist())
            and set(int(c) for c in extra) <= set(start.t_cols.tolist())
        ):
            first = self.refit(start, cols)
            eps = start.eps_in
        elif initial_errors is None:
            eps = self.ls(cols[~noise]).residuals
        else:
            eps = np.asarray(initial_errors, dtype=float)
        limit = 1e6 * max(self.yy, np.finfo(float).tiny)
        changes: list[float] = []
        converged = False
        fit = None
        auto = self.estimator == "auto"
        for it in range(1, max_iter + 1):
            if first is not None:
                fit, first = first, None
            else:
                fit = self.ls(cols, eps, extra)
            new_eps = (
                fit.residuals if self.residual_mode == "regression" else self._recursive(cols, fit.theta)
            )
            energy = float(new_eps @ new_eps)
            if not np.isfinite(energy) or energy > limit:
                if auto:
                    break
                raise divergence_error(it, energy)
            change = relative_change(new_eps, eps, energy)
            changes.append(change)
            eps = new_eps
            if change < tol:
                converged = True
                break
            if stalled(changes, AUTO_STALL_WINDOW if auto else self.stall_window):
                break
        assert fit is not None
        if auto and not converged:
            self.use_pem = True
            return self._pem(cols, fit, None, max_iter, pem_step_tol)
        if not converged and warn:
            warn_not_converged(it if it < max_iter else None, max_iter, changes, tol, stacklevel=3)
        fit.iterations = it
        fit.converged = converged
        fit.changes = changes
        if self.residual_mode == "recursive":
            fit.errors = eps
        return fit

    def _pem(
        self, cols: np.ndarray, start: SubsetFit | None, initial_errors, max_iter: int, step_tol: float | None
    ) -> SubsetFit:
        """Prediction-error fit of ``cols``, warm-started from ``start`` (its θ on the common columns).

        Without a prediction-error ``start`` (the first fit of a selection), the start comes from a
        fit on the first ``COARSE_ROWS`` rows when the data are at least four times longer: from the
        least-squares start, Gauss–Newton needs 10–15 steps to move the noise model onto the unit
        circle's neighbourhood (measured on the aeroelastic system), and on a quarter of the rows or
        less they cost a quarter or less; the full-data fit then takes two or three.  The result of
        such a cold fit is shared, through the design, by every fitter of the same design and settings
        (the methods of one Monte-Carlo realization), bit for bit what each would have computed.
        """
        from ._pem import PEM_MAX_ITER, PEM_STEP_TOL, pem_fit

        iters = min(max_iter, PEM_MAX_ITER)
        opts = {"max_iter": iters, "step_tol": PEM_STEP_TOL if step_tol is None else float(step_tol)}
        keep = self.pem_rows()
        if isinstance(start, PemFit) and start.k:
            theta0 = _reduced_start(start, cols)
            if set(int(c) for c in cols) - set(int(c) for c in start.cols):
                # a new term starts at zero, possibly far from its estimate (a new noise lag moves the
                # whole noise model): find the way on the coarse rows first
                theta0 = self._coarse_start(cols, theta0, opts)
            return pem_fit(self, cols, theta0, keep=keep, **opts)
        cache = self.design.__dict__.setdefault("_pem_cold_fits", {})
        key = (self.residual_mode, tuple(int(c) for c in cols), iters, opts["step_tol"],
               None if start is None else start.theta.tobytes(),
               None if initial_errors is None else hashlib.sha1(np.asarray(initial_errors).tobytes()).digest())
        if key in cache:
            return copy.copy(cache[key])
        if start is not None and start.k:
            theta0 = _theta_on(start, cols)
        else:
            proc = cols[~self.noise_mask[cols]]
            theta0 = _theta_on(self.ls(cols, initial_errors) if initial_errors is not None else self.ls(proc), cols)
        theta0 = self._coarse_start(cols, theta0, opts)
        self.n_pem += 1
        fit = pem_fit(self, cols, theta0, keep=keep, **opts)
        cache[key] = fit
        return copy.copy(fit)

    def _coarse_start(self, cols: np.ndarray, theta0: np.ndarray, opts: dict) -> np.ndarray:
        """``theta0`` refined by a prediction-error fit on the coarse rows (unchanged for short data or on failure)."""
        from ._pem import pem_fit

        coarse = self._coarse_fitter()
        if coarse is None:
            return theta0
        with contextlib.suppress(NarmaxError, np.linalg.LinAlgError):
            return pem_fit(coarse, cols, theta0, keep=coarse.pem_rows(), **opts).theta
        return theta0

    def pem_rows(self) -> np.ndarray:
        """Rows of the prediction-error criterion: all but a start-up burn-in (the same for every sub-model).

        The burn-in (:func:`narmax.selection._pem.burn_in_mask`) follows the AR polynomial of least
        squares on all process candidates: a property of the data, not of the sub-model, so every
        sub-model and every method is judged on the same rows.
        """
        if self.pem_keep is None:
            from ._pem import burn_in_mask

            theta = self.ls(self.proc).theta if self.kp else np.zeros(0)
            self.pem_keep = burn_in_mask(self.design, self.proc, theta)
        return self.pem_keep

    def _coarse_fitter(self) -> SubsetFitter | None:
        """A fitter of the first ``COARSE_ROWS`` rows (records in order; built once), or None for short data."""
        if self.n < 4 * COARSE_ROWS:
            return None
        if self._coarse is not None:
            return self._coarse
        design = self.design
        records, rows = [], 0
        for r in design.records:
            take = min(r.n_samples - design.max_lag, COARSE_ROWS - rows)
            if take <= 10 * max(design.max_lag, 1):
                break
            records.append(r.slice(0, design.max_lag + take))
            rows += take
            if rows >= COARSE_ROWS:
                break
        if not records:
            return None
        coarse = Design(design.terms, records, max_lag=design.max_lag)
        self._coarse = SubsetFitter(coarse, self.residual_mode, self.stall_window, estimator="pem")
        return self._coarse

    def _recursive(self, cols: np.ndarray, theta: np.ndarray) -> np.ndarray:
        from ..recursion import design_prediction_errors

        return design_prediction_errors(self.design, cols, theta)

    # ------------------------------------------------------------------ bases for bootstrap
    def resampled_product(
        self, fit: SubsetFit, e: np.ndarray, idx, block_rows: int = 4096, workers: int = 1
    ) -> np.ndarray:
        """``Q_Sᵀ E*`` with ``E*[n, b] = e[idx[n, b]]``, accumulated over row blocks (shape (k, B)).

        ``E*`` is never stored whole: each block of rows is gathered by a compiled loop and enters
        one BLAS product, so the whole computation is one ``(· × N)(N × B)`` product.  The left
        factor is either the basis ``[Q₀ | W]`` of the compressed coordinates (``m`` columns,
        mapped to ``Q_S`` afterwards by ``R_W⁻ᵀ`` and ``Q_Aᵀ``) or ``Q_S`` itself (``k`` columns,
        formed first), whichever needs fewer flops.

        Parameters
        ----------
        fit : SubsetFit
            The sub-model.
        e : ndarray, shape (N,)
            Residuals to resample.
        idx : ndarray (N, B) or list of (int, int, ndarray)
            Resampling indices, or fixed column blocks ``(b0, b1, idx[:, b0:b1])`` of them; the
            blocks are processed by ``workers`` threads, and since every block's arithmetic is
            fixed the result does not depend on ``workers``.
        block_rows : int
            Rows per gathered block.
        workers : int
            Threads.
        """
        blocks = [(0, idx.shape[1], idx)] if isinstance(idx, np.ndarray) else list(idx)
        b = blocks[-1][1]
        n = self.n
        k = fit.k
        if k == 0:
            return np.zeros((0, b))
        pem = isinstance(fit, PemFit)
        w = None if pem else self.projected_noise(fit)
        ke = 0 if w is None else w.shape[1]
        m = self.kp + ke
        explicit = m * k + k * b < m * b
        e = np.ascontiguousarray(e, dtype=float)
        if pem:
            left = fit.g  # Q_Sᵀ E* = R⁻ᵀ (Ψ̃ᵀ E*), applied below
        elif explicit:
            left = self.explicit_q(fit)
        elif w is None:
            left = self.q0
        else:
            left = np.hstack([self.q0, w])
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
        if pem:
            return scipy.linalg.solve_triangular(fit.ra, out, trans="T", check_finite=False)
        if explicit:
            return out
        if w is not None:
            out[self.kp :] = scipy.linalg.solve_triangular(
                fit.rw[:ke, :ke], out[self.kp :], trans="T", check_finite=False
            )
        return fit.qa.T @ out

    def projected_noise(self, fit: SubsetFit) -> np.ndarray | None:
        """``W = xe − Q₀c``: the sub-model's noise columns with span(Q₀) removed (None without)."""
        if fit.xe is None:
            return None
        if fit.w is None:
            fit.w = fit.xe - self.q0 @ fit.c
        return fit.w

    def deviations(self, fit: SubsetFit, qtf: np.ndarray) -> np.ndarray:
        """``R⁻¹ (Q_Sᵀ E)`` in the order of ``fit.cols`` (shape (k, B))."""
        coef = scipy.linalg.solve_triangular(fit.ra, qtf, check_finite=False)
        out = np.empty_like(coef)
        out[fit.pa] = coef
        return out

    def explicit_q(self, fit: SubsetFit) -> np.ndarray:
        """Orthonormal factor ``Q_S`` (n_rows × k) of the sub-model, in pivoted order."""
        if isinstance(fit, PemFit):
            return scipy.linalg.solve_triangular(fit.ra, fit.g.T, trans="T", check_finite=False).T
        q = self.q0 @ fit.qa[: self.kp]
        w = self.projected_noise(fit)
        if w is not None:
            ke = w.shape[1]
            qw = scipy.linalg.solve_triangular(fit.rw[:ke, :ke], w.T, trans="T", check_finite=False).T
            q += qw @ fit.qa[self.kp :]
        return q

    def to_els_result(self, fit: SubsetFit) -> ELSResult:
        """The core :class:`~narmax.estimation.ELSResult` of a sub-model fit."""
        if isinstance(fit, PemFit):
            q = self.explicit_q(fit)
            ls = LSFit(fit.theta.copy(), fit.residuals.copy(), fit.rss, fit.dof, fit.rss / fit.dof, q,
                       fit.ra.copy(), fit.pa.copy())
            excluded = 0 if fit.keep is None else int((~fit.keep).sum())
            return ELSResult(fit.cols.copy(), fit.theta.copy(), fit.residuals.copy(), ls, fit.g, 0,
                             fit.converged, [], "pem", fit.iterations, excluded)
        psi = self.design.matrix(fit.eps_in, fit.cols)
        k = fit.k
        dof = self.n - k
        lsres = fit.residuals.copy()
        lsrss = float(lsres @ lsres)
        if k:
            q = self.explicit_q(fit)
            ls = LSFit(fit.theta.copy(), lsres, lsrss, dof, lsrss / dof, q, fit.ra.copy(), fit.pa.copy())
        else:
            ls = LSFit(
                np.zeros(0),
                lsres,
                lsrss,
                dof,
                lsrss / dof,
                np.zeros((self.n, 0)),
                np.zeros((0, 0)),
                np.zeros(0, dtype=int),
            )
        return ELSResult(
            fit.cols.copy(),
            fit.theta.copy(),
            fit.prediction_errors.copy(),
            ls,
            psi,
            fit.iterations,
            fit.converged,
            list(fit.changes),
        )


def _theta_on(fit: SubsetFit, cols: np.ndarray) -> np.ndarray:
    """``fit``'s coefficients on the columns ``cols`` (zero where ``fit`` has no such term)."""
    where = {int(c): i for i, c in enumerate(fit.cols)}
    return np.array([fit.theta[where[int(c)]] if int(c) in where else 0.0 for c in cols])


def _reduced_start(start: PemFit, cols: np.ndarray) -> np.ndarray:
    """Start for a prediction-error fit of ``cols`` from the fit ``start`` of another sub-model.

    Terms of ``start`` that are dropped are projected out through its Gauss–Newton quadratic model:
    θ_S = θ̂_S + (Ψ̃_SᵀΨ̃_S)⁻¹ Ψ̃_SᵀΨ̃_R θ̂_R (S kept, R dropped) — the exact minimiser of the linearised
    criterion with θ_R = 0, so the fit itself needs one or two steps.  New terms start at zero.
    """
    where = {int(c): i for i, c in enumerate(start.cols)}
    kept = [where[int(c)] for c in cols if int(c) in where]
    in_cols = set(int(c) for c in cols)
    dropped = [i for i in range(start.k) if int(start.cols[i]) not in in_cols]
    theta_s = start.theta[kept].copy()
    if dropped and kept:
        gram = start.ra.T @ start.ra  # Ψ̃ᵀΨ̃ of ``start`` (pa is the identity)
        try:
            theta_s += np.linalg.solve(gram[np.ix_(kept, kept)], gram[np.ix_(kept, dropped)] @ start.theta[dropped])
        except np.linalg.LinAlgError:  # pragma: no cover - the kept block of a full-rank Gram is regular
            pass
    value = dict(zip((int(start.cols[i]) for i in kept), theta_s, strict=True))
    return np.array([value.get(int(c), 0.0) for c in cols])


ROW_CHUNK = 16384
"""Rows per block of the threaded O(N) kernels (fixed, so results do not depend on the thread count)."""

_EXECUTOR: ThreadPoolExecutor | None = None


def _row_chunks(n: int) -> list[slice]:
    """Fixed row blocks: one block up to 1.5 chunks, else blocks of ROW_CHUNK rows (last one longer)."""
    if n <= ROW_CHUNK * 3 // 2:
        return [slice(0, n)]
    edges = list(range(0, n - ROW_CHUNK // 2, ROW_CHUNK)) + [n]
    return [slice(a, b) for a, b in zip(edges[:-1], edges[1:], strict=True)]


def _pmap(fn, items: list) -> list:
    """``[fn(x) for x in items]`` on the shared worker threads (in order)."""
    global _EXECUTOR
    workers = worker_count()
    if workers <= 1 or len(items) <= 1:
        return [fn(x) for x in items]
    if _EXECUTOR is None:
        _EXECUTOR = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="narmax")
    return list(_EXECUTOR.map(fn, items))


@numba.njit(cache=True, nogil=True)
def _gather(e, idx, out):  # pragma: no cover - compiled
    """out[i, j] = e[idx[i, j]]."""
    for i in range(idx.shape[0]):
        for j in range(idx.shape[1]):
            out[i, j] = e[idx[i, j]]


def _rank_error(r: np.ndarray, perm: np.ndarray, rank: int, names: list[str]) -> None:
    from ..estimation import _raise_rank_deficient

    _raise_rank_deficient(r, perm, rank, names)

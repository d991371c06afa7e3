"""Fits of sub-models in structure detection: one interface (:class:`SubModelFit`), two estimators.

A structure-detection method fits many sub-models of one candidate set
(:class:`~narmax.estimation.SubsetFitter`).  Each fit is a :class:`SubsetFit` (least squares / ELS in
compressed coordinates, this module) or a :class:`~narmax.estimation.pem.PemFit` (prediction error by
Gauss–Newton, next to the algorithm in :mod:`narmax.estimation.pem`).  Both answer the questions the
testers and the elimination driver ask through the same methods, so nothing above the estimation layer
branches on the type:

=====================================  ====================================  ==================================
question                               ELS / least squares (SubsetFit)       prediction error (PemFit)
=====================================  ====================================  ==================================
``unscaled_covariance()``              (ΨᵀΨ)⁻¹ (Eqs. 9–10)                   (Ψ̃ᵀΨ̃)⁻¹
``asymptotic_unscaled_covariance()``   ELS sandwich M⁻¹M⁻ᵀ                   (Ψ̃ᵀΨ̃)⁻¹
``resampling_population()``            the residuals                         kept rows' prediction errors
``replicate_deviations()``             R⁻¹Qᵀε* or M⁻¹Qᵀε* (linearised)       (Ψ̃ᵀΨ̃)⁻¹Ψ̃ᵀε*
``partial_f()``                        partial F of least squares            score test with Ψ̃
``with_candidates()``                  re-compress with the candidates       itself (score tests need nothing)
``is_precise(tol)``                    ELS change below ``tol``              always (Gauss–Newton converged)
``start_for_added_terms()``            None (ELS warm-starts by its errors)  itself (new terms start at zero)
``to_result()``                        :class:`~.results.ELSResult`          :class:`~.results.PEMResult`
=====================================  ====================================  ==================================

``fitter`` arguments are the :class:`~narmax.estimation.submodel.SubsetFitter` of the design the fit
belongs to.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import scipy.linalg

from .bootstrap_kernel import IndexBlocks, blocked_product, index_blocks
from .lstsq import LSFit, unscaled_covariance
from .results import ELSResult
from .sandwich import els_factor, sandwich_unscaled_covariance

__all__ = ["SubModelFit", "SubsetFit"]

_UNSET: Any = object()


@dataclass(eq=False, kw_only=True)
class SubModelFit:
    """What every sub-model fit has: the coefficients of some design columns and their errors.

    Attributes
    ----------
    cols : ndarray of int
        Design columns of the sub-model, in the order of ``theta``.
    theta : ndarray
        Coefficients.
    residuals : ndarray, shape (n_rows,)
        Residuals of the fit (least squares), or prediction errors on the criterion's rows.
    rss : float
        Residual sum of squares of the criterion.
    dof : int
        Residual degrees of freedom.
    eps_in : ndarray or None
        Prediction errors the noise regressors were built from (None without noise columns).
    iterations : int
        ELS refits (SubsetFit) or Gauss–Newton steps (PemFit).
    converged : bool
        Whether the estimator's convergence test held.
    changes : list of float
        Relative ELS residual change per refit, or Gauss–Newton step sizes in standard errors.
    """

    cols: np.ndarray
    theta: np.ndarray
    residuals: np.ndarray
    rss: float
    dof: int
    eps_in: np.ndarray | None = None
    iterations: int = 0
    converged: bool = True
    changes: list[float] = field(default_factory=list)

    @property
    def estimator(self) -> str:  # pragma: no cover - every fit class defines it
        """``"ls"``, ``"els"`` or ``"pem"``: the estimator that produced the fit."""
        raise NotImplementedError

    @property
    def k(self) -> int:
        """Number of coefficients."""
        return int(self.cols.shape[0])

    @property
    def prediction_errors(self) -> np.ndarray:
        """Prediction errors ε̂ (Eq. 5) after this fit."""
        return self.residuals

    @property
    def sigma2(self) -> float:
        """σ̂² = ε̂ᵀε̂ / dof (Eq. 10), from the prediction errors."""
        e = self.prediction_errors
        return float(e @ e) / self.dof

    def unscaled_covariance(self) -> np.ndarray:  # pragma: no cover - every fit class defines it
        """The estimator's own unscaled covariance (σ̂² times it is P̂)."""
        raise NotImplementedError

    def std_errors(self) -> np.ndarray:
        """Standard errors √P̂_ii from :meth:`unscaled_covariance`."""
        return np.sqrt(np.clip(np.diag(self.unscaled_covariance()), 0.0, None) * self.sigma2)

    def theta_on(self, cols: Sequence[int]) -> np.ndarray:
        """The coefficients on the columns ``cols`` (zero where this fit has no such term)."""
        where = {int(c): i for i, c in enumerate(self.cols)}
        return np.array([self.theta[where[int(c)]] if int(c) in where else 0.0 for c in cols])


@dataclass(eq=False, kw_only=True)
class SubsetFit(SubModelFit):
    """Least-squares / ELS fit of a subset of design columns, in compressed coordinates.

    Attributes
    ----------
    qa, ra, pa : ndarray
        Pivoted QR of the compressed regressor block: ``T[:, pa] = qa @ ra``.
    xe, c, rw : ndarray or None
        Noise columns (``n_rows × kₑ``), their coordinates ``Q₀ᵀxe`` and the triangular factor of
        ``[W | y⊥]`` with ``W = xe − Q₀c``; ``None`` without noise columns.
    w : ndarray or None
        ``W`` itself when it had to be re-orthogonalised (otherwise recomputed on demand).
    t, b, rho2, t_cols
        The compressed problem: coordinates of the design columns ``t_cols`` ⊇ ``cols``, of the
        target, and the target's squared norm outside them.
    xe_cols : ndarray of int or None
        Design column of each column of ``xe`` (a superset of the fit's noise columns after a
        :meth:`SubsetFitter.refit`).
    errors : ndarray or None
        ELS prediction errors after this fit when they are not the residuals (the one-step errors
        of the recursive variant); ``None`` means the residuals.
    """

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
    errors: np.ndarray | None = None
    _sandwich: Any = field(default=_UNSET, init=False, repr=False)

    @property
    def estimator(self) -> str:
        """``"els"`` when the sub-model has noise columns, else ``"ls"``."""
        if self.xe_cols is None or not self.k:
            return "ls"
        return "els" if set(self.cols.tolist()) & set(self.xe_cols.tolist()) else "ls"

    @property
    def prediction_errors(self) -> np.ndarray:
        """ELS prediction errors ε̂ (Eq. 5) after this fit."""
        return self.residuals if self.errors is None else self.errors

    def unscaled_covariance(self) -> np.ndarray:
        """(Ψ_SᵀΨ_S)⁻¹ from the triangular factor."""
        return unscaled_covariance(self.ra, self.pa)

    # ------------------------------------------------------------------ covariance
    def sandwich_factor(self, fitter: Any) -> np.ndarray | None:
        """M = Q_SᵀΨ̃ of the ELS sandwich covariance (:func:`~.sandwich.els_factor`), computed once."""
        if self._sandwich is _UNSET:
            self._sandwich = els_factor(fitter, self)
        return self._sandwich

    def asymptotic_unscaled_covariance(self, fitter: Any) -> np.ndarray:
        """M⁻¹M⁻ᵀ in the order of ``cols``: accounts for the estimated noise regressors (LS (ΨᵀΨ)⁻¹ without)."""
        m = self.sandwich_factor(fitter)
        if m is None:
            return self.unscaled_covariance()
        return sandwich_unscaled_covariance(m, self.pa)

    # ------------------------------------------------------------------ bases
    def projected_noise(self, fitter: Any) -> np.ndarray | None:
        """``W = xe − Q₀c``: the noise columns with span(Q₀) removed (None without noise columns)."""
        if self.xe is None:
            return None
        if self.w is None:
            self.w = self.xe - fitter.q0 @ self.c
        return self.w

    def explicit_q(self, fitter: Any) -> np.ndarray:
        """Orthonormal factor ``Q_S`` (n_rows × k) of the sub-model, in pivoted order."""
        q = fitter.q0 @ self.qa[: fitter.kp]
        w = self.projected_noise(fitter)
        if w is not None:
            ke = w.shape[1]
            qw = scipy.linalg.solve_triangular(self.rw[:ke, :ke], w.T, trans="T", check_finite=False).T
            q += qw @ self.qa[fitter.kp :]
        return q

    # ------------------------------------------------------------------ bootstrap
    def resampling_population(self) -> np.ndarray:
        """The values the residual bootstrap resamples: the least-squares residuals."""
        return self.residuals

    def resampled_product(
        self, fitter: Any, e: np.ndarray, idx: np.ndarray | IndexBlocks, block_rows: int = 4096, workers: int = 1
    ) -> np.ndarray:
        """``Q_Sᵀ E*`` with ``E*[n, b] = e[idx[n, b]]`` (shape (k, B)), by :func:`~.bootstrap_kernel.blocked_product`.

        The left factor is either the basis ``[Q₀ | W]`` of the compressed coordinates (``m`` columns,
        mapped to ``Q_S`` afterwards by ``R_W⁻ᵀ`` and ``Q_Aᵀ``) or ``Q_S`` itself (``k`` columns, formed
        first), whichever needs fewer flops.

        Parameters
        ----------
        fitter : SubsetFitter
            The fitter of the design.
        e : ndarray, shape (N,)
            Values to resample.
        idx : ndarray (N, B) or list of (int, int, ndarray)
            Resampling indices, or fixed column blocks of them.
        block_rows : int, default 4096
            Rows per gathered block.
        workers : int, default 1
            Threads (the result does not depend on it).
        """
        blocks = index_blocks(idx)
        b = blocks[-1][1]
        k = self.k
        if k == 0:
            return np.zeros((0, b))
        w = self.projected_noise(fitter)
        ke = 0 if w is None else w.shape[1]
        m = fitter.kp + ke
        explicit = m * k + k * b < m * b
        e = np.ascontiguousarray(e, dtype=float)
        if explicit:
            left = self.explicit_q(fitter)
        elif w is None:
            left = fitter.q0
        else:
            left = np.hstack([fitter.q0, w])
        out = blocked_product(left, e, blocks, block_rows, workers)
        if explicit:
            return out
        if w is not None:
            out[fitter.kp :] = scipy.linalg.solve_triangular(
                self.rw[:ke, :ke], out[fitter.kp :], trans="T", check_finite=False
            )
        return self.qa.T @ out

    def deviations(self, qtf: np.ndarray) -> np.ndarray:
        """``R⁻¹ (Q_Sᵀ E)`` in the order of ``cols`` (shape (k, B)): re-estimates with fixed noise regressors."""
        coef = scipy.linalg.solve_triangular(self.ra, qtf, check_finite=False)
        out = np.empty_like(coef)
        out[self.pa] = coef
        return out

    def replicate_deviations(
        self,
        fitter: Any,
        e: np.ndarray,
        idx: np.ndarray | IndexBlocks,
        block_rows: int = 4096,
        workers: int = 1,
        *,
        linearized: bool = False,
    ) -> np.ndarray:
        """θ*_b − θ̂ of every bootstrap replicate (k × B) for the resampled values ``e[idx]``.

        With ``linearized=True`` the noise regressors are re-estimated to first order, M⁻¹Q_Sᵀε*
        (:mod:`~narmax.estimation.sandwich`); otherwise they are held fixed, R⁻¹Q_Sᵀε*.

        Parameters
        ----------
        fitter : SubsetFitter
            The fitter of the design.
        e : ndarray, shape (N,)
            Values to resample.
        idx : ndarray (N, B) or list of (int, int, ndarray)
            Resampling indices, or fixed column blocks of them.
        block_rows : int, default 4096
            Rows per gathered block.
        workers : int, default 1
            Threads.
        linearized : bool, default False
            Linearised re-estimation of the noise regressors.
        """
        qtf = self.resampled_product(fitter, e, idx, block_rows, workers)
        m = self.sandwich_factor(fitter) if linearized else None
        if m is None:
            return self.deviations(qtf)
        dev = np.empty_like(qtf)
        dev[self.pa] = np.linalg.solve(m, qtf)
        return dev

    # ------------------------------------------------------------------ candidates
    def covers(self, candidates: Sequence[int]) -> bool:
        """True when the compressed problem holds every candidate column (partial F needs no O(N) work)."""
        return self.t_cols is not None and set(int(c) for c in candidates) <= set(self.t_cols.tolist())

    def with_candidates(self, fitter: Any, candidates: Sequence[int]) -> SubsetFit:
        """The same least-squares fit compressed together with ``candidates`` (for their partial F).

        The noise candidates are built from the fit's own noise regressors' errors, or — for a model
        without noise terms — from its residuals.
        """
        if not len(candidates):
            return self
        if self.eps_in is not None:
            return fitter.ls(self.cols, self.eps_in, candidates)
        return fitter.els(self.cols, extra=candidates)

    def partial_f(self, fitter: Any, candidates: Sequence[int]) -> tuple[np.ndarray, int]:
        """Partial F of adding each candidate to the sub-model (least squares with these noise regressors).

        Candidates outside the compressed problem are compressed first (one O(N) pass).

        Returns
        -------
        F : ndarray
            One value per candidate (NaN for a candidate linearly dependent on the model).
        dof : int
            Denominator degrees of freedom N − k − 1.
        """
        if not self.covers(candidates):
            return fitter.ls(self.cols, self.eps_in, candidates).partial_f(fitter, candidates)
        where_t = {int(c): i for i, c in enumerate(self.t_cols)}
        a = self.t[:, [where_t[int(c)] for c in self.cols]]
        x = self.t[:, [where_t[int(c)] for c in candidates]]
        k = self.k
        q = np.linalg.qr(a)[0] if k else np.zeros((self.t.shape[0], 0))
        r = self.b - q @ (q.T @ self.b)
        rss = float(r @ r) + self.rho2
        w = x - q @ (q.T @ x)
        w -= q @ (q.T @ w)
        nrm2 = np.sum(w * w, axis=0)
        col2 = np.sum(x * x, axis=0)
        ok = nrm2 > 1e-20 * np.maximum(col2, np.finfo(float).tiny)
        g = w.T @ r
        drss = np.where(ok, g * g / np.where(ok, nrm2, 1.0), 0.0)
        dof = fitter.n - k - 1
        out = np.full(len(candidates), np.nan)
        new_rss = np.maximum(rss - drss, np.finfo(float).tiny)
        out[ok] = drss[ok] / (new_rss[ok] / dof)
        return out, dof

    # ------------------------------------------------------------------ warm starts
    def is_precise(self, tol: float) -> bool:
        """True when the last ELS iteration changed the prediction errors by less than ``tol``."""
        return bool(self.changes) and self.changes[-1] < tol

    def can_refit(self, cols: Sequence[int], extra: Sequence[int] = ()) -> bool:
        """True when a fit of ``cols`` (compressed with ``extra``) can start as an exact :meth:`SubsetFitter.refit`."""
        if self.eps_in is None or self.t_cols is None:
            return False
        have = set(self.t_cols.tolist())
        return set(int(c) for c in cols) <= have and set(int(c) for c in extra) <= have

    def start_for_added_terms(self) -> None:
        """None: an ELS fit of a model with new terms warm-starts through these prediction errors instead."""
        return None

    def pem_start(self, cols: Sequence[int]) -> None:
        """None: a prediction-error fit started from an ELS fit is a cold fit (see ``SubsetFitter``)."""
        return None

    # ------------------------------------------------------------------ result
    def to_result(self, fitter: Any) -> ELSResult:
        """The public :class:`~narmax.estimation.results.ELSResult` of this fit."""
        psi = fitter.design.matrix(self.eps_in, self.cols)
        k = self.k
        dof = fitter.n - k
        lsres = self.residuals.copy()
        lsrss = float(lsres @ lsres)
        if k:
            q = self.explicit_q(fitter)
            ls = LSFit(self.theta.copy(), lsres, lsrss, dof, lsrss / dof, q, self.ra.copy(), self.pa.copy())
        else:
            ls = LSFit(np.zeros(0), lsres, lsrss, dof, lsrss / dof, np.zeros((fitter.n, 0)), np.zeros((0, 0)),
                       np.zeros(0, dtype=int))
        return ELSResult(
            self.cols.copy(),
            self.theta.copy(),
            self.prediction_errors.copy(),
            ls,
            psi,
            self.iterations,
            self.converged,
            list(self.changes),
            estimator="els" if fitter.noise_mask[self.cols].any() else "ls",
        )

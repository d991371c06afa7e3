"""Prediction-error estimation of a sub-model: damped Gauss–Newton on the one-step prediction errors.

ELS converges only where the noise model satisfies a strictly-positive-real condition; on output
noise through a lightly damped structure (the paper's aeroelastic system) it stalls 60–140 standard
errors from the truth.  :func:`pem_fit` minimises the energy of the model's own one-step prediction
errors instead, with the gradient Ψ̃ = −∂ε/∂θ of :mod:`narmax.estimation.error_filter`.  Its
pieces, and why each is there, are described in ``docs/estimation.md``:

* :class:`_ErrorRecursion` — ε(θ) set up once per fit (compiled recursion over the noise terms);
* :func:`burn_in_mask` — the start-up rows left out of the criterion;
* :func:`pem_fit` — the Gauss–Newton iteration with step halving and a stable start;
* :class:`PemFit` — its result, with the interface of :class:`~narmax.estimation.fits.SubModelFit`
  (covariance, bootstrap replicates, score tests, warm starts).

Which start a fit gets, and when structure detection switches to this estimator, is the sub-model
fitter's business (:mod:`narmax.estimation.submodel`, :mod:`narmax.estimation.switch`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg

from ..errors import RankDeficientError
from ..recursion import _cached_encoding, _compile_feedback, _recurse_cached
from ..regressors import Design
from .bootstrap_kernel import IndexBlocks, blocked_product, index_blocks
from .els_loop import divergence_error, divergence_limit
from .error_filter import (
    FilteredColumns,
    constant_filter,
    filter_coefficients,
    filtered,
    prediction_errors,
    spectral_radius,
)
from .fits import SubModelFit
from .lstsq import unscaled_covariance
from .results import PEMResult

__all__ = ["PemFit", "pem_fit", "burn_in_mask", "burn_in_rows", "PEM_STEP_TOL", "PEM_MAX_ITER", "BURN_IN_DECAY",
           "EXTRAPOLATION_MAX"]


PEM_STEP_TOL = 0.05
"""Convergence test of :func:`pem_fit`: the last Gauss–Newton step moved every coefficient by less
than this many of its standard errors (statistically invisible; a relative test on the cost would
either stop early on a flat valley or iterate for nothing)."""

PEM_MAX_ITER = 30
"""Gauss–Newton iterations of :func:`pem_fit` when the caller's ELS limit is larger."""

@dataclass(eq=False, kw_only=True)
class PemFit(SubModelFit):
    """Prediction-error (Gauss–Newton) fit of a sub-model (:func:`narmax.estimation.pem.pem_fit`).

    ``residuals`` are the one-step prediction errors on the criterion's rows (zero on the burn-in
    rows; ``eps_in`` has them on all rows), ``changes`` each step's size in standard errors.

    Attributes
    ----------
    r : ndarray, shape (k, k)
        Upper Cholesky factor of Ψ̃ᵀΨ̃, so ``unscaled_covariance()`` is (Ψ̃ᵀΨ̃)⁻¹.
    g : ndarray, shape (n_rows, k)
        Ψ̃ = −∂ε/∂θ at the estimate (zero outside ``keep``).
    lags, a : ndarray
        The error filter of Ψ̃ (:func:`narmax.estimation.error_filter.filter_coefficients`), reused
        by score tests (``a`` is None when the filter is constant: ``filter_coefs``).
    keep : ndarray of bool or None
        Rows of the criterion (None: all).
    filter_coefs : ndarray or None
        The filter's coefficients when they are constant (:func:`~narmax.estimation.error_filter.constant_filter`;
        then ``a[l, :] == filter_coefs[l]``), else None.
    """

    r: np.ndarray
    g: np.ndarray
    lags: np.ndarray
    a: np.ndarray | None
    keep: np.ndarray | None = None
    filter_coefs: np.ndarray | None = None

    def filter_columns(self, design: Design, x_cols: np.ndarray) -> np.ndarray:
        """The design columns ``x_cols`` (noise columns from ``eps_in``) through this fit's error filter,
        zero outside ``keep``."""
        if self.filter_coefs is not None:
            plan = FilteredColumns(design, x_cols)
            if plan.ok:
                return plan(self.eps_in, self.lags, self.filter_coefs, _zero_rows(self.keep))
        a = self.a
        if a is None:
            a = np.repeat(self.filter_coefs[:, None], design.n_rows, axis=1)
        return filtered(design, design.matrix(self.eps_in, x_cols), self.lags, a, self.keep)

    @property
    def estimator(self) -> str:
        """``"pem"``."""
        return "pem"

    def unscaled_covariance(self) -> np.ndarray:
        """(Ψ̃ᵀΨ̃)⁻¹ from the Cholesky factor."""
        return unscaled_covariance(self.r, np.arange(self.k))

    def asymptotic_unscaled_covariance(self, fitter: Any) -> np.ndarray:
        """(Ψ̃ᵀΨ̃)⁻¹: already the asymptotic covariance of a prediction-error estimate."""
        return self.unscaled_covariance()

    @property
    def excluded_rows(self) -> int:
        """Burn-in rows left out of the criterion."""
        return 0 if self.keep is None else int((~self.keep).sum())

    def explicit_q(self, fitter: Any) -> np.ndarray:
        """Orthonormal factor of Ψ̃ (n_rows × k): Ψ̃R⁻¹."""
        return scipy.linalg.solve_triangular(self.r, self.g.T, trans="T", check_finite=False).T

    # ------------------------------------------------------------------ bootstrap
    def resampling_population(self) -> np.ndarray:
        """The prediction errors of the criterion's rows, laid out over all rows for resampling.

        Burn-in rows (outside ``keep``) carry no error; they are filled cyclically with the kept
        rows' errors so that uniform row indices draw (almost uniformly) from the kept errors only.
        """
        if self.keep is None or self.keep.all():
            return self.residuals
        kept = self.residuals[self.keep]
        return np.resize(kept, self.residuals.shape[0])

    def resampled_product(
        self, fitter: Any, e: np.ndarray, idx: np.ndarray | IndexBlocks, block_rows: int = 4096, workers: int = 1
    ) -> np.ndarray:
        """``R⁻ᵀ Ψ̃ᵀ E*`` (shape (k, B)): the product of the orthonormal factor of Ψ̃ with the replicates.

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
        """
        blocks = index_blocks(idx)
        if self.k == 0:
            return np.zeros((0, blocks[-1][1]))
        e = np.ascontiguousarray(e, dtype=float)
        out = blocked_product(self.g, e, blocks, block_rows, workers)
        return scipy.linalg.solve_triangular(self.r, out, trans="T", check_finite=False)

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
        """Linearised re-estimates (Ψ̃ᵀΨ̃)⁻¹Ψ̃ᵀε*_b of every replicate (k × B).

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
            Ignored: a prediction-error fit's replicates are always the linearised re-estimates.
        """
        qtf = self.resampled_product(fitter, e, idx, block_rows, workers)
        return scipy.linalg.solve_triangular(self.r, qtf, check_finite=False)

    # ------------------------------------------------------------------ candidates
    def covers(self, candidates: Sequence[int]) -> bool:
        """True: score tests filter any candidate column directly."""
        return True

    def with_candidates(self, fitter: Any, candidates: Sequence[int]) -> PemFit:
        """Itself: score tests need no compressed candidates."""
        return self

    def partial_f(self, fitter: Any, candidates: Sequence[int]) -> tuple[np.ndarray, int]:
        """Score (Lagrange-multiplier) F of adding each candidate: the partial F of least squares with Ψ̃ for Ψ.

        The candidate's gradient column is its regressor (built from the fit's prediction errors)
        filtered by the fit's error filter; F = (wᵀε̂)² / (‖w‖² σ̂²₊) with w that column's part outside
        span(Ψ̃) and σ̂²₊ the variance after the corresponding Gauss–Newton step.

        Returns
        -------
        F : ndarray
            One value per candidate (NaN when it depends linearly on the model).
        dof : int
            N − k − 1 (criterion rows).
        """
        design = fitter.design
        cand = np.asarray(candidates, dtype=int)
        x = self.filter_columns(design, cand)
        k = self.k
        dof = self.dof - 1
        eps = self.residuals
        col2 = np.einsum("ij,ij->j", x, x)
        xe = x.T @ eps
        if k:
            # w = x − G(GᵀG)⁻¹Gᵀx without forming it: ‖w‖² = ‖x‖² − ‖R⁻ᵀGᵀx‖², wᵀε = xᵀε − (R⁻ᵀGᵀx)ᵀ(R⁻ᵀGᵀε)
            a = scipy.linalg.solve_triangular(self.r, self.g.T @ x, trans="T", check_finite=False)
            b = scipy.linalg.solve_triangular(self.r, self.g.T @ eps, trans="T", check_finite=False)
            nrm2 = col2 - np.einsum("ij,ij->j", a, a)
            gv = xe - a.T @ b
        else:
            nrm2, gv = col2, xe
        ok = np.isfinite(nrm2) & (nrm2 > 1e-8 * np.maximum(col2, np.finfo(float).tiny))
        drss = np.where(ok, gv * gv / np.where(ok, nrm2, 1.0), 0.0)
        out = np.full(cand.size, np.nan)
        new_rss = np.maximum(self.rss - drss, np.finfo(float).tiny)
        out[ok] = drss[ok] / (new_rss[ok] / dof)
        return out, dof

    # ------------------------------------------------------------------ warm starts
    def is_precise(self, tol: float) -> bool:
        """True: Gauss–Newton runs to its own convergence test at every step."""
        return True

    def can_refit(self, cols: Sequence[int], extra: Sequence[int] = ()) -> bool:
        """False: an ELS iteration cannot start from a prediction-error fit."""
        return False

    def start_for_added_terms(self) -> PemFit:
        """Itself: a model with a new term starts from this estimate, the new coefficient at zero."""
        return self

    def pem_start(self, cols: Sequence[int]) -> np.ndarray | None:
        """Start of a prediction-error fit of ``cols`` from this fit (None for an empty fit).

        Terms of this fit that are dropped are projected out through its Gauss–Newton quadratic model:
        θ_S = θ̂_S + (Ψ̃_SᵀΨ̃_S)⁻¹ Ψ̃_SᵀΨ̃_R θ̂_R (S kept, R dropped) — the exact minimiser of the
        linearised criterion with θ_R = 0, so the fit itself needs one or two steps.  New terms start
        at zero.
        """
        if not self.k:
            return None
        where = {int(c): i for i, c in enumerate(self.cols)}
        kept = [where[int(c)] for c in cols if int(c) in where]
        in_cols = set(int(c) for c in cols)
        dropped = [i for i in range(self.k) if int(self.cols[i]) not in in_cols]
        theta_s = self.theta[kept].copy()
        if dropped and kept:
            gram = self.r.T @ self.r  # Ψ̃ᵀΨ̃
            try:
                theta_s += np.linalg.solve(gram[np.ix_(kept, kept)], gram[np.ix_(kept, dropped)] @ self.theta[dropped])
            except np.linalg.LinAlgError:  # pragma: no cover - the kept block of a full-rank Gram is regular
                pass
        value = dict(zip((int(self.cols[i]) for i in kept), theta_s, strict=True))
        return np.array([value.get(int(c), 0.0) for c in cols])

    # ------------------------------------------------------------------ result
    def to_result(self, fitter: Any, els_iterations: int = 0, els_changes: Sequence[float] = ()) -> PEMResult:
        """The public :class:`~narmax.estimation.results.PEMResult` of this fit.

        Parameters
        ----------
        fitter : SubsetFitter
            The fitter of the design.
        els_iterations : int, default 0
            ELS refits made before the hand-over to prediction error.
        els_changes : sequence of float
            Their relative residual changes.
        """
        return PEMResult(
            self.cols.copy(),
            self.theta.copy(),
            self.residuals.copy(),
            self.g,
            self.r.copy(),
            int(els_iterations),
            self.converged,
            list(els_changes),
            pem_iterations=self.iterations,
            pem_changes=list(self.changes),
            excluded_rows=self.excluded_rows,
        )


_RANK_RTOL = 1e-7
"""Smallest pivot of the Cholesky factor of the column-scaled GᵀG (unit diagonal) before a column
counts as dependent: √eps-level, the resolution of normal equations."""


def _gradient_matrix(design: Design, cols: np.ndarray, theta: np.ndarray, eps: np.ndarray, keep=None, psi=None):
    """(Ψ̃, lags, a): Ψ̃ = −∂ε/∂θ at ``theta`` with prediction errors ``eps``, and its filter.

    Rows outside ``keep`` are zero (the errors there are not part of the criterion).  ``psi`` is an
    optional buffer holding the sub-model's process columns; its noise columns are rebuilt in place.
    """
    if psi is None:
        psi = design.matrix(eps, cols)
    else:
        _fill_noise_columns(design, cols, eps, psi)
    lags, a = filter_coefficients(design, cols, theta, eps, smooth=True)
    return filtered(design, psi, lags, a, keep), lags, a


def _zero_rows(keep: np.ndarray | None) -> np.ndarray:
    """Rows outside the criterion (burn-in), as indices."""
    return np.zeros(0, dtype=np.int64) if keep is None else np.flatnonzero(~keep).astype(np.int64)


class _Gradient:
    """Ψ̃ of one sub-model at any θ, set up once per fit.

    With a constant error filter (the noise model's plain lags ``e(n-k)``; bases of e enter pseudo-linearly)
    and noise columns that are functions of one lagged error, one compiled pass builds, filters and zeroes
    the columns (:class:`~narmax.estimation.error_filter.FilteredColumns`); otherwise the general path
    (:func:`_gradient_matrix`).  Both give the same bits.
    """

    def __init__(self, design: Design, cols: np.ndarray, keep: np.ndarray | None) -> None:
        self.design = design
        self.cols = cols
        self.keep = keep
        self.plan = FilteredColumns(design, cols)
        self.zero_rows = _zero_rows(keep)
        self.psi: np.ndarray | None = None

    def __call__(self, theta: np.ndarray, eps: np.ndarray):
        """(Ψ̃, lags, a or None, constant coefficients or None) at ``theta`` with prediction errors ``eps``."""
        if self.plan.ok:
            cf = constant_filter(self.design, self.cols, theta)
            if cf is not None:
                lags, coefs = cf
                return self.plan(eps, lags, coefs, self.zero_rows), lags, None, coefs
        if self.psi is None:
            self.psi = _regressor_buffer(self.design, self.cols)
        g, lags, a = _gradient_matrix(self.design, self.cols, theta, eps, self.keep, self.psi)
        return g, lags, a, None


def _regressor_buffer(design: Design, cols: np.ndarray) -> np.ndarray:
    """A C-ordered Ψ of the sub-model: process columns filled, noise columns zero (see :func:`_fill_noise_columns`)."""
    return np.ascontiguousarray(design.matrix(None, cols))


def _fill_noise_columns(design: Design, cols: np.ndarray, eps: np.ndarray, psi: np.ndarray) -> None:
    """Overwrite the noise columns of ``psi`` with the regressors built from ``eps``."""
    pos = np.flatnonzero(design.noise_mask[cols])
    if pos.size:
        psi[:, pos] = design.matrix(eps, cols[pos])


def _gram(g: np.ndarray) -> np.ndarray:
    """GᵀG of a gradient matrix; non-finite where G has a non-finite entry or the product overflows."""
    with np.errstate(over="ignore", invalid="ignore"):  # an exploding gradient is judged (and named) by the caller
        return g.T @ g


def _halved_step(errors: _ErrorRecursion, theta: np.ndarray, delta: np.ndarray, v: float, mu: float,
                 below_test: bool) -> tuple[bool, float, np.ndarray | None, np.ndarray | None, float]:
    """The first of the steps μδ, μδ/2, … (down to δ/1024) whose energy is not above ``v``:
    ``(found, μ, θ + μδ, its errors, its energy)``.

    ``below_test``: the full step is below the convergence test, and so is every shorter one, so only the first is
    tried — at the minimum, rounding decides whether a step of a few hundredths of a standard error lowers the
    energy, and halving ten times to find out cost ten error recursions.
    """
    while mu >= 1.0 / 1024:
        cand = theta + mu * delta
        e_new, v_new = errors(cand)
        if v_new <= v:
            return True, mu, cand, e_new, v_new
        if below_test:
            break
        mu *= 0.5
    return False, mu, None, None, np.inf


def _linearisation(gradient: _Gradient, theta: np.ndarray, eps: np.ndarray, names: list[str]):
    """(Ψ̃, lags, a, coefs, s, R) at ``theta`` (:func:`_scaled_cholesky` of the gradient's Gram), or None when the
    error filter 1/C at ``theta`` is unstable: its constant coefficients have a root on or outside the unit circle,
    or the gradient is not finite or its Gram numerically singular."""
    g, lags, a, coefs = gradient(theta, eps)
    if coefs is not None and coefs.size and float(np.max(np.abs(np.roots(np.r_[1.0, coefs])))) >= 1.0:
        # the constant error filter 1/C (the plain lags e(n-k); bases of e enter pseudo-linearly) is unstable:
        # its gradient grows without bound on a long record, however finite it is on this one (measured: F-16,
        # stepwise, e(n-1) -0.906 beside tanh[e(n-1)] 0.958, root 1.001 — every candidate's score was NaN)
        return None
    gram = _gram(g)
    if not np.all(np.isfinite(gram)):
        return None
    try:
        s, r = _scaled_cholesky(gram, names)
    except RankDeficientError:
        return None
    return g, lags, a, coefs, s, r


def _admissible(design: Design, cols: np.ndarray, theta: np.ndarray) -> bool:
    """False when the constant error filter 1/C of ``theta`` (the plain lags ``e(n-k)``) has a root on or outside the
    unit circle — the test :func:`_linearisation` applies, without the gradient."""
    return constant_filter(design, cols, theta) is None or spectral_radius(design, cols, theta, "e") < 1.0


def _scaled_cholesky(gram: np.ndarray, names: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """Column norms s and the upper Cholesky factor of the scaled Gram matrix; raise on dependent columns.

    ``gram`` is GᵀG (:func:`_gram`) of the gradient G; the factor is that of (G/s)ᵀ(G/s).
    """
    s = np.sqrt(np.diag(gram).copy())
    if not np.all(np.isfinite(s)) or np.any(s == 0.0):
        bad = [names[j] for j in np.flatnonzero(~np.isfinite(s) | (s == 0.0))]
        raise RankDeficientError(f"prediction-error gradient is zero or not finite for {', '.join(bad)}", bad)
    a = gram / np.outer(s, s)
    try:
        r = scipy.linalg.cholesky(a, lower=False, check_finite=False)
    except np.linalg.LinAlgError:
        r = None
    if r is None or np.min(np.abs(np.diag(r))) < _RANK_RTOL:
        # name the culprit: the largest component of the eigenvector of the smallest eigenvalue
        w, v = np.linalg.eigh(a)
        j = int(np.argmax(np.abs(v[:, 0])))
        partners = [names[i] for i in np.argsort(-np.abs(v[:, 0]))[1:4] if abs(v[i, 0]) > 1e-3]
        raise RankDeficientError(
            f"prediction-error gradient is rank deficient: {names[j]!r} is (nearly) a combination of "
            f"{', '.join(repr(p) for p in partners) or 'the other terms'} (smallest eigenvalue {w[0]:.2e})",
            [names[j]],
        )
    return s, r


class _ErrorRecursion:
    """ε(θ) of one sub-model, set up once per fit: the process part is one product with the design's
    fixed columns, and only the noise terms run in the compiled recursion.

    Falls back to :func:`narmax.estimation.error_filter.prediction_errors` when a noise term multiplies
    e with another signal or uses a basis the compiled kernel does not know.
    """

    def __init__(self, design: Design, cols: np.ndarray, keep: np.ndarray | None) -> None:
        self.design = design
        self.cols = cols
        self.keep = keep
        noise = design.noise_mask[cols]
        self.proc = np.flatnonzero(~noise)
        self.fb = np.flatnonzero(noise)
        self.encoded = None
        terms = [design.terms[c] for c in cols[self.fb]]
        if all(t.signals <= {"e"} for t in terms) and hasattr(design, "_fixed"):
            self.encoded = _compile_feedback([list(t.factors) for t in terms])
        if self.encoded is not None:
            self.encoded = _cached_encoding(self.encoded)
            self.full_theta = np.zeros(design.p)  # process part = fixed columns @ θ scattered over all columns
            self.targets = [np.asarray(r.z, dtype=float) for r in design.records]
        self._x_key: bytes | None = None
        self._x: np.ndarray | None = None

    def _process_part(self, theta: np.ndarray) -> np.ndarray:
        """Ψ_p θ_p (the fixed columns' contribution), kept for the next call with the same process coefficients."""
        key = theta[self.proc].tobytes()
        if key != self._x_key:
            self.full_theta[self.cols[self.proc]] = theta[self.proc]
            self._x = self.design._fixed @ self.full_theta
            self._x_key = key
        return self._x

    def __call__(self, theta: np.ndarray) -> tuple[np.ndarray, float]:
        """Prediction errors at ``theta`` on all rows, and their energy on the rows in ``keep`` (inf when not finite).

        The burn-in rows' errors are returned too: the noise regressors and the gradient recursion
        need them (only the criterion leaves them out).
        """
        design = self.design
        with np.errstate(all="ignore"):
            if self.encoded is None:
                eps = prediction_errors(design, self.cols, theta)
            else:
                x = self._process_part(theta)
                start = design.max_lag
                coef = theta[self.fb]
                if not np.any(coef):
                    # no error feedback: ε = z − Ψ_p θ_p, what the recursion computes (x + 0·v = x) without it
                    eps = design.target - x
                else:
                    mult = np.ascontiguousarray(coef[None, :])  # one row: the same multiplier at every sample
                    parts = []
                    for r, lo, hi, target in zip(
                        design.records, design.offsets[:-1], design.offsets[1:], self.targets, strict=True
                    ):
                        buf = np.zeros(r.n_samples)
                        _recurse_cached(x[lo:hi], mult, *self.encoded, buf, target, start, 0)
                        parts.append(buf[start:])
                    eps = parts[0] if len(parts) == 1 else np.concatenate(parts)
            kept = eps if self.keep is None else np.where(self.keep, eps, 0.0)
            v = float(kept @ kept)
        return eps, (v if np.isfinite(v) else np.inf)


BURN_IN_DECAY = 1e-4
"""The burn-in rows of :func:`burn_in_mask` let the start-up transient decay to this fraction."""


def burn_in_rows(rho: float) -> int:
    """Samples a recursion with root modulus ``rho`` needs to forget its zero start to :data:`BURN_IN_DECAY`.

    ⌈log BURN_IN_DECAY / log ρ⌉ with ρ clipped to [0.5, 0.9995].
    """
    rho = min(max(float(rho), 0.5), 0.9995)
    return int(np.ceil(np.log(BURN_IN_DECAY) / np.log(rho)))


def burn_in_mask(design: Design, cols: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Rows kept in the prediction-error criterion: all but a burn-in at the start of every record.

    The error recursion starts from zero pre-sample errors.  Through the noise model's inverse — for
    output noise on a lightly damped structure, the AR poles at radius ρ near 1 — that mismatch rings
    for hundreds of samples with an amplitude of several noise standard deviations (measured on the
    aeroelastic system at 20 Hz: RMS 60–340 over the first 1,000 rows against σ = 42), enough to
    dominate the criterion and pull spurious terms in.  The first ⌈log(BURN_IN_DECAY)/log ρ⌉ rows of
    each record are therefore left out (at least 10 × the largest lag, at most a fifth of the record).
    """
    rows = burn_in_rows(max(spectral_radius(design, cols, theta, "z"), spectral_radius(design, cols, theta, "e")))
    lo = 10 * max(design.max_lag, 1)
    keep = np.ones(design.n_rows, dtype=bool)
    for a, b in zip(design.offsets[:-1], design.offsets[1:], strict=True):
        burn = int(min(max(rows, lo), max((b - a) // 5, 1)))
        keep[a : a + burn] = False
    return keep


EXTRAPOLATION_MAX = 4.0
"""Largest factor by which :func:`pem_fit` (``extrapolate=True``) lengthens a Gauss–Newton step (and 1/3 the
smallest by which it shortens one)."""


def _relaxation(used: float, z: np.ndarray, prev: np.ndarray | None, current: float) -> float:
    """The step factor for the next Gauss–Newton step from two successive steps (``extrapolate=True``).

    Near the fixed point the error of a linearly converging iteration shrinks by a factor r per plain step
    along its slowest direction, and the steps with it.  Steps taken with a factor f shrink by
    ρ = 1 − f(1 − r); the factor 1/(1 − r) = f/(1 − ρ) removes that direction in one step.  ρ is read off two
    successive (nearly parallel or antiparallel) Gauss–Newton directions ``prev`` and ``z`` (standard-error
    units), ``used`` being the factor the step along ``prev`` was taken with.  A step that shrank more than
    five-fold keeps the ``current`` factor; directions that do not line up reset it to 1.
    """
    if prev is None:
        return 1.0
    pp = float(prev @ prev)
    zz = float(z @ z)
    if not (pp > 0 and zz > 0):
        return 1.0
    if zz < 0.04 * pp:
        return current
    zp = float(z @ prev)
    rho = zp / pp
    if abs(zp) / np.sqrt(pp * zz) < 0.9 or not -3.0 < rho < 0.95:
        return 1.0
    return float(min(max(used / (1.0 - rho), 1.0 / 3.0), EXTRAPOLATION_MAX))


def pem_fit(
    fitter: Any,
    cols,
    theta0: np.ndarray,
    *,
    max_iter: int = PEM_MAX_ITER,
    step_tol: float = PEM_STEP_TOL,
    keep: np.ndarray | None = None,
    extrapolate: bool = False,
) -> PemFit:
    """Prediction-error estimate of the sub-model ``cols`` by damped Gauss–Newton from ``theta0``.

    Minimises the energy of the one-step prediction errors ε(θ) (the model's own recursion, pre-sample
    errors zero).  Each step solves the normal equations of the column-scaled gradient Ψ̃ = −∂ε/∂θ
    (:mod:`narmax.estimation.error_filter`); a step that does not lower the energy — in particular one
    that makes the error recursion unstable, whose energy is then huge or infinite — is halved until it
    does.  The start
    is the better (lower energy) of ``theta0`` and ``theta0`` with the noise coefficients set to zero
    (a model without error feedback is always stable), so an unstable ELS iterate is never a trap.

    Parameters
    ----------
    fitter : SubsetFitter
        Fitter of the design (names, noise mask, output energy).
    cols : sequence of int
        Design columns.
    theta0 : ndarray
        Start (e.g. an ELS iterate, or the previous elimination step's estimate).
    max_iter : int
        Gauss–Newton iterations.
    step_tol : float
        Convergence: the last step is below ``step_tol`` standard errors in every coefficient.
    keep : ndarray of bool, optional
        Rows in the criterion (default all); the others are a start-up burn-in
        (:func:`burn_in_mask`): their prediction error and gradient rows are zero.
    extrapolate : bool, default False
        Scale the steps of a linearly converging run (:func:`_relaxation`): when two successive
        Gauss–Newton directions line up and the second is ρ times the first, the next step is taken with
        the factor that sums the geometric series of the remaining steps (between 1/3 and
        :data:`EXTRAPOLATION_MAX`; kept only if it lowers the energy, else the plain step-halving).  With
        the pseudo-linear treatment of bases of e the Gauss–Newton matrix is not the exact Hessian, and on
        a misspecified model the steps overshoot: measured on intermediate stepwise models of the
        aeroelastic system, successive steps alternate in sign and shrink only by 0.9 (up to 28 steps to
        a 0.5-standard-error test).  The scaled steps reach the same fixed point in fewer passes.

    Returns
    -------
    PemFit
        ``residuals`` are the prediction errors (zero on burn-in rows; ``eps_in`` has them on all
        rows), ``r`` the Cholesky factor of Ψ̃ᵀΨ̃ (so the covariance is σ̂²(Ψ̃ᵀΨ̃)⁻¹), ``g`` = Ψ̃.
    """
    design = fitter.design
    cols = np.asarray(cols, dtype=int)
    k = int(cols.size)
    names = [fitter.names[c] for c in cols]
    noise = fitter.noise_mask[cols]
    n_kept = fitter.n if keep is None else int(keep.sum())
    dof = n_kept - k
    if dof <= 0:
        raise RankDeficientError(f"least squares needs more rows than columns ({fitter.n} rows for {k} terms)")
    theta = np.asarray(theta0, dtype=float).copy()
    errors = _ErrorRecursion(design, cols, keep)
    eps, v = errors(theta)
    quiet = theta.copy()
    quiet[noise] = 0.0
    eps_q, v_q = errors(quiet)
    if v_q < v:
        theta, eps, v = quiet, eps_q, v_q
    if not np.isfinite(v):  # pragma: no cover - the quiet start has no feedback
        raise divergence_error(0, v)
    changes: list[float] = []
    converged = False
    it = 0
    gradient = _Gradient(design, cols, keep)
    lin = _linearisation(gradient, theta, eps, names)
    if lin is None and noise.any() and theta is not quiet:
        # the error filter 1/C of the start is unstable (its energy can still be finite on a short
        # record, while the gradient explodes): the quiet start has no error feedback, so its gradient is Ψ
        theta, eps, v = quiet, eps_q, v_q
        lin = _linearisation(gradient, theta, eps, names)
    if lin is None:  # Ψ itself is deficient: name it
        _scaled_cholesky(_gram(gradient(theta, eps)[0]), names)
        raise RankDeficientError("prediction-error gradient is rank deficient")  # pragma: no cover - raised above
    g, lags, a, coefs, s, r = lin
    # extrapolation: the last Gauss–Newton direction (standard errors), the factor it was taken with, the next factor
    prev_z: np.ndarray | None = None
    used = relax = 1.0
    for it in range(1, max_iter + 1):  # noqa: B007 - reported after the loop
        rhs = (g.T @ eps) / s
        delta = scipy.linalg.cho_solve((r, False), rhs, check_finite=False) / s
        rinv = scipy.linalg.solve_triangular(r, np.eye(k), check_finite=False)
        se = np.sqrt(np.einsum("ij,ij->i", rinv, rinv) * (v / dof)) / s
        z = delta / np.where(se > 0, se, np.inf)
        full_size = float(np.max(np.abs(z)))
        mu = 1.0
        accepted = False
        if extrapolate:
            relax = _relaxation(used, z, prev_z, relax)
        factor = relax if extrapolate and full_size >= step_tol else 1.0
        if factor != 1.0:
            cand = theta + factor * delta
            e_new, v_new = errors(cand)
            if v_new <= v:
                accepted, mu = True, factor
            else:
                relax = 1.0
        if not accepted:
            accepted, mu, cand, e_new, v_new = _halved_step(errors, theta, delta, v, mu, full_size < step_tol)
        lin = None
        unstable = False
        while accepted and float(np.max(np.abs(mu * z))) >= step_tol:
            lin = _linearisation(gradient, cand, e_new, names)
            if lin is not None:
                break
            # the energy is lower but the error filter is unstable there (the gradient explodes, its columns
            # collapse onto the growing mode; on a short record the energy stays finite): not an admissible
            # predictor, so shorter steps toward it
            unstable = True
            accepted, mu, cand, e_new, v_new = _halved_step(errors, theta, delta, v, 0.5 * mu, False)
        if accepted and lin is None and not _admissible(design, cols, cand):
            # a step below the test in standard errors, taken without a new linearisation, into an unstable error
            # filter: near-collinear e(n-k) / tanh[e(n-k)] pairs have standard errors so large that such a step
            # moved a root from inside the unit circle to 1.6 (400 samples of a Wiener–Hammerstein record); the
            # start of the step is the estimate
            converged = True
            changes.append(0.0)
            break
        if not accepted:
            # no descent left at this resolution: a (local) minimum, unless only unstable steps lowered it
            converged = not unstable
            changes.append(0.0)
            break
        size = float(np.max(np.abs(mu * delta) / np.where(se > 0, se, np.inf)))
        changes.append(size)
        prev_z, used = z, mu
        theta, eps, v = cand, e_new, v_new
        if lin is None:
            # a step of under step_tol standard errors changes Ψ̃ by as little: keep the gradient
            # (and covariance) of the start of the step rather than pay for another one
            converged = True
            break
        g, lags, a, coefs, s, r = lin
    if v > divergence_limit(fitter.yy):
        raise divergence_error(it, v)
    return PemFit(
        cols=cols,
        theta=theta,
        residuals=eps if keep is None else np.where(keep, eps, 0.0),
        rss=v,
        dof=dof,
        r=r * s[None, :],  # Cholesky factor of GᵀG itself: GᵀG = (R diag(s))ᵀ (R diag(s))
        eps_in=eps,
        iterations=it,
        converged=converged,
        changes=changes,
        g=g,
        lags=lags,
        a=a,
        keep=keep,
        filter_coefs=coefs,
    )

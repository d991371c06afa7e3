"""Prediction-error estimation of a sub-model: damped Gauss–Newton on the one-step prediction errors.

ELS converges only where the noise model satisfies a strictly-positive-real condition; on output
noise through a lightly damped structure (the paper's aeroelastic system) it stalls 60–140 standard
errors from the truth.  :func:`pem_fit` minimises the energy of the model's own one-step prediction
errors instead, with the gradient Ψ̃ = −∂ε/∂θ of :mod:`narmax.estimation.error_filter`.  Its
pieces, and why each is there, are described in ``docs/estimation.md``:

* :class:`_ErrorRecursion` — ε(θ) set up once per fit (compiled recursion over the noise terms);
* :func:`burn_in_mask` — the start-up rows left out of the criterion;
* :func:`pem_fit` — the Gauss–Newton iteration with step halving and a stable start.

The score test of a candidate term is ``PemFit.partial_f`` (:mod:`narmax.estimation.fits`); which
start a fit gets, and when structure detection switches to this estimator, is the sub-model
fitter's business (:mod:`narmax.estimation.submodel`, :mod:`narmax.estimation.switch`).
"""

from __future__ import annotations

from typing import Any

import numpy as np
import scipy.linalg

from ..errors import RankDeficientError
from ..recursion import _compile_feedback, _recurse
from ..regressors import Design
from .els_loop import divergence_error, divergence_limit
from .error_filter import filter_coefficients, filtered, prediction_errors, spectral_radius
from .fits import PemFit

__all__ = ["pem_fit", "burn_in_mask", "PEM_STEP_TOL", "PEM_MAX_ITER", "BURN_IN_DECAY"]


PEM_STEP_TOL = 0.05
"""Convergence test of :func:`pem_fit`: the last Gauss–Newton step moved every coefficient by less
than this many of its standard errors (statistically invisible; a relative test on the cost would
either stop early on a flat valley or iterate for nothing)."""

PEM_MAX_ITER = 30
"""Gauss–Newton iterations of :func:`pem_fit` when the caller's ELS limit is larger."""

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


def _regressor_buffer(design: Design, cols: np.ndarray) -> np.ndarray:
    """A C-ordered Ψ of the sub-model: process columns filled, noise columns zero (see :func:`_fill_noise_columns`)."""
    return np.ascontiguousarray(design.matrix(None, cols))


def _fill_noise_columns(design: Design, cols: np.ndarray, eps: np.ndarray, psi: np.ndarray) -> None:
    """Overwrite the noise columns of ``psi`` with the regressors built from ``eps``."""
    pos = np.flatnonzero(design.noise_mask[cols])
    if pos.size:
        psi[:, pos] = design.matrix(eps, cols[pos])


def _scaled_cholesky(g: np.ndarray, names: list[str]) -> tuple[np.ndarray, np.ndarray]:
    """Column norms s and the upper Cholesky factor of (G/s)ᵀ(G/s); raise on dependent columns."""
    gram = g.T @ g
    s = np.sqrt(np.diag(gram).copy())
    if not np.all(np.isfinite(s)) or np.any(s == 0.0):
        bad = [names[j] for j in np.flatnonzero(~np.isfinite(s) | (s == 0.0))]
        raise RankDeficientError(f"prediction-error gradient is zero or not finite for {', '.join(bad)}")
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
            f"{', '.join(repr(p) for p in partners) or 'the other terms'} (smallest eigenvalue {w[0]:.2e})"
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
            self.full_theta = np.zeros(design.p)  # process part = fixed columns @ θ scattered over all columns
            self.targets = [np.asarray(r.z, dtype=float) for r in design.records]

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
                self.full_theta[self.cols[self.proc]] = theta[self.proc]
                x = design._fixed @ self.full_theta
                start = design.max_lag
                parts = []
                for r, lo, hi, target in zip(
                    design.records, design.offsets[:-1], design.offsets[1:], self.targets, strict=True
                ):
                    mult = np.empty((hi - lo, self.fb.size))
                    mult[:] = theta[self.fb]
                    buf = np.zeros(r.n_samples)
                    _recurse(x[lo:hi], mult, *self.encoded, buf, target, start, 0)
                    parts.append(buf[start:])
                eps = parts[0] if len(parts) == 1 else np.concatenate(parts)
            kept = eps if self.keep is None else np.where(self.keep, eps, 0.0)
            v = float(kept @ kept)
        return eps, (v if np.isfinite(v) else np.inf)


BURN_IN_DECAY = 1e-4
"""The burn-in rows of :func:`burn_in_mask` let the start-up transient decay to this fraction."""


def burn_in_mask(design: Design, cols: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Rows kept in the prediction-error criterion: all but a burn-in at the start of every record.

    The error recursion starts from zero pre-sample errors.  Through the noise model's inverse — for
    output noise on a lightly damped structure, the AR poles at radius ρ near 1 — that mismatch rings
    for hundreds of samples with an amplitude of several noise standard deviations (measured on the
    aeroelastic system at 20 Hz: RMS 60–340 over the first 1,000 rows against σ = 42), enough to
    dominate the criterion and pull spurious terms in.  The first ⌈log(BURN_IN_DECAY)/log ρ⌉ rows of
    each record are therefore left out (at least 10 × the largest lag, at most a fifth of the record).
    """
    rho = max(spectral_radius(design, cols, theta, "z"), spectral_radius(design, cols, theta, "e"))
    rho = min(max(rho, 0.5), 0.9995)
    rows = int(np.ceil(np.log(BURN_IN_DECAY) / np.log(rho)))
    lo = 10 * max(design.max_lag, 1)
    keep = np.ones(design.n_rows, dtype=bool)
    for a, b in zip(design.offsets[:-1], design.offsets[1:], strict=True):
        burn = int(min(max(rows, lo), max((b - a) // 5, 1)))
        keep[a : a + burn] = False
    return keep


def pem_fit(
    fitter: Any,
    cols,
    theta0: np.ndarray,
    *,
    max_iter: int = PEM_MAX_ITER,
    step_tol: float = PEM_STEP_TOL,
    keep: np.ndarray | None = None,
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
    psi = _regressor_buffer(design, cols)
    g, lags, a = _gradient_matrix(design, cols, theta, eps, keep, psi)
    s, r = _scaled_cholesky(g, names)
    for it in range(1, max_iter + 1):  # noqa: B007 - reported after the loop
        rhs = (g.T @ eps) / s
        delta = scipy.linalg.cho_solve((r, False), rhs, check_finite=False) / s
        rinv = scipy.linalg.solve_triangular(r, np.eye(k), check_finite=False)
        se = np.sqrt(np.einsum("ij,ij->i", rinv, rinv) * (v / dof)) / s
        mu = 1.0
        accepted = False
        while mu >= 1.0 / 1024:
            cand = theta + mu * delta
            e_new, v_new = errors(cand)
            if v_new <= v:
                accepted = True
                break
            mu *= 0.5
        if not accepted:
            converged = True  # no descent left at this resolution: a (local) minimum
            changes.append(0.0)
            break
        size = float(np.max(np.abs(mu * delta) / np.where(se > 0, se, np.inf)))
        changes.append(size)
        theta, eps, v = cand, e_new, v_new
        if size < step_tol:
            # a step of under step_tol standard errors changes Ψ̃ by as little: keep the gradient
            # (and covariance) of the start of the step rather than pay for another one
            converged = True
            break
        g_new, lags_new, a_new = _gradient_matrix(design, cols, theta, eps, keep, psi)
        if not np.all(np.isfinite(g_new)):
            break  # linearised recursion unstable here: keep the estimate, not converged
        g, lags, a = g_new, lags_new, a_new
        s, r = _scaled_cholesky(g, names)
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
    )

"""Covariance of ELS estimates that accounts for the estimated noise regressors.

ELS (Sec. III) solves Ψ(ε̂)ᵀε̂ = 0 with ε̂ = z − Ψ(ε̂)θ̂: the noise columns are built from the
estimate's own prediction errors.  The covariance P̂ = σ̂²(ΨᵀΨ)⁻¹ of Eqs. (9)–(10) treats those
columns as fixed regressors and is too small for the coefficients the noise model interacts with
(measured on Billings' example: null-term t statistics with a standard deviation of up to 1.5
instead of 1).  Linearising the fixed point gives the estimating-equation ("sandwich")
covariance

    Cov(θ̂) ≈ σ² (ΨᵀΨ̃)⁻¹ ΨᵀΨ (Ψ̃ᵀΨ)⁻¹,     Ψ̃ = −∂ε/∂θ = (I + D)⁻¹ Ψ,

where Ψ̃ is the prediction-error gradient: Ψ filtered by the time-varying recursion
Ψ̃(n) = Ψ(n) − Σ_k a_k(n) Ψ̃(n − k), a_k(n) = Σ_j θ̂_j ∂ψ_j(n)/∂e(n − k) (for an ARMAX model
this is the familiar 1/C(q) filter).  With Ψ = QR, Cov = σ² M⁻¹M⁻ᵀ with M = QᵀΨ̃, and the
matching bootstrap replicates are θ* − θ̂ = M⁻¹Qᵀε* — the same one ``(k × N)(N × B)``
product as with fixed noise regressors, and a ``k × k`` solve instead of the triangular one.
Without noise terms Ψ̃ = Ψ and M = R: both reduce to the paper's formulas.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from ..errors import RankDeficientError
from ..estimation import divergence_error
from ..pem import _spectral_radius, ar_filter, prediction_errors
from ..pem import filter_coefficients as core_filter_coefficients
from ..recursion import _compile_feedback, _recurse
from ..regressors import Design
from ._fitter import PemFit, SubsetFit, SubsetFitter

__all__ = [
    "pem_gradient",
    "els_factor",
    "filter_coefficients",
    "els_unscaled_covariance",
    "pem_fit",
    "score_f",
]


def filter_coefficients(fitter: SubsetFitter, fit: SubsetFit) -> tuple[np.ndarray, np.ndarray]:
    """a_k(n) = Σ_j θ_j ∂ψ_j(n)/∂e(n − k) over the noise terms of ``fit`` (see :func:`narmax.pem.filter_coefficients`).

    Parameters
    ----------
    fitter : SubsetFitter
        The fitter of the design.
    fit : SubsetFit
        The sub-model fit.

    Returns
    -------
    lags : ndarray of int
    a : ndarray, shape (len(lags), n_rows)
    """
    eps = fit.eps_in if fit.eps_in is not None else fit.prediction_errors
    return core_filter_coefficients(fitter.design, fit.cols, fit.theta, eps)


def pem_gradient(fitter: SubsetFitter, fit: SubsetFit, psi: np.ndarray | None = None) -> np.ndarray:
    """Ψ̃ = −∂ε/∂θ of the sub-model ``fit`` (columns in the order of ``fit.cols``)."""
    if psi is None:
        psi = fitter.design.matrix(fit.eps_in, fit.cols)
    lags, a = filter_coefficients(fitter, fit)
    return _filtered(fitter.design, psi, lags, a, None)


def els_factor(fitter: SubsetFitter, fit: SubsetFit, q: np.ndarray | None = None) -> np.ndarray | None:
    """M = Q_Sᵀ Ψ̃ (pivoted order, k × k) of a sub-model with noise terms; None without them.

    ``Cov(θ̂_pivoted) = σ² M⁻¹M⁻ᵀ`` and bootstrap deviations are ``M⁻¹ Q_Sᵀ ε*``.
    """
    if fit.k == 0 or isinstance(fit, PemFit) or not fitter.noise_mask[fit.cols].any():
        return None  # a prediction-error fit's covariance is already σ̂²(Ψ̃ᵀΨ̃)⁻¹
    if q is None:
        q = fitter.explicit_q(fit)
    g = pem_gradient(fitter, fit)
    return q.T @ g[:, fit.pa]


def cached_els_factor(fitter: SubsetFitter, fit: SubsetFit) -> np.ndarray | None:
    """:func:`els_factor`, computed once per fit."""
    if not hasattr(fit, "_els_factor"):
        fit._els_factor = els_factor(fitter, fit)  # type: ignore[attr-defined]
    return fit._els_factor  # type: ignore[attr-defined]


def els_unscaled_covariance(fitter: SubsetFitter, fit: SubsetFit) -> np.ndarray:
    """M⁻¹M⁻ᵀ in the order of ``fit.cols`` (the LS (ΨᵀΨ)⁻¹ when the model has no noise terms)."""
    m = cached_els_factor(fitter, fit)
    if m is None:
        return fit.unscaled_covariance()
    minv = np.linalg.inv(m)
    k = fit.k
    cov = np.empty((k, k))
    cov[np.ix_(fit.pa, fit.pa)] = minv @ minv.T
    return cov


# ---------------------------------------------------------------------------------------------
# Prediction-error (Gauss–Newton) estimation of a sub-model
# ---------------------------------------------------------------------------------------------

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
    lags, a = core_filter_coefficients(design, cols, theta, eps, smooth=True)
    return _filtered(design, psi, lags, a, keep), lags, a


def _regressor_buffer(design: Design, cols: np.ndarray) -> np.ndarray:
    """A C-ordered Ψ of the sub-model: process columns filled, noise columns zero (see :func:`_fill_noise_columns`)."""
    return np.ascontiguousarray(design.matrix(None, cols))


def _fill_noise_columns(design: Design, cols: np.ndarray, eps: np.ndarray, psi: np.ndarray) -> None:
    """Overwrite the noise columns of ``psi`` with the regressors built from ``eps``."""
    pos = np.flatnonzero(design.noise_mask[cols])
    if pos.size:
        psi[:, pos] = design.matrix(eps, cols[pos])


def _filtered(design: Design, x: np.ndarray, lags: np.ndarray, a: np.ndarray, keep) -> np.ndarray:
    """Columns ``x`` through the error filter (lags, a), zero outside ``keep`` (a new array)."""
    if lags.size:
        offsets = np.asarray(design.offsets, dtype=np.int64)
        with np.errstate(all="ignore"):
            x = ar_filter(np.ascontiguousarray(x), lags.astype(np.int64), a, offsets)
    else:
        x = x.copy()  # never alias the caller's buffer
    if keep is not None:
        x[~keep] = 0.0
    return x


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

    Falls back to :func:`narmax.pem.prediction_errors` when a noise term multiplies e with another
    signal or uses a basis the compiled kernel does not know.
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
    rho = max(_spectral_radius(design, cols, theta, "z"), _spectral_radius(design, cols, theta, "e"))
    rho = min(max(rho, 0.5), 0.9995)
    rows = int(np.ceil(np.log(BURN_IN_DECAY) / np.log(rho)))
    lo = 10 * max(design.max_lag, 1)
    keep = np.ones(design.n_rows, dtype=bool)
    for a, b in zip(design.offsets[:-1], design.offsets[1:], strict=True):
        burn = int(min(max(rows, lo), max((b - a) // 5, 1)))
        keep[a : a + burn] = False
    return keep


def pem_fit(
    fitter: SubsetFitter,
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
    (:mod:`narmax.pem`); a step that does not lower the energy — in particular one that makes the error
    recursion unstable, whose energy is then huge or infinite — is halved until it does.  The start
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
        rows), ``ra`` the Cholesky factor of Ψ̃ᵀΨ̃ (so the
        covariance is σ̂²(Ψ̃ᵀΨ̃)⁻¹), ``g`` = Ψ̃.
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
    limit = 1e6 * max(fitter.yy, np.finfo(float).tiny)
    if v > limit:
        raise divergence_error(it, v)
    ra = r * s[None, :]  # Cholesky factor of GᵀG itself: GᵀG = (R diag(s))ᵀ (R diag(s))
    return PemFit(
        cols=cols,
        theta=theta,
        residuals=eps if keep is None else np.where(keep, eps, 0.0),
        rss=v,
        dof=dof,
        qa=np.eye(k),
        ra=ra,
        pa=np.arange(k),
        eps_in=eps,
        t_cols=cols.copy(),
        iterations=it,
        converged=converged,
        changes=changes,
        g=g,
        lags=lags,
        a=a,
        keep=keep,
    )


def score_f(fitter: SubsetFitter, fit: PemFit, candidates) -> tuple[np.ndarray, int]:
    """Score (Lagrange-multiplier) F of adding each candidate to the prediction-error fit ``fit``.

    The candidate's gradient column is its regressor (built from the fit's prediction errors) filtered
    by the fit's error filter; F = (wᵀε̂)² / (‖w‖² σ̂²₊) with w that column's part outside span(Ψ̃) and
    σ̂²₊ the variance after the corresponding Gauss–Newton step — the partial F of least squares,
    with Ψ̃ for Ψ.

    Returns
    -------
    F : ndarray
        One value per candidate (NaN when it depends linearly on the model).
    dof : int
        N − k − 1.
    """
    design = fitter.design
    cand = np.asarray(candidates, dtype=int)
    x = _filtered(design, design.matrix(fit.eps_in, cand), fit.lags, fit.a, fit.keep)
    k = fit.k
    dof = fit.dof - 1
    eps = fit.residuals
    col2 = np.einsum("ij,ij->j", x, x)
    xe = x.T @ eps
    if k:
        # w = x − G(GᵀG)⁻¹Gᵀx without forming it: ‖w‖² = ‖x‖² − ‖R⁻ᵀGᵀx‖², wᵀε = xᵀε − (R⁻ᵀGᵀx)ᵀ(R⁻ᵀGᵀε)
        a = scipy.linalg.solve_triangular(fit.ra, fit.g.T @ x, trans="T", check_finite=False)
        b = scipy.linalg.solve_triangular(fit.ra, fit.g.T @ eps, trans="T", check_finite=False)
        nrm2 = col2 - np.einsum("ij,ij->j", a, a)
        gv = xe - a.T @ b
    else:
        nrm2, gv = col2, xe
    ok = np.isfinite(nrm2) & (nrm2 > 1e-8 * np.maximum(col2, np.finfo(float).tiny))
    drss = np.where(ok, gv * gv / np.where(ok, nrm2, 1.0), 0.0)
    out = np.full(cand.size, np.nan)
    new_rss = np.maximum(fit.rss - drss, np.finfo(float).tiny)
    out[ok] = drss[ok] / (new_rss[ok] / dof)
    return out, dof

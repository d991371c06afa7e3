"""Prediction-error refinement of ELS (Gauss–Newton on the one-step prediction errors).

Pseudo-linear ELS converges only when the noise model satisfies a strictly-positive-real
condition (1/C(q) − 1/2 SPR for a linear MA part).  Output-additive noise on a lightly damped
structure violates it: the noise polynomial of the true model equals the AR polynomial (Eq. 21),
whose roots lie next to the unit circle, and ELS then oscillates (measured on the paper's
aeroelastic system: a relative residual change of ~0.1 per iteration after hundreds of
iterations, estimates 60–140 standard errors off).  The paper names PEM — the true gradient — as
the alternative; this module supplies it as a refinement started from the ELS iterate.

The gradient of ε(n; θ) = z(n) − Σ_j θ_j ψ_j(n; ε) is the recursion

    g(n) = −ψ(n) − Σ_l D_l(n) g(n − l),   D_l(n) = Σ_j θ_j ∂ψ_j(n)/∂ε(n − l),

a time-varying filter of the regressors (for a linear noise model, filtering by 1/C(q)).  Each
Gauss–Newton step solves min ‖ε + GΔ‖ by QR with step halving (the prediction-error energy must
fall and stay finite).  The covariance σ̂²(GᵀG)⁻¹ is the asymptotically correct one, where the
ELS value σ̂²(ΨᵀΨ)⁻¹ is optimistic for the AR terms.
"""

from __future__ import annotations

import numba
import numpy as np

from .errors import ELSDivergenceError, RankDeficientError
from .estimation import LSFit, lstsq_qr
from .recursion import one_step_record
from .regressors import Design, _atom_column, record_signals
from .terms import BasisCall, Lagged

__all__ = ["prediction_errors", "gradient", "gauss_newton"]


def prediction_errors(design: Design, cols: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Stacked one-step prediction errors of the sub-model on the design rows."""
    terms = [design.terms[c] for c in cols]
    out = []
    for r in design.records:
        _, eps = one_step_record(terms, theta, r, design.max_lag)
        out.append(eps[design.max_lag :])
    return np.concatenate(out)


@numba.njit(cache=True)
def _filter_gradient(neg_psi, dcoef, lags):
    """g(n) = −ψ(n) − Σ_l D_l(n) g(n − l), rows in order, zero before the first row."""
    n_rows, p = neg_psi.shape
    g = np.empty_like(neg_psi)
    for n in range(n_rows):
        for k in range(p):
            acc = neg_psi[n, k]
            for i in range(lags.shape[0]):
                lag = lags[i]
                if n - lag >= 0:
                    acc -= dcoef[n, i] * g[n - lag, k]
            g[n, k] = acc
    return g


def _derivatives(design: Design, cols, theta, e_full, r, lags: list[int]) -> np.ndarray:
    """D_l(n) for one record: Σ_j θ_j ∂ψ_j(n)/∂ε(n−l) on rows max_lag…N−1."""
    start, stop = design.max_lag, r.n_samples
    sig = record_signals(r, e_full)
    cache: dict = {}
    out = np.zeros((stop - start, len(lags)))
    pos = {lag: i for i, lag in enumerate(lags)}
    for c, th in zip(cols, theta, strict=True):
        term = design.terms[c]
        if not term.is_noise or th == 0:
            continue
        factors = term.factors
        cols_f = [_atom_column(a, sig, start, stop, cache) ** p for a, p in factors]
        for i, (atom, power) in enumerate(factors):
            if "e" not in atom.signals:
                continue
            rest = np.ones(stop - start)
            for k, colk in enumerate(cols_f):
                if k != i:
                    rest = rest * colk
            if isinstance(atom, Lagged):
                base = _atom_column(atom, sig, start, stop, cache)
                d = power * base ** (power - 1) * rest
                out[:, pos[atom.lag]] += th * d
                continue
            assert isinstance(atom, BasisCall)
            inner = atom.inner.factors
            if len(inner) != 1 or not isinstance(inner[0][0], Lagged):
                continue  # derivative through a composite basis argument is not propagated
            lag_atom, q = inner[0]
            v = _atom_column(lag_atom, sig, start, stop, cache)
            x = v**q
            h = 1e-6 * (1.0 + np.abs(x))
            f = atom.basis.func
            fprime = (f(x + h, atom.param) - f(x - h, atom.param)) / (2 * h)
            big_f = _atom_column(atom, sig, start, stop, cache)
            d = power * big_f ** (power - 1) * fprime * q * v ** (q - 1) * rest
            out[:, pos[lag_atom.lag]] += th * d
    return out


def gradient(design: Design, cols: np.ndarray, theta: np.ndarray, eps: np.ndarray) -> np.ndarray:
    """The gradient matrix G = ∂ε/∂θ (n_rows × len(cols)) at θ with prediction errors ``eps``."""
    psi = design.matrix(eps, cols)
    lags = sorted({a.lag for c in cols for a in _e_lagged_atoms(design.terms[c])})
    if not lags:
        return -psi
    padded = design.pad_errors(eps)
    g = np.empty_like(psi)
    lag_arr = np.asarray(lags, dtype=np.int64)
    for r, e_full, lo, hi in zip(design.records, padded, design.offsets[:-1], design.offsets[1:], strict=True):
        dcoef = _derivatives(design, cols, theta, e_full, r, lags)
        g[lo:hi] = _filter_gradient(np.ascontiguousarray(-psi[lo:hi]), dcoef, lag_arr)
    return g


def _e_lagged_atoms(term):
    for atom, _ in term.factors:
        if isinstance(atom, Lagged) and atom.signal == "e":
            yield atom
        elif isinstance(atom, BasisCall):
            yield from _e_lagged_atoms(atom.inner)


def _spectral_radius(design: Design, cols: np.ndarray, theta: np.ndarray, signal: str) -> float:
    """Largest root modulus of the linear lag polynomial 1 − Σ c_k q^-k of ``signal`` in the sub-model."""
    coef: dict[int, float] = {}
    for c, th in zip(cols, theta, strict=True):
        f = design.terms[c].factors
        if len(f) == 1 and isinstance(f[0][0], Lagged) and f[0][0].signal == signal and f[0][1] == 1:
            coef[f[0][0].lag] = th
    if not coef:
        return 0.0
    poly = np.zeros(max(coef) + 1)
    poly[0] = 1.0
    for k, v in coef.items():
        poly[k] = -v
    return float(np.max(np.abs(np.roots(poly)))) if len(poly) > 1 else 0.0


def burn_in_rows(design: Design, cols: np.ndarray, theta: np.ndarray) -> int:
    """Rows at the start of each record left out of the prediction-error criterion.

    The recursion starts with zero pre-sample errors; the mismatch rings through the noise model's
    inverse, which for output noise on a lightly damped system has the AR poles (radius ρ near 1).
    The first ⌈log(1e-6)/log ρ⌉ rows (ρ: the larger of the AR and noise polynomials' root radii,
    capped below 1) carry that transient; at least 10 × the largest lag, at most a fifth of the
    shortest record's rows.
    """
    rho = max(_spectral_radius(design, cols, theta, "z"), _spectral_radius(design, cols, theta, "e"))
    rho = min(max(rho, 0.5), 0.9995)
    rows = int(np.ceil(np.log(1e-6) / np.log(rho)))
    lo = 10 * max(design.max_lag, 1)
    hi = max(min(design.row_counts) // 5, 1)
    return int(min(max(rows, lo), hi))


def gauss_newton(
    design: Design,
    cols: np.ndarray,
    theta0: np.ndarray,
    *,
    max_iter: int = 30,
    tol: float = 1e-8,
) -> tuple[np.ndarray, np.ndarray, LSFit, np.ndarray, int, bool, int]:
    """Minimise the one-step prediction-error energy from ``theta0`` by damped Gauss–Newton.

    Returns
    -------
    theta, eps, fit, psi_eff, iterations, converged, excluded
        ``eps`` is zero on the burn-in rows (``excluded`` in all, see :func:`burn_in_rows`); ``fit`` is
        the QR least-squares fit of Ψ_eff = −G (so that θ* = θ̂ + R⁻¹Qᵀε* is the
        linearised re-estimate for a resampled error ε*), with residuals ``eps``.
    """
    names = [design.term_names[c] for c in cols]
    theta = np.asarray(theta0, dtype=float).copy()
    burn = burn_in_rows(design, cols, theta)
    keep = np.ones(design.n_rows, dtype=bool)
    for lo in design.offsets[:-1]:
        keep[lo : lo + burn] = False

    def errors(th: np.ndarray) -> np.ndarray:
        return np.where(keep, prediction_errors(design, cols, th), 0.0)

    eps = errors(theta)
    v = float(eps @ eps)
    if not np.isfinite(v):
        theta = theta.copy()
        noise = design.noise_mask[cols]
        theta[noise] = 0.0  # no error feedback: the recursion is trivially stable
        eps = errors(theta)
        v = float(eps @ eps)
    converged = False
    it = 0
    for it in range(1, max_iter + 1):  # noqa: B007 - `it` is reported after the loop
        with np.errstate(all="ignore"):
            g = gradient(design, cols, theta, eps) * keep[:, None]
        if not np.all(np.isfinite(g)):
            break  # the linearised error recursion is unstable here: keep the last accepted estimate
        try:
            step = lstsq_qr(-g, eps, names).theta
        except RankDeficientError:
            break  # solves min ‖eps − (−G)Δ‖ = min ‖eps + GΔ‖
        mu = 1.0
        accepted = False
        while mu > 1e-4:
            cand = theta + mu * step
            with np.errstate(all="ignore"):
                e_new = errors(cand)
                v_new = float(e_new @ e_new)
            if np.isfinite(v_new) and v_new <= v:
                accepted = True
                break
            mu *= 0.5
        if not accepted:
            converged = True  # no descent direction left at this resolution
            break
        rel = (v - v_new) / max(v, np.finfo(float).tiny)
        theta, eps, v = cand, e_new, v_new
        if rel < tol:
            converged = True
            break
    with np.errstate(all="ignore"):
        g = gradient(design, cols, theta, eps) * keep[:, None]
    if not np.all(np.isfinite(g)):
        raise ELSDivergenceError("prediction-error estimation failed: the error recursion of the model is unstable")
    fit = lstsq_qr(-g, -g @ theta + eps, names)
    # fit.theta equals theta to round-off; keep the Gauss–Newton value and its true residuals
    fit.theta = theta.copy()
    fit.residuals = eps
    fit.rss = float(eps @ eps)
    fit.dof = int(keep.sum()) - len(cols)
    fit.sigma2 = fit.rss / fit.dof
    return theta, eps, fit, -g, it, converged, int(design.n_rows - keep.sum())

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

import numba
import numpy as np

from ..regressors import _term_column, record_signals
from ..terms import BasisCall, Lagged, Term
from ._fitter import SubsetFit, SubsetFitter

__all__ = ["pem_gradient", "els_factor", "filter_coefficients", "els_unscaled_covariance"]


def _atom_value(atom, signals, start, stop, cache) -> np.ndarray:
    return _term_column(Term(((atom, 1),)), signals, start, stop, cache)


def _term_derivative(term: Term, lag: int, signals, start: int, stop: int, cache) -> np.ndarray | None:
    """∂term(n)/∂e(n − lag) on rows start…stop−1 (None when the term does not depend on it)."""
    total = None
    factors = term.factors
    for i, (atom, power) in enumerate(factors):
        d = _atom_derivative(atom, lag, signals, start, stop, cache)
        if d is None:
            continue
        v = _atom_value(atom, signals, start, stop, cache)
        part = d * (power * v ** (power - 1)) if power > 1 else d.copy()
        for j, (other, p2) in enumerate(factors):
            if j != i:
                part = part * _atom_value(other, signals, start, stop, cache) ** p2
        total = part if total is None else total + part
    return total


def _atom_derivative(atom, lag: int, signals, start: int, stop: int, cache) -> np.ndarray | None:
    if isinstance(atom, Lagged):
        if atom.signal == "e" and atom.lag == lag:
            return np.ones(stop - start)
        return None
    assert isinstance(atom, BasisCall)
    inner_d = _term_derivative(atom.inner, lag, signals, start, stop, cache)
    if inner_d is None:
        return None
    x = _term_column(atom.inner, signals, start, stop, cache)
    h = 1e-6 * np.maximum(1.0, np.abs(x))
    f = atom.basis.func
    slope = (np.asarray(f(x + h, atom.param), float) - np.asarray(f(x - h, atom.param), float)) / (2.0 * h)
    return slope * inner_d


def filter_coefficients(fitter: SubsetFitter, fit: SubsetFit) -> tuple[np.ndarray, np.ndarray]:
    """a_k(n) = Σ_j θ_j ∂ψ_j(n)/∂e(n − k) over the noise terms of ``fit``.

    Returns
    -------
    lags : ndarray of int
        The e-lags k that occur.
    a : ndarray, shape (len(lags), n_rows)
    """
    design = fitter.design
    noise = [(int(c), float(th)) for c, th in zip(fit.cols, fit.theta, strict=True) if fitter.noise_mask[c]]
    lags = sorted({lag for c, _ in noise for lag in range(1, design.terms[c].max_lag("e") + 1)})
    a = np.zeros((len(lags), fitter.n))
    if not noise:
        return np.array(lags, dtype=int), a
    eps = fit.eps_in if fit.eps_in is not None else fit.prediction_errors
    padded = design.pad_errors(eps)
    for r, e_full, lo, hi in zip(
        design.records, padded, design.offsets[:-1], design.offsets[1:], strict=True
    ):
        sig = record_signals(r, e_full)
        cache: dict = {}
        for li, lag in enumerate(lags):
            for c, th in noise:
                d = _term_derivative(design.terms[c], lag, sig, design.max_lag, r.n_samples, cache)
                if d is not None:
                    a[li, lo:hi] += th * d
    return np.array(lags, dtype=int), a


@numba.njit(cache=True)
def _ar_filter(psi, lags, a, offsets):  # pragma: no cover - compiled
    """out(n) = psi(n) − Σ_k a_k(n) out(n − lag_k), restarted at every record (pre-sample terms 0)."""
    n, k = psi.shape
    out = np.empty_like(psi)
    for r in range(offsets.shape[0] - 1):
        lo = offsets[r]
        hi = offsets[r + 1]
        for i in range(lo, hi):
            for j in range(k):
                out[i, j] = psi[i, j]
            for li in range(lags.shape[0]):
                m = i - lags[li]
                if m < lo:
                    continue
                c = a[li, i]
                if c != 0.0:
                    for j in range(k):
                        out[i, j] -= c * out[m, j]
    return out


def pem_gradient(fitter: SubsetFitter, fit: SubsetFit, psi: np.ndarray | None = None) -> np.ndarray:
    """Ψ̃ = −∂ε/∂θ of the sub-model ``fit`` (columns in the order of ``fit.cols``)."""
    if psi is None:
        psi = fitter.design.matrix(fit.eps_in, fit.cols)
    lags, a = filter_coefficients(fitter, fit)
    if lags.size == 0:
        return psi
    offsets = np.asarray(fitter.design.offsets, dtype=np.int64)
    return _ar_filter(np.ascontiguousarray(psi), lags.astype(np.int64), a, offsets)


def els_factor(fitter: SubsetFitter, fit: SubsetFit, q: np.ndarray | None = None) -> np.ndarray | None:
    """M = Q_Sᵀ Ψ̃ (pivoted order, k × k) of a sub-model with noise terms; None without them.

    ``Cov(θ̂_pivoted) = σ² M⁻¹M⁻ᵀ`` and bootstrap deviations are ``M⁻¹ Q_Sᵀ ε*``.
    """
    if fit.k == 0 or not fitter.noise_mask[fit.cols].any():
        return None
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

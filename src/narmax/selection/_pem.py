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

from ..pem import ar_filter
from ..pem import filter_coefficients as core_filter_coefficients
from ._fitter import SubsetFit, SubsetFitter

__all__ = ["pem_gradient", "els_factor", "filter_coefficients", "els_unscaled_covariance"]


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
    if lags.size == 0:
        return psi
    offsets = np.asarray(fitter.design.offsets, dtype=np.int64)
    return ar_filter(np.ascontiguousarray(psi), lags.astype(np.int64), a, offsets)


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

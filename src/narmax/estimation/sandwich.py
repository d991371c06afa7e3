"""Covariance of ELS estimates that accounts for the estimated noise regressors (the "sandwich").

ELS (Sec. III) solves Ψ(ε̂)ᵀε̂ = 0 with ε̂ = z − Ψ(ε̂)θ̂: the noise columns are built from the
estimate's own prediction errors.  The covariance P̂ = σ̂²(ΨᵀΨ)⁻¹ of Eqs. (9)–(10) treats those
columns as fixed regressors and is too small for the coefficients the noise model interacts with
(measured on Billings' example: null-term t statistics with a standard deviation of up to 1.5
instead of 1).  Linearising the fixed point gives the estimating-equation ("sandwich")
covariance

    Cov(θ̂) ≈ σ² (ΨᵀΨ̃)⁻¹ ΨᵀΨ (Ψ̃ᵀΨ)⁻¹,     Ψ̃ = −∂ε/∂θ = (I + D)⁻¹ Ψ,

where Ψ̃ is the prediction-error gradient: Ψ filtered by the time-varying recursion
Ψ̃(n) = Ψ(n) − Σ_k a_k(n) Ψ̃(n − k), a_k(n) = Σ_j θ̂_j ∂ψ_j(n)/∂e(n − k) (for an ARMAX model
this is the familiar 1/C(q) filter, :mod:`narmax.estimation.error_filter`).  With Ψ = QR,
Cov = σ² M⁻¹M⁻ᵀ with M = QᵀΨ̃, and the matching bootstrap replicates are θ* − θ̂ = M⁻¹Qᵀε* — the
same one ``(k × N)(N × B)`` product as with fixed noise regressors, and a ``k × k`` solve instead of
the triangular one.  Without noise terms Ψ̃ = Ψ and M = R: both reduce to the paper's formulas.

The functions take the sub-model fit (:class:`narmax.estimation.fits.SubsetFit`) and its fitter;
``SubsetFit.asymptotic_unscaled_covariance`` and ``SubsetFit.replicate_deviations`` use them.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .error_filter import filter_coefficients, filtered

__all__ = ["pem_gradient", "els_factor", "sandwich_unscaled_covariance"]


def pem_gradient(fitter: Any, fit: Any, psi: np.ndarray | None = None) -> np.ndarray:
    """Ψ̃ = −∂ε/∂θ of the sub-model ``fit`` (columns in the order of ``fit.cols``).

    Parameters
    ----------
    fitter : SubsetFitter
        The fitter of the design.
    fit : SubsetFit
        The sub-model fit.
    psi : ndarray, optional
        Its regressor matrix, when already built.
    """
    design = fitter.design
    if psi is None:
        psi = design.matrix(fit.eps_in, fit.cols)
    eps = fit.eps_in if fit.eps_in is not None else fit.prediction_errors
    lags, a = filter_coefficients(design, fit.cols, fit.theta, eps)
    return filtered(design, psi, lags, a, None)


def els_factor(fitter: Any, fit: Any) -> np.ndarray | None:
    """M = Q_Sᵀ Ψ̃ (pivoted order, k × k) of an ELS sub-model with noise terms; None without them.

    ``Cov(θ̂_pivoted) = σ² M⁻¹M⁻ᵀ`` and bootstrap deviations are ``M⁻¹ Q_Sᵀ ε*``.

    Parameters
    ----------
    fitter : SubsetFitter
        The fitter of the design.
    fit : SubsetFit
        The sub-model fit.
    """
    if fit.k == 0 or not fitter.noise_mask[fit.cols].any():
        return None
    q = fit.explicit_q(fitter)
    g = pem_gradient(fitter, fit)
    return q.T @ g[:, fit.pa]


def sandwich_unscaled_covariance(m: np.ndarray, pa: np.ndarray) -> np.ndarray:
    """M⁻¹M⁻ᵀ mapped from pivoted order back to the sub-model's column order.

    Parameters
    ----------
    m : ndarray, shape (k, k)
        The factor of :func:`els_factor`.
    pa : ndarray of int
        Column pivoting of the fit.
    """
    minv = np.linalg.inv(m)
    k = m.shape[0]
    cov = np.empty((k, k))
    cov[np.ix_(pa, pa)] = minv @ minv.T
    return cov

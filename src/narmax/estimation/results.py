"""Typed estimation results that name the estimator that produced them.

:class:`ELSResult` holds a least-squares or ELS estimate (``estimator`` ``"ls"`` / ``"els"``),
:class:`PEMResult` a prediction-error estimate (``estimator="pem"``).  Both share the
statsmodels-style interface of :class:`~narmax.estimation.statistics.ResultStatistics` —
``params``, ``bse``, ``cov_params()``, ``tvalues``, ``pvalues``, ``conf_int(alpha)`` — and
``theta``, ``residuals``, ``rss``, ``dof``, ``sigma2``, ``covariance()``, ``iterations`` (ELS refits),
``converged``, ``changes`` and ``pem_iterations``, so callers never branch on the type.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from .lstsq import LSFit, unscaled_covariance
from .statistics import ResultStatistics

__all__ = ["ELSResult", "PEMResult", "EstimationResult"]


class _Common(ResultStatistics):
    """What every estimation result derives from its fields."""

    columns: np.ndarray
    theta: np.ndarray
    residuals: np.ndarray
    excluded_rows: int

    def unscaled_covariance(self) -> np.ndarray:  # pragma: no cover - every result class defines it
        raise NotImplementedError

    def covariance(self) -> np.ndarray:
        """P̂ = σ̂² times the estimator's unscaled covariance, σ̂² from the final prediction errors (Eq. 10)."""
        return self.sigma2 * self.unscaled_covariance()

    @property
    def rss(self) -> float:
        """Energy of the final prediction errors."""
        return float(self.residuals @ self.residuals)

    @property
    def dof(self) -> int:
        """Residual degrees of freedom: criterion rows minus coefficients."""
        return int(self.residuals.shape[0] - self.excluded_rows - self.columns.shape[0])

    @property
    def sigma2(self) -> float:
        """σ̂² = RSS / dof."""
        return self.rss / self.dof


@dataclass
class ELSResult(_Common):
    """Result of extended least squares (or plain least squares) on a subset of a design's columns.

    Attributes
    ----------
    columns : ndarray of int
        Columns of the design that were estimated.
    theta : ndarray
        Estimates.
    residuals : ndarray, shape (n_rows,)
        Final prediction errors ε (Eq. 5).
    fit : LSFit
        The last least-squares fit (its Ψ includes noise regressors built from the previous ε).
    psi : ndarray
        The regressor matrix of the last fit.
    iterations : int
        Number of least-squares refits with noise regressors (0 when there are no noise terms).
    converged : bool
        Whether the convergence test held.
    changes : list of float
        Relative residual change per iteration.
    estimator : {"ls", "els"}
        ``"ls"`` when the model has no noise terms (ELS is then one least-squares fit), else ``"els"``.
    """

    columns: np.ndarray
    theta: np.ndarray
    residuals: np.ndarray
    fit: LSFit
    psi: np.ndarray
    iterations: int
    converged: bool
    changes: list[float] = field(default_factory=list)
    estimator: str = "els"

    excluded_rows = 0
    """ELS uses every row (prediction-error fits leave out a burn-in)."""

    pem_iterations = 0
    """Gauss–Newton steps (none: this is not a prediction-error fit)."""

    def unscaled_covariance(self) -> np.ndarray:
        """(ΨᵀΨ)⁻¹ of the last least-squares fit."""
        return self.fit.unscaled_covariance()

    @property
    def refinement(self) -> str:
        """Deprecated: ``"none"`` (use :attr:`estimator`)."""
        warnings.warn("ELSResult.refinement is deprecated; use .estimator", DeprecationWarning, stacklevel=2)
        return "none"

    @property
    def refine_iterations(self) -> int:
        """Deprecated: 0 (use :attr:`pem_iterations`)."""
        warnings.warn("ELSResult.refine_iterations is deprecated; use .pem_iterations", DeprecationWarning,
                      stacklevel=2)
        return 0


@dataclass
class PEMResult(_Common):
    """Result of a prediction-error (Gauss–Newton) estimate of a subset of a design's columns.

    Attributes
    ----------
    columns : ndarray of int
        Columns of the design that were estimated.
    theta : ndarray
        Estimates.
    residuals : ndarray, shape (n_rows,)
        One-step prediction errors on the criterion's rows, zero on the burn-in rows.
    gradient : ndarray, shape (n_rows, k)
        Ψ̃ = −∂ε/∂θ at the estimate (zero on the burn-in rows).
    r : ndarray, shape (k, k)
        Upper Cholesky factor of Ψ̃ᵀΨ̃: the covariance is σ̂²(Ψ̃ᵀΨ̃)⁻¹ = σ̂² R⁻¹R⁻ᵀ.
    iterations : int
        ELS refits made before the estimate was handed over to prediction error (0 when none ran).
    converged : bool
        Whether the Gauss–Newton convergence test held (last step below 0.05 standard errors).
    changes : list of float
        Relative residual change of each of those ELS refits.
    pem_iterations : int
        Gauss–Newton steps.
    pem_changes : list of float
        Size of each step in standard errors.
    excluded_rows : int
        Burn-in rows left out of the criterion (not counted in ``dof``).
    estimator : str
        ``"pem"``.
    """

    columns: np.ndarray
    theta: np.ndarray
    residuals: np.ndarray
    gradient: np.ndarray
    r: np.ndarray
    iterations: int
    converged: bool
    changes: list[float] = field(default_factory=list)
    pem_iterations: int = 0
    pem_changes: list[float] = field(default_factory=list)
    excluded_rows: int = 0
    estimator: str = "pem"

    def unscaled_covariance(self) -> np.ndarray:
        """(Ψ̃ᵀΨ̃)⁻¹ from the Cholesky factor."""
        return unscaled_covariance(self.r, np.arange(self.r.shape[0]))

    @property
    def psi(self) -> np.ndarray:
        """The gradient Ψ̃, which plays the part of the regressors (as ``ELSResult.psi``)."""
        return self.gradient

    @property
    def refinement(self) -> str:
        """Deprecated: ``"pem"`` (use :attr:`estimator`)."""
        warnings.warn("refinement is deprecated; use .estimator", DeprecationWarning, stacklevel=2)
        return "pem"

    @property
    def refine_iterations(self) -> int:
        """Deprecated alias of :attr:`pem_iterations`."""
        warnings.warn("refine_iterations is deprecated; use .pem_iterations", DeprecationWarning, stacklevel=2)
        return self.pem_iterations


EstimationResult = ELSResult | PEMResult
"""The result of a one-step estimate: :class:`ELSResult` or :class:`PEMResult` (check ``.estimator``, not the
type); a simulation-error estimate is a :class:`narmax.estimation.simulation.SimulationResult`."""

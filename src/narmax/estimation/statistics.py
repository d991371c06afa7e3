"""Parameter statistics: the one place for t values, p values, intervals and significance levels.

For estimates θ with standard errors se and ν residual degrees of freedom (Eqs. 9–12):
t = θ/se (Eq. 11), two-sided p = 2·P(T_ν > |t|), and the (1 − α) interval
θ ± t(1 − α/2; ν)·se (Eq. 12 prints P̂_ii where the interval needs its square root).
:func:`parameter_stats` (least squares, ELS), the t test of structure detection and the model
summary all compute them here; :class:`ResultStatistics` gives every estimation result the
statsmodels-style accessors ``params``, ``bse``, ``cov_params()``, ``tvalues``, ``pvalues`` and
``conf_int(alpha)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import stats

from ..errors import ParameterError

__all__ = [
    "check_alpha",
    "ParameterStats",
    "parameter_stats",
    "t_statistics",
    "t_critical",
    "ResultStatistics",
]


def check_alpha(alpha: float, name: str = "alpha") -> float:
    """Validate a significance level in the open interval (0, 1).

    Parameters
    ----------
    alpha : float
        The level.
    name : str, default "alpha"
        How the message names it.

    Returns
    -------
    float

    Raises
    ------
    ParameterError
        If ``alpha`` is not a number in (0, 1).
    """
    try:
        a = float(alpha)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be a float in the range (0, 1); got {alpha!r}") from None
    if not 0.0 < a < 1.0:
        raise ParameterError(f"{name} must be a float in the range (0, 1); got {alpha!r}")
    return a


@dataclass
class ParameterStats:
    """Per-parameter statistics of a fit (Eqs. 9-12).

    Attributes
    ----------
    std_errors, t_values, p_values, ci_low, ci_high : ndarray
        Standard errors √P̂_ii, t = θ/se, two-sided p values with N − p degrees of freedom, and
        the (1 − α) interval θ ± t(1 − α/2, N − p)·se.  (The printed Eq. 12 multiplies by P̂_ii;
        the interval needs its square root.)
    alpha : float
    dof : int
    """

    std_errors: np.ndarray
    t_values: np.ndarray
    p_values: np.ndarray
    ci_low: np.ndarray
    ci_high: np.ndarray
    alpha: float
    dof: int


def t_statistics(theta: np.ndarray, se: np.ndarray, dof: int, alpha: float = 0.05) -> ParameterStats:
    """t values, two-sided p values and (1 − α) intervals from estimates and their standard errors.

    Parameters
    ----------
    theta : ndarray
        Estimates.
    se : ndarray
        Their standard errors.
    dof : int
        Degrees of freedom of the t distribution.
    alpha : float, default 0.05
        Level of the intervals.

    Returns
    -------
    ParameterStats
    """
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(se > 0, theta / se, np.inf * np.sign(theta))
    p = 2.0 * stats.t.sf(np.abs(t), dof)
    q = stats.t.ppf(1.0 - alpha / 2.0, dof)
    return ParameterStats(se, t, p, theta - q * se, theta + q * se, alpha, int(dof))


def t_critical(level: float, dof: float) -> float:
    """Critical |t| of a two-sided test at ``level`` with ``dof`` degrees of freedom.

    Parameters
    ----------
    level : float
        Significance level of the test.
    dof : float
        Degrees of freedom (need not be an integer).

    Returns
    -------
    float
    """
    return float(stats.t.isf(level / 2.0, dof))


def parameter_stats(theta: np.ndarray, cov: np.ndarray, dof: int, alpha: float = 0.05) -> ParameterStats:
    """t statistics, p values and (1 − α) confidence intervals from θ and its covariance.

    Parameters
    ----------
    theta : ndarray, shape (p,)
        Estimates.
    cov : ndarray, shape (p, p)
        Their covariance P̂.
    dof : int
        Residual degrees of freedom N − p of the t distribution.
    alpha : float, default 0.05
        Level of the intervals.

    Returns
    -------
    ParameterStats
    """
    alpha = check_alpha(alpha)
    se = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    return t_statistics(theta, se, dof, alpha)


class ResultStatistics:
    """statsmodels-style accessors of an estimation result with ``theta``, ``covariance()`` and ``dof``.

    ``params`` (θ), ``bse`` (standard errors), ``cov_params()`` (P̂), ``tvalues``, ``pvalues``
    (two-sided, Student t with ``dof`` degrees of freedom) and ``conf_int(alpha)`` (one row
    ``[low, high]`` per coefficient).
    """

    theta: np.ndarray
    dof: int

    def covariance(self) -> np.ndarray:  # pragma: no cover - provided by every result class
        raise NotImplementedError

    @property
    def params(self) -> np.ndarray:
        """The estimates θ."""
        return self.theta

    def cov_params(self) -> np.ndarray:
        """Covariance P̂ of the estimates."""
        return self.covariance()

    @property
    def bse(self) -> np.ndarray:
        """Standard errors √P̂_ii."""
        return np.sqrt(np.clip(np.diag(self.covariance()), 0.0, None))

    def _t(self, alpha: float = 0.05) -> ParameterStats:
        return parameter_stats(self.theta, self.covariance(), self.dof, alpha)

    @property
    def tvalues(self) -> np.ndarray:
        """t = θ/se (Eq. 11)."""
        return self._t().t_values

    @property
    def pvalues(self) -> np.ndarray:
        """Two-sided p values of the t values with ``dof`` degrees of freedom."""
        return self._t().p_values

    def conf_int(self, alpha: float = 0.05) -> np.ndarray:
        """(1 − alpha) t intervals θ ± t(1 − alpha/2; dof)·se, shape (p, 2).

        Parameters
        ----------
        alpha : float, default 0.05
            Level of the intervals.
        """
        st = self._t(alpha)
        return np.column_stack([st.ci_low, st.ci_high])

"""t-test backward elimination on ELS estimates (paper Sec. IV.A, Eqs. 7–12).

Each step estimates the current model by ELS (warm-started from the previous step's prediction
errors), forms P̂ = σ̂²(ΨᵀΨ)⁻¹ (Eqs. 9–10) and t = θ̂ᵢ/√P̂ᵢᵢ (Eq. 11), and calls a term
insignificant when its two-sided p value with N − p degrees of freedom exceeds the per-term level
(equivalently: its interval θ̂ᵢ ± t(1 − a/2, N − p)·√P̂ᵢᵢ, Eq. 12 with the square root, contains
zero).  Insignificant terms are removed (the least significant one per step by default) and the
reduced model is re-estimated and re-tested until no term can be removed.

Options
-------
correction : {"bonferroni", "none"}, default "bonferroni"
    Per-term level ``alpha / m`` (``m`` candidates open to selection) or ``alpha``.
removal : {"least", "all"}, default "least"
    Remove the least significant insignificant term per step, or every insignificant term.
preselect : {"auto", "never", "always"}, default "auto"
    FROLS pre-selection when the full model cannot be fitted reliably (see
    :mod:`narmax.selection.frols`).
min_rows_per_term : float, default 10
    ``auto`` pre-selects below this many rows per candidate term (or on rank deficiency).
max_iter, tol, residuals
    ELS options.
"""

from __future__ import annotations

import numpy as np
from scipy import stats

from ..regressors import Design
from ._fitter import SubsetFit, SubsetFitter
from ._pem import els_unscaled_covariance
from .base import SelectionResult, register_method
from .elimination import OptionParser, Significance, per_term_level
from .strategy import run_backward

__all__ = ["t_test_significance", "TTester"]


def t_test_significance(
    fit: SubsetFit, level: float, alpha: float, fitter: SubsetFitter | None = None, covariance: str = "ls"
) -> Significance:
    """t statistics of a fitted sub-model and the decisions at per-term ``level``.

    Parameters
    ----------
    fit : SubsetFit
        The fitted sub-model.
    level : float
        Per-term significance level of the decision.
    alpha : float
        Level of the reported intervals.
    fitter : SubsetFitter, optional
        Needed for ``covariance="els"``.
    covariance : {"ls", "els"}
        P̂ = σ̂²(ΨᵀΨ)⁻¹ (Eqs. 9–10), or the ELS estimating-equation covariance of
        :mod:`narmax.selection._pem` (accounts for the estimated noise regressors).

    Returns
    -------
    Significance
    """
    k = fit.k
    if k == 0:
        z = np.zeros(0)
        return Significance(z, np.zeros(0, bool), z, "p_value", z, z, z, z, {"t": z, "p_value": z})
    if covariance == "els" and fitter is not None:
        var = np.diag(els_unscaled_covariance(fitter, fit)) * fit.sigma2
        se = np.sqrt(np.clip(var, 0.0, None))
    else:
        se = fit.std_errors()
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(se > 0, fit.theta / se, np.inf * np.sign(fit.theta))
    dof = fit.dof
    p = 2.0 * stats.t.sf(np.abs(t), dof)
    q = stats.t.ppf(1.0 - alpha / 2.0, dof)
    crit = stats.t.isf(level / 2.0, dof)
    return Significance(
        order=np.abs(t),
        significant=p < level,
        statistic=p,
        statistic_name="p_value",
        std_errors=se,
        ci_low=fit.theta - q * se,
        ci_high=fit.theta + q * se,
        distance=np.abs(t) - crit,
        extra={"t": t, "p_value": p},
    )


class TTester:
    """Tester of the elimination driver: t tests at a fixed per-term level."""

    name = "ttest"

    def __init__(
        self, level: float, alpha: float, fitter: SubsetFitter | None = None, covariance: str = "els"
    ) -> None:
        self.level = level
        self.alpha = alpha
        self.fitter = fitter
        self.covariance = covariance

    def __call__(self, fit: SubsetFit, precise: bool = True) -> Significance:
        cov = self.covariance if precise else "ls"
        return t_test_significance(fit, self.level, self.alpha, self.fitter, cov)

    def info(self) -> dict:
        return {"covariance": self.covariance}


@register_method("ttest")
def ttest_method(
    design: Design, *, alpha: float, n_bootstrap: int, seed, forced, **options
) -> SelectionResult:
    """t-test backward elimination (see the module docstring for the options)."""
    opts = OptionParser("ttest", options)
    covariance = opts.get("covariance", "els", choices=("els", "ls"))

    def make_tester(fitter: SubsetFitter, m: int, correction: str) -> TTester:
        return TTester(per_term_level(alpha, correction, m), alpha, fitter, covariance)

    return run_backward("ttest", design, opts, make_tester, alpha=alpha, forced=forced, seed=seed)

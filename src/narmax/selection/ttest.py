"""t-test backward elimination on ELS estimates (paper Sec. IV.A, Eqs. 7–12), and ``frols+ttest``.

Each step estimates the current model (warm-started from the previous step), forms its covariance
P̂ and t = θ̂ᵢ/√P̂ᵢᵢ (Eq. 11), and calls a term insignificant when its two-sided p value with N − p
degrees of freedom is at least the per-term level (equivalently: its interval
θ̂ᵢ ± t(1 − a/2, N − p)·√P̂ᵢᵢ, Eq. 12 with the square root, contains zero).  Insignificant terms are
removed (every one per step by default) and the reduced model is re-estimated and re-tested until no
term can be removed (:mod:`narmax.selection.elimination`).  ``frols+ttest`` starts the elimination
from a FROLS pre-selection.

Options
-------
covariance : {"els", "ls"}, default "els"
    P̂ = σ̂²M⁻¹M⁻ᵀ, the ELS covariance that accounts for the estimated noise regressors
    (:mod:`narmax.estimation.sandwich`; a prediction-error fit's own covariance), or σ̂²(ΨᵀΨ)⁻¹ of
    Eqs. 9–10.
correction : {"bonferroni", "none"}, default "bonferroni"
    Per-term level ``alpha / m`` (``m`` candidates open to selection) or ``alpha``.
removal : {"joint", "all", "least"}, default "joint"
    Remove the individually insignificant terms if they are jointly insignificant (a Wald test on P̂ at the
    per-term level), else the largest jointly insignificant part of them, least significant first
    (:func:`~narmax.selection.elimination.joint_removal`); every insignificant term per step; or only the
    least significant one.
reentry : {"final", "step", "never"}, default "final"
    Re-entry of removed terms (see :func:`~narmax.selection.elimination.backward_elimination`).
preselect : {"auto", "never", "always"}, default "auto" (``"always"`` for ``frols+ttest``)
    FROLS pre-selection when the full model cannot be fitted reliably
    (:func:`narmax.selection.forward.frols_preselect`).
min_rows_per_term : float, default 10
    ``auto`` pre-selects below this many rows per candidate term (or on rank deficiency).
preselect_criterion, preselect_max_terms, step_tol
    Pre-selection stop and size, ELS tolerance of the intermediate steps.
max_iter, tol, residuals, estimator
    Estimation options.
"""

from __future__ import annotations

import numpy as np

from ..estimation import SubModelFit, SubsetFitter
from ..estimation.statistics import t_critical, t_statistics
from ..regressors import Design
from .elimination import Significance, run_backward
from .options import OptionParser, per_term_level
from .registry import register_method
from .results import SelectionResult

__all__ = ["t_test_significance", "TTester", "ttest_method", "frols_ttest_method"]


def t_test_significance(
    fit: SubModelFit, level: float, alpha: float, fitter: SubsetFitter | None = None, covariance: str = "ls"
) -> Significance:
    """t statistics of a fitted sub-model and the decisions at per-term ``level``.

    Parameters
    ----------
    fit : SubsetFit or PemFit
        The fitted sub-model.
    level : float
        Per-term significance level of the decision.
    alpha : float
        Level of the reported intervals.
    fitter : SubsetFitter, optional
        Needed for ``covariance="els"``.
    covariance : {"ls", "els"}
        The estimator's own unscaled covariance (σ̂²(ΨᵀΨ)⁻¹ of Eqs. 9–10 for ELS), or the asymptotic
        one that accounts for the estimated noise regressors (:mod:`narmax.estimation.sandwich`).

    Returns
    -------
    Significance
    """
    k = fit.k
    if k == 0:
        z = np.zeros(0)
        return Significance(z, np.zeros(0, bool), z, "p_value", z, z, z, z, {"t": z, "p_value": z})
    if covariance == "els" and fitter is not None:
        cov = fit.asymptotic_unscaled_covariance(fitter) * fit.sigma2
    else:
        cov = fit.unscaled_covariance() * fit.sigma2
    se = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    st = t_statistics(fit.theta, se, fit.dof, alpha)
    crit = t_critical(level, fit.dof)
    return Significance(
        order=np.abs(st.t_values),
        significant=st.p_values < level,
        statistic=st.p_values,
        statistic_name="p_value",
        std_errors=se,
        ci_low=st.ci_low,
        ci_high=st.ci_high,
        distance=np.abs(st.t_values) - crit,
        extra={"t": st.t_values, "p_value": st.p_values},
        covariance=cov,
        joint_dof=float(fit.dof),
    )


class TTester:
    """Tester of the elimination driver: t tests at a fixed per-term level.

    Parameters
    ----------
    level : float
        Per-term level of the decision.
    alpha : float
        Level of the reported intervals.
    fitter : SubsetFitter, optional
        Needed for ``covariance="els"``.
    covariance : {"els", "ls"}, default "els"
        Covariance of precise fits (screening fits use ``"ls"``).
    """

    name = "ttest"

    def __init__(
        self, level: float, alpha: float, fitter: SubsetFitter | None = None, covariance: str = "els"
    ) -> None:
        self.level = level
        self.alpha = alpha
        self.fitter = fitter
        self.covariance = covariance

    def __call__(self, fit: SubModelFit, precise: bool = True) -> Significance:
        cov = self.covariance if precise else "ls"
        return t_test_significance(fit, self.level, self.alpha, self.fitter, cov)

    def info(self) -> dict:
        """Method-specific entries of the result's info."""
        return {"covariance": self.covariance}


def _ttest_factory(opts: OptionParser, alpha: float):
    covariance = opts.get("covariance", "els", choices=("els", "ls"))

    def make(fitter: SubsetFitter, m: int, correction: str) -> TTester:
        return TTester(per_term_level(alpha, correction, m), alpha, fitter, covariance)

    return make


@register_method("ttest")
def ttest_method(
    design: Design, *, alpha: float, n_bootstrap: int, seed, forced, cache=None, **options
) -> SelectionResult:
    """t-test backward elimination (see the module docstring for the options)."""
    opts = OptionParser("ttest", options)
    make = _ttest_factory(opts, alpha)
    return run_backward("ttest", design, opts, make, alpha=alpha, forced=forced, seed=seed, cache=cache)


@register_method("frols+ttest")
def frols_ttest_method(
    design: Design, *, alpha: float, n_bootstrap: int, seed, forced, cache=None, **options
) -> SelectionResult:
    """FROLS pre-selection, then t-test backward elimination (options of ``ttest``)."""
    opts = OptionParser("frols+ttest", options)
    make = _ttest_factory(opts, alpha)
    return run_backward(
        "frols+ttest", design, opts, make, alpha=alpha, forced=forced, seed=seed, cache=cache,
        preselect_default="always",
    )

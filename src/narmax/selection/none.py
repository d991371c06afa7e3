"""The ``none`` method: estimate the whole candidate set, no structure detection.

``estimator="auto"`` (default) and ``"els"`` are :func:`narmax.estimation.extended_least_squares` of
every candidate (with ``"auto"`` ELS hands over to prediction error by the one switch rule of
:mod:`narmax.estimation.switch`); ``"pem"`` is the cold prediction-error fit of the sub-model fitter,
the same fit a structure detection with ``estimator="pem"`` starts from.  The intervals are t
intervals on the estimate's own covariance, and ``info.estimator`` names the estimator that ran.

Options: ``max_iter``, ``tol``, ``residuals``, ``estimator``.
"""

from __future__ import annotations

import numpy as np

from ..estimation import SubsetFitter, extended_least_squares
from ..regressors import Design
from .options import OptionParser
from .registry import register_method
from .results import SelectionInfo, SelectionResult, t_intervals

__all__ = ["no_selection"]


@register_method("none")
def no_selection(
    design: Design, *, alpha: float, n_bootstrap: int, seed, forced, cache=None, **options
) -> SelectionResult:
    """Estimate the whole candidate set (see the module docstring for the options)."""
    opts = OptionParser("none", options)
    record_path = bool(opts.get("record_path", False, choices=(False, True)))
    kw = opts.els()
    opts.finish()
    estimator = kw.pop("estimator")
    if estimator == "pem":
        fitter = SubsetFitter(design, kw["residuals"], estimator="pem", cache=cache)
        fit = fitter.result(fitter.els(np.arange(design.p), max_iter=kw["max_iter"]))
    else:
        fit = extended_least_squares(design, **kw, estimator=estimator, warn=estimator == "els", cache=cache)
    se, lo, hi = t_intervals(fit, alpha)
    info = SelectionInfo(
        method="none",
        alpha=alpha,
        estimator=fit.estimator,
        els_iterations=fit.iterations,
        pem_iterations=fit.pem_iterations,
        els_converged=fit.converged,
    )
    result = SelectionResult("none", fit.columns, fit, se, lo, hi, [], info)
    if record_path:
        result.path = [[int(c) for c in fit.columns]]
    return result

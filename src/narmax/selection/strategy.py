"""The common pipeline of the backward-elimination methods (t test, bootstrap, their FROLS variants).

1. Parse the shared options (``correction``, ``removal``, ``preselect``, ``min_rows_per_term``,
   ELS options) and the method's own options.
2. Decide whether the full candidate set can be fitted reliably; if not (``preselect="auto"``:
   fewer than ``min_rows_per_term`` rows per candidate, rank-deficient regressors, or a
   rank-deficient full ELS fit), warn and pre-select with FROLS.
3. Backward elimination (:func:`~narmax.selection.elimination.backward_elimination`).
4. Fallback when everything was removed (constant-only model, with a warning), and the result.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from typing import Any

from ..errors import RankDeficientError
from ..estimation import ConvergenceWarning
from ..regressors import Design
from ._fitter import SubsetFitter
from .base import SelectionResult
from .elimination import (
    OptionParser,
    SelectionWarning,
    backward_elimination,
    fallback_model,
    finish_result,
    needs_preselection,
)

__all__ = ["run_backward", "TesterFactory"]

TesterFactory = Callable[[SubsetFitter, int, str], Any]


def run_backward(
    method: str,
    design: Design,
    opts: OptionParser,
    make_tester: TesterFactory,
    *,
    alpha: float,
    forced: list[int],
    seed: Any,
    preselect_default: str = "auto",
) -> SelectionResult:
    """Run the backward-elimination pipeline for one method.

    Parameters
    ----------
    method : str
        Name recorded in the result.
    design : Design
        Candidate terms and data.
    opts : OptionParser
        Method options (the method's own options must be read by ``make_tester``).
    make_tester : callable
        ``make_tester(fitter, m, correction) -> tester``; ``m`` is the number of candidates open to
        selection.  The tester may carry an ``info()`` method whose dict goes into the result.
    alpha : float
        Significance level.
    forced : list of int
        Columns always kept.
    seed : any
        Recorded in the result.
    preselect_default : {"auto", "always", "never"}
        Default of the ``preselect`` option (``"always"`` for the ``frols+…`` methods).

    Returns
    -------
    SelectionResult
    """
    from .frols import frols_preselect

    correction = opts.get("correction", "bonferroni", choices=("bonferroni", "none"))
    removal = opts.get("removal", "all", choices=("all", "least"))
    reentry = opts.get("reentry", "final", choices=("final", "step", "never"))
    preselect = opts.get("preselect", preselect_default, choices=("auto", "always", "never"))
    min_rows = opts.get("min_rows_per_term", 10.0, kind=float)
    pre_criterion = opts.get("preselect_criterion", "bic", choices=("bic", "aic", "ftest", "err"))
    pre_max = opts.get("preselect_max_terms", None)
    step_tol = opts.get("step_tol", None)
    if step_tol is not None:
        step_tol = float(step_tol)
    els_kw = opts.els()
    fitter = opts.fitter(design, els_kw)
    m = design.p - len(forced)
    tester = make_tester(fitter, m, correction)
    opts.finish()
    step_kw = dict(els_kw, warn=False)
    warn_list: list[str] = []
    history: list[dict[str, Any]] = []
    reason = needs_preselection(fitter, min_rows) if preselect == "auto" else None
    start = list(range(design.p))
    preselected: list[int] | None = None

    def do_preselect(why: str | None) -> list[int]:
        if why is not None:
            msg = (
                f"{method}: {why}; the full model cannot be fitted reliably, "
                "so FROLS pre-selects the candidates"
            )
            warnings.warn(msg, SelectionWarning, stacklevel=4)
            warn_list.append(msg)
        pre = frols_preselect(
            fitter,
            forced,
            criterion=pre_criterion,
            max_terms=pre_max,
            min_rows_per_term=min_rows,
            els_options=els_kw,
        )
        history.append(
            {
                "step": 0,
                "action": "preselect",
                "removed": [],
                "added": [fitter.names[c] for c in pre],
                "statistic": None,
                "statistic_name": f"frols_{pre_criterion}",
                "n_terms": len(pre),
                "els_iterations": 0,
            }
        )
        return pre

    if preselect == "always" or reason is not None:
        preselected = do_preselect(reason)
        start = preselected
    try:
        outcome = backward_elimination(
            fitter,
            start,
            tester,
            forced=forced,
            removal=removal,
            els_options=step_kw,
            step_tol=step_tol,
            reentry=reentry,
            level=tester.level,
        )
    except RankDeficientError as exc:
        if preselect != "auto" or preselected is not None:
            raise
        preselected = do_preselect(f"the full model is rank deficient ({exc})")
        outcome = backward_elimination(
            fitter,
            preselected,
            tester,
            forced=forced,
            removal=removal,
            els_options=step_kw,
            step_tol=step_tol,
            reentry=reentry,
            level=tester.level,
        )
    history.extend(outcome.history)
    fit = outcome.fit
    final_cols = [int(c) for c in fit.cols]
    if outcome.emptied:
        final_cols = fallback_model(fitter, forced, method, warn_list)
    if outcome.emptied:
        fit = fitter.els(final_cols, initial_errors=None, **els_kw)
        sig = tester(fit)
    else:
        sig = outcome.significance
        if not fit.converged:
            n_it = len(fit.changes)
            why = f"stalled after {n_it}" if n_it < els_kw["max_iter"] else f"did not converge in {n_it}"
            warnings.warn(
                f"{method}: extended least squares of the final model {why} "
                f"iterations (last relative residual change {fit.changes[-1]:.2e} >= tol {els_kw['tol']:g})",
                ConvergenceWarning,
                stacklevel=4,
            )
    info: dict[str, Any] = {
        "alpha": alpha,
        "correction": correction,
        "per_term_alpha": getattr(tester, "level", alpha),
        "n_tested": m,
        "removal": removal,
        "reentry": reentry,
        "preselected": None if preselected is None else [fitter.names[c] for c in preselected],
        "els_iterations": int(fit.iterations),
        "els_iterations_total": int(outcome.els_iterations),
        "els_converged": bool(fit.converged),
        "steps": outcome.steps,
        "warnings": warn_list,
        "seed": seed if isinstance(seed, int | None) else str(seed),
    }
    extra = tester.info() if hasattr(tester, "info") else {}
    info.update(extra)
    return finish_result(method, fitter, fit, sig, history, info)

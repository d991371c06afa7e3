"""Backward elimination (paper Sec. VI): the driver shared by the t-test and bootstrap methods.

"Parameters of an overparameterised model were estimated and their significance tested …
if the structure detection method indicated that the parameter(s) cannot be distinguished from
zero, it/they were removed from the model.  Next, the reduced model parameters and residuals were
updated and tested again until convergence."

The driver is method-agnostic: a *tester* turns a fitted sub-model into per-term significance
decisions (:class:`Significance`); :func:`backward_elimination` removes every insignificant term
(``removal="all"``, default) or only the least significant one (``removal="least"``), re-estimates
the reduced model warm-started from the previous step, offers removed terms re-entry, and repeats
until every remaining term is significant.  Every step is recorded as a
:class:`~narmax.selection.results.HistoryStep`.

:func:`run_backward` is the whole pipeline of such a method: parse the shared options, decide
whether the full candidate set can be fitted reliably (else pre-select with the forward algorithm,
:func:`narmax.selection.forward.frols_preselect`), eliminate, fall back when everything was removed,
and build the result.  Sub-model fits are :class:`~narmax.estimation.SubsetFit` or
:class:`~narmax.estimation.PemFit`; the driver only uses their common interface.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy import stats

from ..errors import ParameterError, RankDeficientError
from ..estimation import ConvergenceWarning, SubModelFit, SubsetFitter
from ..regressors import Design
from .forward import frols_preselect
from .levels import CORRECTIONS_STEP_DOWN, StepDownTester
from .options import OptionParser
from .results import HistoryStep, SelectionInfo, SelectionResult, SelectionWarning

__all__ = [
    "Significance",
    "EliminationOutcome",
    "backward_elimination",
    "run_backward",
    "TesterFactory",
    "needs_preselection",
    "finish_result",
    "fallback_model",
    "constant_column",
    "step_tolerance",
    "DECISION_MARGIN",
]


@dataclass
class Significance:
    """Per-term outcome of testing one fitted sub-model.

    Attributes
    ----------
    order : ndarray
        Ordering key, larger = more significant (|t|, bootstrap z …).
    significant : ndarray of bool
        Decision at the per-term level.
    statistic : ndarray
        Value recorded in the history for a removed term (p value, ASL …).
    statistic_name : str
    std_errors, ci_low, ci_high : ndarray
        Reported standard errors and (1 − alpha) intervals.
    distance : ndarray
        Signed distance of each term from its decision boundary in standard-error units
        (positive = significant), used to decide whether a loosely converged ELS fit is
        precise enough for the decision.
    extra : dict of str to ndarray
        Further per-term statistics for the result.
    interval : {"t", "bootstrap_percentile"}
        Kind of the reported intervals.
    """

    order: np.ndarray
    significant: np.ndarray
    statistic: np.ndarray
    statistic_name: str
    std_errors: np.ndarray
    ci_low: np.ndarray
    ci_high: np.ndarray
    distance: np.ndarray
    extra: dict[str, np.ndarray] = field(default_factory=dict)
    interval: str = "t"


Tester = Callable[..., Significance]
"""``tester(fit, precise=True) -> Significance``; ``precise=False`` allows cheaper screening statistics."""

TesterFactory = Callable[[SubsetFitter, int, str], Any]
"""``make_tester(fitter, m, correction) -> tester`` (``m``: candidates open to selection)."""


@dataclass
class EliminationOutcome:
    """Result of :func:`backward_elimination`.

    Attributes
    ----------
    fit : SubsetFit or PemFit
        The final fit (converged to ``tol``).
    significance : Significance
        Its test.
    history : list of HistoryStep
        The steps taken.
    els_iterations : int
        ELS refits over all steps.
    steps : int
        Removal and re-entry steps.
    emptied : bool
        Elimination removed every term.
    """

    fit: SubModelFit
    significance: Significance
    history: list[HistoryStep]
    els_iterations: int
    steps: int
    emptied: bool


def constant_column(design: Design) -> int | None:
    """Index of the constant term in the design, or None."""
    for i, t in enumerate(design.terms):
        if t.is_constant:
            return i
    return None


def needs_preselection(fitter: SubsetFitter, min_rows_per_term: float) -> str | None:
    """Why the full candidate set cannot be fitted reliably (None if it can).

    The full model is refused when it has fewer than ``min_rows_per_term`` rows per candidate
    term, or when its process columns are numerically rank deficient.
    """
    design = fitter.design
    if design.n_rows < min_rows_per_term * design.p:
        return (
            f"{design.p} candidate terms for {design.n_rows} rows (fewer than {min_rows_per_term:g} rows "
            f"per term)"
        )
    rank = fitter.process_rank()
    if rank < fitter.kp:
        return f"the candidate regressors are rank deficient (rank {rank} of {fitter.kp} process columns)"
    return None


def step_tolerance(n_rows: int) -> float:
    """Default ELS tolerance of the intermediate elimination steps: min(1e-2, 1/√N).

    The error a loosely converged ELS fit leaves in a t / bootstrap-z statistic is about
    0.27·(relative residual change)·√N standard errors (measured on the speed-benchmark system,
    N = 80,000, and on Billings' example, N = 2,000), so this tolerance keeps it below ~0.3.
    Removals closer than :data:`DECISION_MARGIN` to the boundary, and the final model, are
    re-tested on a fit converged to the full ``tol``.
    """
    return min(1e-2, 1.0 / np.sqrt(max(n_rows, 1)))


DECISION_MARGIN = 0.75
"""Decisions within this many standard errors of the boundary are re-taken on a fully converged fit."""


def backward_elimination(
    fitter: SubsetFitter,
    start: Sequence[int],
    tester: Tester,
    *,
    forced: Sequence[int],
    removal: str,
    els_options: dict[str, Any],
    step_tol: float | None = None,
    initial_errors: np.ndarray | None = None,
    reentry: str = "final",
    level: float = 0.05,
) -> EliminationOutcome:
    """Backward elimination: fit, test, remove, re-estimate (warm-started), until nothing goes.

    Parameters
    ----------
    fitter : SubsetFitter
        Fitter of the design.
    start : sequence of int
        Columns of the starting model (the full candidate set or a pre-selection).
    tester : callable
        ``tester(fit) -> Significance``.
    forced : sequence of int
        Columns never removed.
    removal : {"all", "least"}
        Remove every insignificant term per step, or only the least significant one.
    els_options : dict
        ``max_iter``, ``tol`` (and ``warn``) of the fits; the final model and every
        decision near the boundary use ``tol``.
    step_tol : float, optional
        Looser ELS tolerance of the intermediate steps (default :func:`step_tolerance`).
    initial_errors : ndarray, optional
        Warm start of the first ELS.
    reentry : {"final", "step", "never"}, default "final"
        Offer the removed term with the largest partial F (if its p value is below ``level``)
        re-entry — after every removal (``"step"``) or once elimination has converged
        (``"final"``): it is added if it passes the method's own test in the augmented model, and
        elimination resumes.  A term eliminated early, while collinear substitutes were still in
        the model, can so come back and push them out.  Models already visited are never
        re-entered, so the procedure cannot cycle.
    level : float
        Per-term level of the re-entry screen.

    Returns
    -------
    EliminationOutcome
        The final fit is converged to ``tol`` and every remaining term passed its test on it.
    """
    if removal not in ("least", "all"):
        raise ParameterError(f"removal must be 'least' or 'all'; got {removal!r}")
    forced_set = set(int(f) for f in forced)
    active = sorted(set(int(c) for c in start) | forced_set)
    names = fitter.names
    tol = float(els_options.get("tol", 1e-6))
    loose_tol = step_tolerance(fitter.n) if step_tol is None else float(step_tol)
    loose = dict(els_options, tol=max(tol, loose_tol))
    history: list[HistoryStep] = []
    eps = initial_errors
    prev: SubModelFit | None = None
    total_iter = 0
    step = 0
    emptied = False

    def choose(sig: Significance, cand: np.ndarray) -> np.ndarray:
        if cand.size == 0:
            return cand
        if removal == "least":
            return np.array([cand[np.argmin(sig.order[cand])]])
        return cand[np.argsort(sig.order[cand])]

    def removable(fit: SubModelFit, sig: Significance) -> np.ndarray:
        free = np.array([int(c) not in forced_set for c in fit.cols], dtype=bool)
        return np.flatnonzero(free & ~sig.significant)

    pool = sorted(set(int(c) for c in start) | forced_set)
    visited: set[frozenset[int]] = set()
    n_reentries = 0

    def try_reentry(fit: SubModelFit, eps_now: np.ndarray | None):
        """The removed term with the largest partial F, added if it passes the method's test."""
        outside = [c for c in pool if c not in set(active)]
        if not outside or n_reentries >= len(pool):
            return None
        fvals, dof = fit.partial_f(fitter, outside)
        for i in np.argsort(-np.nan_to_num(fvals, nan=-1.0)):
            if not np.isfinite(fvals[i]) or stats.f.sf(fvals[i], 1, dof) >= level:
                return None
            j = outside[i]
            trial = sorted([*active, j])
            if frozenset(trial) in visited:
                continue
            fit_aug = fitter.els(
                trial, initial_errors=eps_now, start=fit.start_for_added_terms(), **els_options
            )
            sig_aug = tester(fit_aug)
            pos = int(np.flatnonzero(fit_aug.cols == j)[0])
            return (fit_aug, sig_aug, j, pos) if sig_aug.significant[pos] else None
        return None

    while True:
        fit = fitter.els(active, initial_errors=eps, start=prev, **loose)
        total_iter += fit.iterations
        eps = fit.prediction_errors
        has_noise = bool(fitter.noise_mask[fit.cols].any()) if fit.k else False
        loose_fit = has_noise and not fit.is_precise(tol)
        # a loosely converged fit is screened with the cheap fixed-regressor statistics; every
        # decision that is kept is re-taken below on a precise fit with the full statistics
        sig = tester(fit, precise=not loose_fit)
        cand = removable(fit, sig)
        drop = choose(sig, cand)
        if loose_fit and removal == "all" and drop.size:
            # remove now what is clearly insignificant; borderline terms wait for a precise fit
            drop = drop[sig.distance[drop] <= -DECISION_MARGIN]
        if loose_fit and (drop.size == 0 or np.any(sig.distance[drop] > -DECISION_MARGIN)):
            fit = fitter.els(active, initial_errors=eps, **els_options)
            total_iter += fit.iterations
            eps = fit.prediction_errors
            sig = tester(fit)
            cand = removable(fit, sig)
            drop = choose(sig, cand)
        visited.add(frozenset(active))
        if reentry == "step" or (reentry == "final" and drop.size == 0):
            got = try_reentry(fit, eps) if step else None
            if got is not None:
                fit_aug, sig_aug, j, pos = got
                total_iter += fit_aug.iterations
                step += 1
                n_reentries += 1
                active = [int(c) for c in fit_aug.cols]
                history.append(
                    HistoryStep(
                        step=step,
                        action="add",
                        added=[names[j]],
                        statistic=float(sig_aug.statistic[pos]),
                        statistic_name=sig_aug.statistic_name,
                        n_terms=len(active),
                        els_iterations=int(fit_aug.iterations),
                    )
                )
                eps = fit_aug.prediction_errors
                prev = fit_aug
                continue
        if drop.size == 0:
            break
        step += 1
        cols = fit.cols
        removed = [int(cols[i]) for i in drop]
        keep = [int(c) for c in cols if int(c) not in removed]
        history.append(
            HistoryStep(
                step=step,
                action="remove",
                removed=[names[c] for c in removed],
                statistic=[float(sig.statistic[i]) for i in drop],
                statistic_name=sig.statistic_name,
                n_terms=len(keep),
                els_iterations=int(fit.iterations),
            )
        )
        active = keep
        prev = fit
        if not active:
            emptied = True
            break
    if emptied:
        fit = fitter.ls([])
        sig = tester(fit)
    return EliminationOutcome(fit, sig, history, total_iter, step, emptied)


def run_backward(
    method: str,
    design: Design,
    opts: OptionParser,
    make_tester: TesterFactory,
    *,
    alpha: float,
    forced: list[int],
    seed: Any,
    cache: Any = None,
    preselect_default: str = "auto",
) -> SelectionResult:
    """Run the backward-elimination pipeline for one method.

    1. Parse the shared options (``correction``, ``removal``, ``reentry``, ``preselect``,
       ``min_rows_per_term``, ``preselect_criterion``, ``step_tol``, estimation options); the
       method's own options must be read by ``make_tester``.
    2. Decide whether the full candidate set can be fitted reliably; if not (``preselect="auto"``:
       fewer than ``min_rows_per_term`` rows per candidate, rank-deficient regressors, or a
       rank-deficient full fit), warn and pre-select with FROLS.
    3. Backward elimination (:func:`backward_elimination`).
    4. Fallback when everything was removed (constant-only model, with a warning), and the result.

    Parameters
    ----------
    method : str
        Name recorded in the result.
    design : Design
        Candidate terms and data.
    opts : OptionParser
        Method options.
    make_tester : callable
        ``make_tester(fitter, m, correction) -> tester``; ``m`` is the number of candidates open to
        selection.  The tester may carry an ``info()`` method whose dict goes into ``info.details``.
    alpha : float
        Significance level.
    forced : list of int
        Columns always kept.
    seed : any
        Recorded in the result.
    cache : FitCache, optional
        Cold fits shared with other calls.
    preselect_default : {"auto", "always", "never"}
        Default of the ``preselect`` option (``"always"`` for the ``frols+…`` methods).

    Returns
    -------
    SelectionResult
    """
    correction = opts.get("correction", "bonferroni", choices=CORRECTIONS_STEP_DOWN)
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
    fitter = opts.fitter(design, els_kw, cache)
    m = design.p - len(forced)
    tester = make_tester(fitter, m, correction)
    if correction == "holm":
        tester = StepDownTester(tester, alpha, m, forced)
    opts.finish()
    step_kw = dict(els_kw, warn=False)
    warn_list: list[str] = []
    history: list[HistoryStep] = []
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
            HistoryStep(
                step=0,
                action="preselect",
                added=[fitter.names[c] for c in pre],
                statistic=None,
                statistic_name=f"frols_{pre_criterion}",
                n_terms=len(pre),
                els_iterations=0,
            )
        )
        return pre

    if preselect == "always" or reason is not None:
        preselected = do_preselect(reason)
        start = preselected
    elimination = dict(
        tester=tester, forced=forced, removal=removal, els_options=step_kw, step_tol=step_tol, reentry=reentry,
        level=tester.level,
    )
    try:
        outcome = backward_elimination(fitter, start, **elimination)
    except RankDeficientError as exc:
        if preselect != "auto" or preselected is not None:
            raise
        preselected = do_preselect(f"the full model is rank deficient ({exc})")
        outcome = backward_elimination(fitter, preselected, **elimination)
    history.extend(outcome.history)
    fit = outcome.fit
    if outcome.emptied:
        final_cols = fallback_model(fitter, forced, method, warn_list)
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
    details: dict[str, Any] = {
        "correction": correction,
        "per_term_alpha": getattr(tester, "level", alpha),
        "n_tested": m,
        "removal": removal,
        "reentry": reentry,
        "preselected": None if preselected is None else [fitter.names[c] for c in preselected],
        "els_iterations_total": int(outcome.els_iterations),
        "steps": outcome.steps,
        "seed": seed if isinstance(seed, int | None) else str(seed),
    }
    details.update(tester.info() if hasattr(tester, "info") else {})
    info = SelectionInfo(alpha=alpha, warnings=warn_list, details=details)
    return finish_result(method, fitter, fit, sig, history, info)


def finish_result(
    method: str,
    fitter: SubsetFitter,
    fit: SubModelFit,
    sig: Significance,
    history: list[HistoryStep],
    info: SelectionInfo,
) -> SelectionResult:
    """Build the :class:`SelectionResult` (terms in candidate order) from a final sub-model fit.

    The typed fields of ``info`` that describe the final estimate (``method``, ``estimator``,
    ``els_iterations``, ``pem_iterations``, ``els_converged``) are filled in here from it.
    """
    order = np.argsort(fit.cols, kind="stable")
    if np.any(order != np.arange(order.size)):
        raise AssertionError("sub-model columns must be sorted")  # the driver keeps them sorted
    stats_ = {"order": sig.order, **sig.extra}
    result = fit.to_result(fitter)
    info.method = method
    info.estimator = result.estimator
    info.els_iterations = int(result.iterations)
    info.pem_iterations = int(result.pem_iterations)
    info.els_converged = bool(result.converged)
    return SelectionResult(
        method,
        fit.cols.copy(),
        result,
        sig.std_errors,
        sig.ci_low,
        sig.ci_high,
        history,
        info,
        stats_,
        sig.interval,
    )


def fallback_model(
    fitter: SubsetFitter, forced: Sequence[int], method: str, warn_list: list[str]
) -> list[int]:
    """Columns of the model returned when elimination removed every term: forced terms, else the constant."""
    design = fitter.design
    if forced:
        return sorted(int(f) for f in forced)
    const = constant_column(design)
    if const is not None:
        msg = f"{method}: elimination removed every term; returning the constant-only model"
        cols = [const]
    else:
        msg = (
            f"{method}: elimination removed every term and the constant is not a candidate; "
            "returning an empty model"
        )
        cols = []
    warnings.warn(msg, SelectionWarning, stacklevel=4)
    warn_list.append(msg)
    return cols

"""Shared backward-elimination driver of the t-test and bootstrap methods (paper Sec. VI).

"Parameters of an overparameterised model were estimated and their significance tested …
if the structure detection method indicated that the parameter(s) cannot be distinguished from
zero, it/they were removed from the model.  Next, the reduced model parameters and residuals were
updated and tested again until convergence."

The driver is method-agnostic: a *tester* turns a fitted sub-model into per-term significance
decisions; the driver removes the least significant insignificant term (``removal="least"``,
default) or every insignificant term (``removal="all"``), re-estimates the reduced model by ELS
warm-started from the previous step's prediction errors, and repeats until every remaining term
is significant.  Every step is recorded in the history.

Significance levels (``correction``)
------------------------------------
With ``correction="bonferroni"`` (default) every test runs at the per-term level
``alpha / m`` where ``m`` is the number of candidate terms that were open to selection (the
non-forced candidates of the full set, also when a pre-selection shrinks it), so ``alpha`` bounds
the probability of keeping *any* spurious term.  ``correction="none"`` tests every term at
``alpha``, as the paper does; with many candidates that keeps spurious terms in most
realisations (measured in ``docs/selection.md``).
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy import stats

from ..errors import ParameterError
from ..regressors import Design
from ._fitter import ESTIMATORS, PemFit, SubsetFit, SubsetFitter
from .base import SelectionResult

__all__ = [
    "Significance",
    "EliminationOutcome",
    "backward_elimination",
    "per_term_level",
    "OptionParser",
    "SelectionWarning",
    "needs_preselection",
    "finish_result",
    "constant_column",
]


class SelectionWarning(UserWarning):
    """Structure detection did something the caller should know about (pre-selection, empty model …)."""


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


Tester = Callable[..., Significance]
"""``tester(fit, precise=True) -> Significance``; ``precise=False`` allows cheaper screening statistics."""


@dataclass
class EliminationOutcome:
    """Result of :func:`backward_elimination`."""

    fit: SubsetFit
    significance: Significance
    history: list[dict[str, Any]]
    els_iterations: int
    steps: int
    emptied: bool


def per_term_level(alpha: float, correction: str, m: int) -> float:
    """Per-term significance level for ``m`` tested candidates.

    Parameters
    ----------
    alpha : float
        Family-wise (``bonferroni``) or per-term (``none``) level.
    correction : {"bonferroni", "none"}
        Multiplicity correction.
    m : int
        Number of candidate terms open to selection.

    Returns
    -------
    float
    """
    if correction == "none":
        return alpha
    if correction == "bonferroni":
        return alpha / max(int(m), 1)
    raise ParameterError(f"correction must be 'bonferroni' or 'none'; got {correction!r}")


class OptionParser:
    """Pop typed method options with defaults; complain about unknown ones in one line."""

    def __init__(self, method: str, options: dict[str, Any]) -> None:
        self.method = method
        self.options = dict(options)
        self.known: list[str] = []

    def get(
        self, name: str, default: Any, *, choices: Sequence[Any] | None = None, kind: type | None = None
    ) -> Any:
        """Return option ``name`` (or ``default``), checking membership in ``choices`` / type ``kind``."""
        self.known.append(name)
        value = self.options.pop(name, default)
        if choices is not None and value not in choices:
            opts = ", ".join(repr(c) for c in choices)
            raise ParameterError(
                f"option {name!r} of method {self.method!r} must be one of {opts}; got {value!r}"
            )
        if kind is int:
            if isinstance(value, bool) or not isinstance(value, int | np.integer):
                raise ParameterError(
                    f"option {name!r} of method {self.method!r} must be an integer; got {value!r}"
                )
            value = int(value)
        elif kind is float:
            try:
                value = float(value)
            except (TypeError, ValueError):
                raise ParameterError(
                    f"option {name!r} of method {self.method!r} must be a number; got {value!r}"
                ) from None
            if not np.isfinite(value):
                raise ParameterError(
                    f"option {name!r} of method {self.method!r} must be finite; got {value!r}"
                )
        return value

    def els(self) -> dict[str, Any]:
        """ELS options shared by every method: ``max_iter``, ``tol``, ``residuals``, ``estimator``."""
        max_iter = self.get("max_iter", 50, kind=int)
        tol = self.get("tol", 1e-6, kind=float)
        if max_iter < 1:
            raise ParameterError(f"max_iter must be >= 1, got {max_iter}")
        if not tol > 0:
            raise ParameterError(f"tol must be > 0, got {tol}")
        residuals = self.get("residuals", "regression", choices=("regression", "recursive"))
        estimator = self.get("estimator", "auto", choices=ESTIMATORS)
        return {"max_iter": max_iter, "tol": tol, "residuals": residuals, "estimator": estimator}

    def fitter(self, design: Design, els_kw: dict[str, Any]) -> SubsetFitter:
        """The :class:`SubsetFitter` of the design; pops ``residuals`` and ``estimator`` from ``els_kw``."""
        return SubsetFitter(design, els_kw.pop("residuals"), estimator=els_kw.pop("estimator"))

    def finish(self) -> None:
        """Raise on options nobody asked for."""
        if self.options:
            unknown = ", ".join(sorted(self.options))
            known = ", ".join(sorted(set(self.known)))
            raise ParameterError(f"unknown option(s) for method {self.method!r}: {unknown} (known: {known})")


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
    """Backward elimination: fit, test, remove, re-estimate (warm-started ELS), until nothing goes.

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
    removal : {"least", "all"}
        Remove only the least significant insignificant term per step, or all of them.
    els_options : dict
        ``max_iter``, ``tol`` (and ``warn``) of the ELS fits; the final model and every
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
    history: list[dict[str, Any]] = []
    eps = initial_errors
    prev: SubsetFit | None = None
    total_iter = 0
    step = 0
    emptied = False

    def choose(sig: Significance, cand: np.ndarray) -> np.ndarray:
        if cand.size == 0:
            return cand
        if removal == "least":
            return np.array([cand[np.argmin(sig.order[cand])]])
        return cand[np.argsort(sig.order[cand])]

    def fit_is_precise(fit: SubsetFit) -> bool:
        if isinstance(fit, PemFit):
            return True  # Gauss–Newton runs to its own convergence test at every step
        return bool(fit.changes) and fit.changes[-1] < tol

    def removable(fit: SubsetFit, sig: Significance) -> np.ndarray:
        free = np.array([int(c) not in forced_set for c in fit.cols], dtype=bool)
        return np.flatnonzero(free & ~sig.significant)

    pool = sorted(set(int(c) for c in start) | forced_set)
    visited: set[frozenset[int]] = set()
    n_reentries = 0

    def try_reentry(fit: SubsetFit, eps_now: np.ndarray | None):
        """The removed term with the largest partial F, added if it passes the method's test."""
        outside = [c for c in pool if c not in set(active)]
        if not outside or n_reentries >= len(pool):
            return None
        covered = isinstance(fit, PemFit) or set(outside) <= set(fit.t_cols.tolist())
        probe = fit if covered else fitter.ls(fit.cols, fit.eps_in, outside)
        fvals, dof = fitter.partial_f(probe, outside)
        for i in np.argsort(-np.nan_to_num(fvals, nan=-1.0)):
            if not np.isfinite(fvals[i]) or stats.f.sf(fvals[i], 1, dof) >= level:
                return None
            j = outside[i]
            trial = sorted([*active, j])
            if frozenset(trial) in visited:
                continue
            # a prediction-error fit starts from the current estimate (the new term at zero)
            warm = fit if isinstance(fit, PemFit) else None
            fit_aug = fitter.els(trial, initial_errors=eps_now, start=warm, **els_options)
            sig_aug = tester(fit_aug)
            pos = int(np.flatnonzero(fit_aug.cols == j)[0])
            return (fit_aug, sig_aug, j, pos) if sig_aug.significant[pos] else None
        return None

    while True:
        fit = fitter.els(active, initial_errors=eps, start=prev, **loose)
        total_iter += fit.iterations
        eps = fit.prediction_errors
        has_noise = bool(fitter.noise_mask[fit.cols].any()) if fit.k else False
        loose_fit = has_noise and not fit_is_precise(fit)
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
                    {
                        "step": step,
                        "action": "add",
                        "removed": [],
                        "added": [names[j]],
                        "statistic": float(sig_aug.statistic[pos]),
                        "statistic_name": sig_aug.statistic_name,
                        "n_terms": len(active),
                        "els_iterations": int(fit_aug.iterations),
                    }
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
            {
                "step": step,
                "action": "remove",
                "removed": [names[c] for c in removed],
                "added": [],
                "statistic": [float(sig.statistic[i]) for i in drop],
                "statistic_name": sig.statistic_name,
                "n_terms": len(keep),
                "els_iterations": int(fit.iterations),
            }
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


def finish_result(
    method: str,
    fitter: SubsetFitter,
    fit: SubsetFit,
    sig: Significance,
    history: list[dict[str, Any]],
    info: dict[str, Any],
) -> SelectionResult:
    """Build the :class:`SelectionResult` (terms in candidate order) from a final sub-model fit."""
    order = np.argsort(fit.cols, kind="stable")
    if np.any(order != np.arange(order.size)):
        raise AssertionError("sub-model columns must be sorted")  # the driver keeps them sorted
    els = fitter.to_els_result(fit)
    stats = {"order": sig.order, **sig.extra}
    info = dict(info)
    info.setdefault("els_iterations", int(fit.iterations))
    info.setdefault("els_converged", bool(fit.converged))
    return SelectionResult(
        method, fit.cols.copy(), els, sig.std_errors, sig.ci_low, sig.ci_high, history, info, stats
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

"""Stepwise regression with F_in / F_out (paper Sec. IV.B, Eq. 13 and steps 1–3).

1. Enter the forced terms.
2. Among the terms not in the model, find the one with the largest
   F_in = (RSS_p − RSS_{p+1}) / (RSS_{p+1}/(N − p − 1)); if it is at least the critical value
   F(1 − a_in; 1, N − p − 1), add it; otherwise stop.
3. Among the non-forced terms in the model, find the one with the smallest
   F_out = (RSS_{p−1} − RSS_p) / (RSS_p/(N − p)); if it is below F(1 − a_out; 1, N − p), remove it
   and repeat step 3; then go to step 2.

The critical values satisfy F_out ≤ F_in at every step (a_out ≥ a_in; a smaller ``alpha_out``
is raised to ``alpha_in`` with a warning, and the F_out threshold is capped at the current F_in
threshold).  With ``correction="bonferroni"`` (default) both levels are divided by the number of
candidates open to selection, as for the other methods.

All RSS differences come from the compressed representation of
:class:`~narmax.estimation.SubsetFitter` (exact inner products, tiny matrices); with a
prediction-error fit, F_in is its score test.

Noise terms
-----------
The e-regressors of every candidate are built from the ELS prediction errors of the *current*
model: after every change the model is re-estimated by ELS (warm-started), and the compressed
candidate matrix is rebuilt from its prediction errors.  Before any term is in the model the
prediction errors are the output itself, so noise terms effectively compete only once process
terms have entered.

Cycling guard
-------------
Every model visited is remembered and never visited again.  A removal that would return to a model
seen before — typically a term that entered by F_in and fails F_out beside a near-collinear partner
that entered before it, such as e(n−1) after tanh[e(n−1)] — is not made: the term stays and the
inclusions go on (``details["removals_skipped"]`` counts them; a later removal to a new model can
still take it out).  An inclusion whose best candidate would revisit a model takes the best candidate
that would not, if it reaches F_in.  Only when every candidate reaching F_in would revisit a model does
the procedure stop at the current model, with a :class:`~narmax.selection.SelectionWarning` naming the
term.  (Stopping at the first revisit, as before, ended stepwise on 2,000 F-16 samples with the default
additive set at z(n−1), tanh[e(n−1)], e(n−1): no input term, free-run VAF 0.6 %; now 21 terms,
92.4 %.)  ``max_steps`` (default ``4 × candidates``) bounds the number of changes as a last resort.

Options
-------
alpha_in, alpha_out : float, default ``alpha``
correction : {"bonferroni", "none"}, default "bonferroni"
max_steps : int, optional
max_iter, tol, residuals, estimator
    Estimation options.
"""

from __future__ import annotations

import functools
import warnings
from typing import Any

import numpy as np
from scipy import stats

from ..estimation import SubModelFit, SubsetFitter, check_alpha
from ..regressors import Design
from .elimination import fallback_model, finish_result, step_tolerance
from .options import CORRECTIONS, OptionParser, per_term_level
from .registry import register_method
from .results import HistoryStep, SelectionInfo, SelectionResult, SelectionWarning
from .ttest import t_test_significance

__all__ = ["stepwise_method", "f_thresholds"]


def f_thresholds(a_in: float, a_out: float, n: int, p: int) -> tuple[float, float]:
    """Critical F_in (model of p terms → p + 1) and F_out (p → p − 1), with F_out ≤ F_in.

    Parameters
    ----------
    a_in, a_out : float
        Per-term levels.
    n : int
        Rows.
    p : int
        Current number of terms.

    Returns
    -------
    (float, float)
    """
    f_in = _f_isf(float(a_in), max(n - p - 1, 1))
    f_out = _f_isf(float(a_out), max(n - p, 1))
    return f_in, min(f_out, f_in)


@functools.lru_cache(maxsize=4096)
def _f_isf(level: float, dof: int) -> float:
    return float(stats.f.isf(level, 1, dof))


LOOSE_MAX_ITER = 2
"""ELS iterations per change of an intermediate stepwise model (the first one reuses the previous
fit's compressed candidates; the stopping decision is always re-taken on a fully converged fit)."""


LOOSE_PEM_STEP_TOL = 0.5
"""Convergence test (standard errors per Gauss–Newton step) of an intermediate stepwise model's
prediction-error fit; the stopping decision is re-taken on a fit converged to the full tolerance."""

SCREEN_FULL_STEPS = 2
"""At most this many Gauss–Newton steps on all rows for an intermediate stepwise model's prediction-error fit
(from the previous model's estimate, or from the coarse rows' fit on long data): the F_in / F_out decisions
between two changes need the fit near its minimum, not at it (see docs/montecarlo.md, issue 15)."""


class _State:
    """Current stepwise model and its ELS fit, which also carries every other candidate compressed.

    Each ELS iteration compresses the model *and* all other candidates with the same prediction
    errors, so F_in of every candidate and F_out of every term come from one small matrix.
    """

    def __init__(self, fitter: SubsetFitter, loose: dict[str, Any], full: dict[str, Any]) -> None:
        self.fitter = fitter
        self.loose = loose
        self.full = full
        self.precise = False
        self.all = list(range(fitter.design.p))
        self.eps: np.ndarray | None = None
        self.fit: SubModelFit | None = None
        self.iterations = 0
        self.model: list[int] = []
        self.set_model([])

    def set_model(self, model: list[int], precise: bool = False) -> None:
        self.model = sorted(int(c) for c in model)
        others = [c for c in self.all if c not in set(self.model)]
        start = self.fit
        if self.precise or precise:
            # converge the model alone, then compress the candidates once with its final errors
            # (a prediction-error fit's F_in are score tests on the fit itself)
            fit = self.fitter.els(self.model, initial_errors=self.eps, start=start, **self.full)
            self.iterations += fit.iterations
            fit = fit.with_candidates(self.fitter, others)
        else:
            # a prediction-error fit is not capped (two Gauss–Newton steps can leave it tens of SE
            # off) but converged to a screening tolerance in standard errors
            # with the steps of a linearly converging Gauss–Newton run extrapolated (fewer passes, same fixed point)
            opts = (dict(self.full, pem_step_tol=LOOSE_PEM_STEP_TOL, pem_extrapolate=True,
                         pem_full_steps=SCREEN_FULL_STEPS) if self.fitter.use_pem else self.loose)
            fit = self.fitter.els(self.model, initial_errors=self.eps, start=start, extra=others, **opts)
            self.iterations += fit.iterations
        self.fit = fit
        self.eps = fit.prediction_errors if self.model else None

    def f_in(self) -> np.ndarray:
        """F_in of every candidate (NaN inside the model or for dependent columns)."""
        out = np.full(len(self.all), np.nan)
        others = [c for c in self.all if c not in set(self.model)]
        if others:
            vals, _ = self.fit.partial_f(self.fitter, others)
            out[others] = vals
        return out

    def f_out(self, n: int) -> np.ndarray:
        """F_out of every term in the model (its squared t statistic with RSS_p/(N − p))."""
        fit = self.fit
        p = fit.k
        if p == 0:
            return np.zeros(0)
        var = np.diag(fit.unscaled_covariance()) * fit.rss / (n - p)
        return fit.theta**2 / var


@register_method("stepwise")
def stepwise_method(
    design: Design, *, alpha: float, n_bootstrap: int, seed, forced, cache=None, **options
) -> SelectionResult:
    """Stepwise regression (see the module docstring for the options)."""
    opts = OptionParser("stepwise", options)
    a_in = check_alpha(opts.get("alpha_in", alpha), "alpha_in")
    a_out = check_alpha(opts.get("alpha_out", alpha), "alpha_out")
    correction = opts.get("correction", "bonferroni", choices=CORRECTIONS)
    max_steps = opts.get("max_steps", None)
    record_path = bool(opts.get("record_path", False, choices=(False, True)))
    els_kw = opts.els()
    opts.finish()
    warn_list: list[str] = []
    if a_out < a_in:
        msg = (
            f"stepwise: alpha_out={a_out:g} < alpha_in={a_in:g} would make F_out > F_in; "
            "using alpha_out = alpha_in"
        )
        warnings.warn(msg, SelectionWarning, stacklevel=3)
        warn_list.append(msg)
        a_out = a_in
    fitter = opts.fitter(design, els_kw, cache)
    n = fitter.n
    m = design.p - len(forced)
    lin = per_term_level(a_in, correction, m)
    lout = per_term_level(a_out, correction, m)
    max_steps = 4 * design.p if max_steps is None else int(max_steps)
    # intermediate models (often misspecified, so ELS may converge slowly or not at all) get a
    # loose, capped ELS; decisions near a threshold and the final model get the full ELS
    loose = dict(
        els_kw,
        warn=False,
        tol=max(els_kw["tol"], step_tolerance(fitter.n)),
        max_iter=min(els_kw["max_iter"], LOOSE_MAX_ITER),
    )
    state = _State(fitter, loose, dict(els_kw, warn=False))
    forced_set = {int(f) for f in forced}
    names = fitter.names
    history: list[HistoryStep] = []
    # step 1: forced terms
    if forced_set:
        state.set_model(sorted(forced_set))
        history.append(
            HistoryStep(
                step=1,
                action="force",
                added=[names[c] for c in sorted(forced_set)],
                statistic=None,
                statistic_name="F",
                n_terms=len(forced_set),
                els_iterations=state.iterations,
            )
        )
    seen = {frozenset(state.model)}
    moves: dict[int, int] = {}
    stopped = "no candidate reaches F_in"
    n_steps = 0

    visited_path: list[list[int]] = []

    def record(action: str, col: int, fval: float, thresh: float) -> None:
        visited_path.append(list(state.model))
        history.append(
            HistoryStep(
                step=len(history) + 1,
                action=action,
                removed=[names[col]] if action == "remove" else [],
                added=[names[col]] if action == "add" else [],
                statistic=float(fval),
                statistic_name="F_in" if action == "add" else "F_out",
                threshold=float(thresh),
                n_terms=len(state.model),
                els_iterations=state.iterations,
            )
        )

    cycling = False
    n_kept_on_revisit = 0
    while n_steps < max_steps and not cycling:
        # step 2: inclusion
        p = len(state.model)
        f_in_crit, _ = f_thresholds(lin, lout, n, p)
        fin = state.f_in() if p + 1 < n else np.full(design.p, np.nan)
        j = -1 if np.all(np.isnan(fin)) else int(np.nanargmax(fin))
        if j >= 0 and fin[j] >= f_in_crit and frozenset([*state.model, j]) in seen:
            # the best entry would revisit a model: the best one that does not, if it also reaches F_in
            fresh = [c for c in np.argsort(-np.nan_to_num(fin, nan=-np.inf))
                     if fin[c] >= f_in_crit and frozenset([*state.model, int(c)]) not in seen]
            if fresh:
                j = int(fresh[0])
        if j < 0 or not fin[j] >= f_in_crit:
            if not state.precise and state.model and fitter.noise_mask[state.model].any():
                # re-take the stopping decision on a fully converged ELS fit
                state.precise = True
                state.set_model(state.model)
                seen.add(frozenset(state.model))
                continue
            stopped = "no candidate reaches F_in" if j >= 0 else "no candidate left"
            break
        new = frozenset([*state.model, j])
        if new in seen:
            cycling = True
            stopped = "cycling"
            msg = (
                f"stepwise: term {names[j]!r} entered and left the model repeatedly "
                f"({moves.get(j, 0)} moves); "
                f"cycling detected, stopped at the current model"
            )
            warnings.warn(msg, SelectionWarning, stacklevel=3)
            warn_list.append(msg)
            break
        state.set_model([*state.model, j])
        seen.add(new)
        moves[j] = moves.get(j, 0) + 1
        n_steps += 1
        record("add", j, fin[j], f_in_crit)
        # step 3: removals
        while n_steps < max_steps:
            p = len(state.model)
            _, f_out_crit = f_thresholds(lin, lout, n, p - 1)
            fout = state.f_out(n)
            free = [i for i, c in enumerate(state.model) if c not in forced_set]
            if not free:
                break
            i = min(free, key=lambda k: fout[k])
            if not fout[i] < f_out_crit:
                break
            col = state.model[i]
            new = frozenset(c for c in state.model if c != col)
            if new in seen:
                # the removal would return to a model already visited: a term that entered by F_in fails F_out
                # beside a near-collinear partner that entered before it (e(n-1) after tanh[e(n-1)]).  It stays,
                # and the inclusions go on (a later removal to a model not yet visited can still take it out);
                # only an inclusion that revisits a model is a cycle.  Stopping here ended stepwise on 2,000
                # F-16 samples at z(n-1), tanh[e(n-1)], e(n-1): no input term, free-run VAF 0.6 %.
                n_kept_on_revisit += 1
                break
            state.set_model([c for c in state.model if c != col])
            seen.add(new)
            moves[col] = moves.get(col, 0) + 1
            n_steps += 1
            record("remove", col, fout[i], f_out_crit)
    else:
        if n_steps >= max_steps:
            stopped = "max_steps"
            msg = f"stepwise: stopped after max_steps={max_steps} changes"
            warnings.warn(msg, SelectionWarning, stacklevel=3)
            warn_list.append(msg)
    cols = list(state.model)
    if not cols:
        cols = fallback_model(fitter, sorted(forced_set), "stepwise", warn_list)
    if state.precise and cols == state.model and state.fit is not None and state.fit.estimator == "pem":
        # the stopping decision was taken on this model's fit converged with the full options: it is the
        # final fit (a Gauss–Newton refit from it would only confirm it)
        fit = state.fit
    else:
        fit = fitter.els(cols, initial_errors=state.eps, start=state.fit, **els_kw)
    sig = t_test_significance(fit, lout, alpha)
    final_fout = state.f_out(n) if cols == state.model else np.full(len(cols), np.nan)
    sig.extra["F_out"] = final_fout
    info = SelectionInfo(
        alpha=alpha,
        warnings=warn_list,
        details={
            "alpha_in": a_in,
            "alpha_out": a_out,
            "correction": correction,
            "per_term_alpha_in": lin,
            "per_term_alpha_out": lout,
            "n_tested": m,
            "stopped": stopped,
            "steps": n_steps,
            "removals_skipped": n_kept_on_revisit,
            "els_iterations_total": int(state.iterations + (0 if fit is state.fit else fit.iterations)),
        },
    )
    result = finish_result("stepwise", fitter, fit, sig, history, info)
    if record_path:
        result.path = [m for m in visited_path if m]
    return result

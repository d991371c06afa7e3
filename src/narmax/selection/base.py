"""The one interface every structure-detection method implements: :func:`select_structure`.

The estimator, the CLI and the studies call :func:`select_structure` and never know which method
runs.  Built-in methods (see ``docs/selection.md`` for the algorithms, options and the measurements
behind every default):

``bootstrap``        residual bootstrap + backward elimination (Sec. IV.C) — the default
``ttest``            t tests on ELS estimates + backward elimination (Sec. IV.A)
``stepwise``         stepwise regression with F_in / F_out (Sec. IV.B)
``frols``            orthogonal forward regression with the error-reduction ratio
``frols+bootstrap``  FROLS pre-selection, then bootstrap backward elimination
``frols+ttest``      FROLS pre-selection, then t-test backward elimination
``none``             estimation of the whole candidate set

With ``estimator="simulation"`` every method takes its decisions on one-step fits (``"auto"``) and the
model it returns is re-estimated by simulation error (:func:`narmax.estimation.simulation.simulation_refit`):
``fit`` is then a :class:`~narmax.estimation.SimulationResult`, the intervals are its t intervals
(``interval="t"``), and the selection's own statistics stay in ``statistics``.

The registry itself is :mod:`narmax.selection.registry`, the result types :mod:`narmax.selection.results`
(both re-exported here, where they used to live).
"""

from __future__ import annotations

import functools
import time
import warnings
from collections.abc import Sequence
from typing import Any

import numpy as np

from ..data import Record
from ..errors import NarmaxError, ParameterError
from ..estimation import FitCache, check_alpha
from ..estimation.error_filter import constant_filter, spectral_radius
from ..estimation.simulation import simulation_refit
from ..metrics import Stability
from ..parallel import single_threaded_blas
from ..recursion import free_run_record
from ..regressors import Design
from ..terms import Term
from .free_run import PARSIMONY, check_folds, check_holdout, check_select, free_run_selection, unstable_linear_recursion
from .registry import _METHODS, get_method, method_names, register_method  # noqa: F401  (_METHODS: re-exported)
from .results import SelectionResult, SelectionWarning, t_intervals

__all__ = [
    "SelectionResult",
    "register_method",
    "select_structure",
    "method_names",
    "t_intervals",
    "resolve_forced",
]


def resolve_forced(design: Design, forced: Sequence[int | str | Term]) -> list[int]:
    """Column indices of forced terms given as indices, canonical text or :class:`Term` objects.

    Parameters
    ----------
    design : Design
        The candidate set.
    forced : sequence of int, str or Term
        The forced terms.

    Raises
    ------
    ParameterError
        If a forced term is not a candidate (or an index is out of range).
    """
    out: list[int] = []
    for f in forced:
        if isinstance(f, bool):
            raise ParameterError(f"forced terms must be column indices, term text or Terms; got {f!r}")
        if isinstance(f, int | np.integer):
            if not 0 <= int(f) < design.p:
                raise ParameterError(f"forced column {int(f)} is not a candidate (there are {design.p})")
            idx = int(f)
        else:
            try:
                term = f if isinstance(f, Term) else Term.parse(str(f))
            except NarmaxError as exc:
                raise ParameterError(f"forced term {f!r} is not a valid term: {exc}") from None
            if term not in design.terms:
                raise ParameterError(f"forced term {str(term)!r} is not a candidate")
            idx = design.terms.index(term)
        if idx not in out:
            out.append(idx)
    return out


def select_structure(
    design: Design,
    method: str = "bootstrap",
    *,
    alpha: float = 0.05,
    n_bootstrap: int = 100,
    seed: int | np.random.SeedSequence | None = 0,
    forced: Sequence[int | str | Term] = (),
    cache: FitCache | None = None,
    select: str = "significance",
    validation: Sequence[Record] | None = None,
    holdout: float | None = None,
    parsimony: float = PARSIMONY,
    folds: int | None = None,
    **options: Any,
) -> SelectionResult:
    """Run structure detection ``method`` on ``design``.

    Parameters
    ----------
    design : Design
        Candidate terms and data.
    method : str, default "bootstrap"
        A registered method name (see :func:`method_names`).
    alpha : float, default 0.05
        Significance level γ of the tests / intervals (family-wise over the candidate set with the
        default ``correction="bonferroni"``; per term with ``correction="none"``).
    n_bootstrap : int, default 100
        Bootstrap replicates B (bootstrap-based methods only).
    seed : int or SeedSequence, default 0
        Seed of every random draw (``None``: fresh entropy, recorded in ``info["seed_entropy"]``).
    forced : sequence of int, str or Term
        Terms that are always kept (column indices, canonical text or Terms).
    cache : FitCache, optional
        Cold fits to share with other calls on the same design (e.g. the methods of one Monte-Carlo
        realization: pass them one cache).  Default: a fresh cache for this call.  The result does not
        depend on it, only the time.
    select : {"significance", "free_run"}, default "significance"
        Which model the method returns: the one its own significance decisions end at, or the model on
        its path (the nested models it visits) whose free run fits the validation data best
        (:mod:`narmax.selection.free_run`).
    validation : sequence of Record, optional
        ``select="free_run"``: the validation records (same coordinates as the design's records).
    holdout : float, optional
        ``select="free_run"``: the fraction of every identification record held out for scoring (default
        0.25 when ``validation`` is not given; given with ``validation``, the hold-out is used instead).
    parsimony : float, default 0.02
        ``select="free_run"``: the smallest model within this relative free-run RMSE of the best is kept.
    folds : int, optional
        ``select="free_run"``: blocked cross-validation on this many contiguous blocks of every
        identification record (the default, 4 blocks, when neither ``validation`` nor ``holdout`` is given).
    **options
        Method-specific options (see ``docs/selection.md``); unknown names raise
        :class:`~narmax.errors.ParameterError`.

    Returns
    -------
    SelectionResult
    """
    alpha = check_alpha(alpha)
    func = get_method(method)
    forced_idx = resolve_forced(design, forced)
    check_select(select)
    if select == "significance" and (validation is not None or holdout is not None or folds is not None):
        raise ParameterError("validation, holdout and folds are options of select='free_run'")
    if holdout is not None:
        check_holdout(holdout)
    if folds is not None:
        check_folds(folds)
    cache = FitCache() if cache is None else cache
    t0 = time.perf_counter()
    simulation = options.get("estimator") == "simulation"
    with single_threaded_blas():
        if select == "free_run":
            run = functools.partial(func, alpha=alpha, n_bootstrap=n_bootstrap, seed=seed, forced=forced_idx)
            forward = None if method in ("frols", "none") else functools.partial(
                get_method("frols"), alpha=alpha, n_bootstrap=n_bootstrap, seed=seed, forced=forced_idx)
            result = free_run_selection(design, method, run, options, alpha=alpha, validation=validation,
                                        holdout=holdout, parsimony=parsimony, folds=folds, cache=cache,
                                        forward=forward)
        else:
            result = func(
                design, alpha=alpha, n_bootstrap=n_bootstrap, seed=seed, forced=forced_idx, cache=cache, **options
            )
            result.info.details.setdefault("select", "significance")
        check = result.info.details.get("simulation_check")
        if simulation and result.fit.estimator != "simulation":
            # the Levenberg–Marquardt steps stay in the band from the estimated initial state; from the measured
            # outputs the free run can still leave it (measured: 1,024 Cascaded Tanks samples, u(n-4), z(n-1..3)
            # with an output root of modulus 1.02, a free run to 2·10⁶ at sample 495, 92 % on the validation
            # record): the one-step estimate is returned instead
            fit, why = _bounded_simulation_refit(design, result.fit)
            if why is not None:
                msg = f"{method}: the simulation-error estimate's {why}; the one-step estimate is returned"
                warnings.warn(msg, SelectionWarning, stacklevel=3)
                result.info.warnings.append(msg)
                result.info.details["simulation_failed"] = msg
            else:
                result = _simulation_estimate(design, result, alpha, fit)
        elif check is not None and check["kept"] and result.fit.estimator != "simulation":
            try:  # estimator="auto": the simulation-error estimate simulated the held-out data better
                fit, why = _bounded_simulation_refit(design, result.fit)
            except (NarmaxError, np.linalg.LinAlgError) as exc:
                check["kept"] = False
                check["failed"] = str(exc)
            else:
                if why is not None:
                    # the estimate on all the data is not the one the check scored: measured on the Cascaded
                    # Tanks estimation record, a linear model whose simulation-error estimate stopped unconverged
                    # with an output root of modulus 1.02, barely excited by the validation input
                    check["kept"] = False
                    check["failed"] = f"its {why}"
                else:
                    result = _simulation_estimate(design, result, alpha, fit)
    _warn_unstable_error_filter(design, result, method)
    result.info.elapsed_s = time.perf_counter() - t0
    if result.term_names is None:
        result.term_names = [str(design.terms[int(i)]) for i in result.selected]
        result.n_candidates = design.p
    if not result.info.method:
        result.info.method = method
    if result.info.alpha is None:
        result.info.alpha = alpha
    if result.info.estimator is None:
        result.info.estimator = result.fit.estimator
    if result.info.els_iterations is None:
        result.info.els_iterations = int(result.fit.iterations)
        result.info.pem_iterations = int(result.fit.pem_iterations)
        result.info.els_converged = bool(result.fit.converged)
    return result


def _warn_unstable_error_filter(design: Design, result: SelectionResult, method: str) -> None:
    """Warn when the final model's one-step predictor diverges for large prediction errors.

    For large errors the bases of e saturate (tanh …) and the error recursion is governed by the plain lags
    ``e(n-k)`` alone, through 1/C(q) with C = 1 + Σ c_k q⁻ᵏ.  A prediction-error estimate keeps C's roots
    inside the unit circle (:func:`~narmax.estimation.pem.pem_fit`); an ELS estimate need not: measured on
    2,000 F-16 samples, ``e(n-1)`` −199.6 beside ``tanh[e(n-1)]`` +200 (their sum small for small errors) —
    a free-run VAF of 94.4 % and a one-step VAF of −inf on the validation record.
    """
    fit = result.fit
    cols = np.asarray(fit.columns, dtype=int)
    theta = np.asarray(fit.theta, dtype=float)
    if not cols.size or constant_filter(design, cols, theta) is None:
        return
    root = spectral_radius(design, cols, theta, "e")
    if not root >= 1.0:
        return
    msg = (f"{method}: the one-step predictor diverges for large prediction errors: the plain e(n-k) terms give "
           f"its error filter a root of modulus {root:.3g} (estimator={result.info.estimator or fit.estimator!r}); "
           "estimator='pem' keeps that filter stable")
    warnings.warn(msg, SelectionWarning, stacklevel=3)
    result.info.warnings.append(msg)


def _bounded_simulation_refit(design: Design, one_step: Any) -> tuple[Any, str | None]:
    """The simulation-error refit of ``one_step`` and None, or None and why it is not returned (its free run on the
    identification records, from the measured outputs, leaves the bounded band)."""
    fit = simulation_refit(design, one_step)
    if _leaves_band(design, fit):
        return None, ("free run on the identification records (from the measured initial outputs) leaves the "
                      "bounded band")
    if unstable_linear_recursion(design, fit.columns, fit.theta):
        radius = spectral_radius(design, np.asarray(fit.columns, dtype=int), fit.theta, "z")
        return None, f"output recursion is linear with a root outside the unit circle (|z| = {radius:.4g})"
    return fit, None


def _leaves_band(design: Design, fit: Any) -> bool:
    """True when the free run of ``fit`` on the design's records, started from the measured outputs, leaves the
    bounded band (:meth:`narmax.metrics.Stability.of`, as ``NarmaxModel.stability`` reports it)."""
    terms = [design.terms[int(c)] for c in fit.columns]
    records = design.records
    with np.errstate(all="ignore"):
        runs = [free_run_record(terms, fit.theta, r, design.max_lag) for r in records]
    return not Stability.of(runs, [r.z for r in records], [design.max_lag] * len(records)).bounded


def _simulation_estimate(
    design: Design, result: SelectionResult, alpha: float, fit: Any = None
) -> SelectionResult:
    """``result`` with its model re-estimated by simulation error (t intervals of that estimate; ``fit``: the
    simulation-error refit when already computed)."""
    one_step = result.fit
    if fit is None:
        fit = simulation_refit(design, one_step)
    result.fit = fit
    result.std_errors, result.ci_low, result.ci_high = t_intervals(fit, alpha)
    result.interval = "t"
    result.info.estimator = "simulation"
    result.info.details["one_step_estimator"] = one_step.estimator
    result.info.details["simulation_iterations"] = int(fit.iterations)
    result.info.details["simulation_converged"] = bool(fit.converged)
    return result

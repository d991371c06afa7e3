"""The one interface every structure-detection method implements.

A method is a function ``method(design, *, alpha, n_bootstrap, seed, forced, **options) ->
SelectionResult`` registered under a name with :func:`register_method`; the estimator, the CLI and
the studies call :func:`select_structure` and never know which method runs.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import ParameterError
from ..estimation import ELSResult, check_alpha, extended_least_squares, parameter_stats
from ..regressors import Design

__all__ = ["SelectionResult", "register_method", "select_structure", "method_names", "t_intervals"]


@dataclass
class SelectionResult:
    """Outcome of structure detection on a :class:`~narmax.regressors.Design`.

    Attributes
    ----------
    method : str
    selected : ndarray of int
        Selected columns of the design, in candidate order.
    els : ELSResult
        Final ELS estimate of the selected model.
    std_errors, ci_low, ci_high : ndarray
        Per selected term: standard errors and the (1 − alpha) interval the method used
        (t-based, or bootstrap percentile).
    history : list of dict
        Elimination / inclusion steps: ``{"step", "removed" | "added", "statistic", "n_terms"}``.
    info : dict
        Method-specific details (ELS iterations, bootstrap settings, warnings, elapsed_s …).
    """

    method: str
    selected: np.ndarray
    els: ELSResult
    std_errors: np.ndarray
    ci_low: np.ndarray
    ci_high: np.ndarray
    history: list[dict[str, Any]] = field(default_factory=list)
    info: dict[str, Any] = field(default_factory=dict)


MethodFunc = Callable[..., SelectionResult]
_METHODS: dict[str, MethodFunc] = {}


def register_method(name: str, func: MethodFunc | None = None):
    """Register a structure-detection method under ``name`` (usable as a decorator)."""

    def deco(f: MethodFunc) -> MethodFunc:
        _METHODS[name] = f
        return f

    return deco(func) if func is not None else deco


def method_names() -> list[str]:
    """Names of the registered methods."""
    _load_builtin()
    return sorted(_METHODS)


def _load_builtin() -> None:
    # importing the package registers every built-in method
    from .. import selection  # noqa: F401


def t_intervals(els: ELSResult, alpha: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Standard errors and t-based (1 − alpha) intervals of an ELS estimate (Eqs. 11-12)."""
    st = parameter_stats(els.theta, els.covariance(), els.dof, alpha)
    return st.std_errors, st.ci_low, st.ci_high


def select_structure(
    design: Design,
    method: str = "bootstrap",
    *,
    alpha: float = 0.05,
    n_bootstrap: int = 100,
    seed: int | np.random.SeedSequence | None = 0,
    forced: Sequence[int] = (),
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
        Significance level γ of the tests / intervals.
    n_bootstrap : int, default 100
        Bootstrap replicates B (bootstrap-based methods only).
    seed : int or SeedSequence, default 0
        Seed of every random draw.
    forced : sequence of int
        Columns that are always kept.
    **options
        Method-specific options.

    Returns
    -------
    SelectionResult
    """
    _load_builtin()
    alpha = check_alpha(alpha)
    if method not in _METHODS:
        raise ParameterError(f"unknown structure-detection method {method!r} (known: {', '.join(sorted(_METHODS))})")
    forced = [int(f) for f in forced]
    for f in forced:
        if not 0 <= f < design.p:
            raise ParameterError(f"forced column {f} is not a candidate (there are {design.p})")
    t0 = time.perf_counter()
    result = _METHODS[method](design, alpha=alpha, n_bootstrap=n_bootstrap, seed=seed, forced=forced, **options)
    result.info.setdefault("elapsed_s", time.perf_counter() - t0)
    return result


@register_method("none")
def _no_selection(design: Design, *, alpha: float, n_bootstrap: int, seed, forced, **options) -> SelectionResult:
    """Estimate the whole candidate set by ELS (no structure detection)."""
    els = extended_least_squares(design, **_els_options(options))
    se, lo, hi = t_intervals(els, alpha)
    info = {"els_iterations": els.iterations, "els_converged": els.converged}
    return SelectionResult("none", els.columns, els, se, lo, hi, [], info)


def _els_options(options: dict[str, Any]) -> dict[str, Any]:
    allowed = {"max_iter", "tol"}
    unknown = set(options) - allowed
    if unknown:
        raise ParameterError(f"unknown option(s) for this method: {', '.join(sorted(unknown))}")
    return {k: options[k] for k in allowed if k in options}

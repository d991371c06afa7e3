"""The one interface every structure-detection method implements.

A method is a function ``method(design, *, alpha, n_bootstrap, seed, forced, **options) ->
SelectionResult`` registered under a name with :func:`register_method`; the estimator, the CLI and
the studies call :func:`select_structure` and never know which method runs.

Built-in methods (see ``docs/selection.md`` for the algorithms, options and the measurements
behind every default):

``bootstrap``        residual bootstrap + backward elimination (Sec. IV.C) — the default
``ttest``            t tests on ELS estimates + backward elimination (Sec. IV.A)
``stepwise``         stepwise regression with F_in / F_out (Sec. IV.B)
``frols``            orthogonal forward regression with the error-reduction ratio
``frols+bootstrap``  FROLS pre-selection, then bootstrap backward elimination
``frols+ttest``      FROLS pre-selection, then t-test backward elimination
``none``             ELS of the whole candidate set
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import NarmaxError, ParameterError
from ..estimation import ELSResult, check_alpha, extended_least_squares, parameter_stats
from ..parallel import single_threaded_blas
from ..regressors import Design
from ..terms import Term

__all__ = [
    "SelectionResult",
    "register_method",
    "select_structure",
    "method_names",
    "t_intervals",
    "resolve_forced",
]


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
        Elimination / inclusion steps: ``{"step", "action", "removed", "added", "statistic",
        "statistic_name", "n_terms", "els_iterations"}``.
    info : dict
        Method-specific details (ELS iterations, bootstrap settings, warnings, ``elapsed_s`` …).
    statistics : dict of str to ndarray
        Per selected term statistics, e.g. ``"t"``, ``"p_value"`` (t test), ``"boot_z"``,
        ``"asl"`` (bootstrap achieved significance level), ``"F_out"`` (stepwise), ``"err"``
        (FROLS error-reduction ratio).
    """

    method: str
    selected: np.ndarray
    els: ELSResult
    std_errors: np.ndarray
    ci_low: np.ndarray
    ci_high: np.ndarray
    history: list[dict[str, Any]] = field(default_factory=list)
    info: dict[str, Any] = field(default_factory=dict)
    statistics: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def elapsed_s(self) -> float:
        """Wall-clock time of the detection (seconds)."""
        return float(self.info.get("elapsed_s", float("nan")))

    @property
    def n_terms(self) -> int:
        """Number of selected terms."""
        return int(self.selected.shape[0])

    def terms(self, design: Design) -> list[Term]:
        """The selected terms of ``design``."""
        return [design.terms[i] for i in self.selected]


MethodFunc = Callable[..., SelectionResult]
_METHODS: dict[str, MethodFunc] = {}


def register_method(name: str, func: MethodFunc | None = None):
    """Register a structure-detection method under ``name`` (usable as a decorator).

    Parameters
    ----------
    name : str
        Method name used by :func:`select_structure`, the estimator and the CLI.
    func : callable, optional
        The method; omit to use as a decorator.

    Returns
    -------
    callable
        The registered function (or the decorator).
    """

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


def resolve_forced(design: Design, forced: Sequence[int | str | Term]) -> list[int]:
    """Column indices of forced terms given as indices, canonical text or :class:`Term` objects.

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
    **options
        Method-specific options (see ``docs/selection.md``); unknown names raise
        :class:`~narmax.errors.ParameterError`.

    Returns
    -------
    SelectionResult
    """
    _load_builtin()
    alpha = check_alpha(alpha)
    if method not in _METHODS:
        raise ParameterError(
            f"unknown structure-detection method {method!r} (known: {', '.join(sorted(_METHODS))})"
        )
    forced_idx = resolve_forced(design, forced)
    t0 = time.perf_counter()
    with single_threaded_blas():
        result = _METHODS[method](
            design, alpha=alpha, n_bootstrap=n_bootstrap, seed=seed, forced=forced_idx, **options
        )
    result.info["elapsed_s"] = time.perf_counter() - t0
    result.info.setdefault("method", method)
    return result


@register_method("none")
def _no_selection(
    design: Design, *, alpha: float, n_bootstrap: int, seed, forced, **options
) -> SelectionResult:
    """Estimate the whole candidate set (no structure detection) by ELS or prediction error.

    ``estimator="els"`` is the core ELS; ``"auto"`` (default) the same, handing over to the selection
    layer's prediction-error fit when ELS does not converge; ``"pem"`` the prediction-error fit.
    """
    from ._fitter import ESTIMATORS, SubsetFitter

    estimator = options.pop("estimator", "auto")
    if estimator not in ESTIMATORS:
        raise ParameterError(f"option 'estimator' of method 'none' must be one of {', '.join(ESTIMATORS)}; "
                             f"got {estimator!r}")
    kw = _els_options(options)
    els = None
    if estimator != "pem":
        els = extended_least_squares(design, **kw, warn=estimator == "els")
    if els is None or (estimator == "auto" and not els.converged and design.noise_mask.any()):
        fitter = SubsetFitter(design, kw.get("residuals", "regression"), estimator="pem")
        fit = fitter.els(np.arange(design.p), max_iter=kw.get("max_iter", 50))
        els = fitter.to_els_result(fit)
    se, lo, hi = t_intervals(els, alpha)
    info = {"els_iterations": els.iterations, "els_converged": els.converged, "estimator": els.refinement}
    return SelectionResult("none", els.columns, els, se, lo, hi, [], info)


def _els_options(options: dict[str, Any]) -> dict[str, Any]:
    allowed = {"max_iter", "tol", "residuals"}
    unknown = set(options) - allowed
    if unknown:
        raise ParameterError(f"unknown option(s) for this method: {', '.join(sorted(unknown))}")
    return {k: options[k] for k in allowed if k in options}

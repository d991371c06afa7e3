"""The estimator vocabulary and the one rule that hands ELS over to prediction error.

Every entry point — :func:`narmax.estimation.extended_least_squares`, the sub-model fitter of
structure detection, ``select_structure(..., estimator=...)``, ``NarmaxRegressor(method_options=…)``
and ``narmax fit --estimator`` — takes ``estimator`` from :data:`ESTIMATORS`:

``"els"``
    Extended least squares, the paper's estimator.
``"pem"``
    Prediction error: damped Gauss–Newton on the one-step prediction errors
    (:func:`narmax.estimation.pem.pem_fit`).
``"auto"``
    ELS, handed over to prediction error when it fails.
``"simulation"``
    Simulation error (output error): the coefficients of the process terms minimise the free-run
    error (:func:`narmax.estimation.simulation.simulation_fit`, Levenberg–Marquardt with the analytic
    sensitivity recursion), started from the ``"auto"`` estimate.  In structure detection every
    *decision* is still taken on one-step fits (the sub-model fitter runs ``"auto"``: the tests are
    statements about one-step estimates, and a free-run fit per tested sub-model would cost a
    Levenberg–Marquardt run each); the model a method *returns* — and every path model scored by a
    free-run selection — is re-estimated by simulation error.  Noise terms do not enter the free run:
    their coefficients stay at the one-step estimate.

**The switch rule.**  Under ``"auto"`` ELS hands over as soon as it *stalls* (the last
:data:`AUTO_STALL_WINDOW` iterations made no progress on the ones before), *diverges* (its residual
energy blows up — no error is raised) or *hits its iteration limit*; a run that converges is kept.
Inside a selection the hand-over is permanent: ELS's convergence condition is a property of the
data's noise model, so one failure predicts the next.  (``extended_least_squares(refine="auto")``
used to follow a second rule, "hand over after 10 ELS iterations"; this one replaces it.)

**Borderline noise-term decisions.**  Backward elimination (the ``bootstrap`` and ``ttest`` methods) adds
one trigger of the same permanent hand-over under ``"auto"``: a free noise term of the current model within
``pem_margin`` (default 2) standard errors of its decision boundary on a converged ELS fit, on designs of at
most 10,000 rows (:data:`narmax.selection.elimination.PEM_DECISION_MARGIN`, ``PEM_HANDOVER_MAX_ROWS``).  ELS
converges there but is not efficient for the noise model — its standard errors of the noise coefficients
are larger than prediction error's (Billings' u(n−1)e(n−2): |t| 4.4 against 5.1) — so near the boundary the
estimator decides; measured in docs/selection.md (decision 11).

Results name the estimator that actually produced them: ``"ls"`` (no noise terms, so ELS is plain
least squares), ``"els"``, ``"pem"`` or ``"simulation"``.
"""

from __future__ import annotations

import warnings

from ..errors import ParameterError
from .els_loop import ELSRun

__all__ = [
    "ESTIMATORS",
    "RESULT_ESTIMATORS",
    "AUTO_STALL_WINDOW",
    "check_estimator",
    "one_step_estimator",
    "estimator_from_refine",
    "els_stall_window",
    "raises_on_divergence",
    "hands_over",
]

ESTIMATORS = ("auto", "els", "pem", "simulation")
"""Values of the ``estimator`` option."""

ONE_STEP_ESTIMATORS = ("auto", "els", "pem")
"""The estimators of one-step fits (what the sub-model fitter runs)."""

RESULT_ESTIMATORS = ("ls", "els", "pem", "simulation")
"""Values of the ``estimator`` field of a result: the estimator that produced it."""

AUTO_STALL_WINDOW = 4
"""Stall window of ELS under ``estimator="auto"``: it hands over to prediction error once the last 4
iterations made no progress on the 4 before (or at the iteration limit, or on divergence)."""

_REFINE_TO_ESTIMATOR = {"none": "els", "auto": "auto", "pem": "pem"}


def check_estimator(estimator: str, what: str = "estimator") -> str:
    """Validate an ``estimator`` option value.

    Parameters
    ----------
    estimator : str
        One of :data:`ESTIMATORS`.
    what : str, default "estimator"
        How the message names the option.

    Returns
    -------
    str

    Raises
    ------
    ParameterError
        For any other value.
    """
    if estimator not in ESTIMATORS:
        raise ParameterError(f"{what} must be one of {', '.join(ESTIMATORS)}; got {estimator!r}")
    return estimator


def one_step_estimator(estimator: str) -> str:
    """The estimator of the one-step fits behind ``estimator``: ``"auto"`` for ``"simulation"``, else itself.

    Parameters
    ----------
    estimator : str
        One of :data:`ESTIMATORS`.

    Returns
    -------
    str
        One of :data:`ONE_STEP_ESTIMATORS`.
    """
    return "auto" if check_estimator(estimator) == "simulation" else estimator


def estimator_from_refine(estimator: str | None, refine: str | None, default: str = "els") -> str:
    """The estimator of a call that may still use the deprecated ``refine`` option.

    ``refine`` maps ``"none"`` → ``"els"``, ``"auto"`` → ``"auto"``, ``"pem"`` → ``"pem"`` with a
    :class:`DeprecationWarning`; giving both is an error.

    Parameters
    ----------
    estimator : str or None
        The ``estimator`` argument (None: not given).
    refine : str or None
        The deprecated ``refine`` argument (None: not given).
    default : str, default "els"
        The estimator when neither is given.

    Returns
    -------
    str
    """
    if refine is None:
        return check_estimator(default if estimator is None else estimator)
    if estimator is not None:
        raise ParameterError("give either estimator= or the deprecated refine=, not both")
    if refine not in _REFINE_TO_ESTIMATOR:
        raise ParameterError(f"refine must be 'auto', 'pem' or 'none', got {refine!r}")
    mapped = _REFINE_TO_ESTIMATOR[refine]
    warnings.warn(
        f"refine={refine!r} is deprecated; use estimator={mapped!r}", DeprecationWarning, stacklevel=3
    )
    return mapped


def els_stall_window(estimator: str, stall_window: int) -> int:
    """The stall window ELS runs with: :data:`AUTO_STALL_WINDOW` under ``"auto"``, else ``stall_window``."""
    return AUTO_STALL_WINDOW if estimator == "auto" else int(stall_window)


def raises_on_divergence(estimator: str) -> bool:
    """Plain ELS raises on divergence; under ``"auto"`` (and before a ``"pem"`` fit) it hands over instead."""
    return estimator == "els"


def hands_over(estimator: str, run: ELSRun) -> bool:
    """The switch rule: under ``"auto"``, ELS that did not converge (stalled, diverged, limit) hands over."""
    return estimator == "auto" and not run.converged

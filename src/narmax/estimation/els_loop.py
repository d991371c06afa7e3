"""The one extended-least-squares iteration (Sec. III, Eqs. 5-6).

ELS alternates ``prediction errors → noise regressors → refit`` until the prediction errors stop
changing: the relative change ‖ε_k − ε_{k−1}‖ / ‖ε_k‖ < ``tol``.  :func:`els_loop` is that
iteration, and the only one in the library: :func:`narmax.estimation.extended_least_squares`
runs it with a least-squares step on the full regressor matrix, the sub-model fitter of structure
detection (:class:`narmax.estimation.SubsetFitter`) with its compressed least-squares step.  How
the loop ended (:attr:`ELSRun.stop`) is what the estimator switch
(:mod:`narmax.estimation.switch`) looks at.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import ELSDivergenceError

__all__ = [
    "ConvergenceWarning",
    "ELSRun",
    "els_loop",
    "stalled",
    "relative_change",
    "divergence_error",
    "divergence_limit",
    "warn_not_converged",
]


class ConvergenceWarning(UserWarning):
    """ELS (or a prediction-error fit) stopped before its convergence test held."""


@dataclass
class ELSRun:
    """How one run of :func:`els_loop` ended.

    Attributes
    ----------
    fit : object
        The last least-squares fit (whatever the step function returns).
    errors : ndarray
        Prediction errors after the last accepted iteration.
    iterations : int
        Least-squares refits made.
    converged : bool
        The convergence test held.
    changes : list of float
        Relative residual change of every accepted iteration.
    stop : {"converged", "stalled", "limit", "diverged"}
        Why the loop ended: the test held, no progress (:func:`stalled`), ``max_iter`` reached, or the
        residual energy blew up (only when the loop was told not to raise).
    """

    fit: Any
    errors: np.ndarray
    iterations: int
    converged: bool
    changes: list[float] = field(default_factory=list)
    stop: str = "limit"


def els_loop(
    step: Callable[[np.ndarray], Any],
    errors_of: Callable[[Any], np.ndarray],
    eps: np.ndarray,
    *,
    max_iter: int,
    tol: float,
    stall_window: int,
    limit: float,
    first: Any = None,
    raise_on_divergence: bool = True,
) -> ELSRun:
    """Iterate ``fit = step(ε); ε ← errors_of(fit)`` until the prediction errors stop changing.

    Parameters
    ----------
    step : callable
        Least squares with the noise regressors built from the given prediction errors.
    errors_of : callable
        The prediction errors after a fit (its residuals, or the model's one-step recursion).
    eps : ndarray
        Starting prediction errors.
    max_iter : int
        Maximum number of refits.
    tol : float
        Convergence test ‖ε_k − ε_{k−1}‖ / ‖ε_k‖ < tol.
    stall_window : int
        Stop early when :func:`stalled` (0 disables the test).
    limit : float
        Residual energy beyond which the iteration has diverged (:func:`divergence_limit`).
    first : object, optional
        A fit to use as the first iteration's instead of calling ``step`` (an exact warm start).
    raise_on_divergence : bool, default True
        Raise :class:`~narmax.errors.ELSDivergenceError` on divergence; otherwise stop with
        ``stop="diverged"`` (the errors are then those of the last finite iteration).

    Returns
    -------
    ELSRun
    """
    changes: list[float] = []
    stop = "limit"
    fit = None
    it = 0
    for it in range(1, max_iter + 1):
        if first is not None:
            fit, first = first, None
        else:
            fit = step(eps)
        new_eps = errors_of(fit)
        energy = float(new_eps @ new_eps)
        if not np.isfinite(energy) or energy > limit:
            if raise_on_divergence:
                raise divergence_error(it, energy)
            stop = "diverged"
            break
        change = relative_change(new_eps, eps, energy)
        changes.append(change)
        eps = new_eps
        if change < tol:
            stop = "converged"
            break
        if stalled(changes, stall_window):
            stop = "stalled"
            break
    return ELSRun(fit, eps, it, stop == "converged", changes, stop)


def divergence_limit(y: np.ndarray | float) -> float:
    """Residual energy that counts as divergence: 10⁶ times the output energy ``y`` (an array or yᵀy)."""
    yy = float(y @ y) if isinstance(y, np.ndarray) else float(y)
    return 1e6 * max(yy, np.finfo(float).tiny)


def divergence_error(iteration: int, energy: float) -> ELSDivergenceError:
    """The error raised when an ELS iteration's residual energy blows up (non-finite or > 1e6 × output)."""
    return ELSDivergenceError(
        f"extended least squares diverged at iteration {iteration}: residual energy {energy:.3g} "
        f"exceeds 1e6 times the output energy"
    )


def relative_change(new_eps: np.ndarray, eps: np.ndarray, energy: float) -> float:
    """The ELS convergence statistic ‖ε_k − ε_{k−1}‖ / ‖ε_k‖ (``energy`` = ‖ε_k‖²)."""
    diff = new_eps - eps
    return float(np.sqrt(diff @ diff / max(energy, np.finfo(float).tiny)))


def warn_not_converged(
    stalled_at: int | None, max_iter: int, changes: list[float], tol: float, stacklevel: int = 2
) -> None:
    """Emit the :class:`ConvergenceWarning` of an ELS run that stalled (at ``stalled_at``) or hit ``max_iter``."""
    why = f"stalled after {stalled_at} iterations" if stalled_at else f"did not converge in {max_iter} iterations"
    warnings.warn(
        f"extended least squares {why} (last relative residual change {changes[-1]:.2e} >= tol {tol:g})",
        ConvergenceWarning,
        stacklevel=stacklevel + 1,
    )


def stalled(changes: list[float], window: int) -> bool:
    """True when the last ``window`` relative ELS changes made no real progress on the ones before.

    Parameters
    ----------
    changes : list of float
        Relative residual change of every iteration so far.
    window : int
        Iterations compared (0 disables the test).
    """
    if window <= 0 or len(changes) < 2 * window:
        return False
    return min(changes[-window:]) >= 0.5 * min(changes[:-window])

"""Extended least squares of a design's columns (Sec. III): the library's core estimation entry point.

:func:`extended_least_squares` runs the one ELS loop (:mod:`.els_loop`) with a least-squares step on
the full regressor matrix — every iteration builds Ψ(ε) and factorises it by pivoted QR
(:func:`~.lstsq.lstsq_qr`) — and, when asked (``estimator="pem"``) or when the switch rule says so
(``estimator="auto"``, :mod:`.switch`), hands the estimate to the prediction-error fit of the sub-model
fitter (:class:`~.submodel.SubsetFitter`, :func:`~.pem.pem_fit`).
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence

import numpy as np

from ..errors import ELSDivergenceError, ParameterError, RankDeficientError
from ..recursion import design_prediction_errors
from ..regressors import Design
from .cache import FitCache
from .els_loop import ConvergenceWarning, divergence_limit, els_loop, warn_not_converged
from .lstsq import LSFit, lstsq_qr
from .pem import PEM_MAX_ITER, pem_fit
from .results import ELSResult, PEMResult
from .simulation import SimulationResult, simulation_refit
from .submodel import SubsetFitter
from .switch import els_stall_window, estimator_from_refine, hands_over, raises_on_divergence

__all__ = ["extended_least_squares"]


def extended_least_squares(
    design: Design,
    columns: Sequence[int] | np.ndarray | None = None,
    *,
    max_iter: int = 50,
    tol: float = 1e-6,
    initial_errors: np.ndarray | None = None,
    warn: bool = True,
    residuals: str = "regression",
    estimator: str | None = None,
    stall_window: int = 8,
    cache: FitCache | None = None,
    refine: str | None = None,
    auto_switch: int | None = None,
) -> ELSResult | PEMResult | SimulationResult:
    """Extended least squares (Sec. III): iterate prediction errors → noise regressors → refit.

    Parameters
    ----------
    design : Design
        Regressor builder holding the candidate terms and data.
    columns : sequence of int, optional
        Which candidate columns to estimate (default all).
    max_iter : int, default 50
        Maximum number of refits with noise regressors.
    tol : float, default 1e-6
        Convergence test: ‖ε_k − ε_{k−1}‖ / ‖ε_k‖ < tol.
    initial_errors : ndarray, optional
        Starting prediction errors (e.g. those of a previous elimination step).  By default the
        residuals of least squares on the process (non-noise) terms alone.
    warn : bool, default True
        Emit a :class:`ConvergenceWarning` when the estimate did not converge.
    residuals : {"regression", "recursive"}, default "regression"
        How each iteration's prediction errors are formed: ``"regression"`` takes the residuals
        ε = z − Ψ(ε_prev)θ of the fit itself (pseudo-linear regression; its energy can never
        exceed the output's); ``"recursive"`` runs the model's one-step predictor, feeding back
        its own errors (Panuska's form), which diverges when the estimated noise model is unstable.
        Both have the same fixed point.
    estimator : {"els", "auto", "pem"}, default "els"
        ``"els"``: plain ELS, the paper's estimator.  ``"pem"``: ELS, then the prediction-error
        (Gauss–Newton) fit started from the ELS estimate (or, when that is worse, from its noise-free
        version; burn-in rows left out); it has converged when its last step moved every coefficient by
        less than 0.05 standard errors.  ``"auto"``: ELS, handed over to prediction error by the switch
        rule of :mod:`narmax.estimation.switch` — when ELS stalls (no progress over 4 iterations on the
        4 before), diverges or hits ``max_iter``; the prediction-error fit then starts cold, from least
        squares on the process terms, like the first fit of a structure detection with
        ``estimator="pem"`` (the stalled ELS estimate can be tens of standard errors off).  With
        ``"auto"`` a failed prediction-error fit falls back to the ELS estimate with a warning.
        ``"simulation"``: the ``"auto"`` estimate re-estimated by simulation error
        (:func:`narmax.estimation.simulation.simulation_refit`; noise terms held).
    stall_window : int, default 8
        Plain ELS stops early (not converged) when the smallest relative change of the last
        ``stall_window`` iterations is no smaller than half the smallest change before them: the
        iteration is oscillating, not converging (0 disables the test; ``"auto"`` uses 4).
    cache : FitCache, optional
        Cold prediction-error fits to share (see :class:`~narmax.estimation.FitCache`).
    refine : {"none", "auto", "pem"}, optional
        Deprecated spelling of ``estimator`` (``"none"`` is ``"els"``).
    auto_switch : int, optional
        Deprecated and ignored: ``"auto"`` no longer hands over after a fixed number of iterations.

    Returns
    -------
    ELSResult, PEMResult or SimulationResult
        ``.estimator`` says which: ``"ls"`` (no noise terms), ``"els"``, ``"pem"`` or ``"simulation"``.

    Raises
    ------
    RankDeficientError
        If the regressor matrix is rank deficient.
    ELSDivergenceError
        If the prediction errors of plain ELS become non-finite or grow beyond 10⁶ times the output energy.
    """
    est = estimator_from_refine(estimator, refine)
    if est == "simulation":
        start = extended_least_squares(design, columns, max_iter=max_iter, tol=tol, initial_errors=initial_errors,
                                       warn=warn, residuals=residuals, estimator="auto", stall_window=stall_window,
                                       cache=cache, auto_switch=auto_switch)
        return simulation_refit(design, start)
    if auto_switch is not None:
        warnings.warn("auto_switch is deprecated and ignored (see narmax.estimation.switch)", DeprecationWarning,
                      stacklevel=2)
    cols = np.arange(design.p) if columns is None else np.asarray(columns, dtype=int)
    names = [design.term_names[c] for c in cols]
    y = design.target
    noise = design.noise_mask[cols]
    if max_iter < 1:
        raise ParameterError(f"max_iter must be >= 1, got {max_iter}")
    if residuals not in ("regression", "recursive"):
        raise ParameterError(f"residuals must be 'regression' or 'recursive', got {residuals!r}")
    if not noise.any():
        psi = design.matrix(None, cols)
        fit = lstsq_qr(psi, y, names)
        return ELSResult(cols, fit.theta, fit.residuals, fit, psi, 0, True, [], estimator="ls")
    if initial_errors is None:
        proc = cols[~noise]
        eps = lstsq_qr(design.matrix(None, proc), y, [design.term_names[c] for c in proc]).residuals
    else:
        eps = np.asarray(initial_errors, dtype=float)

    def step(e: np.ndarray) -> tuple[np.ndarray, LSFit]:
        psi = design.matrix(e, cols)
        return psi, lstsq_qr(psi, y, names)

    def errors_of(fitted: tuple[np.ndarray, LSFit]) -> np.ndarray:
        if residuals == "regression":
            return fitted[1].residuals
        return design_prediction_errors(design, cols, fitted[1].theta)

    run = els_loop(
        step,
        errors_of,
        eps,
        max_iter=max_iter,
        tol=tol,
        stall_window=els_stall_window(est, stall_window),
        limit=divergence_limit(y),
        raise_on_divergence=raises_on_divergence(est),
    )
    psi, fit = run.fit
    if est == "pem" or hands_over(est, run):
        fitter = SubsetFitter(design, residuals, estimator="pem", cache=cache)
        try:
            if est == "pem":  # refine the ELS estimate
                pem = pem_fit(fitter, cols, fit.theta, max_iter=min(max_iter, PEM_MAX_ITER), keep=fitter.pem_rows())
            else:  # a cold prediction-error fit, as structure detection makes it
                pem = fitter.els(cols, max_iter=max_iter)
        except (RankDeficientError, ELSDivergenceError) as exc:
            if est == "pem":
                raise
            warnings.warn(f"prediction-error estimation failed ({exc}); keeping the ELS estimate",
                          ConvergenceWarning, stacklevel=2)
        else:
            if not pem.converged and warn:
                warnings.warn(
                    f"prediction-error estimation did not converge in {pem.iterations} Gauss-Newton iterations",
                    ConvergenceWarning,
                    stacklevel=2,
                )
            return pem.to_result(fitter, els_iterations=run.iterations, els_changes=run.changes)
    if not run.converged and warn:
        warn_not_converged(run.iterations if run.stop == "stalled" else None, max_iter, run.changes, tol,
                           stacklevel=2)
    return ELSResult(cols, fit.theta, run.errors, fit, psi, run.iterations, run.converged, run.changes)

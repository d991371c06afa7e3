"""Least squares by pivoted QR, extended least squares (ELS), and parameter statistics.

Least squares never forms the normal equations: Ψ = QRPᵀ (column-pivoted Householder QR,
LAPACK ``geqp3``), θ = P R⁻¹ Qᵀ z.  The parameter covariance of Eqs. (9)-(10) is
P̂ = σ̂² (ΨᵀΨ)⁻¹ = σ̂² P R⁻¹ R⁻ᵀ Pᵀ with σ̂² = RSS / (N − p).

Extended least squares (Sec. III, Eqs. 5-6) alternates
``prediction errors → noise regressors → refit`` until the prediction errors stop changing:
the relative change ‖ε_k − ε_{k−1}‖ / ‖ε_k‖ < ``tol``.  The result records the number of
iterations and whether the test held before ``max_iter``.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
from scipy import stats

from .errors import ELSDivergenceError, ParameterError, RankDeficientError
from .regressors import Design

__all__ = [
    "LSFit",
    "ParameterStats",
    "ELSResult",
    "lstsq_qr",
    "parameter_stats",
    "extended_least_squares",
    "check_alpha",
    "ConvergenceWarning",
    "stalled",
]


class ConvergenceWarning(UserWarning):
    """ELS stopped at its iteration limit before the convergence test held."""


def check_alpha(alpha: float, name: str = "alpha") -> float:
    """Validate a significance level in the open interval (0, 1)."""
    try:
        a = float(alpha)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be a float in the range (0, 1); got {alpha!r}") from None
    if not 0.0 < a < 1.0:
        raise ParameterError(f"{name} must be a float in the range (0, 1); got {alpha!r}")
    return a


@dataclass
class LSFit:
    """A least-squares fit through a pivoted QR factorisation.

    Attributes
    ----------
    theta : ndarray, shape (p,)
    residuals : ndarray, shape (N,)
    rss : float
        Residual sum of squares.
    dof : int
        Residual degrees of freedom N − p.
    sigma2 : float
        σ̂² = RSS / (N − p) (Eq. 10).
    q : ndarray, shape (N, p)
        Orthonormal factor (columns in pivoted order).
    r : ndarray, shape (p, p)
        Upper-triangular factor.
    perm : ndarray, shape (p,)
        Column pivoting: ``Psi[:, perm] = q @ r``.
    """

    theta: np.ndarray
    residuals: np.ndarray
    rss: float
    dof: int
    sigma2: float
    q: np.ndarray
    r: np.ndarray
    perm: np.ndarray

    @property
    def n_params(self) -> int:
        return int(self.theta.shape[0])

    def unscaled_covariance(self) -> np.ndarray:
        """(ΨᵀΨ)⁻¹ from the triangular factor."""
        p = self.n_params
        rinv = scipy.linalg.solve_triangular(self.r, np.eye(p), check_finite=False)
        cov_perm = rinv @ rinv.T
        cov = np.empty((p, p))
        cov[np.ix_(self.perm, self.perm)] = cov_perm
        return cov

    def covariance(self) -> np.ndarray:
        """P̂ = σ̂² (ΨᵀΨ)⁻¹ (Eqs. 9-10)."""
        return self.sigma2 * self.unscaled_covariance()

    def solve_many(self, rhs: np.ndarray) -> np.ndarray:
        """Least-squares solutions for many right-hand sides at once: (p, B) for rhs of shape (N, B)."""
        coef_perm = scipy.linalg.solve_triangular(self.r, self.q.T @ rhs, check_finite=False)
        out = np.empty_like(coef_perm)
        out[self.perm] = coef_perm
        return out


def lstsq_qr(psi: np.ndarray, y: np.ndarray, names: Sequence[str] | None = None, rtol: float | None = None) -> LSFit:
    """Least squares ``min ‖y − Ψθ‖`` by column-pivoted QR, refusing rank-deficient Ψ.

    Parameters
    ----------
    psi : ndarray, shape (N, p)
        Regressor matrix.
    y : ndarray, shape (N,)
        Target.
    names : sequence of str, optional
        Column names, used to name linearly dependent terms in the error message.
    rtol : float, optional
        Relative rank tolerance on |R_kk| / |R_00| (default ``max(N, p) * eps``).

    Returns
    -------
    LSFit

    Raises
    ------
    RankDeficientError
        If Ψ is numerically rank deficient; the message names the dependent terms.
    """
    n, p = psi.shape
    if n <= p:
        raise RankDeficientError(f"least squares needs more rows than columns ({n} rows for {p} terms)")
    if p == 0:
        res = np.asarray(y, dtype=float).copy()
        rss = float(res @ res)
        return LSFit(np.zeros(0), res, rss, n, rss / n, np.zeros((n, 0)), np.zeros((0, 0)), np.zeros(0, int))
    q, r, perm = scipy.linalg.qr(psi, mode="economic", pivoting=True, check_finite=False)
    diag = np.abs(np.diag(r))
    tol = (max(n, p) * np.finfo(float).eps if rtol is None else rtol) * max(diag[0], np.finfo(float).tiny)
    rank = int(np.sum(diag > tol))
    if rank < p or not np.isfinite(diag).all():
        _raise_rank_deficient(r, perm, rank, names)
    qty = q.T @ y
    coef_perm = scipy.linalg.solve_triangular(r, qty, check_finite=False)
    theta = np.empty(p)
    theta[perm] = coef_perm
    residuals = y - psi @ theta
    rss = float(residuals @ residuals)
    dof = n - p
    return LSFit(theta, residuals, rss, dof, rss / dof, q, r, perm)


def _raise_rank_deficient(r, perm, rank, names) -> None:
    p = r.shape[0]
    label = (lambda j: repr(names[j])) if names is not None else (lambda j: f"column {j}")
    dependent = perm[rank:]
    first = int(dependent[0])
    if rank > 0:
        # coefficients expressing the first dependent column through the independent ones
        x = scipy.linalg.solve_triangular(r[:rank, :rank], r[:rank, rank], check_finite=False)
        scale = np.max(np.abs(x)) if x.size else 0.0
        partners = [int(perm[i]) for i in np.flatnonzero(np.abs(x) > 1e-6 * max(scale, 1e-300))]
    else:
        partners = []
    dep_names = [label(int(j)).strip("'") for j in dependent]
    if partners:
        msg = (
            f"regressor matrix is rank deficient ({rank} of {p} independent columns): {label(first)} is a "
            f"linear combination of {', '.join(label(j) for j in partners)}"
        )
    else:
        msg = f"regressor matrix is rank deficient ({rank} of {p} independent columns): {label(first)} is zero"
    if len(dependent) > 1:
        msg += f" (dependent columns: {', '.join(label(int(j)) for j in dependent)})"
    names_out = [names[j] for j in [first, *partners]] if names is not None else dep_names
    raise RankDeficientError(msg, names_out)


@dataclass
class ParameterStats:
    """Per-parameter statistics of a least-squares fit (Eqs. 9-12).

    Attributes
    ----------
    std_errors, t_values, p_values, ci_low, ci_high : ndarray
        Standard errors √P̂_ii, t = θ/se, two-sided p values with N − p degrees of freedom, and
        the (1 − α) interval θ ± t(1 − α/2, N − p)·se.  (The printed Eq. 12 multiplies by P̂_ii;
        the interval needs its square root.)
    alpha : float
    dof : int
    """

    std_errors: np.ndarray
    t_values: np.ndarray
    p_values: np.ndarray
    ci_low: np.ndarray
    ci_high: np.ndarray
    alpha: float
    dof: int


def parameter_stats(theta: np.ndarray, cov: np.ndarray, dof: int, alpha: float = 0.05) -> ParameterStats:
    """t statistics, p values and (1 − α) confidence intervals from θ and its covariance.

    Parameters
    ----------
    theta : ndarray, shape (p,)
        Estimates.
    cov : ndarray, shape (p, p)
        Their covariance P̂.
    dof : int
        Residual degrees of freedom N − p of the t distribution.
    alpha : float, default 0.05
        Level of the intervals.

    Returns
    -------
    ParameterStats
    """
    alpha = check_alpha(alpha)
    se = np.sqrt(np.clip(np.diag(cov), 0.0, None))
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(se > 0, theta / se, np.inf * np.sign(theta))
    p = 2.0 * stats.t.sf(np.abs(t), dof)
    q = stats.t.ppf(1.0 - alpha / 2.0, dof)
    return ParameterStats(se, t, p, theta - q * se, theta + q * se, alpha, int(dof))


@dataclass
class ELSResult:
    """Result of extended least squares on a subset of a :class:`~narmax.regressors.Design`.

    Attributes
    ----------
    columns : ndarray of int
        Columns of the design that were estimated.
    theta : ndarray
    residuals : ndarray, shape (n_rows,)
        Final prediction errors ε (Eq. 5).
    fit : LSFit
        The last least-squares fit (its Ψ includes noise regressors built from the previous ε).
    psi : ndarray
        The regressor matrix of the last fit.
    iterations : int
        Number of least-squares refits with noise regressors (0 when there are no noise terms).
    converged : bool
    changes : list of float
        Relative residual change per iteration.
    refinement : str
        ``"pem"`` when the estimate was finished by Gauss–Newton prediction-error refinement
        (then ``fit``/``psi`` hold the linearisation Ψ_eff = −∂ε/∂θ), else ``"none"``.
    refine_iterations : int
        Gauss–Newton iterations of the refinement.
    excluded_rows : int
        Burn-in rows left out of the refinement's criterion (their residual is 0; not counted in ``dof``).
    """

    columns: np.ndarray
    theta: np.ndarray
    residuals: np.ndarray
    fit: LSFit
    psi: np.ndarray
    iterations: int
    converged: bool
    changes: list[float] = field(default_factory=list)
    refinement: str = "none"
    refine_iterations: int = 0
    excluded_rows: int = 0

    def covariance(self) -> np.ndarray:
        """P̂ = σ̂²(ΨᵀΨ)⁻¹ with σ̂² from the final prediction errors (Eq. 10)."""
        return self.sigma2 * self.fit.unscaled_covariance()

    @property
    def rss(self) -> float:
        return float(self.residuals @ self.residuals)

    @property
    def dof(self) -> int:
        return int(self.residuals.shape[0] - self.excluded_rows - self.columns.shape[0])

    @property
    def sigma2(self) -> float:
        return self.rss / self.dof


def extended_least_squares(
    design: Design,
    columns: Sequence[int] | np.ndarray | None = None,
    *,
    max_iter: int = 50,
    tol: float = 1e-6,
    initial_errors: np.ndarray | None = None,
    warn: bool = True,
    residuals: str = "regression",
    refine: str = "none",
    auto_switch: int = 10,
    stall_window: int = 8,
) -> ELSResult:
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
        Emit a :class:`ConvergenceWarning` when ``max_iter`` is reached without convergence.
    residuals : {"regression", "recursive"}, default "regression"
        How each iteration's prediction errors are formed: ``"regression"`` takes the residuals
        ε = z − Ψ(ε_prev)θ of the fit itself (pseudo-linear regression; its energy can never
        exceed the output's); ``"recursive"`` runs the model's one-step predictor, feeding back
        its own errors (Panuska's form), which diverges when the estimated noise model is unstable.
        Both have the same fixed point.
    refine : {"none", "auto", "pem"}, default "none"
        Prediction-error (Gauss–Newton) refinement, see :mod:`narmax.pem`.  ``"auto"`` switches to it
        when ELS has not converged after ``auto_switch`` iterations (or diverges), ``"pem"`` always
        refines the ELS estimate, ``"none"`` is plain ELS.  The refinement is
        :func:`narmax.selection._pem.pem_fit` (burn-in rows, started from the ELS
        iterate); it has converged when its last step moved every coefficient by less than 0.05
        standard errors.  With ``"auto"`` a failed
        refinement (unstable error recursion) falls back to the ELS estimate with a warning.  The
        default is plain ELS, the paper's estimator; see docs/estimation.md for when to refine.
    auto_switch : int, default 10
        ELS iterations before ``refine="auto"`` gives up on plain ELS.
    stall_window : int, default 8
        Stop early (not converged) when the smallest relative change of the last ``stall_window``
        iterations is no smaller than half the smallest change before them: the iteration is
        oscillating, not converging, and more iterations only cost time (0 disables the test).

    Returns
    -------
    ELSResult

    Raises
    ------
    RankDeficientError
        If the regressor matrix is rank deficient.
    ELSDivergenceError
        If the prediction errors become non-finite or grow beyond 10⁶ times the output energy.
    """
    cols = np.arange(design.p) if columns is None else np.asarray(columns, dtype=int)
    names = [design.term_names[c] for c in cols]
    y = design.target
    noise = design.noise_mask[cols]
    if max_iter < 1:
        raise ParameterError(f"max_iter must be >= 1, got {max_iter}")
    if residuals not in ("regression", "recursive"):
        raise ParameterError(f"residuals must be 'regression' or 'recursive', got {residuals!r}")
    if refine not in ("auto", "pem", "none"):
        raise ParameterError(f"refine must be 'auto', 'pem' or 'none', got {refine!r}")
    if not noise.any():
        psi = design.matrix(None, cols)
        fit = lstsq_qr(psi, y, names)
        return ELSResult(cols, fit.theta, fit.residuals, fit, psi, 0, True, [])
    if initial_errors is None:
        proc = cols[~noise]
        eps = lstsq_qr(design.matrix(None, proc), y, [design.term_names[c] for c in proc]).residuals
    else:
        eps = np.asarray(initial_errors, dtype=float)
    limit = 1e6 * max(float(y @ y), np.finfo(float).tiny)
    changes: list[float] = []
    converged = False
    stopped_stalled = False
    els_limit = min(max_iter, auto_switch) if refine == "auto" else max_iter
    fit = None
    for it in range(1, els_limit + 1):
        psi = design.matrix(eps, cols)
        fit = lstsq_qr(psi, y, names)
        new_eps = fit.residuals if residuals == "regression" else _recursive_errors(design, cols, fit.theta)
        energy = float(new_eps @ new_eps)
        if not np.isfinite(energy) or energy > limit:
            if refine != "none":
                break  # hand over to the prediction-error refinement
            raise divergence_error(it, energy)
        change = relative_change(new_eps, eps, energy)
        changes.append(change)
        eps = new_eps
        if change < tol:
            converged = True
            break
        if stalled(changes, stall_window):
            stopped_stalled = True
            break
    if refine == "pem" or (refine == "auto" and not converged):
        try:
            return _refine(design, cols, fit.theta, it, changes, max_iter, tol, warn, limit)
        except (RankDeficientError, ELSDivergenceError) as exc:
            if refine == "pem" or fit is None:
                raise
            warnings.warn(f"prediction-error refinement failed ({exc}); keeping the ELS estimate",
                          ConvergenceWarning, stacklevel=2)
            if not np.isfinite(float(eps @ eps)):
                raise
    if not converged and warn:
        warn_not_converged(it if stopped_stalled else None, max_iter, changes, tol, stacklevel=3)
    return ELSResult(cols, fit.theta, eps, fit, psi, it, converged, changes)


def _recursive_errors(design: Design, cols: np.ndarray, theta: np.ndarray) -> np.ndarray:
    from .recursion import design_prediction_errors

    return design_prediction_errors(design, cols, theta)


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


def _refine(design, cols, theta0, els_iterations, changes, max_iter, tol, warn, limit) -> ELSResult:
    """Finish an ELS estimate by the selection layer's prediction-error fit (one implementation for both)."""
    from .selection._fitter import SubsetFitter
    from .selection._pem import PEM_MAX_ITER, pem_fit

    fitter = SubsetFitter(design, estimator="pem")
    fit = pem_fit(fitter, cols, theta0, max_iter=min(max_iter, PEM_MAX_ITER), keep=fitter.pem_rows())
    if fit.rss > limit:
        raise ELSDivergenceError(
            f"prediction-error estimation diverged: residual energy {fit.rss:.3g} exceeds 1e6 times the output energy"
        )
    if not fit.converged and warn:
        warnings.warn(
            f"prediction-error refinement did not converge in {fit.iterations} Gauss-Newton iterations",
            ConvergenceWarning,
            stacklevel=3,
        )
    res = fitter.to_els_result(fit)
    return ELSResult(cols, fit.theta.copy(), res.residuals, res.fit, res.psi, els_iterations, fit.converged,
                     changes, "pem", fit.iterations, res.excluded_rows)

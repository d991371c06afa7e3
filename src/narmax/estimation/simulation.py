"""Simulation-error (output-error) estimation and the free run's sensitivities.

One-step estimators (least squares, ELS, prediction error) fit the model that predicts the next
output from *measured* past outputs.  A model used in free run — own past outputs, e = 0 — is judged
by the simulation error instead, and on real data the two can disagree by a factor of two in RMS
(Cascaded Tanks: the same 18 terms simulate the test record at 0.68 V RMSE by their one-step estimate
and at 0.38 V re-estimated here, ``docs/estimation.md``).  :func:`simulation_fit` minimises

    V(θ, x₀) = Σ_records Σ_{n ≥ start} (z(n) − ŷ(n; θ, x₀))²,   ŷ the free run (e = 0),

over the coefficients of the process terms (and every record's initial state x₀) by
Levenberg–Marquardt, starting from a one-step estimate.
The Jacobian is the free run's sensitivity, the analytic recursion

    S(n) = Ψ(n; ŷ) + Σ_l A_l(n) S(n − l),   A_l(n) = Σ_j θ_j ∂ψ_j(n)/∂ŷ(n − l),

the same time-varying filter as the prediction-error gradient with the output in place of the errors
(:func:`narmax.estimation.error_filter.lag_coefficients` with ``signal="z"``,
:func:`~narmax.estimation.error_filter.ar_filter`).  The initial state — the ``L_z`` outputs before
``start``, ``L_z`` the largest output lag — enters the same way: its sensitivity is the filter's
response to a unit pre-sample, so it can be estimated jointly with θ (``initial="estimate"``) or
alone (:func:`estimate_initial_state`, for scoring a fixed model).

Steps whose free run leaves the bounded band (:func:`narmax.metrics.free_run_band`) on any record are
rejected (the damping is raised until a step stays bounded or no descent is left); a start whose free
run already leaves it is an error (:class:`~narmax.errors.SimulationDivergenceError`) naming the record
and sample.  Noise terms are evaluated at e = 0 in the free run (most vanish); their coefficients are
held at the start's values during the fit.  :func:`simulation_refit` then re-estimates them by prediction
error for the new process part (:func:`noise_refit`), so that the model's one-step predictor is that of its
process part, not of the one-step estimate's.
"""

from __future__ import annotations

import contextlib
import warnings
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg

from ..data import Record, as_records
from ..errors import DataError, NarmaxError, ParameterError, RankDeficientError, SimulationDivergenceError
from ..metrics import free_run_band, leaves_band
from ..parallel import single_threaded_blas
from ..recursion import Recursion, output_lag
from ..regressors import Design, evaluate_terms, record_signals
from ..terms import Term, parse_terms
from .els_loop import ConvergenceWarning
from .error_filter import ar_filter, lag_coefficients
from .lstsq import lstsq_qr
from .statistics import ResultStatistics

__all__ = [
    "INITIAL",
    "SIMULATION_MAX_ITER",
    "SIMULATION_STEP_TOL",
    "INITIAL_WINDOW",
    "SimulationResult",
    "FreeRunProblem",
    "simulation_fit",
    "simulation_refit",
    "noise_refit",
    "estimate_initial_state",
    "check_initial",
]

INITIAL = ("measured", "estimate")
"""Values of the ``initial`` option: the free run starts from the measured outputs before ``start``, or
from an estimated initial state (least squares of the free-run error on the record's first samples)."""

SIMULATION_MAX_ITER = 100
"""Levenberg–Marquardt iterations of :func:`simulation_fit`."""

SIMULATION_STEP_TOL = 0.05
"""Convergence of :func:`simulation_fit`: the Gauss–Newton step at the estimate is below this many standard
errors in every coefficient (the test of the prediction-error fit, :data:`narmax.estimation.pem.PEM_STEP_TOL`)."""

INITIAL_WINDOW = 1000
"""Samples of each record (from ``start``) whose free-run error the initial state is fitted to by
:func:`estimate_initial_state`; the whole record when shorter (see ``docs/estimation.md`` for the
measurement behind it)."""


_EPS = np.finfo(float).eps

_MAX_REJECTS = 12
"""Damping increases per Levenberg–Marquardt iteration before the fit stops (no descent left): with the
doubling factor of Nielsen's rule the damping has then grown by 2⁷⁸, far past any useful step."""

_LM_START = 1e-3
"""Initial Levenberg–Marquardt damping, relative to the unit diagonal of the column-normalised SᵀS."""


def check_initial(initial: str, what: str = "initial") -> str:
    """Validate an ``initial`` option value (one of :data:`INITIAL`).

    Parameters
    ----------
    initial : str
        The value.
    what : str, default "initial"
        How the message names the option.

    Returns
    -------
    str

    Raises
    ------
    ParameterError
        For any other value.
    """
    if not isinstance(initial, str) or initial not in INITIAL:
        raise ParameterError(f"{what} must be one of {', '.join(INITIAL)}; got {initial!r}")
    return initial


@dataclass
class SimulationResult(ResultStatistics):
    """Result of a simulation-error (output-error) estimate (:func:`simulation_fit`).

    Attributes
    ----------
    columns : ndarray of int
        Design columns of the terms (for a plain term list: ``0 … k−1``).
    terms : list of Term
        The terms, in the order of ``theta``.
    theta : ndarray
        Coefficients (noise terms: held at the start's values during the fit; :func:`simulation_refit` then
        re-estimates them for the new process part, ``noise_refit``).
    free : ndarray of bool
        Which coefficients were estimated (the process terms).
    residuals : ndarray
        Free-run errors z − ŷ on the criterion's rows (``n >= start`` of every record), records stacked.
    sensitivity : ndarray, shape (n_rows, n_free + n_state)
        S = ∂ŷ/∂(θ_free, x₀) at the estimate (state columns last).
    iterations : int
        Levenberg–Marquardt iterations.
    converged : bool
        Whether the convergence test held (last step below ``SIMULATION_STEP_TOL`` standard errors, or
        no descent left).
    changes : list of float
        Size of each accepted step in standard errors.
    cost_start, cost : float
        Free-run error energy at the start and at the estimate.
    initial : {"measured", "estimate"}
        How the free run's initial state was set during the fit.
    initial_states : list of ndarray
        The initial state of every record (the ``L_z`` outputs before ``start``) the free run used.
    n_state : int
        Initial-state values estimated jointly with θ (0 with ``initial="measured"``).
    start : int
        First simulated sample of every record.
    start_covariance : ndarray or None
        Covariance of the start (held coefficients keep their part of it).
    start_estimator : str or None
        The estimator that produced the start (``"ls"``, ``"els"``, ``"pem"``).
    start_index : int
        Which start the estimate came from (0: the given one; see ``alternatives`` of :func:`simulation_fit`).
    one_step_iterations : int
        Iterations of that start (ELS refits or Gauss–Newton steps).
    noise_refit : bool
        The noise coefficients were re-estimated by prediction error with the process part held
        (:func:`noise_refit`; their covariance is then that fit's, in ``start_covariance``).
    stop : {"converged", "limit", "unstable"}
        Why the iteration ended: the convergence test held (or no descent was left), the iteration limit,
        or a linearised free run that is not finite.
    estimator : str
        ``"simulation"``.
    """

    columns: np.ndarray
    terms: list[Term]
    theta: np.ndarray
    free: np.ndarray
    residuals: np.ndarray
    sensitivity: np.ndarray
    iterations: int
    converged: bool
    changes: list[float] = field(default_factory=list)
    cost_start: float = float("nan")
    cost: float = float("nan")
    initial: str = "estimate"
    initial_states: list[np.ndarray] = field(default_factory=list)
    n_state: int = 0
    start: int = 0
    start_covariance: np.ndarray | None = None
    start_estimator: str | None = None
    start_index: int = 0
    one_step_iterations: int = 0
    stop: str = "converged"
    estimator: str = "simulation"
    noise_refit: bool = False

    excluded_rows = 0
    """Every simulated row is in the criterion."""

    pem_iterations = 0
    """Gauss–Newton steps of a prediction-error fit (none: this is a simulation-error fit)."""

    @property
    def rss(self) -> float:
        """Energy of the free-run errors."""
        return float(self.residuals @ self.residuals)

    @property
    def n_free(self) -> int:
        """Coefficients estimated (process terms)."""
        return int(self.free.sum())

    @property
    def dof(self) -> int:
        """Criterion rows minus estimated coefficients and estimated initial-state values."""
        return int(self.residuals.shape[0] - self.n_free - self.n_state)

    @property
    def sigma2(self) -> float:
        """σ̂² = RSS / dof of the free-run errors."""
        return self.rss / self.dof

    @property
    def psi(self) -> np.ndarray:
        """The sensitivity of the estimated coefficients (plays the part of the regressors)."""
        return self.sensitivity[:, : self.n_free]

    def unscaled_covariance(self) -> np.ndarray:
        """(SᵀS)⁻¹ of the estimated coefficients (the θ block of the joint inverse when x₀ was estimated)."""
        s = self.sensitivity
        if s.shape[1] == 0:
            return np.zeros((0, 0))
        d = np.sqrt(np.einsum("ij,ij->j", s, s))
        d = np.where(d > 0, d, 1.0)
        r = np.linalg.qr(s / d, mode="r")
        rinv = scipy.linalg.solve_triangular(r, np.eye(r.shape[0]), check_finite=False)
        cov = (rinv @ rinv.T) / np.outer(d, d)
        k = self.n_free
        return cov[:k, :k]

    def covariance(self) -> np.ndarray:
        """P̂ over all terms: σ̂²(SᵀS)⁻¹ for the estimated coefficients; the start's covariance for held ones.

        Cross-covariances between estimated and held coefficients are zero (the held ones did not move);
        held coefficients without a start covariance get NaN.
        """
        p = self.theta.shape[0]
        cov = np.zeros((p, p))
        idx = np.flatnonzero(self.free)
        cov[np.ix_(idx, idx)] = self.sigma2 * self.unscaled_covariance()
        held = np.flatnonzero(~self.free)
        if held.size:
            if self.start_covariance is not None:
                cov[np.ix_(held, held)] = np.asarray(self.start_covariance)[np.ix_(held, held)]
            else:
                cov[held, held] = np.nan
        return cov

    @property
    def refinement(self) -> str:
        """``"simulation"`` (as the deprecated ``refinement`` of the other results)."""
        return "simulation"


class FreeRunProblem:
    """The free runs of fixed terms on fixed records, with their sensitivities (set up once).

    Parameters
    ----------
    terms : sequence of Term
        Model terms (noise terms are allowed: they are zero in the free run).
    records : sequence of Record
        Inputs and measured outputs.
    start : int
        First simulated sample of every record (at least the terms' largest lag).
    """

    def __init__(self, terms: Sequence[Term], records: Sequence[Record], start: int) -> None:
        self.terms = list(terms)
        self.records = list(records)
        self.start = int(start)
        self.lz = output_lag(self.terms)
        for i, r in enumerate(self.records):
            if r.n_samples <= self.start:
                raise DataError(
                    f"record {i} has {r.n_samples} samples, not more than the model's largest lag {self.start}"
                )
        self.runs = [Recursion(self.terms, r, self.start, "z") for r in self.records]
        self.process = np.array([not t.involves("e") for t in self.terms], dtype=bool)
        self.fb = [j for j, t in enumerate(self.terms) if t.involves("z")]  # noise terms count at e = 0
        self.lags = np.arange(1, self.lz + 1, dtype=np.int64)
        self.band = free_run_band([r.z for r in self.records])

    def measured_state(self, i: int) -> np.ndarray:
        """The measured outputs before ``start`` of record ``i`` (the default initial state)."""
        return np.array(self.records[i].z[self.start - self.lz : self.start], dtype=float)

    def simulate(self, theta: np.ndarray, states: Sequence[np.ndarray | None] | None = None) -> list[np.ndarray]:
        """Free-run trajectories (full length, the initial state before ``start``) of every record.

        Parameters
        ----------
        theta : ndarray
            Coefficients of all terms.
        states : sequence of ndarray or None, optional
            Initial state per record (None: measured).
        """
        out = []
        for i, run in enumerate(self.runs):
            x0 = None if states is None else states[i]
            _, buf = run.run(theta, x0 if self.lz else None)
            out.append(buf)
        return out

    def errors(self, trajectories: Sequence[np.ndarray]) -> np.ndarray:
        """Free-run errors z − ŷ on the criterion's rows, records stacked."""
        return np.concatenate([r.z[self.start :] - y[self.start :] for r, y in zip(self.records, trajectories,
                                                                                   strict=True)])

    def unbounded_at(self, trajectories: Sequence[np.ndarray]) -> tuple[int, int] | None:
        """(record, sample) where a free run first leaves the band (or is not finite); None when bounded."""
        for i, y in enumerate(trajectories):
            n = leaves_band(y[self.start :], self.band)
            if n is not None:
                return i, self.start + n
        return None

    def sensitivities(
        self, theta: np.ndarray, trajectories: Sequence[np.ndarray], columns: Sequence[int], with_state: bool,
        rows: int | None = None,
    ) -> np.ndarray:
        """S = ∂ŷ/∂(θ_columns, x₀) on the criterion's rows (records stacked; one state block per record).

        Parameters
        ----------
        theta : ndarray
            Coefficients of all terms.
        trajectories : sequence of ndarray
            The free runs at ``theta`` (:meth:`simulate`).
        columns : sequence of int
            The coefficients to differentiate by (process terms).
        with_state : bool
            Append the sensitivities to every record's initial state (``L_z`` columns per record, zero
            outside that record's rows).
        rows : int, optional
            Only the first ``rows`` simulated rows of every record (the initial-state window).

        Returns
        -------
        ndarray, shape (n_rows, len(columns) + n_records·L_z·with_state)
        """
        columns = [int(c) for c in columns]
        k = len(columns)
        lz = self.lz
        n_state = lz * len(self.records) if with_state else 0
        blocks, coefs, offsets = [], [], [0]
        fb_terms = [self.terms[j] for j in self.fb]
        fb_theta = np.asarray(theta, dtype=float)[self.fb]
        for i, (r, y) in enumerate(zip(self.records, trajectories, strict=True)):
            stop = r.n_samples if rows is None else min(r.n_samples, self.start + int(rows))
            sig = record_signals(r, np.zeros(r.n_samples))  # the free run: e = 0
            sig["z"] = y
            m = stop - self.start
            forcing = np.zeros((lz + m, k + n_state))
            if k:
                forcing[lz:, :k] = evaluate_terms([self.terms[c] for c in columns], sig, self.start, stop)
            if with_state and lz:
                forcing[np.arange(lz), k + i * lz + np.arange(lz)] = 1.0
            a = np.zeros((lz, lz + m))
            if lz and fb_terms:
                a[:, lz:] = -lag_coefficients(fb_terms, fb_theta, sig, "z", self.lags, self.start, stop)
            blocks.append(forcing)
            coefs.append(a)
            offsets.append(offsets[-1] + lz + m)
        forcing = np.vstack(blocks)
        if lz:
            s = ar_filter(np.ascontiguousarray(forcing), self.lags, np.ascontiguousarray(np.hstack(coefs)),
                          np.asarray(offsets, dtype=np.int64))
        else:
            s = forcing
        keep = np.ones(s.shape[0], dtype=bool)
        for lo in offsets[:-1]:
            keep[lo : lo + lz] = False
        return s[keep]


def _scaled_factor(s: np.ndarray, eps: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Column norms d of S, the triangular factor R of S / d = QR and Qᵀε (one QR of [S / d | ε], no Q formed)."""
    d = np.sqrt(np.einsum("ij,ij->j", s, s))
    d = np.where((d > 0) & np.isfinite(d), d, 1.0)
    k = s.shape[1]
    aug = scipy.linalg.qr(np.column_stack([s / d, eps]), mode="r", check_finite=False)[0]
    return d, aug[:k, :k], aug[:k, k]


def _lm_step(r: np.ndarray, qtr: np.ndarray, d: np.ndarray, lam: float) -> np.ndarray:
    """The Levenberg–Marquardt step for damping ``lam`` (on the column-normalised problem)."""
    k = r.shape[0]
    aug = np.vstack([r, np.sqrt(lam) * np.eye(k)])
    rhs = np.concatenate([qtr, np.zeros(k)])
    step, *_ = np.linalg.lstsq(aug, rhs, rcond=None)
    return step / d


def _predicted_decrease(r: np.ndarray, qtr: np.ndarray, d: np.ndarray, step: np.ndarray) -> float:
    """Decrease of the energy the linearised free run predicts for ``step``: ‖ε‖² − ‖ε − S·step‖²."""
    h = r @ (step * d)
    return float(2.0 * qtr @ h - h @ h)


def _usable_factor(s: np.ndarray, eps: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """:func:`_scaled_factor` of a sensitivity, or None when it is not finite or fails :func:`_check_identifiable`."""
    with np.errstate(all="ignore"):
        if not np.all(np.isfinite(s)):
            return None
    factor = _scaled_factor(s, eps)
    return None if _unidentified(factor[1], n) is not None else factor


def _unidentified(r: np.ndarray, n: int) -> int | None:
    """The column whose sensitivity is (nearly) a combination of the others' (the rank rule of ``lstsq_qr`` on the
    column-normalised factor ``r``), or None at full numerical rank."""
    diag = np.abs(np.diag(r))
    if diag.size and (not np.all(np.isfinite(diag)) or np.min(diag) <= max(n, diag.size) * _EPS * np.max(diag)):
        return int(np.argmin(np.where(np.isfinite(diag), diag, -1.0)))
    return None


def _check_identifiable(r: np.ndarray, names: Sequence[str], n: int) -> None:
    """Raise unless the column-normalised sensitivity has full numerical rank (:func:`_unidentified`)."""
    j = _unidentified(r, n)
    if j is not None:
        raise RankDeficientError(
            f"the free run does not identify {names[j]!r}: its sensitivity is (nearly) a combination of the "
            f"others'", [names[j]]
        )


def simulation_fit(
    terms: Sequence[Term | str],
    records,
    theta0: np.ndarray,
    *,
    start: int | None = None,
    initial: str = "estimate",
    free: np.ndarray | None = None,
    max_iter: int = SIMULATION_MAX_ITER,
    step_tol: float = SIMULATION_STEP_TOL,
    start_covariance: np.ndarray | None = None,
    columns: np.ndarray | None = None,
    alternatives: Sequence[np.ndarray] = (),
) -> SimulationResult:
    """Simulation-error estimate of the process-term coefficients, from ``theta0`` (Levenberg–Marquardt).

    Parameters
    ----------
    terms : sequence of Term or str
        Model terms.
    records : Record, list of Record, or (u, z)
        Identification data (one criterion over all records; each record its own initial state).
    theta0 : ndarray
        Start (a one-step estimate).
    start : int, optional
        First simulated sample of every record (default the terms' largest lag).
    initial : {"estimate", "measured"}, default "estimate"
        Free-run initial state during the fit: estimated jointly with θ (``L_z`` values per record), or the
        measured outputs before ``start`` (whose noise the fit would otherwise bend θ to follow: on the
        lightly damped aeroelastic system that cost 3–4 points of validation VAF, docs/estimation.md).
    free : ndarray of bool, optional
        Coefficients to estimate (default: every process term; noise terms are always held).
    max_iter : int, default SIMULATION_MAX_ITER
        Iteration limit (per start).
    step_tol : float, default SIMULATION_STEP_TOL
        Convergence: the Gauss–Newton step at the estimate is below ``step_tol`` standard errors in every
        coefficient.
    start_covariance : ndarray, optional
        Covariance of ``theta0`` (held coefficients keep their part of it).
    columns : ndarray of int, optional
        Design columns of the terms, recorded in the result (default ``0 … k−1``).
    alternatives : sequence of ndarray, optional
        Further starts (the criterion is not convex): every start whose free run stays bounded is fitted
        and the lowest free-run error kept (``start_index`` of the result says which; 0 is ``theta0``).
        Their held coefficients are taken from ``theta0``.

    Returns
    -------
    SimulationResult

    Raises
    ------
    SimulationDivergenceError
        If the free run of every start leaves the bounded band (the message names record and sample of
        ``theta0``'s).
    RankDeficientError
        If a coefficient has no independent effect on the free run.
    """
    with single_threaded_blas():
        terms = parse_terms(terms)
        recs = as_records(records)
        check_initial(initial)
        theta = _check_start(theta0, len(terms))
        if not isinstance(max_iter, int | np.integer) or isinstance(max_iter, bool) or max_iter < 1:
            raise ParameterError(f"max_iter must be an int >= 1, got {max_iter!r}")
        lag = max((t.max_lag() for t in terms), default=0)
        s0 = lag if start is None else int(start)
        if s0 < lag:
            raise ParameterError(f"start {s0} is before the model's largest lag {lag}")
        prob = FreeRunProblem(terms, recs, s0)
        mask = prob.process.copy() if free is None else (np.asarray(free, dtype=bool) & prob.process)
        joint = initial == "estimate" and prob.lz > 0
        n_rows = sum(r.n_samples - s0 for r in recs)
        n_par = int(mask.sum()) + (prob.lz * len(recs) if joint else 0)
        if n_rows <= n_par:
            raise DataError(f"too few samples: {n_rows} simulated rows for {n_par} parameters")
        starts = [theta]
        for alt in alternatives:
            cand = theta.copy()
            cand[mask] = _check_start(alt, len(terms))[mask]
            starts.append(cand)
        best, first_failure = None, None
        for index, th in enumerate(starts):
            try:
                res = _levenberg_marquardt(prob, th, mask, joint, max_iter, step_tol)
            except SimulationDivergenceError as exc:
                first_failure = first_failure or exc
                continue
            res.start_index = index
            if best is None or res.cost < best.cost:
                best = res
        if best is None:
            raise first_failure
        best.columns = np.arange(len(terms)) if columns is None else np.asarray(columns, dtype=int)
        best.initial = initial
        best.start_covariance = None if start_covariance is None else np.asarray(start_covariance, dtype=float)
        return best


def _check_start(theta0, k: int) -> np.ndarray:
    theta = np.asarray(theta0, dtype=float).reshape(-1).copy()
    if theta.shape[0] != k:
        raise ParameterError(f"{k} terms but {theta.shape[0]} start coefficients")
    if not np.all(np.isfinite(theta)):
        raise ParameterError("the start coefficients of a simulation-error fit must be finite")
    return theta


def _levenberg_marquardt(
    prob: FreeRunProblem, theta: np.ndarray, mask: np.ndarray, joint: bool, max_iter: int, step_tol: float
) -> SimulationResult:
    """The Levenberg–Marquardt iteration of :func:`simulation_fit` from one start (Nielsen's damping rule)."""
    recs, s0, terms = prob.records, prob.start, prob.terms
    cols = np.flatnonzero(mask)
    names = [str(terms[c]) for c in cols]
    states = [prob.measured_state(i) for i in range(len(recs))]
    n_rows = sum(r.n_samples - s0 for r in recs)
    n_par = cols.size + (prob.lz * len(recs) if joint else 0)
    traj = prob.simulate(theta, states)
    where = prob.unbounded_at(traj)
    if where is not None:
        i, n = where
        centre, bound = prob.band
        raise SimulationDivergenceError(
            f"the free run of the start diverges: record {i} leaves {centre:.4g} ± {bound:.4g} at sample {n}; "
            f"the simulation estimator needs a start whose free run stays bounded"
        )
    eps = prob.errors(traj)
    cost = float(eps @ eps)
    cost_start = cost
    changes: list[float] = []
    converged = not n_par
    it = 0
    sens = prob.sensitivities(theta, traj, cols, joint)
    state_names = [f"the initial state of record {i}" for i in range(len(recs)) for _ in range(prob.lz if joint else 0)]
    lam, nu = _LM_START, 2.0

    def apply(step: np.ndarray) -> tuple[np.ndarray, list[np.ndarray]]:
        cand = theta.copy()
        cand[cols] += step[: cols.size]
        if not joint:
            return cand, states
        x = step[cols.size :].reshape(len(recs), prob.lz)
        return cand, [st + x[i] for i, st in enumerate(states)]

    with np.errstate(all="ignore"):
        finite = bool(np.all(np.isfinite(sens)))
    factor = _scaled_factor(sens, eps) if finite else None
    if factor is not None:
        _check_identifiable(factor[1], names + state_names, n_rows)
    while not converged and it < max_iter and factor is not None:  # None: the linearised free run is unstable
        it += 1
        d, r, qtr = factor
        rinv = scipy.linalg.solve_triangular(r, np.eye(r.shape[0]), check_finite=False)
        se = np.sqrt(np.einsum("ij,ij->i", rinv, rinv) * (cost / max(n_rows - n_par, 1))) / d
        gauss_newton = (rinv @ qtr) / d
        size = float(np.max(np.abs(gauss_newton) / np.where(se > 0, se, np.inf)))
        changes.append(size)
        if size < step_tol:
            converged = True  # the minimum of the local quadratic model is within step_tol standard errors
            break
        accepted = False
        for _ in range(_MAX_REJECTS):
            step = _lm_step(r, qtr, d, lam)
            cand, cand_states = apply(step)
            t_new = prob.simulate(cand, cand_states)
            c_new = np.inf
            if prob.unbounded_at(t_new) is None:  # a step whose free run leaves the band is rejected
                e_new = prob.errors(t_new)
                c_new = float(e_new @ e_new)
            predicted = _predicted_decrease(r, qtr, d, step)
            rho = (cost - c_new) / predicted if predicted > 0 else -1.0
            if np.isfinite(c_new) and c_new < cost and rho > 0:
                sens_new = prob.sensitivities(cand, t_new, cols, joint)
                factor_new = _usable_factor(sens_new, e_new, n_rows)
                if factor_new is not None:
                    accepted = True
                    lam *= max(1.0 / 3.0, 1.0 - (2.0 * rho - 1.0) ** 3)
                    nu = 2.0
                    break
                # a lower cost where the sensitivity is not finite or loses rank (measured: F-16, 2,000 samples,
                # a singular factor two steps later): the step is rejected like one that does not descend
            lam = min(lam * nu, 1e30)  # raise the damping faster after each failure (Nielsen)
            nu *= 2.0
        if not accepted:
            converged = True  # no descent left at any damping: a (local) minimum
            break
        theta, states, traj, eps, cost = cand, cand_states, t_new, e_new, c_new
        sens, factor = sens_new, factor_new
    stop = "converged" if converged else ("limit" if it >= max_iter else "unstable")
    return SimulationResult(
        columns=np.arange(len(terms)),
        terms=list(terms),
        theta=theta,
        free=mask,
        residuals=eps,
        sensitivity=sens,
        iterations=it,
        converged=converged,
        changes=changes,
        cost_start=cost_start,
        cost=cost,
        initial_states=[np.asarray(x, dtype=float) for x in states],
        n_state=prob.lz * len(recs) if joint else 0,
        start=s0,
        stop=stop,
    )


def simulation_refit(
    design: Design, fit, *, initial: str = "estimate", max_iter: int = SIMULATION_MAX_ITER, warn: bool = True
) -> SimulationResult:
    """The simulation-error re-estimate of a one-step estimate of some of a design's columns.

    Two starts: the one-step estimate, and least squares on the model's process terms (the criterion is
    not convex; on a short aeroelastic record a prediction-error estimate 25–108 standard errors off in
    its AR coefficients led the free-run fit to a local minimum 45 % above the one least squares leads
    to, docs/estimation.md).  The lower free-run error wins.

    Parameters
    ----------
    design : Design
        Candidate terms and identification records (the free run starts at its first row).
    fit : ELSResult or PEMResult
        The one-step estimate (its columns, θ and covariance start the fit).
    initial : {"estimate", "measured"}, default "estimate"
        As for :func:`simulation_fit`.
    max_iter : int, default SIMULATION_MAX_ITER
        Iteration limit per start.
    warn : bool, default True
        Emit a :class:`~narmax.estimation.ConvergenceWarning` when the fit did not converge.

    Returns
    -------
    SimulationResult
    """
    cols = np.asarray(fit.columns, dtype=int)
    terms = [design.terms[c] for c in cols]
    try:
        cov = fit.covariance()
    except (np.linalg.LinAlgError, ValueError):  # pragma: no cover - a fit that has a covariance at all
        cov = None
    alternatives = []
    proc = np.flatnonzero(~design.noise_mask[cols])
    if proc.size:
        with contextlib.suppress(RankDeficientError):
            ls = lstsq_qr(design.matrix(None, cols[proc]), design.target)
            alt = np.zeros(cols.size)
            alt[proc] = ls.theta
            alternatives.append(alt)
    res = simulation_fit(terms, design.records, fit.theta, start=design.max_lag, initial=initial,
                         max_iter=max_iter, start_covariance=cov, columns=cols, alternatives=alternatives)
    refit = noise_refit(design, cols, res.theta)
    if refit is not None:
        held = np.flatnonzero(~res.free)
        res.theta = res.theta.copy()
        res.theta[held] = refit[0]
        start_cov = np.full((cols.size, cols.size), np.nan) if cov is None else np.array(cov, dtype=float)
        start_cov[np.ix_(held, held)] = refit[1]
        res.start_covariance = start_cov
        res.noise_refit = True
    res.start_estimator = fit.estimator
    res.one_step_iterations = int(fit.iterations) + int(fit.pem_iterations)
    if warn and not res.converged:
        why = (f"stopped after {res.iterations} iterations (the linearised free run is not finite)"
               if res.stop == "unstable" else f"did not converge in {max_iter} Levenberg-Marquardt iterations")
        warnings.warn(f"simulation-error estimation {why}", ConvergenceWarning, stacklevel=2)
    return res


def noise_refit(design: Design, cols: np.ndarray, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """The noise coefficients of the sub-model ``cols`` re-estimated by prediction error with its process
    coefficients held at ``theta``: ``(coefficients, covariance)`` in the order of the noise columns, or None.

    A simulation-error estimate moves the process part away from the one-step estimate that its noise
    coefficients were fitted beside; kept as they were, the pair's one-step predictor can diverge (measured:
    FROLS on 2,000 F-16 samples, ``e(n-1)`` −203.5 beside ``tanh[e(n-1)]`` +203.7, a stable error filter for
    small errors and an unstable one — root 203 — for large ones: one-step VAF −inf on the validation record
    beside a free-run VAF of 94.5 %).  The noise model is fitted to the one-step residuals of the held process
    part, w = z − Ψ_p θ_p, as ``w(n) = Σ θ_j ψ_j(e) + e(n)`` by :func:`~narmax.estimation.pem.pem_fit` from the
    held coefficients (or from none, whichever has the lower energy), so its error filter is admissible.
    None when the sub-model has no noise term, a noise term involves another signal than e (its regressor
    would change with w), or the fit fails.
    """
    from .pem import burn_in_mask, pem_fit  # noqa: PLC0415 - the estimation modules import this one
    from .submodel import SubsetFitter  # noqa: PLC0415

    cols = np.asarray(cols, dtype=int)
    noise = design.noise_mask[cols]
    if not noise.any() or any(not design.terms[int(c)].signals <= {"e"} for c in cols[noise]):
        return None
    proc = cols[~noise]
    with np.errstate(all="ignore"):
        part = design.matrix(None, proc) @ theta[~noise] if proc.size else np.zeros(design.n_rows)
    if not np.all(np.isfinite(part)):
        return None
    records = []
    for r, lo, hi in zip(design.records, design.offsets[:-1], design.offsets[1:], strict=True):
        w = np.zeros(r.n_samples)
        w[design.max_lag :] = r.z[design.max_lag :] - part[lo:hi]
        records.append(Record(r.u, w))
    terms = [design.terms[int(c)] for c in cols[noise]]
    residual_design = Design(terms, records, max_lag=design.max_lag)
    fitter = SubsetFitter(residual_design, estimator="pem")
    every = np.arange(len(terms))
    start = np.asarray(theta, dtype=float)[noise]
    try:
        with np.errstate(all="ignore"):
            fit = pem_fit(fitter, every, start, keep=burn_in_mask(residual_design, every, start))
    except (NarmaxError, np.linalg.LinAlgError):
        return None
    return fit.theta, fit.sigma2 * fit.unscaled_covariance()


def estimate_initial_state(
    terms: Sequence[Term],
    theta: np.ndarray,
    record: Record,
    start: int,
    *,
    window: int | None = INITIAL_WINDOW,
    max_iter: int = 20,
) -> tuple[np.ndarray, int]:
    """The free run's initial state that best fits the record's first samples (Gauss–Newton).

    The ``L_z`` outputs before ``start`` (``L_z`` the largest output lag of the terms) are chosen to
    minimise the free-run error energy over samples ``start … start + window − 1``; the start is the
    measured outputs.  For a model linear in its output lags one step is exact.  A step whose free run
    leaves the bounded band or does not lower the energy is halved.

    Parameters
    ----------
    terms : sequence of Term
        Model terms.
    theta : ndarray
        Coefficients.
    record : Record
        The record to be simulated (its measured outputs are the target).
    start : int
        First simulated sample.
    window : int or None, default INITIAL_WINDOW
        Samples fitted (None: the whole record).
    max_iter : int, default 20
        Gauss–Newton iterations.

    Returns
    -------
    state : ndarray, shape (L_z,)
        The initial state (the measured outputs when the model has no output lags, or when no step
        lowers the energy).
    fitted : int
        Samples the state was fitted to (0 without output lags).
    """
    with single_threaded_blas():
        return _estimate_initial_state(terms, theta, record, start, window, max_iter)


def _estimate_initial_state(terms, theta, record, start, window, max_iter) -> tuple[np.ndarray, int]:
    if record.n_samples <= start:
        raise DataError(f"record of {record.n_samples} samples is not longer than the first simulated sample {start}")
    w = record.n_samples - start if window is None else min(int(window), record.n_samples - start)
    if w < 1:
        raise ParameterError(f"the initial-state window must be at least 1 sample; got {window!r}")
    prob = FreeRunProblem(terms, [record.slice(0, start + w)], start)  # only the fitted samples are simulated
    theta = np.asarray(theta, dtype=float)
    state = prob.measured_state(0)
    if prob.lz == 0:
        return state, 0
    z = record.z[start : start + w]

    def energy(x: np.ndarray) -> tuple[float, list[np.ndarray]]:
        traj = prob.simulate(theta, [x])
        with np.errstate(all="ignore"):
            e = z - traj[0][start : start + w]
            v = float(e @ e)
        return (v if np.isfinite(v) else np.inf), traj

    v, traj = energy(state)
    if not np.isfinite(v):
        return state, w
    for _ in range(max_iter):
        s = prob.sensitivities(theta, traj, [], True, rows=w)
        e = z - traj[0][start : start + w]
        d = np.sqrt(np.einsum("ij,ij->j", s, s))
        if not np.all(np.isfinite(d)) or np.any(d == 0):
            break
        step, *_ = np.linalg.lstsq(s / d, e, rcond=None)
        step = step / d
        mu = 1.0
        accepted = False
        while mu >= 1.0 / 64:
            cand = state + mu * step
            v_new, t_new = energy(cand)
            if v_new < v:
                accepted = True
                break
            mu *= 0.5
        if not accepted:
            break
        gain = (v - v_new) / max(v, np.finfo(float).tiny)
        state, v, traj = cand, v_new, t_new
        if gain < 1e-10:
            break
    return state, w

"""Backward elimination (paper Sec. VI): the driver shared by the t-test and bootstrap methods.

"Parameters of an overparameterised model were estimated and their significance tested …
if the structure detection method indicated that the parameter(s) cannot be distinguished from
zero, it/they were removed from the model.  Next, the reduced model parameters and residuals were
updated and tested again until convergence."

The driver is method-agnostic: a *tester* turns a fitted sub-model into per-term significance
decisions (:class:`Significance`); :func:`backward_elimination` removes the individually insignificant
terms together if they are jointly insignificant, else the largest jointly insignificant part of them
(``removal="joint"``, default; :func:`joint_removal`), or every insignificant term at once
(``removal="all"``), or only the least significant one (``removal="least"``), re-estimates
the reduced model warm-started from the previous step, offers removed terms re-entry, and repeats
until every remaining term is significant.  Every step is recorded as a
:class:`~narmax.selection.results.HistoryStep`.

:func:`run_backward` is the whole pipeline of such a method: parse the shared options, decide
whether the full candidate set can be fitted reliably (else pre-select with the forward algorithm,
:func:`narmax.selection.forward.frols_preselect`), eliminate, fall back when everything was removed,
and build the result.  Sub-model fits are :class:`~narmax.estimation.SubsetFit` or
:class:`~narmax.estimation.PemFit`; the driver only uses their common interface.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy import stats

from ..errors import ParameterError, RankDeficientError
from ..estimation import ConvergenceWarning, SubModelFit, SubsetFitter
from ..regressors import Design
from .forward import dependent_column, frols_preselect
from .levels import CORRECTIONS_STEP_DOWN, StepDownTester
from .options import OptionParser
from .results import HistoryStep, SelectionInfo, SelectionResult, SelectionWarning

__all__ = [
    "Significance",
    "EliminationOutcome",
    "backward_elimination",
    "run_backward",
    "TesterFactory",
    "needs_preselection",
    "finish_result",
    "fallback_model",
    "constant_column",
    "step_tolerance",
    "DECISION_MARGIN",
    "PEM_DECISION_MARGIN",
    "EXCHANGE_CANDIDATES",
    "EXCHANGE_SCREEN",
    "EXCHANGE_MAX_ROWS",
    "PEM_HANDOVER_MAX_ROWS",
    "borderline_for_pem",
    "REMOVALS",
    "JointTest",
    "joint_test",
    "joint_removal",
    "JOINT_KEEP_MAX",
    "explained_variance",
    "collapse_warning",
]

REMOVALS = ("joint", "all", "least")
"""Values of the ``removal`` option of the backward-elimination methods (the first is the default)."""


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
    interval : {"t", "bootstrap_percentile"}
        Kind of the reported intervals.
    replicates : ndarray, optional
        The bootstrap estimates Θ* (k × B) the statistics were computed from (bootstrap testers only).
    covariance : ndarray or None
        P̂ of the coefficients for joint tests (:func:`joint_test`); None: the tester gives none.
    joint_dof : float or None
        Denominator degrees of freedom of the joint test (N − k), or the number of replicates B with
        ``joint_kind="bootstrap_hotelling"``.
    joint_kind : {"wald_f", "bootstrap_hotelling"}
        Reference distribution of the joint test.
    fallback : callable or None
        ``() -> (P̂, N − k)``: the estimator's covariance, used by a bootstrap joint test of more than B/2
        terms (whose replicate covariance is too noisy to invert).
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
    interval: str = "t"
    replicates: np.ndarray | None = None
    covariance: np.ndarray | None = None
    joint_dof: float | None = None
    joint_kind: str = "wald_f"
    fallback: Callable[[], tuple[np.ndarray, float]] | None = None


@dataclass
class JointTest:
    """A joint (Wald) test that a set of coefficients is zero.

    Attributes
    ----------
    terms : list of str
        The tested terms.
    statistic : float
        The F-scaled statistic (W/q for ``wald_f``; (B − q)/(q(B − 1))·W for ``bootstrap_hotelling``).
    df : tuple of float
        Numerator and denominator degrees of freedom of its F reference.
    p_value : float
    kind : {"wald_f", "bootstrap_hotelling"}
        How the covariance was obtained: the estimator's (t test) or the bootstrap replicates'.
    """

    terms: list[str]
    statistic: float
    df: tuple[float, float]
    p_value: float
    kind: str

    def to_dict(self) -> dict[str, Any]:
        """JSON form (the ``joint`` entry of a history step)."""
        return {"terms": list(self.terms), "statistic": float(self.statistic), "df": [float(d) for d in self.df],
                "p_value": float(self.p_value), "kind": self.kind}


def joint_test(sig: Significance, idx: np.ndarray, theta: np.ndarray, names: Sequence[str] = ()) -> JointTest | None:
    """Wald test θ_Sᵀ P_SS⁻¹ θ_S of the coefficients ``idx`` (positions in the fit) against F.

    ``sig.covariance`` is P̂ (the t test's ELS / estimator covariance, or the covariance of the bootstrap
    replicates).  With the estimator's covariance W/q is referred to F(q, N − k); with the bootstrap
    replicates' covariance estimated from B replicates, Hotelling's T²: (B − q)/(q(B − 1))·W ~ F(q, B − q),
    for sets of at most B/2 terms; larger sets are tested with ``sig.fallback`` (the estimator's covariance).
    Directions P̂_SS cannot resolve (eigenvalues below 1e-12 of the largest) are left out of W and q.

    Parameters
    ----------
    sig : Significance
        Test of the fit (must carry ``covariance``).
    idx : ndarray of int
        Positions of the tested terms among the fit's coefficients.
    theta : ndarray
        The fit's coefficients.
    names : sequence of str, optional
        Names of the tested terms (recorded).

    Returns
    -------
    JointTest or None
        None when the tester gives no covariance.
    """
    if sig.covariance is None or idx.size == 0:
        return None
    idx = np.asarray(idx, dtype=int)
    p = np.asarray(sig.covariance, dtype=float)[np.ix_(idx, idx)]
    th = np.asarray(theta, dtype=float)[idx]
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(th))):
        return None
    # scale to unit diagonal before the eigen-decomposition (the coefficients may differ by orders of magnitude)
    d = np.sqrt(np.clip(np.diag(p), 0.0, None))
    d = np.where(d > 0, d, 1.0)
    w_, v_ = np.linalg.eigh(p / np.outer(d, d))
    keep = w_ > 1e-12 * max(float(w_.max()), np.finfo(float).tiny)
    q = int(keep.sum())
    if q == 0:
        return None
    proj = v_[:, keep].T @ (th / d)
    wald = float(np.sum(proj * proj / w_[keep]))
    if sig.joint_kind == "bootstrap_hotelling" and 2 * idx.size > float(sig.joint_dof or 0.0):
        if sig.fallback is None:
            return None
        cov, dof = sig.fallback()
        alt = Significance(sig.order, sig.significant, sig.statistic, sig.statistic_name, sig.std_errors,
                           sig.ci_low, sig.ci_high, sig.distance, covariance=cov, joint_dof=dof)
        return joint_test(alt, idx, theta, names)
    if sig.joint_kind == "bootstrap_hotelling":
        b = float(sig.joint_dof or 0.0)
        df2 = b - q
        fval = wald * df2 / (q * (b - 1.0))
    else:
        df2 = float(sig.joint_dof or 1.0)
        fval = wald / q
    pval = float(stats.f.sf(fval, q, df2)) if df2 > 0 else 0.0
    return JointTest([str(names[i]) for i in idx] if len(names) else [], fval, (float(q), float(df2)), pval,
                     sig.joint_kind)


JOINT_KEEP_MAX = 8
"""At most this many terms of a jointly significant set are kept back by the greedy search of
:func:`joint_removal` before it falls back to the longest jointly insignificant prefix."""


def joint_removal(
    sig: Significance, cand: np.ndarray, theta: np.ndarray, level: float, names: Sequence[str] = ()
) -> tuple[np.ndarray, JointTest | None]:
    """The terms of ``cand`` that ``removal="joint"`` removes, and the joint test that decided it.

    ``cand`` holds the positions of the individually insignificant terms.  If they are jointly
    insignificant at ``level`` (Wald test, :func:`joint_test`) they are removed together, as with
    ``removal="all"``.  Otherwise the terms that carry the joint significance are kept back greedily — each
    time the term whose exclusion from the tested set raises the joint p value the most — until the rest is
    jointly insignificant, and the rest is removed.  A collinear group of individually insignificant terms
    with a real effect (AR lags at a high sampling rate, a slowly varying input's lags, an offset and its
    proxies) so keeps a representative — in a collinear polynomial set, the term with the real effect,
    whose substitutes leave with the rest — instead of being removed whole.  When more than
    :data:`JOINT_KEEP_MAX` terms would have to be kept back, the longest jointly insignificant prefix of
    the least-significant-first order is removed instead (bisection on its length), at least the least
    significant term.  Without a covariance every term of ``cand`` goes, as with ``removal="all"``.

    Returns
    -------
    drop : ndarray of int
        Positions to remove, least significant first.
    test : JointTest or None
        The joint test of the removed set (None for a single removed term or without a covariance).
    """
    order = cand[np.argsort(sig.order[cand], kind="stable")]
    if order.size <= 1:
        return order, None
    whole = joint_test(sig, order, theta, names)
    if whole is None:
        return order, None
    if whole.p_value >= level:
        return order, whole
    rest = list(order)
    for _ in range(min(JOINT_KEEP_MAX, order.size - 1)):
        i = _least_joint_loss(sig, np.array(rest), theta)
        if i is None:
            break
        rest.pop(i)
        t = joint_test(sig, np.array(rest), theta, names) if len(rest) > 1 else None
        if len(rest) == 1 or (t is not None and t.p_value >= level):
            drop = np.array(rest)
            drop = drop[np.argsort(sig.order[drop], kind="stable")]
            return drop, t
    lo, hi = 1, order.size  # prefix lo is removable (individually insignificant), prefix hi is not
    best: JointTest | None = None
    while hi - lo > 1:
        mid = (lo + hi) // 2
        t = joint_test(sig, order[:mid], theta, names)
        if t is not None and t.p_value >= level:
            lo, best = mid, t
        else:
            hi = mid
    return order[:lo], best


def _least_joint_loss(sig: Significance, idx: np.ndarray, theta: np.ndarray) -> int | None:
    """Position in ``idx`` whose exclusion lowers the Wald statistic of the set the most.

    With A = P_SS⁻¹ and a = Aθ_S, leaving term i out of the tested set gives W₋ᵢ = W − aᵢ²/Aᵢᵢ (block
    inversion), so one inverse ranks every candidate.
    """
    cov = sig.covariance
    if sig.joint_kind == "bootstrap_hotelling" and 2 * idx.size > float(sig.joint_dof or 0.0):
        if sig.fallback is None:
            return None
        cov = sig.fallback()[0]
    if cov is None:
        return None
    p = np.asarray(cov, dtype=float)[np.ix_(idx, idx)]
    th = np.asarray(theta, dtype=float)[idx]
    d = np.sqrt(np.clip(np.diag(p), 0.0, None))
    d = np.where(d > 0, d, 1.0)
    try:
        a_mat = np.linalg.pinv(p / np.outer(d, d), rcond=1e-12, hermitian=True)
    except np.linalg.LinAlgError:
        return None
    a = a_mat @ (th / d)
    diag = np.diag(a_mat)
    with np.errstate(divide="ignore", invalid="ignore"):
        gain = np.where(diag > 0, a * a / diag, 0.0)
    if not np.all(np.isfinite(gain)):
        return None
    return int(np.argmax(gain))


def explained_variance(fit: SubModelFit, target: np.ndarray) -> float:
    """One-step R² = 1 − RSS/Σ(z − z̄)² of a fit (its criterion's rows)."""
    zc = target - target.mean()
    tss = float(zc @ zc)
    if not tss > 0:
        return 0.0
    return 1.0 - float(fit.rss) / tss


def collapse_warning(
    method: str, start: SubModelFit, final: SubModelFit, target: np.ndarray, level: float
) -> str | None:
    """A message when elimination lost most of the variance the starting model explained, else None.

    Collapse: the final model's one-step R² is below half the starting model's, and the loss is
    significant — the partial F test of all removed terms together, (ΔRSS/Δk)/(RSS_start/dof_start),
    has a p value below ``level`` (so a pure-noise record, whose starting model explains nothing
    significant, is not flagged).
    """
    r0, r1 = explained_variance(start, target), explained_variance(final, target)
    if not (r0 > 0 and r1 < 0.5 * r0):
        return None
    dk = start.k - final.k
    if dk <= 0 or start.dof < 1:
        return None
    fval = ((final.rss - start.rss) / dk) / max(start.rss / start.dof, np.finfo(float).tiny)
    pval = float(stats.f.sf(fval, dk, start.dof))
    if pval >= level:
        return None
    return (f"{method}: elimination lost most of the explained variance: one-step R² {r0:.3f} of the starting "
            f"model ({start.k} terms) fell to {r1:.3f} ({final.k} terms), a significant loss (partial F p = "
            f"{pval:.2g}); the removed terms were jointly significant — try removal='joint' or select='free_run'")


Tester = Callable[..., Significance]
"""``tester(fit, precise=True) -> Significance``; ``precise=False`` allows cheaper screening statistics."""

TesterFactory = Callable[[SubsetFitter, int, str], Any]
"""``make_tester(fitter, m, correction) -> tester`` (``m``: candidates open to selection)."""


@dataclass
class EliminationOutcome:
    """Result of :func:`backward_elimination`.

    Attributes
    ----------
    fit : SubsetFit or PemFit
        The final fit (converged to ``tol``).
    significance : Significance
        Its test.
    history : list of HistoryStep
        The steps taken.
    els_iterations : int
        ELS refits over all steps.
    steps : int
        Removal and re-entry steps.
    emptied : bool
        Elimination removed every term.
    start_fit : SubsetFit or PemFit or None
        The first fit (of the starting model), for the collapse check.
    path : list of list of int
        The columns of every model tested, in order (the elimination path).
    pem_handover : bool
        The ``pem_margin`` rule handed the selection over to prediction error.
    """

    fit: SubModelFit
    significance: Significance
    history: list[HistoryStep]
    els_iterations: int
    steps: int
    emptied: bool
    start_fit: SubModelFit | None = None
    path: list[list[int]] = field(default_factory=list)
    pem_handover: bool = False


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

PEM_DECISION_MARGIN = 2.0
"""Under ``estimator="auto"``: a decision on a model with noise terms within this many standard errors of the
boundary (on a converged ELS fit) hands the selection over to prediction error (``pem_margin`` option)."""

EXCHANGE_CANDIDATES = 2
"""``exchange="final"``: the candidates (largest ERR in the place of the left-out term) refitted per noise term."""

EXCHANGE_MAX_ROWS = 10_000
"""``exchange="final"`` acts on designs of at most this many rows.  Near-collinear substitutes are a short-record
failure (at N = 2,000 nothing was missed on the NARMAX systems before the exchange existed, docs/selection.md),
while on long records the screen and its refits cost O(N) each (the speed system, N = 80,000: t test 0.24 →
0.58 s, bootstrap 0.34 → 0.76 s on a loaded machine, with the same result)."""

EXCHANGE_SCREEN = 25.0
"""``exchange="final"``: a candidate whose screened RSS (least squares with the incumbent's noise columns) exceeds
the incumbent's by more than this many residual variances (a partial F of 25, |t| = 5) is not refitted."""

PEM_HANDOVER_MAX_ROWS = 10_000
"""The ``pem_margin`` rule applies to designs of at most this many rows: a noise term's t statistic grows
like √N, so on long records only negligible coefficients sit near the boundary, while a prediction-error fit
costs more than an ELS fit there (the speed system, N = 80,000: bootstrap 1.3 → 1.9 s, t test 1.2 → 2.7 s on a
loaded machine with the rule; docs/selection.md decision 11)."""


def borderline_for_pem(
    fitter: SubsetFitter, fit: SubModelFit, sig: Significance, forced: set[int], margin: float
) -> bool:
    """Whether a decision on ``fit`` should be re-taken by prediction error (the ``pem_margin`` rule).

    True when the fitter runs ``estimator="auto"`` and has not handed over yet, ``fit`` is an ELS fit
    with noise terms, and a free noise term of it lies within ``margin`` standard errors of its decision
    boundary — on designs of at most :data:`PEM_HANDOVER_MAX_ROWS` rows.
    """
    if fitter.estimator != "auto" or fitter.use_pem or getattr(fit, "estimator", "") != "els":
        return False
    if fitter.n > PEM_HANDOVER_MAX_ROWS:
        return False
    if not fitter.noise_mask[fit.cols].any():
        return False
    cols = np.asarray(fit.cols, dtype=int)
    free_noise = fitter.noise_mask[cols] & np.array([int(c) not in forced for c in cols], dtype=bool)
    return bool(np.any(free_noise & (np.abs(sig.distance) < margin)))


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
    pem_margin: float = 0.0,
    exchange: str = "never",
) -> EliminationOutcome:
    """Backward elimination: fit, test, remove, re-estimate (warm-started), until nothing goes.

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
    removal : {"joint", "all", "least"}
        Remove the insignificant terms that are jointly insignificant (:func:`joint_removal`), every
        insignificant term per step, or only the least significant one.
    els_options : dict
        ``max_iter``, ``tol`` (and ``warn``) of the fits; the final model and every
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
    pem_margin : float, default 0
        With the fitter's ``estimator="auto"``: when a free noise term of the current model is within
        this many standard errors of its decision boundary on a converged ELS fit, the fitter hands over
        to prediction error for the rest of the selection and the decision is re-taken on the
        prediction-error fit (ELS is not efficient for the noise model: its standard errors of the
        noise-term coefficients are larger, so near the boundary the estimator decides).  0: never.
    exchange : {"final", "never"}, default "never"
        Once elimination (and re-entry) has converged, try exchanging one free noise term for a
        candidate outside the model — any term of the design: for each noise term the
        :data:`EXCHANGE_CANDIDATES` candidates with the largest ERR in its place (given the other terms,
        least squares on the compressed columns; none that screens more than :data:`EXCHANGE_SCREEN`
        residual variances worse; designs of at most :data:`EXCHANGE_MAX_ROWS` rows) are refitted by the
        fitter's estimator; the exchange
        that lowers the residual sum of squares most at the same model size is made if the new term
        passes the method's test in the exchanged model, and elimination resumes.  (The screen cannot
        decide by itself: with the noise columns built from the incumbent's own prediction errors the
        incumbent always fits best.)  Forward pre-selection and elimination keep
        whichever of two near-collinear candidates entered first (z(n−1)e(n−1) for u(n−2)e(n−1) when
        z(n−1) carries u(n−2)); the exchange lets the better-fitting one take its place.

    Returns
    -------
    EliminationOutcome
        The final fit is converged to ``tol`` and every remaining term passed its test on it.
    """
    if removal not in REMOVALS:
        raise ParameterError(f"removal must be one of {', '.join(map(repr, REMOVALS))}; got {removal!r}")
    forced_set = set(int(f) for f in forced)
    active = sorted(set(int(c) for c in start) | forced_set)
    names = fitter.names
    tol = float(els_options.get("tol", 1e-6))
    loose_tol = step_tolerance(fitter.n) if step_tol is None else float(step_tol)
    loose = dict(els_options, tol=max(tol, loose_tol))
    history: list[HistoryStep] = []
    eps = initial_errors
    prev: SubModelFit | None = None
    total_iter = 0
    step = 0
    emptied = False

    joint_of: dict[int, JointTest | None] = {}

    def choose(sig: Significance, cand: np.ndarray, fit: SubModelFit) -> np.ndarray:
        joint_of.clear()
        if cand.size == 0:
            return cand
        if removal == "least":
            return np.array([cand[np.argmin(sig.order[cand])]])
        if removal == "joint":
            drop, test = joint_removal(sig, cand, fit.theta, level, [names[int(c)] for c in fit.cols])
            joint_of[id(sig)] = test
            return drop
        return cand[np.argsort(sig.order[cand])]

    def removable(fit: SubModelFit, sig: Significance) -> np.ndarray:
        free = np.array([int(c) not in forced_set for c in fit.cols], dtype=bool)
        return np.flatnonzero(free & ~sig.significant)

    pool = sorted(set(int(c) for c in start) | forced_set)
    visited: set[frozenset[int]] = set()
    fits_seen: list[list[int]] = []
    first_fit: SubModelFit | None = None
    n_reentries = 0
    n_handover = 0

    def try_reentry(fit: SubModelFit, eps_now: np.ndarray | None):
        """The removed term with the largest partial F, added if it passes the method's test."""
        outside = [c for c in pool if c not in set(active)]
        if not outside or n_reentries >= len(pool):
            return None
        fvals, dof = fit.partial_f(fitter, outside)
        for i in np.argsort(-np.nan_to_num(fvals, nan=-1.0)):
            if not np.isfinite(fvals[i]) or stats.f.sf(fvals[i], 1, dof) >= level:
                return None
            j = outside[i]
            trial = sorted([*active, j])
            if frozenset(trial) in visited:
                continue
            fit_aug = fitter.els(
                trial, initial_errors=eps_now, start=fit.start_for_added_terms(), **els_options
            )
            sig_aug = tester(fit_aug)
            pos = int(np.flatnonzero(fit_aug.cols == j)[0])
            return (fit_aug, sig_aug, j, pos) if sig_aug.significant[pos] else None
        return None

    n_exchanges = 0

    def try_exchange(fit: SubModelFit, eps_now: np.ndarray | None):
        """The one-for-one exchange of a noise term that lowers the RSS most, if the new term passes the test."""
        cols_in = [int(c) for c in fit.cols]
        free = [i for i, c in enumerate(cols_in) if c not in forced_set and fitter.noise_mask[c]]
        inside = set(cols_in)
        outside = [c for c in range(fitter.design.p) if c not in inside]
        if not free or not outside or n_exchanges >= fitter.design.p or fitter.n > EXCHANGE_MAX_ROWS:
            return None
        all_cols = cols_in + outside
        t, b, *_ = fitter.compressed(np.asarray(all_cols, dtype=int), eps_now)
        k = len(cols_in)
        norms0 = np.sum(t * t, axis=0)
        sigma2 = fit.rss / max(fit.dof, 1)
        best = None
        for i in free:
            # the candidates that best take the place of term i given the others (largest ERR)
            q, _ = np.linalg.qr(np.delete(t[:, :k], i, axis=1))
            a = t[:, k:] - q @ (q.T @ t[:, k:])
            r = b - q @ (q.T @ b)
            nrm2 = np.sum(a * a, axis=0)
            ok = nrm2 > 1e-10 * norms0[k:]
            score = np.where(ok, (a.T @ r) ** 2 / np.where(ok, nrm2, 1.0), -1.0)
            a_i = t[:, i] - q @ (q.T @ t[:, i])
            score_i = float(a_i @ r) ** 2 / max(float(a_i @ a_i), np.finfo(float).tiny)
            for pos_out in np.argsort(-score)[:EXCHANGE_CANDIDATES]:
                # the screened RSS increase, in residual variances: a refit cannot close a wide gap
                if score[pos_out] < 0 or (score_i - score[pos_out]) > EXCHANGE_SCREEN * sigma2:
                    break
                c = outside[int(pos_out)]
                trial = sorted([*(x for x in cols_in if x != cols_in[i]), c])
                if frozenset(trial) in visited:
                    continue
                try:
                    fit_new = fitter.els(
                        trial, initial_errors=eps_now, start=fit.start_for_added_terms(), **els_options
                    )
                except (RankDeficientError, FloatingPointError, np.linalg.LinAlgError):
                    continue  # an exchange that cannot be estimated is not made
                if not fit_new.rss < fit.rss * (1.0 - 1e-9) or (best is not None and fit_new.rss >= best[0].rss):
                    continue
                sig_new = tester(fit_new)
                pos = int(np.flatnonzero(fit_new.cols == c)[0])
                if sig_new.significant[pos]:
                    best = (fit_new, sig_new, cols_in[i], c, pos)
        return best

    while True:
        fit = fitter.els(active, initial_errors=eps, start=prev, **loose)
        total_iter += fit.iterations
        eps = fit.prediction_errors
        has_noise = bool(fitter.noise_mask[fit.cols].any()) if fit.k else False
        loose_fit = has_noise and not fit.is_precise(tol)
        # a loosely converged fit is screened with the cheap fixed-regressor statistics; every
        # decision that is kept is re-taken below on a precise fit with the full statistics
        sig = tester(fit, precise=not loose_fit)
        cand = removable(fit, sig)
        if loose_fit and removal != "least" and cand.size:
            # remove now what is clearly insignificant; borderline terms wait for a precise fit
            cand = cand[sig.distance[cand] <= -DECISION_MARGIN]
        drop = choose(sig, cand, fit)
        if loose_fit and (drop.size == 0 or np.any(sig.distance[drop] > -DECISION_MARGIN)):
            fit = fitter.els(active, initial_errors=eps, **els_options)
            total_iter += fit.iterations
            eps = fit.prediction_errors
            sig = tester(fit)
            cand = removable(fit, sig)
            drop = choose(sig, cand, fit)
        if pem_margin > 0 and has_noise and borderline_for_pem(fitter, fit, sig, forced_set, pem_margin):
            fitter.use_pem = True
            try:
                pem = fitter.els(active, start=fit, **els_options)
            except (RankDeficientError, FloatingPointError, np.linalg.LinAlgError):
                # the prediction-error fit cannot be formed here (e.g. a rank-deficient gradient):
                # the selection stays with ELS, and the rule is not tried again
                fitter.use_pem = False
                pem_margin = 0.0
            else:
                n_handover += 1
                fit = pem
                total_iter += fit.iterations
                eps = fit.prediction_errors
                sig = tester(fit)
                cand = removable(fit, sig)
                drop = choose(sig, cand, fit)
        if step == 0:
            first_fit = fit
        fits_seen.append([int(c) for c in fit.cols])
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
                    HistoryStep(
                        step=step,
                        action="add",
                        added=[names[j]],
                        statistic=float(sig_aug.statistic[pos]),
                        statistic_name=sig_aug.statistic_name,
                        n_terms=len(active),
                        els_iterations=int(fit_aug.iterations),
                    )
                )
                eps = fit_aug.prediction_errors
                prev = fit_aug
                continue
        if drop.size == 0 and exchange == "final":
            got = try_exchange(fit, eps)
            if got is not None:
                fit_new, sig_new, j, c, pos = got
                total_iter += fit_new.iterations
                n_exchanges += 1
                active = [int(x) for x in fit_new.cols]
                for action, term in (("remove", j), ("add", c)):
                    step += 1
                    history.append(
                        HistoryStep(
                            step=step,
                            action=action,
                            removed=[names[term]] if action == "remove" else [],
                            added=[names[term]] if action == "add" else [],
                            statistic=float(sig_new.statistic[pos]) if action == "add" else None,
                            statistic_name=sig_new.statistic_name,
                            n_terms=len(active) - (action == "remove"),
                            els_iterations=int(fit_new.iterations) if action == "add" else 0,
                        )
                    )
                eps = fit_new.prediction_errors
                prev = fit_new
                continue
        if drop.size == 0:
            break
        step += 1
        cols = fit.cols
        removed = [int(cols[i]) for i in drop]
        keep = [int(c) for c in cols if int(c) not in removed]
        jt = joint_of.get(id(sig))
        history.append(
            HistoryStep(
                step=step,
                action="remove",
                removed=[names[c] for c in removed],
                statistic=[float(sig.statistic[i]) for i in drop],
                statistic_name=sig.statistic_name,
                n_terms=len(keep),
                els_iterations=int(fit.iterations),
                joint=None if jt is None else jt.to_dict(),
            )
        )
        active = keep
        prev = fit
        if not active:
            emptied = True
            break
    if emptied:
        fit = fitter.ls([])
        sig = tester(fit)
    return EliminationOutcome(fit, sig, history, total_iter, step, emptied, first_fit, fits_seen, n_handover > 0)


def run_backward(
    method: str,
    design: Design,
    opts: OptionParser,
    make_tester: TesterFactory,
    *,
    alpha: float,
    forced: list[int],
    seed: Any,
    cache: Any = None,
    preselect_default: str = "auto",
) -> SelectionResult:
    """Run the backward-elimination pipeline for one method.

    1. Parse the shared options (``correction``, ``removal``, ``reentry``, ``preselect``,
       ``min_rows_per_term``, ``preselect_criterion``, ``step_tol``, estimation options); the
       method's own options must be read by ``make_tester``.
    2. Decide whether the full candidate set can be fitted reliably; if not (``preselect="auto"``:
       fewer than ``min_rows_per_term`` rows per candidate, rank-deficient regressors, or a
       rank-deficient full fit), warn and pre-select with FROLS.
    3. Backward elimination (:func:`backward_elimination`).
    4. Fallback when everything was removed (constant-only model, with a warning), and the result.

    Parameters
    ----------
    method : str
        Name recorded in the result.
    design : Design
        Candidate terms and data.
    opts : OptionParser
        Method options.
    make_tester : callable
        ``make_tester(fitter, m, correction) -> tester``; ``m`` is the number of candidates open to
        selection.  The tester may carry an ``info()`` method whose dict goes into ``info.details``.
    alpha : float
        Significance level.
    forced : list of int
        Columns always kept.
    seed : any
        Recorded in the result.
    cache : FitCache, optional
        Cold fits shared with other calls.
    preselect_default : {"auto", "always", "never"}
        Default of the ``preselect`` option (``"always"`` for the ``frols+…`` methods).

    Returns
    -------
    SelectionResult
    """
    correction = opts.get("correction", "bonferroni", choices=CORRECTIONS_STEP_DOWN)
    removal = opts.get("removal", REMOVALS[0], choices=REMOVALS)
    reentry = opts.get("reentry", "final", choices=("final", "step", "never"))
    preselect = opts.get("preselect", preselect_default, choices=("auto", "always", "never"))
    min_rows = opts.get("min_rows_per_term", 10.0, kind=float)
    pre_criterion = opts.get("preselect_criterion", "bic", choices=("bic", "aic", "ftest", "err"))
    pre_max = opts.get("preselect_max_terms", None)
    step_tol = opts.get("step_tol", None)
    if step_tol is not None:
        step_tol = float(step_tol)
    exchange = opts.get("exchange", "final", choices=("final", "never"))
    pem_margin = opts.get("pem_margin", PEM_DECISION_MARGIN, kind=float)
    if not pem_margin >= 0:
        raise ParameterError(f"pem_margin must be >= 0, got {pem_margin}")
    record_path = bool(opts.get("record_path", False, choices=(False, True)))
    els_kw = opts.els()
    fitter = opts.fitter(design, els_kw, cache)
    m = design.p - len(forced)
    tester = make_tester(fitter, m, correction)
    if correction == "holm":
        tester = StepDownTester(tester, alpha, m, forced)
    opts.finish()
    step_kw = dict(els_kw, warn=False)
    warn_list: list[str] = []
    history: list[HistoryStep] = []
    reason = needs_preselection(fitter, min_rows) if preselect == "auto" else None
    start = list(range(design.p))
    preselected: list[int] | None = None

    def do_preselect(why: str | None) -> list[int]:
        if why is not None:
            msg = (
                f"{method}: {why}; the full model cannot be fitted reliably, "
                "so FROLS pre-selects the candidates"
            )
            warnings.warn(msg, SelectionWarning, stacklevel=4)
            warn_list.append(msg)
        pre = frols_preselect(
            fitter,
            forced,
            criterion=pre_criterion,
            max_terms=pre_max,
            min_rows_per_term=min_rows,
            els_options=els_kw,
        )
        history.append(
            HistoryStep(
                step=0,
                action="preselect",
                added=[fitter.names[c] for c in pre],
                statistic=None,
                statistic_name=f"frols_{pre_criterion}",
                n_terms=len(pre),
                els_iterations=0,
            )
        )
        return pre

    if preselect == "always" or reason is not None:
        preselected = do_preselect(reason)
        start = preselected
    elimination = dict(
        tester=tester, forced=forced, removal=removal, els_options=step_kw, step_tol=step_tol, reentry=reentry,
        level=tester.level, pem_margin=pem_margin, exchange=exchange,
    )
    forced_set = {int(f) for f in forced}
    while True:
        try:
            outcome = backward_elimination(fitter, start, **elimination)
            break
        except RankDeficientError as exc:
            if preselect == "auto" and preselected is None:
                preselected = do_preselect(f"the full model is rank deficient ({exc})")
                start = preselected
                continue
            # the pre-selection's rank test (FROLS: 1e-10 of a column's norm, in the order of entry) is looser than
            # the prediction-error fit's (Cholesky pivots of 1e-7 in column order): a term the fit names as dependent
            # on the others leaves the start (measured: a 1 kHz servo position, 1,000 samples, a cubic set —
            # u(n-1)*z(n-1)*z(n-3) beside u(n-3)*z(n-1)*z(n-3), u(n-2)^2*z(n-3), u(n-2)^2*z(n-1))
            bad = dependent_column(exc, start, fitter.names, forced_set)
            if bad is None or len(start) <= 1:
                raise
            start = [c for c in start if c != bad]
            msg = f"{method}: {fitter.names[bad]!r} left the starting model ({exc})"
            warnings.warn(msg, SelectionWarning, stacklevel=4)
            warn_list.append(msg)
    history.extend(outcome.history)
    fit = outcome.fit
    if outcome.start_fit is not None and not outcome.emptied:
        msg = collapse_warning(method, outcome.start_fit, fit, fitter.design.target, alpha)
        if msg is not None:
            warnings.warn(msg, SelectionWarning, stacklevel=4)
            warn_list.append(msg)
    if outcome.emptied:
        final_cols = fallback_model(fitter, forced, method, warn_list)
        fit = fitter.els(final_cols, initial_errors=None, **els_kw)
        sig = tester(fit)
    else:
        sig = outcome.significance
        if not fit.converged:
            n_it = len(fit.changes)
            why = f"stalled after {n_it}" if n_it < els_kw["max_iter"] else f"did not converge in {n_it}"
            warnings.warn(
                f"{method}: extended least squares of the final model {why} "
                f"iterations (last relative residual change {fit.changes[-1]:.2e} >= tol {els_kw['tol']:g})",
                ConvergenceWarning,
                stacklevel=4,
            )
    details: dict[str, Any] = {
        "correction": correction,
        "per_term_alpha": getattr(tester, "level", alpha),
        "n_tested": m,
        "removal": removal,
        "reentry": reentry,
        "preselected": None if preselected is None else [fitter.names[c] for c in preselected],
        "els_iterations_total": int(outcome.els_iterations),
        "steps": outcome.steps,
        "pem_margin": pem_margin,
        "exchange": exchange,
        "pem_handover": bool(outcome.pem_handover),
        "seed": seed if isinstance(seed, int | None) else str(seed),
    }
    details.update(tester.info() if hasattr(tester, "info") else {})
    info = SelectionInfo(alpha=alpha, warnings=warn_list, details=details)
    result = finish_result(method, fitter, fit, sig, history, info)
    if record_path:
        result.path = [*outcome.path, *continue_path(fitter, fit, forced, step_kw)]
    return result


FREE_RUN_CONTINUATION_MAX = 60
"""Past the significance stop, models of at most this many terms lose the term whose removal hurts the free
run on the selection data least; larger ones the term of smallest |θ|/se (each candidate removal costs a
refit and a free run)."""


def continue_path(
    fitter: SubsetFitter, fit: SubModelFit, forced: Sequence[int], els_options: dict[str, Any]
) -> list[list[int]]:
    """The models below a final one, one term fewer at a time, down to one term.

    Used to extend an elimination path past the significance stop for selection by free-run fit
    (``select="free_run"``): significance at large N keeps every term the data support, and the model that
    simulates best may be smaller.  Each step removes the free process term (noise terms, which do not act
    in the free run, and forced terms stay) without which the refitted model's free
    run (measured initial state) on the selection data — the data the method ran on, never the validation
    data — has the smallest error (a diverging free run counts as ∞); above
    :data:`FREE_RUN_CONTINUATION_MAX` terms, the term of smallest |θ|/se (the fit's own standard errors).
    """
    from ..metrics import free_run_band, leaves_band
    from ..recursion import free_run_record

    design = fitter.design
    band = free_run_band([r.z for r in design.records])
    start = design.max_lag

    def sim_error(f: SubModelFit) -> float:
        terms = [design.terms[c] for c in f.cols]
        total = 0.0
        for r in design.records:
            with np.errstate(all="ignore"):
                y = free_run_record(terms, f.theta, r, start)[start:]
            if leaves_band(y, band) is not None:
                return np.inf
            e = r.z[start:] - y
            total += float(e @ e)
        return total

    forced_set = {int(f) for f in forced}
    noise = fitter.noise_mask
    out: list[list[int]] = []
    prev = fit
    while True:
        # noise terms do not act in the free run: they stay (the method judged them), process terms go
        free = [i for i, c in enumerate(prev.cols) if int(c) not in forced_set and not noise[int(c)]]
        if len(free) <= (0 if forced_set else 1):
            break
        if not free:
            break
        best: tuple[float, SubModelFit] | None = None
        if prev.k <= FREE_RUN_CONTINUATION_MAX:
            for i in free:
                cols = [int(c) for c in prev.cols if int(c) != int(prev.cols[i])]
                try:
                    trial = fitter.els(cols, initial_errors=prev.prediction_errors, start=prev, **els_options)
                except (RankDeficientError, np.linalg.LinAlgError):
                    continue
                err = sim_error(trial)
                if best is None or err < best[0]:
                    best = (err, trial)
        if best is None:
            with np.errstate(divide="ignore", invalid="ignore"):
                z = np.abs(prev.theta) / prev.std_errors()
            z = np.nan_to_num(z, nan=0.0, posinf=np.inf)
            i = min(free, key=lambda j: z[j])
            cols = [int(c) for c in prev.cols if int(c) != int(prev.cols[i])]
            try:
                best = (np.nan, fitter.els(cols, initial_errors=prev.prediction_errors, start=prev, **els_options))
            except (RankDeficientError, np.linalg.LinAlgError):
                break
        prev = best[1]
        out.append([int(c) for c in prev.cols])
    return out


def finish_result(
    method: str,
    fitter: SubsetFitter,
    fit: SubModelFit,
    sig: Significance,
    history: list[HistoryStep],
    info: SelectionInfo,
) -> SelectionResult:
    """Build the :class:`SelectionResult` (terms in candidate order) from a final sub-model fit.

    The typed fields of ``info`` that describe the final estimate (``method``, ``estimator``,
    ``els_iterations``, ``pem_iterations``, ``els_converged``) are filled in here from it.
    """
    order = np.argsort(fit.cols, kind="stable")
    if np.any(order != np.arange(order.size)):
        raise AssertionError("sub-model columns must be sorted")  # the driver keeps them sorted
    stats_ = {"order": sig.order, **sig.extra}
    result = fit.to_result(fitter)
    info.method = method
    info.estimator = result.estimator
    info.els_iterations = int(result.iterations)
    info.pem_iterations = int(result.pem_iterations)
    info.els_converged = bool(result.converged)
    return SelectionResult(
        method,
        fit.cols.copy(),
        result,
        sig.std_errors,
        sig.ci_low,
        sig.ci_high,
        history,
        info,
        stats_,
        sig.interval,
        sig.replicates,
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

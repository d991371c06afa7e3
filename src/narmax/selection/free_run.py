"""Selection validated by simulation: keep the model on the method's path whose free run fits validation data best.

``select_structure(design, method, select="free_run", validation=..., holdout=...)`` runs the method with
``record_path=True``: it records the nested models it visits — the elimination path (continued past the
significance stop by removing the least significant term one at a time), the forward path of FROLS (its
first k terms for k up to max(40, 2 × the selected size)), the models stepwise regression passes through.
Every model on the path is estimated on the selection data (the method's own one-step estimator; with
``estimator="simulation"`` re-estimated by simulation error first) and scored by its free-run RMSE on the
validation records, each free run started from an estimated initial state
(:func:`narmax.estimation.estimate_initial_state`, as every reported figure is).  A free run that is not
finite or leaves the bounded band (:func:`narmax.metrics.free_run_band`) counts as diverged and is never
chosen.

**Parsimony.**  Among the bounded models, the smallest (in process terms: noise terms do not act in the
free run) whose free-run RMSE is within ``parsimony`` (default 2 %) of the best is kept (ties: the lower
RMSE).  A standard error of a free-run RMSE is not
available (the errors are strongly autocorrelated), so the tolerance is relative and documented instead.

**Validation data.**  ``validation`` records when given (the ``--validation`` file, the ``--split`` part);
otherwise blocked cross-validation (:func:`blocked_folds`, ``folds`` = :data:`DEFAULT_FOLDS` blocks): the
method runs on all identification data, every path model is fitted on each fold's training records (the
record without one contiguous block) and its free run scored on the block, the squared errors pooled over
the blocks; a model diverging on any block is diverged.  With ``holdout`` the last ``holdout`` fraction of
every identification record is held out instead: the method runs on the first parts and the path is scored
on the held-out parts.  The chosen model is always re-estimated on the whole design, its intervals are t
intervals of that estimate (``interval="t"``).

**Noise terms.**  The chosen process structure takes the significance choice's noise terms when that model
simulates within the parsimony tolerance (the free run cannot judge noise terms).  Noise terms are then
judged where they act, by one-step prediction: the chosen model and its process part are fitted on each
fold's training data and their one-step prediction errors pooled over the held-out data (the start-up of
the error recursion left out of both); when the noise terms do not lower that RMSE — their error
recursion amplifies instead of whitening the errors of data they were not fitted to, as aliased products
of a held input with e(n−k) do — the model is returned without them (``details["noise_check"]``).

**Simulation check** (``estimator="auto"``).  The chosen model is also estimated by simulation error on the
same training data and scored the same way; when that beats the one-step estimate by more than the
parsimony tolerance (and diverges nowhere), the model is returned re-estimated by simulation error.

This is the paper's Sec. VII cross-validated percent fit, generalised from the scale grid to a method's path.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..data import Record
from ..errors import DataError, NarmaxError, ParameterError
from ..estimation import SubsetFitter
from ..estimation.error_filter import spectral_radius
from ..estimation.lstsq import lstsq_qr
from ..estimation.pem import burn_in_rows
from ..estimation.simulation import estimate_initial_state, simulation_fit
from ..metrics import free_run_band, leaves_band, vaf
from ..recursion import free_run_record, one_step_record
from ..regressors import Design
from ..terms import Lagged, Term
from .elimination import finish_result
from .results import SelectionResult, SelectionWarning
from .ttest import t_test_significance

__all__ = [
    "SELECT",
    "DEFAULT_HOLDOUT",
    "DEFAULT_FOLDS",
    "DEFAULT_VALIDATION",
    "PARSIMONY",
    "MIN_HOLDOUT_SAMPLES",
    "PathScore",
    "unstable_linear_recursion",
    "returns_from_edges",
    "check_select",
    "check_holdout",
    "holdout_split",
    "check_folds",
    "blocked_folds",
    "holdout_possible",
    "has_input_term",
    "score_free_run",
    "choose_on_path",
    "free_run_selection",
]

SELECT = ("significance", "free_run")
"""Selection rules: the method's own significance decisions, or the free-run fit on validation data."""

DEFAULT_HOLDOUT = 0.25
"""Fraction of every identification record held out for scoring when no validation data is given."""

PARSIMONY = 0.02
"""Relative free-run RMSE tolerance of the parsimony rule (the smallest model within 2 % of the best)."""

DEFAULT_FOLDS = 4
"""Blocks of the blocked cross-validation when no validation data and no hold-out fraction is given."""

DEFAULT_VALIDATION = "blocked"
"""What free-run selection scores on without validation data: ``"blocked"`` cross-validation
(:data:`DEFAULT_FOLDS` blocks) or the ``"holdout"`` (:data:`DEFAULT_HOLDOUT`)."""

MIN_HOLDOUT_SAMPLES = 200
"""``select="auto"`` of the estimator uses the free run only when every held-out part has at least
max(MIN_HOLDOUT_SAMPLES, 20 × the largest lag) samples."""


def check_select(select: str) -> str:
    """Validate a ``select`` value (one of :data:`SELECT`)."""
    if not isinstance(select, str) or select not in SELECT:
        raise ParameterError(f"select must be one of {', '.join(SELECT)}; got {select!r}")
    return select


def check_holdout(holdout: float) -> float:
    """Validate a hold-out fraction: a number strictly between 0 and 1."""
    if isinstance(holdout, bool) or not isinstance(holdout, int | float | np.integer | np.floating):
        raise ParameterError(f"holdout must be a fraction in (0, 1); got {holdout!r}")
    h = float(holdout)
    if not (0.0 < h < 1.0):
        raise ParameterError(f"holdout must be a fraction in (0, 1); got {holdout!r}")
    return h


def holdout_possible(records: Sequence[Record], holdout: float, max_lag: int) -> bool:
    """Whether every record's held-out part has at least max(MIN_HOLDOUT_SAMPLES, 20·max_lag) samples."""
    need = max(MIN_HOLDOUT_SAMPLES, 20 * max_lag)
    return all(r.n_samples - _cut(r.n_samples, holdout) >= need for r in records)


def _cut(n: int, holdout: float) -> int:
    return int(round(n * (1.0 - holdout)))


def holdout_split(records: Sequence[Record], holdout: float, max_lag: int) -> tuple[list[Record], list[Record]]:
    """First ``1 − holdout`` and last ``holdout`` of every record.

    Raises
    ------
    DataError
        If a part does not leave at least 2 samples after the ``max_lag`` warm-up.
    """
    h = check_holdout(holdout)
    first, last = [], []
    for i, r in enumerate(records):
        cut = _cut(r.n_samples, h)
        which = "the data" if len(records) == 1 else f"record {i + 1} of {len(records)}"
        for part, n in (("identification part", cut), ("held-out part", r.n_samples - cut)):
            if n < max_lag + 2:
                raise DataError(f"holding out {h:g} of {which} ({r.n_samples} samples) leaves a {part} of {n} "
                                f"sample(s); the candidate set reaches back {max_lag}, so it needs at least "
                                f"{max_lag + 2}")
        first.append(r.slice(0, cut))
        last.append(r.slice(cut))
    return first, last


def check_folds(folds: int) -> int:
    """Validate a number of cross-validation blocks: an int >= 2."""
    if isinstance(folds, bool) or not isinstance(folds, int | np.integer) or int(folds) < 2:
        raise ParameterError(f"folds must be an int >= 2; got {folds!r}")
    return int(folds)


def blocked_folds(records: Sequence[Record], folds: int, max_lag: int) -> list[tuple[list[Record], list[Record]]]:
    """Blocked cross-validation: fold k holds out the k-th of ``folds`` contiguous blocks of every record.

    The training part of fold k is every record without its k-th block: the samples before and after the
    block become separate records (no sample of one is a lag of the other), pieces not longer than
    ``max_lag`` + 1 samples are dropped.  The held-out part is the blocks themselves.

    Returns
    -------
    list of (train records, held-out records), one per fold

    Raises
    ------
    DataError
        If a block does not leave at least 2 samples after the ``max_lag`` warm-up.
    """
    k = check_folds(folds)
    out: list[tuple[list[Record], list[Record]]] = [([], []) for _ in range(k)]
    for i, r in enumerate(records):
        edges = _block_edges(r.n_samples, k)
        which = "the data" if len(records) == 1 else f"record {i + 1} of {len(records)}"
        for j in range(k):
            a, b = edges[j], edges[j + 1]
            if b - a < max_lag + 2:
                raise DataError(f"{k} cross-validation blocks of {which} ({r.n_samples} samples) are "
                                f"{b - a} sample(s) long; the candidate set reaches back {max_lag}, so each needs "
                                f"at least {max_lag + 2}")
            train, held = out[j]
            held.append(r.slice(a, b))
            for lo, hi in ((0, a), (b, r.n_samples)):
                if hi - lo > max_lag + 1:
                    train.append(r.slice(lo, hi))
    return out


def _block_edges(n: int, folds: int) -> list[int]:
    """First sample of each of ``folds`` contiguous blocks of ``n`` samples, and ``n``."""
    return [int(round(n * j / folds)) for j in range(folds + 1)]


@dataclass
class PathScore:
    """One model on the path and its free-run fit on the validation data.

    Attributes
    ----------
    cols : list of int
        Design columns.
    rmse : float
        Free-run RMSE (inf when diverged).
    vaf : float
        Free-run VAF in % (-inf when diverged).
    diverged : bool
        The free run was not finite or left the bounded band on some record.
    theta : ndarray
        The coefficients it was scored with.
    estimator : str
        Their estimator.
    n_process : int or None
        Process (non-noise) terms; None: all terms count.
    """

    cols: list[int]
    rmse: float
    vaf: float
    diverged: bool
    theta: np.ndarray
    estimator: str
    n_process: int | None = None

    @property
    def n_terms(self) -> int:
        """Model size."""
        return len(self.cols)

    @property
    def size(self) -> int:
        """Size counted by the parsimony rule: the process terms (noise terms do not act in the free run)."""
        return self.n_terms if self.n_process is None else self.n_process

    def to_dict(self) -> dict[str, Any]:
        """JSON form: ``n_terms``, ``n_process_terms``, ``free_run_rmse``, ``free_run_vaf`` (None when diverged),
        ``diverged``."""
        ok = not self.diverged
        return {"n_terms": self.n_terms, "n_process_terms": self.size,
                "free_run_rmse": float(self.rmse) if ok else None, "free_run_vaf": float(self.vaf) if ok else None,
                "diverged": bool(self.diverged)}


def _free_run_errors(terms, theta: np.ndarray, records: Sequence[Record], start: int,
                     band: tuple[float, float], edge: bool = False) -> tuple[np.ndarray, np.ndarray] | None:
    """Measured and simulated outputs from ``start`` on (records stacked), None when a free run diverges.

    ``edge``: the free run must also stay in the band when started from outside the measured range
    (:func:`_edge_starts_bounded`)."""
    z_all, y_all = [], []
    for r in records:
        try:
            x0, _ = estimate_initial_state(terms, theta, r, start)
            with np.errstate(all="ignore"):
                y = free_run_record(terms, theta, r, start, x0)[start:]
            if leaves_band(y, band) is not None or (edge and not _edge_starts_bounded(terms, theta, r, start, x0)):
                return None
        except (NarmaxError, FloatingPointError, OverflowError, np.linalg.LinAlgError):
            return None
        z_all.append(r.z[start:])
        y_all.append(y)
    return np.concatenate(z_all), np.concatenate(y_all)


EDGE_OFFSET = 0.5
"""In-sample scoring starts the free run of every model also from outside the measured output range, this many
ranges beyond its maximum and its minimum (every output lag there): :func:`_edge_starts_bounded`."""

INPUT_STRETCH = 1.5
"""In-sample scoring also drives every model with the record's input stretched by this factor about its mid-range
(:func:`_edge_starts_bounded`; 0 switches it off)."""


def _edge_starts_bounded(terms, theta: np.ndarray, record: Record, start: int, x0: np.ndarray) -> bool:
    """True when the free run on ``record`` stays in the band of its own output from both edge starts and when
    driven by the input stretched by :data:`INPUT_STRETCH`.

    A free run scored on the record the model was fitted to (records too short to hold data out) cannot show how
    the model behaves beyond the range it was fitted on, and that is where an unseen record takes it.  Measured on
    600 F-16 samples with the voltage input alone: the in-sample choice (21 terms, 72 % on its own record) had
    output lags with a root of modulus 2.6 held in by tanh[z(n-k)] terms within the range; beyond it the tanh
    terms saturate, and its free run on the validation record diverged at sample 22.  A model of a stable system
    returns to its forced response from a start :data:`EDGE_OFFSET` ranges beyond the measured extremes.  The wider
    input tests what the output starts cannot: on the first 300 Cascaded Tanks samples with a degree-3 set the
    choice without it followed its own record and gave −306 % on the validation record, whose pump voltage goes
    1.2 V below the segment's; with it 75.8 %.  Factor 2 would also reject the true model of a polynomial
    benchmark (``poly-b``, whose own free run diverges under an input twice as wide).
    """
    band = free_run_band([record.z])
    if x0.size:
        lo, hi = float(np.min(record.z)), float(np.max(record.z))
        span = hi - lo
        for level in (hi + EDGE_OFFSET * span, lo - EDGE_OFFSET * span):
            with np.errstate(all="ignore"):
                y = free_run_record(terms, theta, record, start, np.full(x0.shape, level))[start:]
            if leaves_band(y, band) is not None:
                return False
    if INPUT_STRETCH:
        centre = 0.5 * (np.min(record.u, axis=0) + np.max(record.u, axis=0))
        wider = Record(centre + INPUT_STRETCH * (record.u - centre), record.z)
        with np.errstate(all="ignore"):
            y = free_run_record(terms, theta, wider, start, x0)[start:]
        if leaves_band(y, band) is not None:
            return False
    return True


def score_free_run(terms, theta: np.ndarray, records: Sequence[Record], start: int) -> tuple[float, float, bool]:
    """Free-run RMSE and VAF of a model on ``records`` (initial state estimated), and whether it diverged.

    Parameters
    ----------
    terms : sequence of Term
        Model terms.
    theta : ndarray
        Coefficients.
    records : sequence of Record
        Validation records (the same coordinates as the design the model was fitted on).
    start : int
        First scored sample of every record (the candidate set's largest lag, the same for every model).

    Returns
    -------
    rmse, vaf : float
        Over all records' samples from ``start`` (inf / -inf when diverged).
    diverged : bool
    """
    out = _free_run_errors(terms, theta, records, start, free_run_band([r.z for r in records]))
    if out is None:
        return math.inf, -math.inf, True
    z, y = out
    e = z - y
    return float(np.sqrt(np.mean(e * e))), float(vaf(z, y)), False


def choose_on_path(
    scores: Sequence[PathScore], parsimony: float = PARSIMONY, in_sample: int | None = None
) -> int | None:
    """Index of the chosen model: the smallest bounded one within ``parsimony`` of the best RMSE (None if all diverge).

    Size is the number of process terms (:attr:`PathScore.size`); ties go to the lower RMSE, then to fewer terms.
    ``in_sample``: the scores are free runs on the identification records themselves, of that many samples; the
    model with the lowest n·log(RMSE²) + size·log(n) is chosen instead (BIC of the free-run error): an in-sample
    error falls with every term, and the 2 % rule is made for held-out data.  Measured on the 16 short records of
    ``benchmarks/bench_in_sample_choice.py``: the same or a smaller choice, the same or better validation fit
    (FROLS on 300 F-16 samples 28 → 24 terms, 86.2 → 86.9 %); it does not save the 22-term cubic choice on 256
    Cascaded Tanks samples that diverges on the validation record.
    """
    ok = [i for i, s in enumerate(scores) if not s.diverged and math.isfinite(s.rmse)]
    if not ok:
        return None
    if in_sample is not None and in_sample > 1:
        n = float(in_sample)

        def bic(i: int) -> float:
            return n * math.log(max(scores[i].rmse, 1e-300) ** 2) + scores[i].size * math.log(n)

        return min(ok, key=lambda i: (bic(i), scores[i].size, scores[i].n_terms))
    best = min(scores[i].rmse for i in ok)
    near = [i for i in ok if scores[i].rmse <= best * (1.0 + parsimony)]
    return min(near, key=lambda i: (scores[i].size, scores[i].rmse, scores[i].n_terms))


def unstable_linear_recursion(design: Design, cols: Sequence[int], theta: np.ndarray) -> bool:
    """True when the model's free run is a linear recursion in the output (every process term with the output is a
    plain lag z(n−k)) whose polynomial 1 − Σ a_k q⁻ᵏ has a root outside the unit circle.

    Such a free run grows without bound on any record long enough, however well it follows a short one: on 300 F-16
    samples with one input the in-sample choice was an ARX model with a root of modulus 1.0044, 75 % on its own
    record and a free run to 2·10⁶ on the 4,096-sample validation record.  Models with other output terms are judged
    by their free run alone.
    """
    cols = [int(c) for c in cols]
    for c in cols:
        term = design.terms[c]
        if design.noise_mask[c] or "z" not in term.signals:
            continue
        f = term.factors
        if len(f) != 1 or not isinstance(f[0][0], Lagged) or f[0][1] != 1:
            return False
    return spectral_radius(design, np.asarray(cols, dtype=int), np.asarray(theta, dtype=float), "z") > 1.0


def returns_from_edges(design: Design, cols: Sequence[int], theta: np.ndarray) -> bool:
    """True when the model's free run on the records of ``design`` stays bounded as an in-sample score requires:
    from the estimated initial state, from the edge starts and with the wider input (:func:`_edge_starts_bounded`)."""
    terms = [design.terms[int(c)] for c in cols]
    band = free_run_band([r.z for r in design.records])
    return _free_run_errors(terms, np.asarray(theta, dtype=float), design.records, design.max_lag, band,
                            edge=True) is not None


def has_input_term(design: Design, cols: Sequence[int]) -> bool:
    """True when one of the terms involves an input (or the candidate set has no input terms at all)."""
    def with_input(c: int) -> bool:
        return any(sig.startswith("u") for sig in design.terms[c].signals)
    return any(with_input(c) for c in cols) or not any(with_input(c) for c in range(design.p))


def _simulates(design: Design, scores: Sequence[PathScore], i: int | None) -> bool:
    """True when model ``i`` is bounded, depends on an input, and simulates better than the scoring data's mean."""
    return i is not None and not scores[i].diverged and scores[i].vaf > 0.0 and has_input_term(design, scores[i].cols)


def _is_linear(term: Term) -> bool:
    """The constant or a single lagged signal to the first power."""
    return term.is_constant or (len(term.factors) == 1 and isinstance(term.factors[0][0], Lagged)
                                and term.factors[0][1] == 1)


def _linear_parts(design: Design, path: Sequence[Sequence[int]]) -> list[list[int]]:
    """The distinct linear parts (:func:`_is_linear` terms) of the path models that are not path models, with an
    input term, largest first."""
    have = {tuple(sorted(int(c) for c in cols)) for cols in path}
    out: list[list[int]] = []
    for cols in sorted(path, key=len, reverse=True):
        lin = sorted(int(c) for c in cols if _is_linear(design.terms[int(c)]))
        if lin and tuple(lin) not in have and has_input_term(design, lin):
            have.add(tuple(lin))
            out.append(lin)
    return out


def _forward_models(forward: Callable[..., SelectionResult], design: Design, options: dict[str, Any], cache: Any,
                    have: set[tuple[int, ...]]) -> list[list[int]]:
    """The models of FROLS' forward path on ``design`` and their linear parts, less those in ``have`` (none when
    FROLS fails on the data)."""
    kw = {k: options[k] for k in ("max_iter", "tol", "residuals", "estimator") if k in options}
    if kw.get("estimator") == "simulation":
        kw["estimator"] = "auto"  # the path is scored with the one-step estimates, as the method's own path
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            res = forward(design, cache=cache, record_path=True, **kw)
    except (NarmaxError, np.linalg.LinAlgError, FloatingPointError):
        return []
    models = [sorted(int(c) for c in cols) for cols in res.path if len(cols)]
    out: list[list[int]] = []
    seen = set(have)
    for cols in [*models, *_linear_parts(design, models)]:
        if tuple(cols) not in seen:
            seen.add(tuple(cols))
            out.append(cols)
    return out


def _simulation_estimate(design: Design, one_step, previous: tuple[list[int], np.ndarray] | None) -> np.ndarray:
    """Simulation-error estimate of a path model; starts: the one-step estimate, least squares, and the
    previous path model's simulation estimate on these columns (zero for new terms, so that a model one
    term larger than a bounded one starts from a bounded free run).  The initial state is estimated jointly."""
    cols = np.asarray(one_step.columns, dtype=int)
    terms = [design.terms[c] for c in cols]
    alternatives = []
    proc = np.flatnonzero(~design.noise_mask[cols])
    if proc.size:
        try:
            ls = lstsq_qr(design.matrix(None, cols[proc]), design.target)
            alt = np.zeros(cols.size)
            alt[proc] = ls.theta
            alternatives.append(alt)
        except (NarmaxError, np.linalg.LinAlgError):
            pass
    if previous is not None:
        where = {c: i for i, c in enumerate(previous[0])}
        alternatives.append(np.array([previous[1][where[int(c)]] if int(c) in where else 0.0 for c in cols]))
    try:
        cov = one_step.covariance()
    except (np.linalg.LinAlgError, ValueError):
        cov = None
    # the same estimate as the chosen model's final one (initial state estimated jointly); a model for which
    # that fails is scored with its one-step estimate (tried: falling back to the measured initial state
    # there admitted Cascaded Tanks models whose final re-estimate on all data diverges on the test record)
    res = simulation_fit(terms, design.records, one_step.theta, start=design.max_lag, initial="estimate",
                         start_covariance=cov, columns=cols, alternatives=alternatives)
    return np.asarray(res.theta, dtype=float)


def _check_validation(records: Sequence[Record], design: Design) -> list[Record]:
    out = []
    for i, r in enumerate(records):
        if not isinstance(r, Record):
            raise DataError(f"validation data must be Records; got {type(r).__name__}")
        if r.n_inputs != design.records[0].n_inputs:
            raise DataError(f"validation record {i + 1} has {r.n_inputs} input(s); the design has "
                            f"{design.records[0].n_inputs}")
        if r.n_samples < design.max_lag + 2:
            raise DataError(f"validation record {i + 1} has {r.n_samples} sample(s); the candidate set reaches back "
                            f"{design.max_lag} samples, so scoring a free run needs at least {design.max_lag + 2}")
        out.append(r)
    if not out:
        raise DataError("validation data is empty")
    return out


def free_run_selection(
    design: Design,
    method: str,
    run: Callable[..., SelectionResult],
    options: dict[str, Any],
    *,
    alpha: float,
    validation: Sequence[Record] | None,
    holdout: float | None,
    parsimony: float = PARSIMONY,
    folds: int | None = None,
    cache: Any = None,
    forward: Callable[..., SelectionResult] | None = None,
) -> SelectionResult:
    """Run ``method`` recording its path, score the path by free run, re-estimate the chosen model.

    Parameters
    ----------
    design : Design
        Candidate terms and identification records.
    method : str
        Method name (recorded).
    run : callable
        ``run(design, **options) -> SelectionResult`` of the method (options without ``record_path``).
    options : dict
        The method's options (estimation options ``max_iter``, ``tol``, ``residuals``, ``estimator`` read here).
    alpha : float
        Level of the reported intervals.
    validation : sequence of Record, optional
        Validation records; None: the identification records are cross-validated (:data:`DEFAULT_FOLDS`
        blocks) or, with ``holdout``, their last part held out.
    holdout : float, optional
        Hold-out fraction; given, the last ``holdout`` of every identification record is held out (also when
        ``validation`` is given: the validation records then stay independent of the selection).
    parsimony : float, default PARSIMONY
        Relative RMSE tolerance of the parsimony rule.
    folds : int, optional
        Blocked cross-validation on this many contiguous blocks of every identification record (the
        default, with :data:`DEFAULT_FOLDS`, when neither ``validation`` nor ``holdout`` is given; given with
        ``validation``, it is used instead of it).
    cache : FitCache, optional
        Cold fits shared with the method (used when the method runs on ``design`` itself).
    forward : callable, optional
        ``forward(design, **options) -> SelectionResult`` of the FROLS method (same level, seed and forced terms):
        when neither a model on the method's path nor its linear part simulates the scoring data, FROLS' forward
        path on the same selection data is scored too (``details["fallback"]["forward"]``).

    Returns
    -------
    SelectionResult
        The chosen model re-estimated on all of ``design``; ``info.details`` carries ``select``,
        ``validation``, ``holdout``, ``folds``, ``parsimony``, ``path`` (n_terms and free-run fit per visited
        model), ``chosen``, ``significance_terms`` and, under ``estimator="auto"``, ``simulation_check``.
    """
    if not (isinstance(parsimony, int | float) and math.isfinite(parsimony) and parsimony >= 0):
        raise ParameterError(f"parsimony must be a number >= 0; got {parsimony!r}")
    if holdout is not None and folds is not None:
        raise ParameterError("give either holdout or folds, not both")
    h, k = None, None
    in_sample: int | None = None
    if holdout is not None or (validation is None and folds is None and DEFAULT_VALIDATION == "holdout"):
        h = check_holdout(DEFAULT_HOLDOUT if holdout is None else holdout)
        first, held = holdout_split(design.records, h, design.max_lag)
        sel_design = Design(design.terms, first, max_lag=design.max_lag)
        fold_list = [(sel_design, held)]
        band = free_run_band([r.z for r in held])
        source = "holdout"
    elif folds is not None or validation is None:
        k = check_folds(DEFAULT_FOLDS if folds is None else folds)
        sel_design = design
        fold_list = [(Design(design.terms, tr, max_lag=design.max_lag), he)
                     for tr, he in blocked_folds(design.records, k, design.max_lag)]
        band = free_run_band([r.z for r in design.records])
        source = "blocked"
    else:
        val = _check_validation(list(validation), design)
        sel_design = design
        fold_list = [(design, val)]
        band = free_run_band([r.z for r in val])
        source = "validation"
        if len(val) == len(design.records) and all(
                v.n_samples == r.n_samples and np.array_equal(v.z, r.z) and np.array_equal(v.u, r.u)
                for v, r in zip(val, design.records, strict=True)):
            # scored on the identification records themselves (the estimator's rule for records too short to hold
            # out): the choice is penalised for size (choose_on_path)
            in_sample = sum(r.n_samples - design.max_lag for r in val)
    # scored on the identification records themselves: a model must also come back from outside their range
    edge = in_sample is not None
    estimator = options.get("estimator", "auto")
    one_step = "auto" if estimator == "simulation" else estimator
    run_opts = dict(options, record_path=True)
    if estimator == "simulation":
        run_opts["estimator"] = one_step
    res = run(sel_design, cache=cache if sel_design is design else None, **run_opts)
    els_kw = {"max_iter": int(options.get("max_iter", 50)), "tol": float(options.get("tol", 1e-6))}
    residuals = options.get("residuals", "regression")
    fitters = [SubsetFitter(d, residuals, estimator=one_step, cache=cache if d is design else None)
               for d, _ in fold_list]
    sig_cols = sorted(int(c) for c in res.selected)
    sig_noise = {c for c in sig_cols if design.noise_mask[c]}
    path: list[list[int]] = []
    seen: set[tuple[int, ...]] = set()
    for cols in [*res.path, sig_cols]:
        key = tuple(sorted(int(c) for c in cols))
        if key and key not in seen:
            seen.add(key)
            path.append(list(key))
    start = design.max_lag
    scored: dict[tuple[int, ...], PathScore] = {}
    # per fold: bounded simulation estimates, for warm starts (smallest first: nested paths)
    estimates: list[list[tuple[set[int], list[int], np.ndarray]]] = [[] for _ in fold_list]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for cols in sorted(path, key=len):
            s = _score_on_folds(design, fold_list, fitters, cols, start, band, els_kw,
                                estimates if estimator == "simulation" else None, edge=edge)
            if s is not None:
                scored[tuple(cols)] = s
    scores = [scored[tuple(c)] for c in path if tuple(c) in scored]
    chosen = choose_on_path(scores, parsimony, in_sample)
    warn_list = list(res.info.warnings)

    def warn(msg: str) -> None:
        warnings.warn(msg, SelectionWarning, stacklevel=5)
        warn_list.append(msg)

    def score_off_path(variant: list[int]) -> PathScore | None:
        """The score of a model that may not be on the path (scored the same way; fresh warm starts)."""
        if tuple(variant) in scored:
            return scored[tuple(variant)]
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return _score_on_folds(design, fold_list, fitters, variant, start, band, els_kw,
                                   [[] for _ in fold_list] if estimator == "simulation" else None, edge=edge)

    fallback = None
    if method != "none" and not _simulates(design, scores, chosen):  # "none": the whole set, as asked
        # every path model with an input diverged, or the best one is an autonomous recursion or no better than
        # the mean (measured: a 256-sample Cascaded Tanks record with a degree-3 polynomial set, whose cubic
        # terms diverge on the validation record, returned z(n) = 0.079·z(n−1)², VAF 0 %): the linear parts of the
        # path models extrapolate without the nonlinear terms' blow-up, so they are scored as well
        linear = _linear_parts(design, path)
        extra = [sc for sc in (score_off_path(v) for v in linear) if sc is not None]
        pool = scores + extra
        pick = choose_on_path(pool, parsimony, in_sample)
        taken = _simulates(design, pool, pick)
        fallback = {"linear_models": len(linear), "scored": len(extra), "taken": bool(taken), "forward": None}
        from_forward = False
        scored_all = pool
        if not taken and forward is not None:
            # the method's own significance path can hold no model that simulates: on 300 F-16 samples with one
            # input channel, backward elimination, the t test and stepwise removed every input term early (their
            # one-step criterion is met by noise terms carrying the output's dynamics; best free-run VAF 1.8 %),
            # while FROLS' forward path, ordered by what each term explains of the output, holds input models
            # (76 %).  That path and its linear parts are scored the same way.
            extra_fwd = _forward_models(forward, sel_design, options, cache if sel_design is design else None,
                                        {tuple(sc.cols) for sc in pool})
            more = [sc for sc in (score_off_path(v) for v in extra_fwd) if sc is not None]
            pool_fwd = scored_all = pool + more
            pick_fwd = choose_on_path(pool_fwd, parsimony, in_sample)
            fallback["forward"] = {"models": len(extra_fwd), "scored": len(more)}
            if _simulates(design, pool_fwd, pick_fwd):
                pool, pick, taken, from_forward = pool_fwd, pick_fwd, True, True
                fallback["taken"] = True
        if taken:
            scores, chosen = pool, pick
        fallback["terms"] = [design.term_names[c] for c in pool[pick].cols] if taken else None
        scoring = ("identification data (in-sample)" if in_sample is not None
                   else "validation data" if source == "validation" else "held-out data")
        if taken:
            what = "a model of the FROLS forward path" if from_forward else "the linear part of a path model"
            msg = (f"{method}: no model on the path simulates the {scoring} (those with an input diverge or fit "
                   f"worse than its mean); returning {what}, free-run VAF {pool[pick].vaf:.1f} %")
            warn(msg)
        else:
            best = max((sc.vaf for sc in scored_all if not sc.diverged), default=-math.inf)
            also = ", nor a model of the FROLS forward path" if fallback["forward"] is not None else ""
            msg = (f"{method}: no model on the path (nor its linear part{also}) simulates the {scoring} better than "
                   f"its mean (best free-run VAF {best:.1f} %); the record may be too short for the candidate set, or "
                   "the set may not extrapolate to the scoring data")
            warn(msg)
    if chosen is None:
        msg = (f"{method}: the free run of every model on the path diverges on the validation data; "
               "returning the significance choice")
        warn(msg)
        cols = sig_cols
    else:
        cols = sorted(scores[chosen].cols)

    noise_swap = None
    if chosen is not None and sig_noise:
        # the free run cannot judge noise terms (they vanish in it), so a path model without the method's noise
        # terms can win by a free-run difference that is noise: the chosen process structure takes the
        # significance choice's noise terms instead when that model simulates within the parsimony tolerance
        variant = sorted({c for c in cols if not design.noise_mask[c]} | sig_noise)
        if variant != cols:
            alt = score_off_path(variant)
            ok = alt is not None and not alt.diverged and alt.rmse <= scores[chosen].rmse * (1.0 + parsimony)
            noise_swap = {"terms": [design.term_names[c] for c in variant],
                          "free_run_rmse": None if alt is None or alt.diverged else float(alt.rmse), "kept": bool(ok)}
            if ok:
                scores.append(alt)
                chosen = len(scores) - 1
                cols = variant
    noise_check = None
    if chosen is not None and design.noise_mask[cols].any():
        pieces = _one_step_pieces(design.records, source, fold_list, k, h)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            noise_check = _noise_check(design, pieces, fitters, cols, start, els_kw)
        if noise_check is not None and not noise_check["kept"]:
            proc = [c for c in cols if not design.noise_mask[c]]
            alt = score_off_path(proc)
            if alt is None or alt.diverged:
                noise_check["kept"] = True  # the process part alone does not simulate: keep the model as chosen
            else:
                scores.append(alt)
                chosen = len(scores) - 1
                cols = proc
    details = dict(res.info.details)
    details.update({
        "select": "free_run",
        "validation": source,
        "path_criterion": "bic" if in_sample is not None else "parsimony",
        "holdout": h,
        "folds": k,
        "validation_samples": int(sum(r.n_samples for _, held in fold_list for r in held)),
        "scored_from_sample": int(start),
        "parsimony": float(parsimony),
        "path_estimator": scores[0].estimator if scores else None,
        "path": [s.to_dict() for s in scores],
        "chosen": chosen,
        "significance_terms": [design.term_names[c] for c in sig_cols],
        "noise_terms": noise_swap,
        "noise_check": noise_check,
        "fallback": fallback,
    })
    if estimator == "auto" and chosen is not None:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            sim = _score_on_folds(design, fold_list, fitters, cols, start, band, els_kw,
                                  [[] for _ in fold_list], require_simulation=True, edge=edge)
        one = scores[chosen]
        # kept only when clearly better: by more than the parsimony tolerance (the one-step estimate keeps its
        # method's intervals and statistics)
        keep = sim is not None and not sim.diverged and sim.rmse < one.rmse * (1.0 - parsimony)
        details["simulation_check"] = {
            "one_step_rmse": float(one.rmse),
            "simulation_rmse": None if sim is None or sim.diverged else float(sim.rmse),
            "kept": bool(keep),
        }
    res.info.details = details
    res.info.warnings = warn_list
    if sel_design is design and cols == sig_cols and _own_fit_simulates(design, res.fit, source, fold_list,
                                                                          scores, chosen, start, parsimony, estimator):
        res.path = [s.cols for s in scores]
        return res
    full = SubsetFitter(design, residuals, estimator=one_step, cache=cache)
    fit = full.els(cols, **els_kw)
    sig = t_test_significance(fit, alpha, alpha, full, "els")
    out = finish_result(method, full, fit, sig, res.history, res.info)
    out.path = [s.cols for s in scores]
    return out


def _own_fit_simulates(design: Design, fit: Any, source: str, fold_list, scores: Sequence[PathScore],
                       chosen: int | None, start: int, parsimony: float, estimator: str) -> bool:
    """Whether the method's own estimate of the chosen model may be returned: it simulates the scoring records within
    the parsimony tolerance of the estimate that was scored (checked where the scoring records are one set of
    validation records; elsewhere True).

    The path is scored with a fresh fitter's estimates, the method's own fit can be another estimate of the same
    terms (measured: stepwise on 600 F-16 samples, whose prediction-error fit kept the input terms at zero beside a
    noise model that predicts one step ahead without them: free-run VAF 1.1 % on the validation record, where the
    scored estimate of the same five terms had 77.8 %).
    """
    if source != "validation" or chosen is None or estimator == "simulation":
        return True
    terms = [design.terms[int(c)] for c in fit.columns]
    rmse, _vaf, diverged = score_free_run(terms, np.asarray(fit.theta), fold_list[0][1], start)
    return not diverged and rmse <= scores[chosen].rmse * (1.0 + parsimony)


def _score_on_folds(
    design: Design,
    fold_list: Sequence[tuple[Design, Sequence[Record]]],
    fitters: Sequence[SubsetFitter],
    cols: list[int],
    start: int,
    band: tuple[float, float],
    els_kw: dict[str, Any],
    estimates: list[list[tuple[set[int], list[int], np.ndarray]]] | None,
    require_simulation: bool = False,
    edge: bool = False,
) -> PathScore | None:
    """Free-run score of the model ``cols`` pooled over the folds: fitted on each fold's design, simulated on
    its held-out records (squared errors summed over all folds).  ``estimates`` (per fold) switches on the
    simulation-error re-estimate with warm starts; ``require_simulation``: None when one fails.  None when
    a one-step fit fails."""
    z_all, y_all = [], []
    how, theta0, fcols0 = "", None, None
    diverged = False
    for f, ((fd, held), fitter) in enumerate(zip(fold_list, fitters, strict=True)):
        try:
            fit = fitter.els(cols, warn=False, **els_kw)
        except (NarmaxError, np.linalg.LinAlgError):
            return None
        terms = [design.terms[c] for c in fit.cols]
        theta, est = fit.theta, fit.estimator
        fcols = [int(c) for c in fit.cols]
        if estimates is not None:
            subs = [e for e in estimates[f] if e[0] <= set(fcols)]
            previous = max(subs, key=lambda e: len(e[0]))[1:] if subs else None
            try:
                theta = _simulation_estimate(fd, fitter.result(fit), previous)
                est = "simulation"
            except (NarmaxError, np.linalg.LinAlgError):
                if require_simulation:
                    return None
                # scored with the one-step estimate (whose free run then usually diverges)
        if f == 0:
            theta0, fcols0, how = np.asarray(theta), fcols, est
        elif est != how:
            how = "mixed"
        # the estimate on all the data (validation records, in-sample scores) is the one returned: a linear output
        # recursion with a root outside the unit circle is not (a fold's estimate is only scored on its block)
        unstable = fd is design and unstable_linear_recursion(design, fcols, theta)
        out = None if unstable else _free_run_errors(terms, theta, held, start, band, edge)
        if out is None:
            diverged = True
            break
        if est == "simulation" and estimates is not None:
            estimates[f].append((set(fcols), fcols, np.asarray(theta)))
        z_all.append(out[0])
        y_all.append(out[1])
    n_proc = int(np.sum(~design.noise_mask[np.asarray(fcols0, dtype=int)]))
    if diverged:
        return PathScore(fcols0, math.inf, -math.inf, True, theta0, how, n_proc)
    z, y = np.concatenate(z_all), np.concatenate(y_all)
    e = z - y
    return PathScore(fcols0, float(np.sqrt(np.mean(e * e))), float(vaf(z, y)), False, theta0, how, n_proc)


def _one_step_pieces(
    records: Sequence[Record], source: str, fold_list: Sequence[tuple[Design, Sequence[Record]]],
    folds: int | None, holdout: float | None,
) -> list[list[tuple[Record, int | None]]]:
    """Per fold, the records the one-step check runs the error recursion on and the first sample it scores.

    A held-out block or part is scored inside its own record from the block's first sample on, so that the
    error recursion has run over the measured data before it (one-step prediction may use every past
    measurement) instead of starting from zero pre-sample errors at the block; the first block of a record,
    which has no past, is not scored.  Validation records are scored from the recursion's start-up on
    (``None``: the burn-in of :func:`_noise_check`).
    """
    if source == "blocked":
        out: list[list[tuple[Record, int | None]]] = [[] for _ in range(int(folds))]
        for r in records:
            edges = _block_edges(r.n_samples, folds)
            for j in range(1, folds):
                out[j].append((r.slice(0, edges[j + 1]), edges[j]))
        return out
    if source == "holdout":
        return [[(r, _cut(r.n_samples, holdout)) for r in records]]
    return [[(r, None) for r in held] for _, held in fold_list]


def _noise_check(
    design: Design,
    pieces: Sequence[Sequence[tuple[Record, int | None]]],
    fitters: Sequence[SubsetFitter],
    cols: list[int],
    start: int,
    els_kw: dict[str, Any],
) -> dict[str, Any] | None:
    """Whether the noise terms of ``cols`` lower the pooled one-step prediction RMSE on the held-out data.

    The model and its process part are fitted on each fold's training data and score the same samples of
    that fold's ``pieces`` (:func:`_one_step_pieces`; a piece without a first sample leaves out the error
    recursion's start-up, :meth:`NarmaxModel.one_step_burn_in` of the fold's model, at most a fifth of the
    record).  None when a fit fails or there are no process terms to compare with.
    """
    proc = [c for c in cols if not design.noise_mask[c]]
    if not proc:
        return None
    sums = {"with": 0.0, "without": 0.0}
    count = 0
    for fold_pieces, fitter in zip(pieces, fitters, strict=True):
        if not fold_pieces:
            continue
        try:
            fits = {"with": fitter.els(cols, warn=False, **els_kw), "without": fitter.els(proc, warn=False, **els_kw)}
        except (NarmaxError, np.linalg.LinAlgError):
            return None
        rho = spectral_radius(design, fits["with"].cols, fits["with"].theta, "e")
        burn = 0 if rho == 0.0 else burn_in_rows(rho)
        for r, first in fold_pieces:
            if first is None:
                first = start + min(burn, (r.n_samples - start) // 5)
            first = max(int(first), start)
            for name, fit in fits.items():
                with np.errstate(all="ignore"):
                    _, e = one_step_record([design.terms[c] for c in fit.cols], fit.theta, r, start)
                tail = e[first:]
                sums[name] += float(tail @ tail) if np.all(np.isfinite(tail)) else math.inf
            count += r.n_samples - first
    if count == 0:
        return None
    rmse = {name: math.sqrt(v / count) if math.isfinite(v) else math.inf for name, v in sums.items()}
    return {"terms": [design.term_names[c] for c in cols if design.noise_mask[c]],
            "one_step_rmse": rmse["with"], "one_step_rmse_without": rmse["without"],
            "kept": bool(rmse["with"] < rmse["without"])}

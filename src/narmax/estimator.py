"""A scikit-learn-style estimator: candidate set + structure detection + ELS in one object."""

from __future__ import annotations

import inspect
import json
import time
import warnings
from typing import Any

import numpy as np

from .candidates import CandidateSet, count_spec, parse_spec
from .data import Record, as_records, as_signal
from .errors import DataError, ParameterError
from .estimation import check_alpha, check_initial
from .estimation.redundancy import redundant_candidates
from .limits import check_design
from .metrics import vaf
from .model import NarmaxModel
from .regressors import Design
from .selection import SelectionResult, SelectionWarning, method_names, select_structure
from .selection.free_run import (
    DEFAULT_FOLDS,
    DEFAULT_HOLDOUT,
    DEFAULT_VALIDATION,
    check_folds,
    check_holdout,
    has_input_term,
    holdout_possible,
    returns_from_edges,
)
from .terms import Term

__all__ = ["NarmaxRegressor", "fit_result_dict", "OPERATING_POINTS", "OFFSET_DOMINANCE", "SELECT_RULES",
           "operating_point"]

OPERATING_POINTS = ("auto", "mean", "none")
"""Values of ``NarmaxRegressor(operating_point=...)`` / ``narmax fit --operating-point``."""

SELECT_RULES = ("auto", "significance", "free_run")
"""Values of ``NarmaxRegressor(select=...)`` (``narmax fit --select``, with ``free-run`` for ``free_run``)."""

OFFSET_DOMINANCE = 0.5
"""``operating_point="auto"`` centres a signal whose |mean| exceeds this many standard deviations."""


def operating_point(records: list[Record], rule: str) -> tuple[np.ndarray, float]:
    """Per-input offsets and the output offset that ``rule`` takes out of the identification records.

    ``"none"``: zeros.  ``"mean"``: the sample means (over all records).  ``"auto"``: the mean of every
    signal (each input channel, the output) whose offset dominates it, |mean| > OFFSET_DOMINANCE · std;
    zero for the others.  Why not always the mean: a polynomial structure depends on the coordinates
    ((u + c)² = u² + 2cu + c²), and on a record that is zero-mean by design the sample mean is only
    O(1/√N) off zero — centring it *creates* a constant term (gain × mean) and, through products with z,
    linear terms the system does not have.

    Parameters
    ----------
    records : list of Record
        Identification records.
    rule : {"auto", "mean", "none"}
        The rule.

    Returns
    -------
    input_offsets : ndarray, shape (n_inputs,)
    output_offset : float
    """
    if rule not in OPERATING_POINTS:
        raise ParameterError(
            f"The 'operating_point' parameter of NarmaxRegressor must be one of {', '.join(OPERATING_POINTS)}; "
            f"got {rule!r}"
        )
    m = records[0].n_inputs
    if rule == "none":
        return np.zeros(m), 0.0
    u = np.vstack([r.u for r in records])
    z = np.concatenate([r.z for r in records])
    mu, mz = u.mean(axis=0), float(z.mean())
    if rule == "mean":
        return mu, mz
    keep_u = np.abs(mu) > OFFSET_DOMINANCE * u.std(axis=0)
    keep_z = abs(mz) > OFFSET_DOMINANCE * float(z.std())
    return np.where(keep_u, mu, 0.0), (mz if keep_z else 0.0)


class NarmaxRegressor:
    """NARMAX identification with structure detection, in the manner of a scikit-learn estimator.

    Parameters
    ----------
    candidates : str or sequence of str/Term, default "additive:nu=4,nz=4,ne=4,basis=tanh"
        Candidate-set spec (contract §2) or an explicit term list.
    method : str, default "bootstrap"
        Structure-detection method: ``bootstrap``, ``ttest``, ``stepwise``, ``frols``,
        ``frols+bootstrap`` or ``none`` (estimate the whole candidate set).
    alpha : float, default 0.05
        Significance level γ of the tests and intervals.
    n_bootstrap : int, default 100
        Bootstrap replicates B.
    seed : int, default 0
        Seed of every random draw.
    forced : sequence of str, default ()
        Terms that structure detection must keep.
    max_iter : int, default 50
        ELS iteration limit.
    tol : float, default 1e-6
        ELS convergence tolerance on the relative change of the prediction errors.
    method_options : dict, optional
        Extra options passed to the method (e.g. ``{"estimator": "simulation"}``: decisions on one-step
        fits, the returned model re-estimated by simulation error; see :mod:`narmax.estimation.switch`).
    operating_point : {"auto", "mean", "none"}, default "auto"
        Offsets taken out of the data before identification (:func:`operating_point`): ``"auto"`` centres
        each signal whose offset dominates it (|mean| > 0.5 std), ``"mean"`` every signal, ``"none"``
        none.  The model stores them and takes and returns data in the user's units.
    select : {"auto", "significance", "free_run"}, default "auto"
        Which model structure detection returns (:mod:`narmax.selection.free_run`): the method's own
        significance choice, or the model on the method's path whose free run (estimated initial state)
        fits validation data best — the ``validation`` records of :meth:`fit`, else blocked cross-validation
        of the identification records (``folds`` contiguous blocks, each simulated by the model fitted on
        the rest), or with ``holdout`` their last part; the chosen structure is then re-estimated on all of
        them.  ``"auto"``: ``free_run`` when validation records are given or every held-out block has at
        least max(200, 20 × the largest lag) samples, else ``significance``.  Under free-run selection the
        default estimator (``"auto"``) re-estimates the chosen model by simulation error when that
        estimate simulates the held-out data better (``docs/selection.md``).
    holdout : float, optional
        Score the free runs on the last ``holdout`` of every identification record instead (given
        explicitly it is used even when validation records are, which then stay independent).
    folds : int, optional
        Blocks of the blocked cross-validation (default 4 without validation records and ``holdout``;
        given explicitly it is used even when validation records are, which then stay independent).

    Attributes
    ----------
    model_ : NarmaxModel
        The identified model.
    selection_ : SelectionResult
        Details of the structure detection (history, intervals, ELS iterations).
    candidates_ : CandidateSet
    stability_ : Stability
        Whether the model's free run on the identification input stays bounded
        (:meth:`NarmaxModel.stability`; also in ``model_.info["stability"]``).
    n_samples_ : int
    elapsed_s_ : float

    Examples
    --------
    >>> est = NarmaxRegressor(candidates="poly:nu=2,nz=2,ne=0,degree=2,umin=1", method="ttest")
    >>> est.fit(u, z).model_.equation()  # doctest: +SKIP
    """

    def __init__(
        self,
        *,
        candidates: str | list = "additive:nu=4,nz=4,ne=4,basis=tanh",
        method: str = "bootstrap",
        alpha: float = 0.05,
        n_bootstrap: int = 100,
        seed: int = 0,
        forced: tuple = (),
        max_iter: int = 50,
        tol: float = 1e-6,
        method_options: dict | None = None,
        operating_point: str = "auto",
        select: str = "auto",
        holdout: float | None = None,
        folds: int | None = None,
    ) -> None:
        self.candidates = candidates
        self.method = method
        self.alpha = alpha
        self.n_bootstrap = n_bootstrap
        self.seed = seed
        self.forced = forced
        self.max_iter = max_iter
        self.tol = tol
        self.method_options = method_options
        self.operating_point = operating_point
        self.select = select
        self.holdout = holdout
        self.folds = folds

    # ------------------------------------------------------------------ sklearn protocol
    @classmethod
    def _param_names(cls) -> list[str]:
        sig = inspect.signature(cls.__init__)
        return [p for p in sig.parameters if p != "self"]

    def get_params(self, deep: bool = True) -> dict[str, Any]:
        """Parameters of this estimator (scikit-learn protocol)."""
        return {name: getattr(self, name) for name in self._param_names()}

    def set_params(self, **params: Any) -> NarmaxRegressor:
        """Set parameters (scikit-learn protocol); returns self."""
        valid = self._param_names()
        for key, value in params.items():
            if key not in valid:
                raise ParameterError(f"invalid parameter {key!r} for NarmaxRegressor (valid: {', '.join(valid)})")
            setattr(self, key, value)
        return self

    def __repr__(self) -> str:
        args = ", ".join(f"{k}={v!r}" for k, v in self.get_params().items())
        return f"NarmaxRegressor({args})"

    # ------------------------------------------------------------------ validation
    def _validate(self, n_inputs: int) -> CandidateSet:
        check_alpha(self.alpha, "The 'alpha' parameter of NarmaxRegressor")
        if not isinstance(self.n_bootstrap, int | np.integer) or self.n_bootstrap < 1:
            raise ParameterError(
                f"The 'n_bootstrap' parameter of NarmaxRegressor must be a positive int; got {self.n_bootstrap!r}"
            )
        if self.method not in method_names():
            raise ParameterError(
                f"The 'method' parameter of NarmaxRegressor must be one of {', '.join(method_names())}; "
                f"got {self.method!r}"
            )
        if not isinstance(self.max_iter, int | np.integer) or self.max_iter < 1:
            raise ParameterError(
                f"The 'max_iter' parameter of NarmaxRegressor must be an int >= 1; got {self.max_iter!r}"
            )
        if not (isinstance(self.tol, float | int) and self.tol > 0):
            raise ParameterError(f"The 'tol' parameter of NarmaxRegressor must be a positive float; got {self.tol!r}")
        if isinstance(self.candidates, CandidateSet):
            return self.candidates
        if isinstance(self.candidates, str):
            return parse_spec(self.candidates, n_inputs)
        terms = [t if isinstance(t, Term) else Term.parse(t) for t in self.candidates]
        return parse_spec("terms:" + ";".join(str(t) for t in terms), n_inputs)

    @staticmethod
    def _records(X, y) -> list[Record]:
        if y is None:
            if not isinstance(X, Record | list | tuple):
                raise DataError("the output y is missing: call fit(u, z) with the measured output, or fit(records)")
            return as_records(X)
        u = as_signal(X, "input")
        z = as_signal(y, "output")
        if u.ndim == 1:
            u = u[:, None]
        if u.shape[0] != z.shape[0]:
            raise DataError(f"inputs and output have different lengths ({u.shape[0]} vs {z.shape[0]} samples)")
        return [Record(u, z)]

    # ------------------------------------------------------------------ fit / predict
    def fit(self, X, y=None, *, validation=None) -> NarmaxRegressor:
        """Identify the model from data.

        Parameters
        ----------
        X : array (N,) or (N, m), Record, or list of Record
            Inputs (or whole records, then ``y`` is None).
        y : array (N,), optional
            Measured output.
        validation : Record or list of Record, optional
            Validation records for ``select="free_run"`` / ``"auto"`` (in the user's units).

        Returns
        -------
        self
        """
        t0 = time.perf_counter()
        records = self._records(X, y)
        _check_design_size(self.candidates, records)
        cset = self._validate(records[0].n_inputs)
        _check_lengths(records, cset.max_lag())
        if self.select not in SELECT_RULES:
            raise ParameterError(f"The 'select' parameter of NarmaxRegressor must be one of {', '.join(SELECT_RULES)}; "
                                 f"got {self.select!r}")
        if self.holdout is not None:
            check_holdout(self.holdout)
        if self.folds is not None:
            check_folds(self.folds)
            if self.holdout is not None:
                raise ParameterError("give NarmaxRegressor either holdout or folds, not both")
        val_records = None if validation is None else as_records(validation)
        for i, r in enumerate(val_records or []):
            if r.n_inputs != records[0].n_inputs:
                raise DataError(f"validation record {i + 1} has {r.n_inputs} input(s); the data has "
                                f"{records[0].n_inputs}")
            if r.n_samples < cset.max_lag() + 2:
                raise DataError(f"validation record {i + 1} has {r.n_samples} sample(s); the candidate set reaches "
                                f"back {cset.max_lag()} samples, so scoring a free run needs at least "
                                f"{cset.max_lag() + 2}")
        rule = self.select
        if rule == "auto":
            if self.holdout is not None:
                part = self.holdout
            elif self.folds is not None or DEFAULT_VALIDATION == "blocked":
                part = 1.0 / (DEFAULT_FOLDS if self.folds is None else self.folds)
            else:
                part = DEFAULT_HOLDOUT
            can = val_records is not None or holdout_possible(records, part, cset.max_lag())
            rule = "free_run" if can else "significance"
        u0, z0 = operating_point(records, self.operating_point)
        user_records = records
        if np.any(u0 != 0.0) or z0 != 0.0:
            records = [Record(r.u - u0, r.z - z0, r.fs, r.input_columns, r.output_column) for r in records]
            if val_records is not None:
                val_records = [Record(r.u - u0, r.z - z0, r.fs, r.input_columns, r.output_column) for r in val_records]
        select_kw: dict[str, Any] = {}
        if rule == "free_run":
            select_kw = {"select": "free_run", "validation": val_records, "holdout": self.holdout, "folds": self.folds}
        for r in records:
            for j in range(r.n_inputs):
                col = r.u[:, j]
                if np.ptp(col) == 0:
                    raise DataError(f"input column {r.input_columns[j]!r} is constant; it cannot excite the system")
        design = Design(cset.terms, records)
        forced_idx = []
        for f in self.forced:
            t = f if isinstance(f, Term) else Term.parse(f)
            if t not in cset.terms:
                raise ParameterError(f"forced term {str(t)!r} is not a candidate")
            forced_idx.append(cset.terms.index(t))
        options = dict(self.method_options or {})
        options.setdefault("max_iter", self.max_iter)
        options.setdefault("tol", self.tol)
        def select(**kw: Any) -> tuple[SelectionResult, NarmaxModel]:
            sel = select_structure(design, self.method, alpha=self.alpha, n_bootstrap=self.n_bootstrap,
                                   seed=self.seed, forced=forced_idx, **kw, **options)
            sel.info.details["select_requested"] = self.select
            model = self._build_model(design, sel, user_records)
            model.input_offsets = np.asarray(u0, dtype=float)
            model.output_offset = float(z0)
            return sel, model

        self.candidates_ = cset
        self.n_samples_ = int(sum(r.n_samples for r in records))
        # candidates that the data's scale makes numerical combinations of others (tanh[u] ≈ u for signals of
        # amplitude 10⁻⁴) are left out before the selection: the fit cannot tell them apart, and a joint test of
        # the pair cannot resolve their precise sum (measured: t test and bootstrap removed u(n-1) with
        # tanh[u(n-1)], then every term — a constant-only model)
        redundant = [r for r in redundant_candidates(design) if r.column not in set(forced_idx)]
        dropped_msg = None
        dropped = [design.term_names[r.column] for r in redundant]
        if redundant:
            gone = {r.column for r in redundant}
            kept_terms = [t for c, t in enumerate(design.terms) if c not in gone]
            dropped_msg = (f"{len(redundant)} candidate(s) left out as numerical combinations of the others on "
                           "these data: " + "; ".join(r.describe(design.term_names) for r in redundant[:3])
                           + ("; …" if len(redundant) > 3 else "")
                           + " — at this signal scale their basis is linear; give it a scale in the signal's units "
                           "(e.g. additive:…,su=S,sz=S,se=S) or run scale-search")
            forced_terms = [design.terms[c] for c in forced_idx]
            design = Design(kept_terms, records)
            forced_idx = [kept_terms.index(t) for t in forced_terms]
            warnings.warn(dropped_msg, SelectionWarning, stacklevel=2)
        sel, model = select(**select_kw)
        self.design_ = design
        stability = model.stability(user_records)
        driven = has_input_term(design, list(sel.selected))
        if self.select == "auto" and rule == "significance" and self.method != "none":
            # too short for held-out scoring: the method's path is also scored by the free run on the identification
            # records themselves (in-sample), and that choice is taken when it simulates them better than the
            # significance choice does.  Measured on 16 short measured and simulated records (300–600 F-16 samples,
            # 256 Cascaded Tanks samples, 400 Wiener–Hammerstein samples; bootstrap, t test, stepwise, FROLS), the
            # in-sample choice simulated the unseen validation record better in all 16 (median validation VAF 73 →
            # 91 %; stepwise on 600 F-16 samples 1.1 → 78.5 %, a 6-term Wiener–Hammerstein choice 57 → 99 %;
            # benchmarks/bench_in_sample_choice.py), and a significance choice whose free run diverges or has no
            # input term is replaced whenever the in-sample choice does not
            sel_in, model_in = select(select="free_run", validation=records)
            stability_in = model_in.stability(user_records)
            driven_in = has_input_term(design, list(sel_in.selected))
            if stability_in.bounded and (driven_in or not driven):
                vaf_sig = _in_sample_vaf(model, user_records) if stability.bounded else -np.inf
                vaf_in = _in_sample_vaf(model_in, user_records)
                fragile = (stability.bounded and driven and vaf_in <= vaf_sig
                           and not returns_from_edges(design, sel.fit.columns, sel.fit.theta)
                           and returns_from_edges(design, sel_in.fit.columns, sel_in.fit.theta))
                if not (stability.bounded and driven) or vaf_in > vaf_sig or fragile:
                    sel_in.info.details["validation"] = "identification"
                    if not stability.bounded:
                        why = "the significance choice's free run diverges on the identification data"
                    elif not driven:
                        why = "the significance choice has no input term"
                    elif fragile:
                        why = ("the significance choice's free run leaves the bounded band when started outside the "
                               "identification data's range or driven by a wider input")
                    else:
                        why = (f"the significance choice simulates the identification data with VAF {vaf_sig:.1f} %, "
                               f"the in-sample free-run choice with {vaf_in:.1f} %")
                    msg = (f"the data are too short for held-out scoring and {why}; the model was chosen on the "
                           "method's path by its free run on the identification data itself (in-sample)")
                    warnings.warn(msg, SelectionWarning, stacklevel=2)
                    sel_in.info.warnings = [*sel_in.info.warnings, msg]
                    sel_in.info.details["significance_in_sample_vaf"] = float(vaf_sig)
                    sel, model, stability = sel_in, model_in, stability_in
        if dropped_msg is not None:
            sel.info.warnings = [dropped_msg, *sel.info.warnings]
            sel.info.details["dropped_candidates"] = dropped
        self.selection_ = sel
        self.model_ = model
        self.stability_ = stability
        self.model_.info["stability"] = self.stability_.to_dict()
        self.elapsed_s_ = time.perf_counter() - t0
        return self

    def _build_model(self, design: Design, sel: SelectionResult, records: list[Record]) -> NarmaxModel:
        terms = [design.terms[i] for i in sel.selected]
        fit = sel.fit
        info = {
            "method": sel.method,
            "n_samples": int(sum(r.n_samples for r in records)),
            "els_iterations": int(fit.iterations),
            "els_converged": bool(fit.converged),
        }
        if sel.replicates is not None:
            info["n_bootstrap"] = int(np.asarray(sel.replicates).shape[1])
        return NarmaxModel(
            terms=terms,
            coefficients=fit.theta,
            std_errors=sel.std_errors,
            ci_low=sel.ci_low,
            ci_high=sel.ci_high,
            sigma2=fit.sigma2,
            dof=fit.dof,
            n_inputs=records[0].n_inputs,
            input_columns=records[0].input_columns,
            output_column=records[0].output_column,
            alpha=float(self.alpha),
            info=info,
            estimator=fit.estimator,
            interval=sel.interval,
            statistics=_term_statistics(sel),
        )

    def _check_fitted(self) -> NarmaxModel:
        if not hasattr(self, "model_"):
            raise ParameterError("this NarmaxRegressor is not fitted yet; call fit first")
        return self.model_

    def predict(self, X, y=None, *, mode: str = "free_run", initial: str = "estimate") -> np.ndarray:
        """Predicted output: free-run simulation (default) or one-step-ahead (needs measured ``y``).

        Parameters
        ----------
        X : array or Record(s)
            Inputs.
        y : array, optional
            Measured output: the initial state of the free run is fitted to it (or taken from it), and
            one-step prediction needs it.  Without ``y`` the free run starts at the operating point.
        mode : {"free_run", "one_step"}
            Which prediction to return.
        initial : {"measured", "estimate"}, default "estimate"
            Initial state of the free run (:meth:`NarmaxModel.simulate`); ignored without ``y``.
        """
        model = self._check_fitted()
        if mode not in ("free_run", "one_step"):
            raise ParameterError(f"mode must be 'free_run' or 'one_step'; got {mode!r}")
        check_initial(initial, "The 'initial' argument of NarmaxRegressor.predict")
        if y is None and not isinstance(X, Record | list):
            if mode == "one_step":
                raise ParameterError("one-step prediction needs the measured output y")
            u = as_signal(X, "input")
            y = np.full(u.shape[0], model.output_offset)
            initial = "measured"
        records = self._records(X, y)
        return model.simulate(records, initial=initial) if mode == "free_run" else model.predict(records)

    def score(self, X, y=None, *, initial: str = "estimate") -> float:
        """Free-run variance accounted for, as a fraction (1 = perfect).

        Parameters
        ----------
        X : array or Record(s)
            Inputs (or whole records, then ``y`` is None).
        y : array, optional
            Measured output.
        initial : {"measured", "estimate"}, default "estimate"
            Initial state of the free run (:meth:`NarmaxModel.simulate`).
        """
        check_initial(initial, "The 'initial' argument of NarmaxRegressor.score")
        records = self._records(X, y)
        sim = self._check_fitted().simulate(records, initial=initial)
        return vaf(np.concatenate([r.z for r in records]), sim) / 100.0


def fit_result_dict(
    est: NarmaxRegressor,
    records: list[Record],
    validation: list[Record] | None = None,
    *,
    elapsed_s: float | None = None,
    initial: str = "estimate",
) -> dict[str, Any]:
    """The ``narmax fit`` JSON (contract §4) of a fitted estimator.

    Parameters
    ----------
    est : NarmaxRegressor
        A fitted estimator.
    records : list of Record
        The identification records (for the ``fit`` figures).
    validation : list of Record, optional
        Validation records (for ``validation_fit``).
    elapsed_s : float, optional
        Wall time to report (default the estimator's own fit time).
    initial : {"measured", "estimate"}, default "estimate"
        Initial state of the free runs of ``fit`` and ``validation_fit``.

    Returns
    -------
    dict
    """
    check_initial(initial)
    model = est._check_fitted()
    sel = est.selection_
    out: dict[str, Any] = {
        "method": sel.method,
        "select": sel.info.details.get("select", "significance"),
        "alpha": float(est.alpha),
        "n_bootstrap": int(est.n_bootstrap),
        "seed": est.seed,
        "inputs": list(model.input_columns),
        "output": model.output_column,
        "n_samples": est.n_samples_,
        "n_records": len(records),
        "candidates_spec": est.candidates_.spec,
        "candidates": est.candidates_.texts,
        "terms": model.term_names,
        "coefficients": [float(c) for c in model.coefficients],
        "std_errors": [float(c) for c in model.std_errors],
        "ci_low": [float(c) for c in model.ci_low],
        "ci_high": [float(c) for c in model.ci_high],
        "sigma2": float(model.sigma2),
        "dof": int(model.dof),
        "n_inputs": model.n_inputs,
        "els": {
            "iterations": int(sel.fit.iterations),
            "converged": bool(sel.fit.converged),
            # the final model's estimator: "ls" (no noise terms), "els", "pem" (Gauss–Newton prediction
            # error; then `iterations` counts ELS refits before it and `pem_iterations` its steps) or
            # "simulation" (then `iterations` counts Levenberg–Marquardt steps; `one_step_*` describe its start)
            "estimator": sel.fit.estimator,
            "pem_iterations": int(sel.fit.pem_iterations),
            **({"one_step_estimator": sel.fit.start_estimator, "one_step_iterations": int(sel.fit.one_step_iterations),
                "initial": sel.fit.initial} if sel.fit.estimator == "simulation" else {}),
        },
        "input_offsets": [float(v) for v in model.input_offsets],
        "output_offset": float(model.output_offset),
        "interval": sel.interval,
        "statistics": model.to_dict()["statistics"],
        "equation": model.equation(),
        "fit": model.fit_metrics(records, initial=initial),
        "stability": model.stability(records).to_dict(),
        "history": [h.to_dict() for h in sel.history],
        "selection_info": {k: v for k, v in sel.info.to_dict().items() if _jsonable(v)},
        "elapsed_s": float(est.elapsed_s_ if elapsed_s is None else elapsed_s),
    }
    if sel.replicates is not None:
        # the bootstrap estimates of the kept terms (one list of B values per term, null for a failed replicate)
        out["bootstrap_replicates"] = {
            "terms": model.term_names,
            "estimator": sel.info.details.get("one_step_estimator", sel.fit.estimator),
            "values": [[None if not np.isfinite(x) else float(x) for x in row] for row in np.asarray(sel.replicates)],
        }
    if validation is not None:
        out["validation_fit"] = model.fit_metrics(validation, initial=initial)
    return out


def _in_sample_vaf(model: NarmaxModel, records: list[Record]) -> float:
    """The model's free-run VAF (%) on its own identification records (−inf when not finite)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        value = float(model.fit_metrics(records)["free_run_vaf"])
    return value if np.isfinite(value) else -np.inf


def _check_design_size(candidates: Any, records: list[Record]) -> None:
    """Refuse, before the candidate set is generated, a regressor matrix above the memory limit."""
    if isinstance(candidates, str):
        count, what = count_spec(candidates, records[0].n_inputs, check=False), f"candidate spec {candidates!r}"
    elif isinstance(candidates, CandidateSet | list | tuple):
        count, what = len(candidates), "the candidate set"
    else:
        return  # _validate reports it
    check_design(sum(r.n_samples for r in records), count, what)


def _check_lengths(records: list[Record], max_lag: int) -> None:
    """Refuse records not longer than the lags of the candidate set (numbered from 1)."""
    for i, r in enumerate(records):
        if r.n_samples <= max_lag:
            which = "the data" if len(records) == 1 else f"record {i + 1} of {len(records)}"
            raise DataError(f"{which} has {r.n_samples} sample(s); the candidate set reaches back {max_lag} samples, "
                            f"so it needs more than {max_lag}")


def _term_statistics(sel: SelectionResult) -> dict[str, np.ndarray]:
    """The per-term statistics of the selection worth keeping in the model (not the ordering key)."""
    return {k: np.asarray(v, dtype=float) for k, v in sel.statistics.items() if k != "order"}


def _jsonable(v: Any) -> bool:
    try:
        json.dumps(v)
    except (TypeError, ValueError):
        return False
    return True

"""The fitted NARMAX model: terms, coefficients, statistics, prediction, reports and JSON."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from .data import Record, as_records, input_names_for
from .errors import DataError, NarmaxError
from .estimation import ParameterStats, parameter_stats
from .estimation.simulation import INITIAL_WINDOW, check_initial, estimate_initial_state
from .metrics import Stability, correlation_tests, fit_report
from .recursion import free_run_record, one_step_record, output_lag
from .terms import Term, parse_terms

__all__ = ["NarmaxModel", "Prediction"]

FORMAT_VERSION = 1
"""Model JSON version.  Files of version 1 without ``estimator`` / ``interval`` / ``statistics`` (written
before those keys existed) still load: the interval kind is then inferred from the method."""

INTERVALS = ("t", "bootstrap_percentile")
"""Kinds of interval a model can carry: Student t (Eq. 12) or bootstrap percentile (Eq. 15)."""

_BOOTSTRAP_METHODS = ("bootstrap", "frols+bootstrap")


@dataclass
class Prediction:
    """Predicted outputs of one or more records (NaN during each record's warm-up before ``start``).

    Attributes
    ----------
    measured, one_step, free_run, errors : ndarray
        Measured output, one-step prediction, free run and one-step prediction errors, records concatenated.
    start : int
        First predicted sample of every record.
    initial : {"measured", "estimate"}
        How the free run's initial state was set.
    skipped : int
        Samples left out of every figure (the warm-up of all records).
    initial_samples : int
        Samples the initial states were fitted to (0 with ``initial="measured"`` or without output lags).
    one_step_scored : ndarray of bool, optional
        Samples the one-step figures are computed on (default: all predicted samples).  A model with
        noise terms starts its error recursion from zero pre-sample errors; through the inverse noise
        model that start-up transient rings for ⌈log 10⁻⁴ / log ρ⌉ samples (ρ: the largest root of the
        noise polynomial), which are left out of the one-step figures (at most a fifth of each record).
    """

    measured: np.ndarray
    one_step: np.ndarray
    free_run: np.ndarray
    errors: np.ndarray
    start: int
    initial: str = "measured"
    skipped: int = 0
    initial_samples: int = 0
    one_step_scored: np.ndarray | None = None

    def fit(self) -> dict[str, Any]:
        """The labelled percent-fit figures (contract §4) and how they were computed.

        Returns
        -------
        dict
            ``one_step_vaf``, ``free_run_vaf``, ``one_step_nrmse_fit``, ``free_run_nrmse_fit`` (percent), and
            ``initial`` (``"measured"`` / ``"estimate"``), ``skipped`` (samples left out: the warm-up),
            ``initial_samples`` (samples the free run's initial state was fitted to) and
            ``one_step_skipped`` (further samples left out of the one-step figures: the start-up of the
            error recursion of a model with noise terms).
        """
        # a NaN past the warm-up (or among the scored samples) is a recursion that diverged (inf − inf), not a
        # sample left out: it counts as diverged (−inf); ignoring it scored only the samples before the divergence
        # (the free run needs no such rule: it diverges through inf, which the figures already count)
        one_step = self.one_step
        with np.errstate(invalid="ignore"):
            if self.one_step_scored is not None:
                diverged = not np.all(np.isfinite(one_step[self.one_step_scored]))
            else:
                diverged = int(np.count_nonzero(np.isnan(one_step))) > int(self.skipped)
        if diverged:
            one_step = np.where(np.isnan(one_step), np.inf, one_step)
        extra = 0
        if self.one_step_scored is not None:
            one_step = np.where(self.one_step_scored, one_step, np.nan)
            extra = int(np.count_nonzero(~self.one_step_scored & ~np.isnan(self.one_step)))
        return {**fit_report(self.measured, one_step, self.free_run), "initial": self.initial,
                "skipped": int(self.skipped), "initial_samples": int(self.initial_samples), "one_step_skipped": extra}


@dataclass
class NarmaxModel:
    """A NARMAX model with its coefficient statistics.

    Parameters
    ----------
    terms : list of Term
        Model terms (the noise terms ``e(n-k)`` included).
    coefficients : ndarray
        θ, one per term.
    std_errors, ci_low, ci_high : ndarray, optional
        Standard errors and (1 − alpha) intervals (t-based, or bootstrap standard errors and
        percentile intervals when the model came from bootstrap detection: see ``interval``).
    sigma2 : float
        Prediction-error variance σ̂² (Eq. 10).
    dof : int
        Residual degrees of freedom.
    n_inputs : int
        Number of input channels.
    input_columns, output_column : names of the data columns the model was identified on.
    alpha : float
        Level of the intervals.
    info : dict
        Anything else worth keeping (ELS iterations, method, …); JSON-serialisable.
    estimator : {"ls", "els", "pem"}, optional
        The estimator that produced the coefficients (None: unknown, e.g. a model written by hand).
    interval : {"t", "bootstrap_percentile"}, default "t"
        Kind of ``std_errors`` / ``ci_low`` / ``ci_high``.  Student t statistics (t, p) are shown only
        for ``"t"``; a bootstrap model shows the bootstrap statistics of ``statistics`` instead.
    statistics : dict of str to ndarray, optional
        Per-term statistics of the structure detection (``boot_z``, ``asl``, ``t``, ``p_value`` …).
    input_offsets : ndarray, optional
        Operating point of the inputs, one value per channel (default zeros): the terms are in the
        deviations ``u − input_offsets``.
    output_offset : float, default 0.0
        Operating point of the output: the terms and the left-hand side are in ``z − output_offset``.
        Predictions, simulations and metrics take and return data in the user's units; the
        coefficients are those of the deviation variables.
    """

    terms: list[Term]
    coefficients: np.ndarray
    std_errors: np.ndarray | None = None
    ci_low: np.ndarray | None = None
    ci_high: np.ndarray | None = None
    sigma2: float = float("nan")
    dof: int = 0
    n_inputs: int = 1
    input_columns: tuple[str, ...] = ()
    output_column: str = "z"
    alpha: float = 0.05
    info: dict[str, Any] = field(default_factory=dict)
    estimator: str | None = None
    interval: str = "t"
    statistics: dict[str, np.ndarray] | None = None
    input_offsets: np.ndarray | None = None
    output_offset: float = 0.0

    def __post_init__(self) -> None:
        self.terms = parse_terms(self.terms)
        self.coefficients = _real_vector(self.coefficients, "coefficients")
        if self.coefficients.shape[0] != len(self.terms):
            raise NarmaxError(f"{len(self.terms)} terms but {self.coefficients.shape[0]} coefficients")
        for name in ("std_errors", "ci_low", "ci_high"):
            v = getattr(self, name)
            if v is not None:
                v = _real_vector(v, name)
                if v.shape != self.coefficients.shape:
                    raise NarmaxError(f"{name} has {v.shape[0]} entries for {len(self.terms)} terms")
                setattr(self, name, v)
        if self.interval not in INTERVALS:
            raise NarmaxError(f"interval must be one of {', '.join(INTERVALS)}; got {self.interval!r}")
        if self.statistics is not None:
            stats_ = {}
            for name, v in self.statistics.items():
                v = np.array([np.nan if x is None else x for x in v], dtype=float)
                if v.shape != self.coefficients.shape:
                    raise NarmaxError(f"statistic {name!r} has {v.shape[0]} entries for {len(self.terms)} terms")
                stats_[str(name)] = v
            self.statistics = stats_
        allowed = set(input_names_for(self.n_inputs)) | {"z", "e"}
        for t in self.terms:
            if t.signals - allowed:
                raise NarmaxError(f"term {str(t)!r} does not fit a model with {self.n_inputs} input(s)")
        if not self.input_columns:
            self.input_columns = tuple(input_names_for(self.n_inputs))
        self.input_columns = tuple(self.input_columns)
        offsets = np.zeros(self.n_inputs) if self.input_offsets is None else np.asarray(
            self.input_offsets, dtype=float).reshape(-1)
        if offsets.shape != (self.n_inputs,) or not np.all(np.isfinite(offsets)):
            raise NarmaxError(f"input_offsets must be {self.n_inputs} finite value(s); got {self.input_offsets!r}")
        self.input_offsets = offsets
        self.output_offset = float(self.output_offset)
        if not np.isfinite(self.output_offset):
            raise NarmaxError(f"output_offset must be finite; got {self.output_offset!r}")

    # ------------------------------------------------------------------ basic properties
    @property
    def term_names(self) -> list[str]:
        """Canonical text of the terms."""
        return [str(t) for t in self.terms]

    @property
    def max_lag(self) -> int:
        """Largest lag over the terms (the warm-up length of prediction and simulation)."""
        return max((t.max_lag() for t in self.terms), default=0)

    @property
    def n_terms(self) -> int:
        return len(self.terms)

    def coefficient(self, term: str | Term) -> float:
        """Coefficient of one term (by text or Term)."""
        t = term if isinstance(term, Term) else Term.parse(term)
        try:
            return float(self.coefficients[self.terms.index(t)])
        except ValueError:
            raise NarmaxError(f"term {str(t)!r} is not in the model") from None

    def stats(self) -> ParameterStats | None:
        """t statistics of the coefficients from the standard errors.

        None without standard errors, and for bootstrap models (``interval="bootstrap_percentile"``):
        Student t p values of bootstrap standard errors are not what the selection tested; see
        :attr:`statistics` for the bootstrap statistics it computed.
        """
        if self.std_errors is None or self.dof <= 0 or self.interval != "t":
            return None
        return parameter_stats(self.coefficients, np.diag(self.std_errors**2), self.dof, self.alpha)

    # ------------------------------------------------------------------ prediction
    @property
    def output_lag(self) -> int:
        """Largest output lag: the length of the free run's initial state (0: the model has none)."""
        return output_lag(self.terms)

    @property
    def has_operating_point(self) -> bool:
        """True when the model is written in deviations from a non-zero operating point."""
        return bool(self.output_offset != 0.0 or np.any(self.input_offsets != 0.0))

    def _records(self, data, start: int | None = None) -> list[Record]:
        records = as_records(data)
        first = self.max_lag if start is None else int(start)
        if first < self.max_lag:
            raise DataError(f"start {first} is before the model's largest lag {self.max_lag}")
        for r in records:
            if r.n_inputs != self.n_inputs:
                raise DataError(f"model has {self.n_inputs} input(s), data has {r.n_inputs}")
            if r.n_samples <= first:
                what = f"the model's lag {self.max_lag}" if start is None else f"the first predicted sample {first}"
                raise DataError(f"record of {r.n_samples} samples is not longer than {what}")
        return records

    def _centred(self, records: list[Record]) -> list[Record]:
        """The records in the model's deviation variables (themselves without an operating point)."""
        if not self.has_operating_point:
            return records
        return [Record(r.u - self.input_offsets, r.z - self.output_offset, r.fs, r.input_columns, r.output_column)
                for r in records]

    def predict(self, data, *, start: int | None = None) -> np.ndarray:
        """One-step-ahead prediction: measured past outputs and the model's own past prediction errors.

        Parameters
        ----------
        data : Record, list of Record, or (u, z)
            Records to predict (measured outputs are used as regressors).
        start : int, optional
            First predicted sample of each record (default the model's largest lag).

        Returns
        -------
        ndarray
            Predictions of all records concatenated (NaN during each record's warm-up).
        """
        s = self.max_lag if start is None else start
        recs = self._centred(self._records(data, start))
        return np.concatenate([one_step_record(self.terms, self.coefficients, r, s)[0] for r in recs]) + \
            self.output_offset

    def prediction_errors(self, data, *, start: int | None = None) -> np.ndarray:
        """One-step prediction errors ε = z − ẑ (zero during the warm-up), records concatenated."""
        s = self.max_lag if start is None else start
        recs = self._centred(self._records(data, start))
        return np.concatenate([one_step_record(self.terms, self.coefficients, r, s)[1] for r in recs])

    def _free_runs(self, records: list[Record], start: int, initial: str, window: int | None):
        """Free runs (deviation variables) of centred records, and the samples their initial states were fitted to."""
        sims, fitted = [], 0
        for r in records:
            x0 = None
            if initial == "estimate":
                x0, w = estimate_initial_state(self.terms, self.coefficients, r, start, window=window)
                fitted += w
            sims.append(free_run_record(self.terms, self.coefficients, r, start, x0))
        return sims, fitted

    def simulate(
        self, data, *, start: int | None = None, initial: str = "measured", window: int | None = INITIAL_WINDOW
    ) -> np.ndarray:
        """Free-run simulation: the model's own past outputs, e = 0.

        Parameters
        ----------
        data : Record, list of Record, or (u, z)
            Inputs to simulate with; the measured outputs are used only for the initial state.
        start : int, optional
            First simulated sample (default the model's largest lag).
        initial : {"measured", "estimate"}, default "measured"
            The initial state (the outputs before ``start``): the measured ones, or the state that best
            fits the free run to the record's first ``window`` samples
            (:func:`narmax.estimation.estimate_initial_state`; as MATLAB's ``compare``).  Reported
            figures (:meth:`fit_metrics`, :meth:`evaluate`) estimate it by default.
        window : int or None, default INITIAL_WINDOW
            Samples the initial state is fitted to with ``initial="estimate"`` (None: the whole record).

        Returns
        -------
        ndarray
            Simulated outputs of all records concatenated (NaN during the warm-up).
        """
        check_initial(initial)
        s = self.max_lag if start is None else start
        recs = self._centred(self._records(data, start))
        sims, _ = self._free_runs(recs, s, initial, window)
        return np.concatenate(sims) + self.output_offset

    def evaluate(self, data, *, initial: str = "estimate", window: int | None = INITIAL_WINDOW) -> Prediction:
        """One-step and free-run predictions with the measured output, for reports and metrics.

        Parameters
        ----------
        data : Record, list of Record, or (u, z)
            Records.
        initial : {"measured", "estimate"}, default "estimate"
            Initial state of the free run (see :meth:`simulate`).
        window : int or None, default INITIAL_WINDOW
            Samples the initial state is fitted to.
        """
        check_initial(initial)
        users = self._records(data)
        s = self.max_lag
        for r in users:
            if r.n_samples - s < 2:
                raise DataError(f"record of {r.n_samples} samples leaves {r.n_samples - s} after the model's warm-up "
                                f"of {s}: too short to score")
        records = self._centred(users)
        outs = [one_step_record(self.terms, self.coefficients, r, s) for r in records]
        sims, fitted = self._free_runs(records, s, initial, window)
        burn = self.one_step_burn_in()
        scored = np.concatenate([np.arange(r.n_samples) >= s + min(burn, (r.n_samples - s) // 5) for r in records])
        return Prediction(
            measured=np.concatenate([r.z for r in users]),
            one_step=np.concatenate([o[0] for o in outs]) + self.output_offset,
            free_run=np.concatenate(sims) + self.output_offset,
            errors=np.concatenate([np.where(np.isnan(o[0]), np.nan, o[1]) for o in outs]),
            start=s,
            initial=initial if self.output_lag else "measured",
            skipped=s * len(records),
            initial_samples=fitted,
            one_step_scored=scored,
        )

    def one_step_burn_in(self) -> int:
        """Samples the error recursion of the one-step prediction needs to forget its zero start.

        ⌈log 10⁻⁴ / log ρ⌉ with ρ the largest root modulus of the noise polynomial 1 + Σ c_k q⁻ᵏ of the
        linear noise terms (clipped to [0.5, 0.9995], the rule of the prediction-error criterion); 0 for a
        model without linear noise terms.  :meth:`evaluate` leaves these samples (at most a fifth of each
        record) out of the one-step figures.
        """
        from types import SimpleNamespace

        from .estimation.error_filter import spectral_radius
        from .estimation.pem import burn_in_rows

        holder = SimpleNamespace(terms=self.terms)
        rho = spectral_radius(holder, np.arange(len(self.terms)), np.asarray(self.coefficients, dtype=float), "e")
        return 0 if rho == 0.0 else burn_in_rows(rho)

    def fit_metrics(self, data, *, initial: str = "estimate", window: int | None = INITIAL_WINDOW) -> dict[str, Any]:
        """The labelled fit figures on data and how they were computed (:meth:`Prediction.fit`).

        Parameters
        ----------
        data : Record, list of Record, or (u, z)
            Records.
        initial : {"measured", "estimate"}, default "estimate"
            Initial state of the free run (see :meth:`simulate`).
        window : int or None, default INITIAL_WINDOW
            Samples the initial state is fitted to.

        Returns
        -------
        dict
            ``one_step_vaf``, ``free_run_vaf``, ``one_step_nrmse_fit``, ``free_run_nrmse_fit``, ``initial``,
            ``skipped``, ``initial_samples``.
        """
        return self.evaluate(data, initial=initial, window=window).fit()

    def stability(self, data) -> Stability:
        """Whether the free run on the inputs of ``data`` stays bounded (measured initial state).

        Bounded means within the band of :func:`narmax.metrics.free_run_band` around the measured outputs:
        (BAND_FACTOR + ½) = 10.5 output ranges of the measured mid-range.

        Parameters
        ----------
        data : Record, list of Record, or (u, z)
            Records (usually the identification records).

        Returns
        -------
        Stability
        """
        users = self._records(data)
        sims, _ = self._free_runs(self._centred(users), self.max_lag, "measured", None)
        return Stability.of([y + self.output_offset for y in sims], [r.z for r in users],
                            [self.max_lag] * len(users))

    def residual_tests(self, data, max_lag: int = 20):
        """Billings' correlation tests of the one-step prediction errors (:func:`narmax.metrics.correlation_tests`)."""
        records = self._records(data)
        s = self.max_lag
        parts = [one_step_record(self.terms, self.coefficients, r, s) for r in self._centred(records)]
        errors = np.concatenate([np.where(np.isnan(o[0]), np.nan, o[1]) for o in parts])
        u = np.concatenate([r.u[:, 0] for r in records])
        ok = ~np.isnan(errors)
        return correlation_tests(errors[ok], u[ok], max_lag=max_lag)

    # ------------------------------------------------------------------ reports
    def _repr_html_(self) -> str:
        """Notebook display: the equation (Eq. 23 and numeric) and the coefficient table."""
        from .display import model_html

        return model_html(self)

    def plot_validation(self, data, *, mode: str = "free_run", initial: str = "estimate",
                        title: str | None = None) -> Any:
        """The model's output over the measured output of ``data``, one panel per record.

        Parameters
        ----------
        data : Record, list of Record, or (u, z)
            Records with measured outputs.
        mode : {"free_run", "one_step"}, default "free_run"
            Free-run simulation or one-step prediction.
        initial : {"measured", "estimate"}, default "estimate"
            Initial state of the free run (see :meth:`simulate`).
        title : str, optional
            Figure title.

        Returns
        -------
        matplotlib.figure.Figure
            The figure, with the labelled percent fits (VAF, NRMSE fit) of each record in its panel title.
        """
        from .figures import prediction_figure
        from .metrics import nrmse_fit, vaf

        if mode not in ("free_run", "one_step"):
            raise NarmaxError(f"mode must be 'free_run' or 'one_step'; got {mode!r}")
        records = as_records(data)
        panels = []
        for i, r in enumerate(records):
            pred = self.evaluate(r, initial=initial)
            zhat = pred.free_run if mode == "free_run" else pred.one_step
            t = np.arange(r.n_samples, dtype=float)
            xlabel = "sample"
            if r.fs:
                t, xlabel = t / float(r.fs), "time (s)"
            label = f"record {i + 1}" if len(records) > 1 else ""
            panels.append({"t": t, "measured": r.z, "predicted": zhat, "label": label, "xlabel": xlabel,
                           "fit": {"vaf": vaf(r.z, zhat), "nrmse_fit": nrmse_fit(r.z, zhat)}})
        return prediction_figure(panels, kind=mode, title=title, ylabel=self.output_column)

    def summary_frame(self) -> pd.DataFrame:
        """Coefficient table, one row per term.

        t intervals: estimate, std error, t, p, interval bounds.  Bootstrap intervals: estimate,
        bootstrap std error, the bootstrap statistics of the selection (``boot_z`` = |θ|/sd*, ``asl`` =
        achieved significance level) when known, percentile interval bounds — no Student t p values.
        """
        st = self.stats()
        data: dict[str, Any] = {"coef": self.coefficients}
        if st is not None:
            data |= {"std_err": st.std_errors, "t": st.t_values, "p": st.p_values}
        elif self.std_errors is not None:
            data["std_err"] = self.std_errors
        if self.interval != "t" and self.statistics:
            data |= {k: self.statistics[k] for k in ("boot_z", "asl") if k in self.statistics}
        if self.ci_low is not None and self.ci_high is not None:
            lo, hi = f"[{self.alpha / 2:.3f}", f"{1 - self.alpha / 2:.3f}]"
            data |= {lo: self.ci_low, hi: self.ci_high}
        return pd.DataFrame(data, index=pd.Index(self.term_names, name="term"))

    def summary(self) -> str:
        """A statsmodels-style text summary of the model and its coefficients."""
        frame = self.summary_frame()
        width = 78
        lines = ["=" * width, "NARMAX model".center(width), "=" * width]
        meta = [
            ("Output", self.output_column),
            ("Inputs", ", ".join(self.input_columns)),
            ("Terms", str(self.n_terms)),
            ("Residual dof", str(self.dof)),
            ("sigma^2", f"{self.sigma2:.6g}"),
            ("Estimator", self.estimator or "unknown"),
        ]
        for key in ("method", "n_samples", "els_iterations", "els_converged"):
            if key in self.info:
                meta.append((key.replace("_", " ").capitalize(), str(self.info[key])))
        if self.has_operating_point:
            meta.append(("Operating pt", self._operating_point_text()))
        for i in range(0, len(meta), 2):
            left = f"{meta[i][0] + ':':<16}{meta[i][1]:<23}"
            right = f"{meta[i + 1][0] + ':':<16}{meta[i + 1][1]}" if i + 1 < len(meta) else ""
            lines.append(left + right)
        kind = "Student t" if self.interval == "t" else "bootstrap percentile (std_err: bootstrap; no t / p)"
        lines.append(f"{'Intervals:':<16}{100 * (1 - self.alpha):g}% {kind}")
        lines.append("-" * width)
        lines.append(frame.to_string(float_format=lambda v: f"{v: .5g}"))
        lines.append("=" * width)
        return "\n".join(lines)

    def equation(self, *, latex: bool = False, precision: int = 4, symbolic: bool = False) -> str:
        """The model as a difference equation in the form of the paper's Eq. (23).

        Parameters
        ----------
        latex : bool, default False
            LaTeX instead of plain text.
        precision : int, default 4
            Significant digits of the coefficients.
        symbolic : bool, default False
            Write θ̂_0, θ̂_1, … instead of the numbers.
        """
        parts = []
        for i, (term, c) in enumerate(zip(self.terms, self.coefficients, strict=True)):
            if symbolic:
                coef = f"\\hat{{\\theta}}_{{{i}}}" if latex else f"θ{i}"
                sign = "+"
            else:
                sign = "-" if c < 0 else "+"
                coef = f"{abs(c):.{precision}g}"
            body = (term.latex() if latex else str(term)) if not term.is_constant else ""
            joiner = " " if latex else "*"
            piece = f"{coef}{joiner}{body}" if body else coef
            parts.append((sign, piece))
        lhs = "z(n)"
        if not parts:
            rhs = "e(n)"
        else:
            first_sign, first = parts[0]
            rhs = ("-" if first_sign == "-" else "") + first
            for sign, piece in parts[1:]:
                rhs += f" {sign} {piece}"
            rhs += " + e(n)"
        if self.has_operating_point:
            where = self._operating_point_text(precision)
            if latex:
                return f"{lhs} = {rhs} \\quad (\\text{{deviations from }} {where})"
            return f"{lhs} = {rhs}   (deviations from {where})"
        return f"{lhs} = {rhs}"

    def _operating_point_text(self, precision: int = 4) -> str:
        """``u = 2.801, z = 5.603``: the operating point in canonical signal names."""
        names = input_names_for(self.n_inputs)
        parts = [f"{n} = {v:.{precision}g}" for n, v in zip(names, self.input_offsets, strict=True)]
        parts.append(f"z = {self.output_offset:.{precision}g}")
        return ", ".join(parts)

    # ------------------------------------------------------------------ JSON
    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dictionary (floats round-trip exactly)."""

        def arr(v):
            return None if v is None else [float(x) for x in v]

        return {
            "format": "narmax-model",
            "version": FORMAT_VERSION,
            "terms": self.term_names,
            "coefficients": arr(self.coefficients),
            "std_errors": arr(self.std_errors),
            "ci_low": arr(self.ci_low),
            "ci_high": arr(self.ci_high),
            "sigma2": float(self.sigma2),
            "dof": int(self.dof),
            "n_inputs": int(self.n_inputs),
            "inputs": list(self.input_columns),
            "output": self.output_column,
            "alpha": float(self.alpha),
            "info": self.info,
            "estimator": self.estimator,
            "interval": self.interval,
            "statistics": None if self.statistics is None else {
                k: [None if np.isnan(x) else float(x) for x in v] for k, v in self.statistics.items()
            },
            "input_offsets": arr(self.input_offsets),
            "output_offset": float(self.output_offset),
        }

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> NarmaxModel:
        """Rebuild a model from :meth:`to_dict` output (or a ``narmax fit`` JSON).

        Parameters
        ----------
        data : dict
            The model JSON.  With ``"format"`` it must be ``"narmax-model"`` of a version this narmax reads
            (1); without, a ``narmax fit --json`` result.

        Returns
        -------
        NarmaxModel

        Raises
        ------
        DataError
            If the JSON is not a narmax model (format), is of a newer version, or has missing, malformed,
            non-finite or inconsistent entries (the message names the key and the term).
        """
        if not isinstance(data, dict):
            raise DataError(f"a model file holds a JSON object, not {_json_kind(data)}")
        if "format" in data or "version" in data:
            _check_format(data.get("format"), data.get("version"))
        try:
            terms = data["terms"]
            coefs = data["coefficients"]
        except KeyError:
            raise DataError("model JSON needs 'terms' and 'coefficients'") from None
        if not isinstance(terms, list) or not all(isinstance(t, str) for t in terms):
            raise DataError("model JSON: 'terms' must be a list of term texts")
        theta = _model_vector(coefs, "coefficients", terms, finite=True)
        inputs = data.get("inputs") or []
        if not isinstance(inputs, list) or not all(isinstance(c, str) for c in inputs):
            raise DataError("model JSON: 'inputs' must be a list of column names")
        n_inputs = data.get("n_inputs", len(inputs) or 1)
        if isinstance(n_inputs, bool) or not isinstance(n_inputs, int) or n_inputs < 1:
            raise DataError(f"model JSON: 'n_inputs' must be a positive integer, got {n_inputs!r}")
        if inputs and len(inputs) != n_inputs:
            raise DataError(f"model JSON: {len(inputs)} input names for n_inputs = {n_inputs}")
        info = data.get("info", {})
        if not isinstance(info, dict):
            raise DataError("model JSON: 'info' must be an object")
        info = dict(info)
        interval = data.get("interval")
        if interval is None:  # written before the interval kind was recorded
            method = data.get("method") or info.get("method")
            interval = "bootstrap_percentile" if method in _BOOTSTRAP_METHODS else "t"
        estimator = data.get("estimator")
        if estimator is None and isinstance(data.get("els"), dict):  # a `narmax fit` JSON
            estimator = data["els"].get("estimator")
        if estimator not in (None, "ls", "els", "pem", "simulation"):
            raise DataError(f"model JSON: unknown estimator {estimator!r} (expected ls, els, pem or simulation)")
        statistics = data.get("statistics")
        if statistics is not None:
            if not isinstance(statistics, dict):
                raise DataError("model JSON: 'statistics' must be an object of per-term lists")
            statistics = {str(k): _model_vector(v, f"statistics.{k}", terms) for k, v in statistics.items()}
        output = data.get("output", "z")
        if not isinstance(output, str):
            raise DataError(f"model JSON: 'output' must be a column name, got {output!r}")
        alpha = _model_number(data.get("alpha", 0.05), "alpha")
        if not 0.0 < alpha < 1.0:
            raise DataError(f"model JSON: 'alpha' must be in (0, 1), got {alpha!r}")
        dof = data.get("dof", 0)
        if isinstance(dof, bool) or not isinstance(dof, int) or dof < 0:
            raise DataError(f"model JSON: 'dof' must be a non-negative integer, got {dof!r}")
        try:
            return cls(
                terms=terms,
                coefficients=theta,
                std_errors=_model_vector(data.get("std_errors"), "std_errors", terms),
                ci_low=_model_vector(data.get("ci_low"), "ci_low", terms),
                ci_high=_model_vector(data.get("ci_high"), "ci_high", terms),
                sigma2=_model_number(data.get("sigma2", float("nan")), "sigma2"),
                dof=dof,
                n_inputs=n_inputs,
                input_columns=tuple(inputs),
                output_column=output,
                alpha=alpha,
                info=info,
                estimator=estimator,
                interval=interval,
                statistics=statistics,
                input_offsets=_offsets(data.get("input_offsets"), n_inputs),  # zeros for files without
                output_offset=_offset(data.get("output_offset"), "output_offset"),
            )
        except DataError:
            raise
        except NarmaxError as exc:
            raise DataError(f"model JSON: {exc}") from None

    def to_json(self, **kwargs) -> str:
        """JSON text of :meth:`to_dict`."""
        return json.dumps(self.to_dict(), **kwargs)

    @classmethod
    def from_json(cls, text: str) -> NarmaxModel:
        """Parse :meth:`to_json` output (checked as :meth:`from_dict` checks)."""
        try:
            data = json.loads(text)
        except json.JSONDecodeError as exc:
            raise NarmaxError(f"not valid model JSON: {exc}") from None
        except RecursionError:
            raise NarmaxError("not valid model JSON: nested too deeply") from None
        return cls.from_dict(data)

    def save(self, path: str | Path) -> None:
        """Write the model as JSON (atomically: no partial file is ever left)."""
        from .io import atomic_write_text

        atomic_write_text(path, self.to_json(indent=2))

    @classmethod
    def load(cls, path: str | Path) -> NarmaxModel:
        """Read a model written by :meth:`save` (or a ``narmax fit --json`` file).

        Parameters
        ----------
        path : str or Path
            The file.

        Returns
        -------
        NarmaxModel

        Raises
        ------
        NarmaxError
            If the file cannot be read or is not valid JSON; :class:`DataError` (a ``NarmaxError``) if it is
            not a valid model (see :meth:`from_dict`).  Every message names the file.
        """
        try:
            text = Path(path).read_bytes().decode("utf-8")
        except OSError as exc:
            raise NarmaxError(f"cannot read model file {str(path)!r}: {exc.strerror or exc}") from None
        except UnicodeDecodeError:
            raise DataError(f"model file {str(path)!r} is not a UTF-8 text (JSON) file") from None
        try:
            return cls.from_json(text)
        except NarmaxError as exc:
            raise type(exc)(f"model file {str(path)!r}: {exc}") from None


def _json_kind(value: Any) -> str:
    return {list: "a list", str: "a string", bool: "a boolean", type(None): "null"}.get(type(value), "a number")


def _check_format(fmt: Any, version: Any) -> None:
    """Refuse JSON that is not a narmax model file of a version this narmax reads."""
    if fmt != "narmax-model":
        raise DataError(f"not a narmax model file: format {fmt!r} (expected 'narmax-model')")
    if isinstance(version, bool) or not isinstance(version, int) or version < 1:
        raise DataError(f"model file has an invalid version {version!r} (expected an integer >= 1)")
    if version > FORMAT_VERSION:
        raise DataError(f"model file version {version} is newer than this narmax reads (version {FORMAT_VERSION}); "
                        "upgrade narmax to load it")


def _model_number(value: Any, key: str) -> float:
    if value is None:
        return float("nan")
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise DataError(f"model JSON: '{key}' must be a number, got {value!r}")
    try:
        return float(value)
    except OverflowError:
        raise DataError(f"model JSON: '{key}' is too large for a float") from None


def _offset(value: Any, key: str) -> float:
    """A finite operating-point offset (0 when the file predates operating points)."""
    v = 0.0 if value is None else _model_number(value, key)
    if not np.isfinite(v):
        raise DataError(f"model JSON: '{key}' must be a finite number, got {value!r}")
    return v


def _offsets(values: Any, n_inputs: int) -> list[float] | None:
    """The per-input offsets of the operating point (None: a file written before operating points)."""
    if values is None:
        return None
    if not isinstance(values, list) or len(values) != n_inputs:
        raise DataError(f"model JSON: 'input_offsets' must be a list of {n_inputs} number(s), one per input")
    return [_offset(v, "input_offsets") for v in values]


def _model_vector(values: Any, key: str, terms: list[str], *, finite: bool = False) -> np.ndarray | None:
    """One number per term (None entries are NaN unless ``finite``); None for a missing optional key."""
    if values is None and not finite:
        return None
    if not isinstance(values, list):
        raise DataError(f"model JSON: '{key}' must be a list of numbers, one per term")
    if len(values) != len(terms):
        raise DataError(f"model JSON: {len(terms)} terms but {len(values)} entries in '{key}'")
    out = np.empty(len(values))
    for i, v in enumerate(values):
        if v is None and not finite:
            out[i] = np.nan
            continue
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise DataError(f"model JSON: '{key}' of term {terms[i]!r} is {v!r}, not a number")
        try:
            out[i] = float(v)
        except OverflowError:
            out[i] = np.inf if v > 0 else -np.inf
        if finite and not np.isfinite(out[i]):
            raise DataError(f"model JSON: '{key}' of term {terms[i]!r} is {v!r}; a model needs finite coefficients")
    return out


def _real_vector(values: Any, name: str) -> np.ndarray:
    """``values`` as a 1-D float array; text, complex numbers, None and other objects are refused by name."""
    try:
        arr = np.asarray(values)
    except ValueError:  # ragged nesting
        raise DataError(f"{name} must be a flat list of numbers") from None
    if arr.dtype.kind in "biuf":
        return arr.astype(float).reshape(-1)
    flat = arr.reshape(-1).tolist()
    if arr.dtype.kind in "US":  # mixed numbers and text become all text: name the first non-number
        flat = sorted(flat, key=lambda v: _is_number_text(v))[:1]
    for v in flat:
        if isinstance(v, str | bytes):
            raise DataError(f"{name} must be numbers, got the text {v!r}")
        if isinstance(v, complex):
            raise DataError(f"{name} are complex; a NARMAX model has real coefficients")
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise DataError(f"{name} must be numbers, got {v!r}")
    try:
        return np.asarray(arr.tolist(), dtype=float).reshape(-1)
    except (TypeError, ValueError, OverflowError):
        raise DataError(f"{name} must be a flat list of numbers") from None


def _is_number_text(text: Any) -> bool:
    try:
        float(text)
    except (TypeError, ValueError):
        return False
    return True

"""What structure detection returns: the result, its history steps and its info, all typed.

:class:`SelectionResult` holds the selected columns, the final estimate (:attr:`SelectionResult.fit`,
an :class:`~narmax.estimation.ELSResult` or :class:`~narmax.estimation.PEMResult` that names its
estimator), per-term statistics and intervals, the steps taken (:class:`HistoryStep`) and the
details of the run (:class:`SelectionInfo`).
"""

from __future__ import annotations

import warnings
from collections.abc import Iterator, Mapping
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from ..errors import ParameterError
from ..estimation import ELSResult, PEMResult, parameter_stats
from ..regressors import Design
from ..terms import Term

__all__ = ["SelectionWarning", "HistoryStep", "SelectionInfo", "SelectionResult", "t_intervals", "INTERVALS"]

INTERVALS = ("t", "bootstrap_percentile")
"""Kinds of the reported intervals: Student t (Eq. 12) or bootstrap percentile (Eq. 15)."""


class SelectionWarning(UserWarning):
    """Structure detection did something the caller should know about (pre-selection, empty model …)."""


@dataclass
class HistoryStep:
    """One step of a structure detection.

    Attributes
    ----------
    step : int
        Step number (0 for a pre-selection).
    action : {"remove", "add", "preselect", "force"}
        What the step did.
    removed, added : list of str
        Terms removed / added.
    statistic : float, list of float or None
        The statistic that decided it (one value per removed term for a removal, None for a
        pre-selection or forced entry).
    statistic_name : str
        Its name (``p_value``, ``asl``, ``F_in``, ``F_out``, ``err``, ``frols_bic`` …).
    n_terms : int
        Model size after the step.
    els_iterations : int
        ELS refits of the fit the decision was taken on (stepwise: cumulative).
    threshold : float or None
        The critical value the statistic was compared with (stepwise only).
    joint : dict or None
        ``removal="joint"``: the joint Wald test of the removed terms (or of the rejected set of all
        individually insignificant terms when only part of it was removed) — ``terms``, ``statistic``,
        ``df``, ``p_value``, ``kind`` (:class:`~narmax.selection.elimination.JointTest`).
    """

    step: int
    action: str
    removed: list[str] = field(default_factory=list)
    added: list[str] = field(default_factory=list)
    statistic: float | list[float] | None = None
    statistic_name: str = ""
    n_terms: int = 0
    els_iterations: int = 0
    threshold: float | None = None
    joint: dict[str, Any] | None = None

    def to_dict(self) -> dict[str, Any]:
        """The step as the JSON of ``narmax fit`` writes it (contract §4 ``history``)."""
        out: dict[str, Any] = {
            "step": self.step,
            "action": self.action,
            "removed": list(self.removed),
            "added": list(self.added),
            "statistic": self.statistic,
            "statistic_name": self.statistic_name,
        }
        if self.threshold is not None:
            out["threshold"] = self.threshold
        out["n_terms"] = self.n_terms
        out["els_iterations"] = self.els_iterations
        if self.joint is not None:
            out["joint"] = dict(self.joint)
        return out


@dataclass
class SelectionInfo(Mapping):
    """Details of a structure detection: common fields typed, method-specific ones in :attr:`details`.

    Also a read-only mapping over :meth:`to_dict` (``info["n_bootstrap"]``, ``info.get(...)``).

    Attributes
    ----------
    method : str
        The method that ran.
    alpha : float or None
        Significance level γ.
    estimator : str or None
        Estimator of the final model: ``"ls"``, ``"els"`` or ``"pem"``.
    els_iterations : int or None
        ELS refits of the final estimate (``fit.iterations``).
    pem_iterations : int or None
        Gauss–Newton steps of the final estimate (0 unless ``estimator="pem"``).
    els_converged : bool or None
        Whether the final estimate converged (``fit.converged``).
    warnings : list of str
        Warnings emitted during the detection (also raised as :class:`SelectionWarning`).
    elapsed_s : float or None
        Wall-clock time.
    details : dict
        Method-specific entries (this is the one documented place for them):

        * backward elimination (``bootstrap``, ``ttest``, ``frols+…``): ``correction``,
          ``per_term_alpha``, ``n_tested``, ``removal``, ``reentry``, ``preselected`` (term names or
          None), ``els_iterations_total``, ``steps``, ``seed``;
          ``ttest``: ``covariance``; ``bootstrap``: ``n_bootstrap``, ``interval``,
          ``quantile_method``, ``residual_scale``, ``noise_regressors``, ``bootstrap_evaluations``,
          ``seed_entropy``;
        * ``stepwise``: ``alpha_in``, ``alpha_out``, ``correction``, ``per_term_alpha_in``,
          ``per_term_alpha_out``, ``n_tested``, ``stopped``, ``steps``, ``els_iterations_total``;
        * ``frols``: ``criterion``, ``correction``, ``per_term_alpha``, ``err_tol``, ``passes``;
        * ``none``: nothing;
        * every method: ``select`` (``"significance"`` or ``"free_run"``); with ``select="free_run"``
          (:mod:`narmax.selection.free_run`) also ``validation``, ``holdout``, ``validation_samples``,
          ``scored_from_sample``, ``parsimony``, ``path_estimator``, ``path``, ``chosen``,
          ``significance_terms``; ``NarmaxRegressor`` adds ``select_requested``.
    """

    method: str = ""
    alpha: float | None = None
    estimator: str | None = None
    els_iterations: int | None = None
    pem_iterations: int | None = None
    els_converged: bool | None = None
    warnings: list[str] = field(default_factory=list)
    elapsed_s: float | None = None
    details: dict[str, Any] = field(default_factory=dict)

    _TYPED = ("method", "alpha", "estimator", "els_iterations", "pem_iterations", "els_converged", "warnings",
              "elapsed_s")

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> SelectionInfo:
        """Typed fields from their keys, every other key into :attr:`details`.

        Parameters
        ----------
        data : mapping
            Keys as :meth:`to_dict` writes them.
        """
        typed = {k: data[k] for k in cls._TYPED if k in data}
        return cls(**typed, details={k: v for k, v in data.items() if k not in cls._TYPED})

    def to_dict(self) -> dict[str, Any]:
        """Every entry as one dict (typed fields that are None are left out)."""
        out: dict[str, Any] = {}
        for f in fields(self):
            if f.name in ("details", "elapsed_s"):
                continue
            v = getattr(self, f.name)
            if v is not None:
                out[f.name] = v
        out.update(self.details)
        if self.elapsed_s is not None:
            out["elapsed_s"] = self.elapsed_s
        return out

    def __getitem__(self, key: str) -> Any:
        return self.to_dict()[key]

    def __iter__(self) -> Iterator[str]:
        return iter(self.to_dict())

    def __len__(self) -> int:
        return len(self.to_dict())


@dataclass
class SelectionResult:
    """Outcome of structure detection on a :class:`~narmax.regressors.Design`.

    Attributes
    ----------
    method : str
        The method that ran.
    selected : ndarray of int
        Selected columns of the design, in candidate order.
    fit : ELSResult or PEMResult
        Final estimate of the selected model; ``fit.estimator`` names its estimator
        (``"ls"``, ``"els"`` or ``"pem"``).
    std_errors, ci_low, ci_high : ndarray
        Per selected term: standard errors and the (1 − alpha) interval the method used
        (:attr:`interval` says which kind).
    history : list of HistoryStep
        Elimination / inclusion steps (``to_dict()`` gives the JSON form).
    info : SelectionInfo
        Details of the run (common fields typed, method-specific ones in ``info.details``).
    statistics : dict of str to ndarray
        Per selected term statistics, e.g. ``"t"``, ``"p_value"`` (t test), ``"boot_z"``,
        ``"asl"`` (bootstrap achieved significance level), ``"F_out"`` (stepwise), ``"err"``
        (FROLS error-reduction ratio).
    interval : {"t", "bootstrap_percentile"}
        Kind of ``ci_low`` / ``ci_high`` (and of ``std_errors``: bootstrap standard errors with
        ``"bootstrap_percentile"``).
    replicates : ndarray, optional
        Bootstrap methods: the bootstrap estimates Θ* (terms × B, rows in the order of ``selected``) of
        the fit the final decisions were taken on (the one-step fit, also when ``estimator="simulation"``
        re-estimated the model afterwards); None for the other methods.
    term_names : list of str, optional
        Canonical text of the selected terms (set by :func:`~narmax.selection.select_structure`; used by
        the notebook display).
    n_candidates : int, optional
        Size of the candidate set (set with ``term_names``).
    path : list of list of int
        The nested models the method visited (design columns), in order — filled when the method is
        asked to record it (``record_path=True``, as ``select="free_run"`` does), else empty.
    """

    method: str
    selected: np.ndarray
    fit: ELSResult | PEMResult
    std_errors: np.ndarray
    ci_low: np.ndarray
    ci_high: np.ndarray
    history: list[HistoryStep] = field(default_factory=list)
    info: SelectionInfo = field(default_factory=SelectionInfo)
    statistics: dict[str, np.ndarray] = field(default_factory=dict)
    interval: str = "t"
    replicates: np.ndarray | None = None
    term_names: list[str] | None = None
    n_candidates: int | None = None
    path: list[list[int]] = field(default_factory=list)

    def __post_init__(self) -> None:
        if not isinstance(self.info, SelectionInfo):
            self.info = SelectionInfo.from_dict(self.info)
        self.history = [h if isinstance(h, HistoryStep) else HistoryStep(**h) for h in self.history]
        if self.interval not in INTERVALS:
            raise ParameterError(f"interval must be one of {', '.join(INTERVALS)}; got {self.interval!r}")

    @property
    def els(self) -> ELSResult | PEMResult:
        """Deprecated alias of :attr:`fit` (the same object)."""
        warnings.warn("SelectionResult.els is deprecated; use .fit", DeprecationWarning, stacklevel=2)
        return self.fit

    @property
    def estimator(self) -> str:
        """Estimator of the final model (``fit.estimator``)."""
        return self.fit.estimator

    @property
    def elapsed_s(self) -> float:
        """Wall-clock time of the detection (seconds)."""
        return float("nan") if self.info.elapsed_s is None else float(self.info.elapsed_s)

    @property
    def n_terms(self) -> int:
        """Number of selected terms."""
        return int(self.selected.shape[0])

    def terms(self, design: Design) -> list[Term]:
        """The selected terms of ``design``."""
        return [design.terms[i] for i in self.selected]

    def _names(self) -> list[str]:
        if self.term_names is not None:
            return list(self.term_names)
        return [f"column {int(i)}" for i in self.selected]

    def _repr_html_(self) -> str:
        """Notebook display: the method, the estimator, the coefficient table and the history."""
        from ..display import selection_html

        return selection_html(self)

    def plot_history(self, *, title: str | None = None) -> Any:
        """The detection step by step: model size and the statistic of each decision.

        Parameters
        ----------
        title : str, optional
            Figure title.

        Returns
        -------
        matplotlib.figure.Figure
            Draw it in a notebook, or save it with ``fig.savefig(path)``.
        """
        from ..figures import history_figure

        return history_figure([h.to_dict() for h in self.history], n_candidates=self.n_candidates,
                              title=title or f"{self.method}: structure detection history")


def t_intervals(fit: ELSResult | PEMResult, alpha: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Standard errors and t-based (1 − alpha) intervals of an estimate (Eqs. 11-12).

    Parameters
    ----------
    fit : ELSResult or PEMResult
        The estimate.
    alpha : float
        Level of the intervals.
    """
    st = parameter_stats(fit.theta, fit.covariance(), fit.dof, alpha)
    return st.std_errors, st.ci_low, st.ci_high

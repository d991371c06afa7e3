"""Step-down significance levels (Holm) for backward elimination and the FROLS F-test stop.

Bonferroni tests every term at ``alpha / m`` (``m`` = candidates open to selection).  Holm's step-down
procedure keeps the same family-wise guarantee and is never less powerful: order the p values
``p(1) ≤ … ≤ p(m)``; ``H(1)`` is rejected if ``p(1) ≤ alpha/m``, then ``H(2)`` if also
``p(2) ≤ alpha/(m − 1)``, and so on; the first failure stops the procedure and every remaining
hypothesis is retained.

In backward elimination (``correction="holm"``) the hypotheses are the ``m`` candidate terms; at each
step the terms of the current model are the candidates for rejection and the terms already removed
are taken as retained (their p values are larger than those of the terms kept — the assumption
that makes Holm on the current model Holm on the family).  The ``j``-th most significant free term
of the model is so tested at ``alpha/(m − j + 1)``.  The gain over Bonferroni is largest when the
true model is a sizeable fraction of the candidate set; with 6 true terms among 286 candidates the
weakest true term is tested at ``alpha/281`` instead of ``alpha/286`` (measured in
``docs/selection.md``).

The FROLS F-test stop with ``correction="holm"`` tests the ``j``-th free term to enter at
``alpha/(m − j + 1)``: forward selection enters terms in (approximately) decreasing significance.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from scipy import stats

from ..errors import ParameterError

__all__ = ["holm_levels", "step_down", "StepDownTester", "CORRECTIONS_STEP_DOWN"]

CORRECTIONS_STEP_DOWN = ("bonferroni", "holm", "none")
"""Corrections of the backward-elimination methods and of ``frols`` (stepwise: ``bonferroni``, ``none``)."""


def holm_levels(alpha: float, m: int, k: int | None = None) -> np.ndarray:
    """Holm's step-down levels ``alpha/m, alpha/(m − 1), …`` for the first ``k`` ranks.

    Parameters
    ----------
    alpha : float
        Family-wise level.
    m : int
        Number of hypotheses (candidate terms open to selection).
    k : int, optional
        Number of ranks (default ``m``); ranks beyond ``m`` get ``alpha``.

    Returns
    -------
    ndarray
        ``levels[j]`` = level of the ``(j + 1)``-th smallest p value.
    """
    m = max(int(m), 1)
    k = m if k is None else int(k)
    if k < 0:
        raise ParameterError(f"k must be >= 0, got {k}")
    return alpha / np.maximum(m - np.arange(k), 1)


def step_down(p_values: np.ndarray, levels: np.ndarray) -> np.ndarray:
    """Step-down decisions: reject in order of increasing p while ``p(j) ≤ levels[j]``.

    Parameters
    ----------
    p_values : ndarray, shape (k,)
        p values of the hypotheses tested (NaN counts as 1).
    levels : ndarray, shape (≥ k,)
        Level of each rank (non-decreasing, e.g. :func:`holm_levels`).

    Returns
    -------
    ndarray of bool
        Rejected (significant) hypotheses.
    """
    p = np.nan_to_num(np.asarray(p_values, dtype=float), nan=1.0)
    k = p.size
    out = np.zeros(k, dtype=bool)
    if k == 0:
        return out
    levels = np.asarray(levels, dtype=float)
    if levels.size < k:
        raise ParameterError(f"need a level for each of the {k} hypotheses, got {levels.size}")
    order = np.argsort(p, kind="stable")
    passed = p[order] <= levels[:k]
    n_rej = k if passed.all() else int(np.argmin(passed))
    out[order[:n_rej]] = True
    return out


class StepDownTester:
    """Wrap an elimination tester so that its decisions follow Holm's step-down levels.

    The inner tester decides at the Bonferroni level ``alpha/m`` (and keeps it as ``level``, the
    level of the re-entry screen); its per-term p values (``significance.extra["p_value"]``) are
    re-decided here.  ``distance`` (the margin used to trust loosely converged fits) is shifted by
    the difference of the normal critical values of the two levels.

    Parameters
    ----------
    inner : callable
        ``inner(fit, precise=True) -> Significance`` with ``extra["p_value"]``.
    alpha : float
        Family-wise level.
    m : int
        Candidates open to selection.
    forced : sequence of int
        Columns outside the family (never tested).
    """

    def __init__(self, inner: Any, alpha: float, m: int, forced: Any = ()) -> None:
        self.inner = inner
        self.alpha = float(alpha)
        self.m = max(int(m), 1)
        self.forced = {int(f) for f in forced}
        self.level = getattr(inner, "level", self.alpha / self.m)
        self.name = getattr(inner, "name", "tester")

    def __call__(self, fit: Any, precise: bool = True) -> Any:
        sig = self.inner(fit, precise=precise)
        p = sig.extra.get("p_value")
        if p is None or fit.k == 0:
            return sig
        cols = np.asarray(fit.cols, dtype=int)
        free = np.array([int(c) not in self.forced for c in cols], dtype=bool)
        idx = np.flatnonzero(free)
        levels = holm_levels(self.alpha, self.m, idx.size)
        rej = step_down(np.asarray(p)[idx], levels)
        significant = sig.significant.copy()
        significant[idx] = rej
        # per-term level of each free term: that of its rank
        rank = np.empty(idx.size, dtype=int)
        rank[np.argsort(np.nan_to_num(np.asarray(p)[idx], nan=1.0), kind="stable")] = np.arange(idx.size)
        base = stats.norm.isf(self.level / 2.0)
        shift = np.zeros(cols.size)
        shift[idx] = base - stats.norm.isf(levels[rank] / 2.0)
        distance = sig.distance + shift
        # a term blocked by the step-down (its own level passed, an earlier rank failed) is insignificant
        distance = np.where(significant | (distance <= 0), distance, -1e-12)
        sig.significant = significant
        sig.distance = distance
        return sig

    def info(self) -> dict:
        """Method-specific entries of the result's info (the inner tester's, plus the correction)."""
        out = self.inner.info() if hasattr(self.inner, "info") else {}
        out["step_down"] = "holm"
        return out

"""Forward orthogonal regression with the error-reduction ratio (FROLS): the forward algorithm.

FROLS (Billings, Chen & Korenberg) grows the model one term at a time: every candidate is
orthogonalised against the terms already chosen (modified Gram–Schmidt), and the one with the
largest error-reduction ratio ERR = (wᵀz)² / (wᵀw · zᵀz) — the fraction of the output energy it
explains — enters.  All of this runs on the compressed representation of
:class:`~narmax.estimation.SubsetFitter` (same inner products as the full ``N``-row matrices), so a
forward pass costs ``O(m p k)`` with ``m ≤ p`` instead of ``O(N p k)``.

Used by the ``frols`` method (:mod:`narmax.selection.frols`) and by the pre-selection of the
backward-elimination methods (:func:`frols_preselect`).

Stopping
--------
``criterion="ftest"``: stop when the best candidate's partial-F p value reaches the per-term level;
``"bic"``: the model size minimising N·log(RSS/N) + k·log N; ``"aic"``: N·log(RSS/N) + 2k;
``"err"``: stop once 1 − ΣERR < ``err_tol``.  The criteria are evaluated along the forward path up to
``max_terms`` (default: as many terms as leave ``min_rows_per_term`` rows per term, at most the
candidate count) — one pass, never a re-run per model size.

Noise terms: the extended orthogonal forward regression
--------------------------------------------------------
The e-regressors need prediction errors, which need a model (Billings, Chen & Korenberg 1989;
Billings 2013, Sec. 3.6).  Pass 1 selects among the process (non-noise) candidates only.  Then, with
``noise_search="alternate"``, two stages alternate until the term set is stable (at most
``noise_passes`` rounds):

* **noise stage** — the selected process terms are entered first (forced), and the noise candidates
  ``e(n−k)`` and their products with inputs and outputs, built from the current model's prediction
  errors, compete for what the process terms leave of the output: a forward search over the noise
  candidates alone, with the same stopping rule;
* the model is re-estimated (ELS, or the fitter's estimator; warm-started), its prediction errors
  rebuild the noise columns;
* **process stage** — the selected noise terms are entered first and the process candidates are
  selected afresh, so that a process term that entered in pass 1 only to mimic the noise model
  (a lagged output standing in for a moving-average term, or an input lag picked up by
  input-dependent noise) can drop out, and one that the coloured residual masked can enter.

``noise_search="joint"`` (the default, measured better: docs/selection.md decision 7): after pass 1,
every pass selects among *all* candidates at once; noise candidates, whose contribution to the output
energy is small, then come late in the forward order, after process terms that may stand in for them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy import stats

from ..errors import ParameterError, RankDeficientError
from ..estimation import SubsetFitter

__all__ = ["ForwardPath", "forward_path", "frols_select", "frols_preselect", "prune_path", "dependent_column"]


@dataclass
class ForwardPath:
    """One FROLS forward pass.

    Attributes
    ----------
    order : list of int
        Columns in order of entry (forced columns first).
    err : ndarray
        ERR of each entered column.
    rss : ndarray
        RSS after each entry (``rss[k]`` for the first ``k + 1`` columns); ``rss0`` before any.
    rss0 : float
    n_forced : int
    """

    order: list[int]
    err: np.ndarray
    rss: np.ndarray
    rss0: float
    n_forced: int

    def size(
        self, criterion: str, n: int, err_tol: float, level: float | np.ndarray = 0.05, rank_offset: int = 0
    ) -> int:
        """Number of columns (including forced ones) chosen by ``criterion``.

        ``level`` of the ``ftest`` stop: one per-term level, or step-down levels by rank (the ``j``-th
        free column to enter is tested at ``level[rank_offset + j]``, see :mod:`.levels`).
        """
        k_all = len(self.order)
        if k_all == self.n_forced:
            return k_all
        if criterion == "ftest":
            levels = np.atleast_1d(np.asarray(level, dtype=float))
            prev = self.rss0
            for k in range(k_all):
                rss = self.rss[k]
                if k >= self.n_forced:
                    dof = n - (k + 1)
                    fval = (prev - rss) / max(rss / max(dof, 1), np.finfo(float).tiny)
                    lev = levels[min(rank_offset + k - self.n_forced, levels.size - 1)]
                    if dof < 1 or stats.f.sf(fval, 1, dof) >= lev:
                        return k
                prev = rss
            return k_all
        if criterion == "err":
            total = 0.0
            for k in range(k_all):
                total += self.err[k]
                if k + 1 >= self.n_forced and 1.0 - total < err_tol:
                    return k + 1
            return k_all
        pen = 2.0 if criterion == "aic" else math.log(n)
        sizes = np.arange(self.n_forced, k_all + 1)
        rss = np.concatenate([[self.rss0], self.rss])[sizes]
        with np.errstate(divide="ignore"):
            crit = n * np.log(np.maximum(rss, 1e-300) / n) + pen * sizes
        return int(sizes[int(np.argmin(crit))])


def forward_path(
    t: np.ndarray,
    b: np.ndarray,
    rho2: float,
    cols: Sequence[int],
    *,
    forced: Sequence[int] = (),
    max_terms: int,
    yy: float,
    stop_err_tol: float | None = None,
) -> ForwardPath:
    """Forward orthogonal selection on a compressed problem.

    Parameters
    ----------
    t : ndarray, shape (m, q)
        Compressed candidate columns (coordinates of the design columns ``cols``).
    b : ndarray, shape (m,)
        Compressed target.
    rho2 : float
        Squared norm of the target outside the coordinate space.
    cols : sequence of int
        Design column of each column of ``t``.
    forced : sequence of int
        Design columns entered first.
    max_terms : int
        Largest model size explored.
    yy : float
        zᵀz, the denominator of ERR.
    stop_err_tol : float, optional
        Stop as soon as 1 − ΣERR < tol (the ``err`` criterion needs no longer path).

    Returns
    -------
    ForwardPath
    """
    a = np.array(t, dtype=float, copy=True)
    r = np.array(b, dtype=float, copy=True)
    cols = [int(c) for c in cols]
    where = {c: i for i, c in enumerate(cols)}
    norms0 = np.sqrt(np.sum(a * a, axis=0))
    alive = norms0 > 0
    rss = float(r @ r) + rho2
    rss0 = rss
    order: list[int] = []
    errs: list[float] = []
    rsss: list[float] = []
    forced_pos = [where[int(f)] for f in forced if int(f) in where]
    yy = max(yy, np.finfo(float).tiny)
    total_err = 0.0
    max_terms = min(max_terms, len(cols), a.shape[0])
    while len(order) < max_terms:
        nrm2 = np.sum(a * a, axis=0)
        ok = alive & (nrm2 > (1e-10 * norms0) ** 2)
        if len(order) < len(forced_pos):
            j = forced_pos[len(order)]
            if not ok[j]:
                alive[j] = False
                forced_pos.pop(len(order))
                continue
        else:
            if not ok.any():
                break
            g = a.T @ r
            score = np.where(ok, g * g / np.where(ok, nrm2, 1.0), -1.0)
            j = int(np.argmax(score))
        norm = math.sqrt(float(nrm2[j]))
        q = a[:, j] / norm
        gj = float(q @ r)
        r -= gj * q
        a -= np.outer(q, q @ a)
        # re-orthogonalise against q (modified Gram–Schmidt, twice is enough)
        a -= np.outer(q, q @ a)
        alive[j] = False
        a[:, j] = 0.0
        rss = max(rss - gj * gj, 0.0)
        err = gj * gj / yy
        total_err += err
        order.append(cols[j])
        errs.append(err)
        rsss.append(rss)
        if stop_err_tol is not None and len(order) >= len(forced_pos) and 1.0 - total_err < stop_err_tol:
            break
    return ForwardPath(order, np.array(errs), np.array(rsss), rss0, min(len(forced_pos), len(order)))


def prune_path(
    fitter: SubsetFitter,
    selected: Sequence[int],
    eps: np.ndarray | None,
    forced: Sequence[int],
    level: float | np.ndarray,
) -> list[int]:
    """Backward pruning of a forward selection: drop terms whose partial F fails in the final model.

    Forward selection cannot undo an early entry: a lagged input that explains the output before the
    lagged output enters (z(n−1) carries u(n−2)) stays in the model although it adds nothing once
    the right terms are in.  Here the least significant free term of the selected model (partial F
    of least squares, the noise columns built from ``eps`` — the statistic of the F-test stop) is
    removed while its p value is at least the level of its rank, and the reduced model re-solved
    from the same compressed columns (no O(N) work).

    Parameters
    ----------
    fitter : SubsetFitter
        Fitter of the design.
    selected : sequence of int
        Columns chosen by the forward pass (order of entry).
    eps : ndarray or None
        Prediction errors the noise columns are built from.
    forced : sequence of int
        Columns never removed.
    level : float or ndarray
        Per-term level, or step-down levels by rank (the least significant of ``k`` free terms is
        tested at ``level[k − 1]``).

    Returns
    -------
    list of int
        The kept columns, in order of entry.
    """
    forced_set = {int(f) for f in forced}
    keep = [int(c) for c in selected]
    levels = np.atleast_1d(np.asarray(level, dtype=float))
    if not keep:
        return keep
    fit = fitter.ls(np.array(sorted(keep), dtype=int), eps)
    while True:
        cols = [int(c) for c in fit.cols]
        free = [i for i, c in enumerate(cols) if c not in forced_set]
        if not free or fit.dof < 1:
            return [c for c in keep if c in set(cols)]
        se = fit.std_errors()
        with np.errstate(divide="ignore", invalid="ignore"):
            fval = np.where(se > 0, (fit.theta / se) ** 2, np.inf)
        worst = min(free, key=lambda i: fval[i])
        lev = levels[min(len(free) - 1, levels.size - 1)]
        if stats.f.sf(fval[worst], 1, fit.dof) < lev:
            return [c for c in keep if c in set(cols)]
        fit = fitter.refit(fit, np.array([c for i, c in enumerate(cols) if i != worst], dtype=int))


def dependent_column(exc: RankDeficientError, cols: Sequence[int], names: Sequence[str],
                     keep: set[int] | frozenset[int] = frozenset()) -> int | None:
    """The first column of ``cols`` (not in ``keep``) that a rank error names as dependent on the others, or None."""
    where = {names[c]: c for c in cols}
    bad = [where[t] for t in exc.dependent_terms if t in where and where[t] not in keep]
    return bad[0] if bad else None


def _default_max_terms(fitter: SubsetFitter, n_cols: int, min_rows_per_term: float) -> int:
    return max(1, min(n_cols, int(fitter.n // max(min_rows_per_term, 1.0)), fitter.n - 1))


def frols_select(
    fitter: SubsetFitter,
    forced: Sequence[int],
    *,
    criterion: str = "bic",
    err_tol: float = 1e-3,
    max_terms: int | None = None,
    min_rows_per_term: float = 10.0,
    noise_passes: int = 4,
    level: float | np.ndarray = 0.05,
    els_options: dict[str, Any],
    noise_search: str = "joint",
    prune: bool = False,
) -> tuple[list[int], ForwardPath, list[dict[str, Any]], np.ndarray | None]:
    """FROLS with the noise-term passes described in the module docstring.

    Parameters
    ----------
    fitter : SubsetFitter
        Fitter of the design.
    forced : sequence of int
        Columns always entered first.
    criterion : {"bic", "aic", "ftest", "err"}
        Stopping rule.
    err_tol : float
        Tolerance of the ``err`` stop.
    max_terms : int, optional
        Longest forward path.
    min_rows_per_term : float
        Default ``max_terms``: as many terms as leave this many rows per term.
    noise_passes : int
        Most rounds of the noise search.
    level : float or ndarray
        Per-term level (or step-down levels by rank) of the ``ftest`` stop.
    els_options : dict
        Options of the fits between passes.
    noise_search : {"joint", "alternate"}
        Joint passes over all candidates (default), or alternating noise and process stages.
    prune : bool, default False
        After every pass, drop the terms whose partial F fails at ``level`` in the selected model
        (:func:`prune_path`; meant for the ``ftest`` stop).

    Returns
    -------
    selected : list of int
        Chosen columns in order of entry.
    path : ForwardPath
        The last forward pass.
    passes : list of dict
        ``{"pass", "stage", "selected"}`` per pass.
    errors : ndarray or None
        Prediction errors of the selected model (None if the candidates have no noise terms).
    """
    if noise_search not in ("alternate", "joint"):
        raise ParameterError(f"noise_search must be 'alternate' or 'joint'; got {noise_search!r}")
    design = fitter.design
    n = fitter.n
    noise_mask = fitter.noise_mask
    proc = [int(c) for c in fitter.proc]
    all_cols = list(range(design.p))
    noise_cols = [c for c in all_cols if noise_mask[c]]
    forced = [int(f) for f in forced]
    forced_set = set(forced)
    has_noise = bool(noise_mask.any())

    def one_pass(cols: list[int], eps: np.ndarray | None, first: list[int]) -> tuple[list[int], ForwardPath]:
        # ``first``: entered before the search (forced, then the other stage's terms)
        cols = list(dict.fromkeys([*first, *cols]))
        mt = max_terms if max_terms is not None else _default_max_terms(fitter, len(cols), min_rows_per_term)
        mt = max(mt, len(first))
        t, b, rho2, *_ = fitter.compressed(np.asarray(cols, dtype=int), eps)
        fcols = [f for f in first if f in cols]
        path = forward_path(
            t,
            b,
            rho2,
            cols,
            forced=fcols,
            max_terms=mt,
            yy=fitter.yy,
            stop_err_tol=err_tol if criterion == "err" else None,
        )
        offset = sum(1 for c in fcols if c not in forced_set)  # free terms already chosen: step-down ranks
        k = path.size(criterion, n, err_tol, level, rank_offset=offset)
        chosen = path.order[:k]
        if prune:
            chosen = prune_path(fitter, chosen, eps, forced, level)
        return chosen, path

    def record(i: int, stage: str, sel: list[int]) -> None:
        passes.append({"pass": i, "stage": stage, "selected": [fitter.names[c] for c in sel]})

    def fit_of(cols: list[int], initial_errors: np.ndarray | None = None) -> tuple[list[int], Any]:
        # the forward pass's rank test (1e-10 of a column's norm, in the order of entry) is looser than the
        # prediction-error fit's (Cholesky pivots of 1e-7 in column order): a chosen term the fit names as
        # dependent on the others leaves the selection (measured: a 1 kHz servo position with a cubic set, where
        # FROLS chose z(n-1)^2*z(n-3) beside z(n-1)*z(n-3)^2, z(n-1)^3 and z(n-3)^3 and the fit stopped)
        cols = list(cols)
        while True:
            try:
                return cols, fitter.els(sorted(cols), initial_errors=initial_errors, **els_options)
            except RankDeficientError as exc:
                bad = dependent_column(exc, cols, fitter.names, forced_set)
                if bad is None or len(cols) <= 1:
                    raise
                cols.remove(bad)
                passes.append({"pass": len(passes) + 1, "stage": "dependent",
                               "selected": [fitter.names[c] for c in cols], "dropped": fitter.names[bad]})

    passes: list[dict[str, Any]] = []
    sel, path = one_pass(proc, None, forced)
    record(1, "process", sel)
    eps = None
    if not has_noise:
        return sel, path, passes, eps
    sel, fit = fit_of(sel)
    eps = fit.prediction_errors
    seen = {frozenset(sel)}
    for i in range(2, noise_passes + 2):
        if noise_search == "joint":
            new, path = one_pass(all_cols, eps, forced)
            record(i, "joint", new)
        else:
            keep_proc = [c for c in sel if not noise_mask[c]]
            stage, path = one_pass(noise_cols, eps, [*forced, *[c for c in keep_proc if c not in forced_set]])
            noise_sel = [c for c in stage if noise_mask[c] and c not in forced_set]
            record(i, "noise", stage)
            if noise_sel:
                stage, fit = fit_of(sorted(set(stage)), eps)
                noise_sel = [c for c in noise_sel if c in set(stage)]
                eps = fit.prediction_errors
            new, path = one_pass(proc, eps, [*forced, *noise_sel])
            record(i, "process", new)
        new, fit = fit_of(new, eps)
        eps = fit.prediction_errors
        stable = frozenset(new) in seen
        seen.add(frozenset(new))
        sel = new
        if stable:
            break
    return sel, path, passes, eps


def frols_preselect(
    fitter: SubsetFitter,
    forced: Sequence[int],
    *,
    criterion: str = "bic",
    max_terms: int | None = None,
    min_rows_per_term: float = 10.0,
    els_options: dict[str, Any],
) -> list[int]:
    """Forward pre-selection for the combined strategy: FROLS (BIC stop by default).

    Returns
    -------
    list of int
        Sorted pre-selected columns (forced columns included).
    """
    kw = {k: v for k, v in els_options.items() if k in ("max_iter", "tol")}
    kw["warn"] = False
    sel, *_ = frols_select(
        fitter,
        forced,
        criterion=criterion,
        max_terms=max_terms,
        min_rows_per_term=min_rows_per_term,
        els_options=kw,
    )
    return sorted(set(sel) | {int(f) for f in forced})

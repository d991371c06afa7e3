"""Basis-function candidates that are numerically combinations of the candidates before them, on given data.

A basis function with a scale far above the signal's amplitude is linear there: ``tanh[x]`` ≈ x − x³/3, so for
signals of amplitude 10⁻³ the column of ``tanh[u(n)]`` differs from that of ``u(n)`` by a few parts in 10⁷ of its
norm — collinear at the resolution of the prediction-error normal equations.  The default additive set has unit
scales in the signal's units, so the same record in other units (volts → kilovolts) turns a full-rank design
into a rank-deficient one.  :func:`redundant_candidates` finds such columns: in candidate order, a column whose
part outside the span of the kept columns before it is below :data:`REDUNDANT_RTOL` of its norm is redundant.
The noise columns are built from the residuals of least squares on the kept process columns (their amplitude
is what decides whether ``tanh[e(n-k)]`` is linear in ``e(n-k)``).
"""

from __future__ import annotations

import numpy as np
import scipy.linalg

from ..regressors import Design
from ..terms import Lagged

__all__ = ["REDUNDANT_RTOL", "Redundancy", "redundant_candidates"]

REDUNDANT_RTOL = 1e-6
"""Relative size of a column's part outside the span of the kept candidates before it below which the column is
redundant.  The prediction-error fit needs 10⁻⁷ of the column-scaled Gram's Cholesky pivots
(:data:`narmax.estimation.pem._RANK_RTOL`); the margin covers the errors moving between fits.  At unit scales on
the F-16 record (errors ≈ 0.05) ``tanh[e(n-1)]`` keeps ≈ 10⁻³ of its norm outside ``e(n-1)``: not touched."""


class Redundancy:
    """A candidate found redundant: its column, and the kept columns it is (nearly) a combination of.

    Parameters
    ----------
    column : int
        Design column of the redundant candidate.
    partners : list of int
        Kept design columns with the largest weights in its least-squares combination (at most three).
    residual : float
        Its part outside the span of the kept columns before it, relative to its norm.
    """

    def __init__(self, column: int, partners: list[int], residual: float) -> None:
        self.column = int(column)
        self.partners = [int(c) for c in partners]
        self.residual = float(residual)

    def describe(self, names: list[str]) -> str:
        """``'tanh[u(n)]' ≈ combination of 'u(n)', … (residual 3e-09)`` with the design's term names."""
        with_ = ", ".join(repr(names[c]) for c in self.partners) or "the other terms"
        return f"{names[self.column]!r} ≈ a combination of {with_} (residual {self.residual:.1e} of its norm)"


def _sequential(x: np.ndarray, droppable: np.ndarray, rtol: float) -> tuple[list[int], list[tuple[int, float]]]:
    """Kept and redundant column positions of ``x`` in column order (the redundant ones with their residual).

    Only ``droppable`` columns are ever redundant; a column that is not droppable but lies in the span of those
    before it (an exact alias, which the estimators name in their rank errors) is kept and left out of the span.
    """
    norms = np.sqrt(np.einsum("ij,ij->j", x, x))
    dropped: list[tuple[int, float]] = []
    basis: list[int] = []
    candidates = []
    for j in range(x.shape[1]):
        if np.isfinite(norms[j]) and norms[j] > 0.0:
            candidates.append(j)
        elif droppable[j]:
            dropped.append((j, 0.0))
    while candidates:
        # unpivoted QR of the columns in order: |R_jj| is column j's part outside the span of those before it
        scaled = x[:, candidates] / norms[candidates]
        r = scipy.linalg.qr(scaled, mode="r", check_finite=False)[0]
        diag = np.abs(np.diag(r))
        bad = np.flatnonzero(diag < rtol)
        if not bad.size:
            basis = candidates
            break
        # the first one only: a redundant column's reflector is noise and perturbs the columns after it
        first = int(bad[0])
        if droppable[candidates[first]]:
            dropped.append((candidates[first], float(diag[first])))
        candidates = candidates[:first] + candidates[first + 1 :]
    return basis, sorted(dropped)


def _partners(x: np.ndarray, kept: list[int], j: int) -> list[int]:
    """The (at most three) kept columns before ``j`` with the largest weights in ``x[:, j]``'s least squares."""
    before = [c for c in kept if c < j]
    if not before:
        return []
    coef = scipy.linalg.lstsq(x[:, before], x[:, j], lapack_driver="gelsy", check_finite=False)[0]
    weight = np.abs(coef) * np.sqrt(np.einsum("ij,ij->j", x[:, before], x[:, before]))
    order = np.argsort(-weight)[:3]
    return [before[i] for i in order if weight[i] > 1e-3 * weight.max()]


def _has_basis(term) -> bool:
    """True when the term applies a basis function (``tanh[…]``, …): only those can be linear at the data's scale."""
    return any(not isinstance(atom, Lagged) for atom, _ in term.factors)


def redundant_candidates(design: Design, rtol: float = REDUNDANT_RTOL) -> list[Redundancy]:
    """The basis-function candidates of ``design`` that are numerically combinations of the candidates before them.

    Only candidates with a basis function (``tanh[u(n)]``, ``tanh[e(n-1)]`` …) are judged: a polynomial or plain
    lagged candidate that aliases others (a held input's lag products, two equal input columns) is left to the
    estimators, which name it in their rank errors or fall back to a pre-selection.  Process columns first (in
    candidate order), then the noise columns built from the residuals of least squares on the kept process
    columns, judged against the kept process columns and the noise columns before them.

    Parameters
    ----------
    design : Design
        Candidate terms and records.
    rtol : float, default REDUNDANT_RTOL
        Relative residual below which a column is redundant.

    Returns
    -------
    list of Redundancy
        In design-column order; empty when every candidate adds a direction of its own.
    """
    proc = np.flatnonzero(~design.noise_mask)
    noise = np.flatnonzero(design.noise_mask)
    has_basis = np.array([_has_basis(t) for t in design.terms], dtype=bool)
    with np.errstate(all="ignore"):
        xp = design.matrix(None, proc) if proc.size else np.zeros((design.n_rows, 0))
        kept_p, dropped_p = _sequential(xp, has_basis[proc], rtol)
        out = [Redundancy(proc[j], [proc[c] for c in _partners(xp, kept_p, j)], res) for j, res in dropped_p]
        if noise.size:
            base = xp[:, kept_p]
            theta = (scipy.linalg.lstsq(base, design.target, lapack_driver="gelsy", check_finite=False)[0]
                     if kept_p else np.zeros(0))
            eps = design.target - base @ theta
            x = np.hstack([base, design.matrix(eps, noise)])
            cols = np.concatenate([proc[kept_p], noise]).astype(int)
            droppable = np.concatenate([np.zeros(len(kept_p), dtype=bool), has_basis[noise]])
            kept, dropped = _sequential(x, droppable, rtol)
            out += [Redundancy(cols[j], [cols[c] for c in _partners(x, kept, j)], res)
                    for j, res in dropped if j >= len(kept_p)]
    return sorted(out, key=lambda r: r.column)

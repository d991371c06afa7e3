"""One-step-ahead prediction and free-run simulation of a NARMAX model.

Both are recursions in one signal: one-step prediction feeds back the model's own prediction
errors ``e`` (with the measured past outputs), free-run simulation feeds back its own outputs
(with ``e = 0``).  Terms that do not involve the fed-back signal are evaluated in one vectorised
pass; for the others, the part that does not involve it is also precomputed as a per-sample
multiplier, and only the fed-back atoms are evaluated inside the loop — in a compiled (numba)
kernel when every such atom is a lagged value or a built-in basis of a lagged value, otherwise in
a plain Python loop.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numba
import numpy as np

from .data import Record
from .regressors import _term_column, record_signals
from .terms import Lagged, Term

__all__ = ["one_step_record", "free_run_record", "design_prediction_errors"]


@numba.njit(cache=True)
def _basis_value(kind: int, v: float, param: float) -> float:
    if kind == 1:
        return math.tanh(v / param)
    if kind == 2:
        return 0.5 * (1.0 + math.tanh(0.5 * v / param))
    if kind == 3:
        x = v / param
        return -1.0 if x < -1.0 else (1.0 if x > 1.0 else x)
    return v


@numba.njit(cache=True)
def _recurse(x, mult, term_ptr, a_lag, a_ipow, a_kind, a_param, a_opow, buf, target, start, mode):
    """Run the feedback recursion in place.

    mode 0 (one-step): buf holds prediction errors, pred[n] = x[n] + Σ ..., buf[n] = target[n] - pred[n].
    mode 1 (free run): buf holds simulated outputs, buf[n] = x[n] + Σ ....
    Returns the prediction array (rows start…N-1 filled).
    """
    n_total = buf.shape[0]
    n_terms = term_ptr.shape[0] - 1
    pred = np.empty(n_total)
    for n in range(start, n_total):
        acc = x[n - start]
        for j in range(n_terms):
            prod = mult[n - start, j]
            for a in range(term_ptr[j], term_ptr[j + 1]):
                v = buf[n - a_lag[a]]
                if a_ipow[a] != 1:
                    v = v ** a_ipow[a]
                if a_kind[a] != 0:
                    v = _basis_value(a_kind[a], v, a_param[a])
                if a_opow[a] != 1:
                    v = v ** a_opow[a]
                prod *= v
            acc += prod
        pred[n] = acc
        if mode == 0:
            buf[n] = target[n] - acc
        else:
            buf[n] = acc
    return pred


def _compile_feedback(atoms_per_term: list[list[tuple]]):
    """Encode the fed-back atoms for the numba kernel, or return None if one is not supported."""
    ptr = [0]
    lag, ipow, kind, param, opow = [], [], [], [], []
    for atoms in atoms_per_term:
        for atom, power in atoms:
            if isinstance(atom, Lagged):
                lag.append(atom.lag), ipow.append(1), kind.append(0), param.append(1.0), opow.append(power)
                continue
            inner = atom.inner.factors
            if atom.basis.kernel_id == 0 or len(inner) != 1 or not isinstance(inner[0][0], Lagged):
                return None
            lag.append(inner[0][0].lag)
            ipow.append(inner[0][1])
            kind.append(atom.basis.kernel_id)
            param.append(float(atom.param))
            opow.append(power)
        ptr.append(len(lag))
    as_int = lambda v: np.asarray(v, dtype=np.int64)  # noqa: E731
    return (as_int(ptr), as_int(lag), as_int(ipow), as_int(kind), np.asarray(param, float), as_int(opow))


def _python_recurse(x, mult, fb_atoms, buf, target, start, mode, signals):
    """Reference loop for fed-back atoms the compiled kernel cannot evaluate (user bases)."""
    n_total = buf.shape[0]
    pred = np.full(n_total, np.nan)
    sig = signals
    for n in range(start, n_total):
        acc = x[n - start]
        for j, atoms in enumerate(fb_atoms):
            prod = mult[n - start, j]
            for atom, power in atoms:
                prod *= float(_term_column(Term(((atom, 1),)), sig, n, n + 1, {})[0]) ** power
            acc += prod
        pred[n] = acc
        buf[n] = target[n] - acc if mode == 0 else acc
    return pred


def _run(terms: Sequence[Term], theta: np.ndarray, record: Record, start: int, feedback: str):
    theta = np.asarray(theta, dtype=float)
    n = record.n_samples
    if feedback == "e":
        known = record_signals(record)
        buf = np.zeros(n)
        mode = 0
    else:
        known = record_signals(record, np.zeros(n))
        buf = np.array(record.z, dtype=float)  # warm start: measured outputs before `start`
        buf[start:] = 0.0
        mode = 1
    rows = n - start
    x = np.zeros(rows)
    cache: dict = {}
    fb_terms, fb_atoms, fb_theta = [], [], []
    for term, th in zip(terms, theta, strict=True):
        if not term.involves(feedback):
            x += th * _term_column(term, known, start, n, cache)
            continue
        static = [(a, p) for a, p in term.factors if feedback not in a.signals]
        fb_terms.append(Term(static))
        fb_atoms.append([(a, p) for a, p in term.factors if feedback in a.signals])
        fb_theta.append(th)
    mult = np.empty((rows, len(fb_terms)))
    for j, (t, th) in enumerate(zip(fb_terms, fb_theta, strict=True)):
        mult[:, j] = th * _term_column(t, known, start, n, cache)
    target = np.asarray(record.z, dtype=float)
    encoded = _compile_feedback(fb_atoms)
    with np.errstate(over="ignore", invalid="ignore"):
        if encoded is None:
            pred = _python_recurse(x, mult, fb_atoms, buf, target, start, mode, {**known, feedback: buf})
        else:
            pred = _recurse(x, mult, *encoded, buf, target, start, mode)
    pred[:start] = np.nan
    return pred, buf


def one_step_record(terms: Sequence[Term], theta: np.ndarray, record: Record, start: int):
    """One-step-ahead prediction on one record.

    Returns
    -------
    prediction, errors : ndarray, shape (N,)
        ``prediction[n]`` for ``n >= start`` (NaN before), and the prediction errors
        ``z - prediction`` (zero before ``start``: the pre-sample convention).
    """
    pred, eps = _run(terms, theta, record, start, "e")
    return pred, eps


def free_run_record(terms: Sequence[Term], theta: np.ndarray, record: Record, start: int) -> np.ndarray:
    """Free-run simulation on one record (own past outputs, e = 0, measured outputs before ``start``).

    Returns
    -------
    ndarray, shape (N,)
        Simulated output for ``n >= start`` (NaN before).
    """
    pred, _ = _run(terms, theta, record, start, "z")
    return pred


def design_prediction_errors(design, columns, theta: np.ndarray) -> np.ndarray:
    """One-step prediction errors of the sub-model ``columns`` of a :class:`~narmax.regressors.Design`.

    Parameters
    ----------
    design : Design
        Candidate terms and records.
    columns : sequence of int
        Columns of the sub-model, in the order of ``theta``.
    theta : ndarray
        Coefficients.

    Returns
    -------
    ndarray, shape (design.n_rows,)
        The errors on the design's rows, records stacked (pre-sample errors zero).
    """
    terms = [design.terms[c] for c in columns]
    out = []
    for r in design.records:
        _, eps = one_step_record(terms, theta, r, design.max_lag)
        out.append(eps[design.max_lag :])
    return np.concatenate(out)

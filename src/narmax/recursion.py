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

__all__ = ["Recursion", "one_step_record", "free_run_record", "output_lag", "design_prediction_errors"]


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
def _atom_transform(v: float, ipow: int, kind: int, param: float, opow: int) -> float:
    """One atom's transform of a fed-back value: inner power, basis function, outer power."""
    if ipow != 1:
        v = v**ipow
    if kind != 0:
        v = _basis_value(kind, v, param)
    if opow != 1:
        v = v**opow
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
                prod *= _atom_transform(buf[n - a_lag[a]], a_ipow[a], a_kind[a], a_param[a], a_opow[a])
            acc += prod
        pred[n] = acc
        if mode == 0:
            buf[n] = target[n] - acc
        else:
            buf[n] = acc
    return pred


@numba.njit(cache=True)
def _recurse_cached(x, mult, term_ptr, a_lag, a_tid, t_ipow, t_kind, t_param, t_opow, buf, target, start, mode):
    """:func:`_recurse` with every distinct atom transform of the fed-back signal evaluated once per sample.

    The atoms of :func:`_recurse` (``a_lag``, and per atom the transform ``a_tid`` into the table
    ``t_ipow, t_kind, t_param, t_opow``) are values ``f_t(buf[n - lag])``; here ``f_t(buf[n])`` is computed
    once, when ``buf[n]`` is set, and kept in a table, instead of once per atom and lag (for the 27-term tanh
    set: one tanh per sample instead of four).  Same arithmetic in the same order, so the same bits.  ``mult``
    may have a single row (a constant multiplier per term).
    """
    n_total = buf.shape[0]
    n_terms = term_ptr.shape[0] - 1
    n_tr = t_ipow.shape[0]
    pred = np.empty(n_total)
    tab = np.empty((n_total, n_tr))
    for n in range(start):
        for t in range(n_tr):
            tab[n, t] = _atom_transform(buf[n], t_ipow[t], t_kind[t], t_param[t], t_opow[t])
    row_step = 1 if mult.shape[0] > 1 else 0
    for n in range(start, n_total):
        acc = x[n - start]
        r = (n - start) * row_step
        for j in range(n_terms):
            prod = mult[r, j]
            for a in range(term_ptr[j], term_ptr[j + 1]):
                prod *= tab[n - a_lag[a], a_tid[a]]
            acc += prod
        pred[n] = acc
        if mode == 0:
            v = target[n] - acc
        else:
            v = acc
        buf[n] = v
        for t in range(n_tr):
            tab[n, t] = _atom_transform(v, t_ipow[t], t_kind[t], t_param[t], t_opow[t])
    return pred


def _cached_encoding(encoded):
    """The table form of :func:`_compile_feedback`'s encoding for :func:`_recurse_cached`."""
    ptr, lag, ipow, kind, param, opow = encoded
    table: dict[tuple, int] = {}
    tid = []
    for spec in zip(ipow.tolist(), kind.tolist(), param.tolist(), opow.tolist(), strict=True):
        tid.append(table.setdefault(spec, len(table)))
    specs = list(table)
    as_int = lambda v: np.asarray(v, dtype=np.int64)  # noqa: E731
    return (
        ptr,
        lag,
        as_int(tid),
        as_int([s[0] for s in specs]),
        as_int([s[1] for s in specs]),
        np.asarray([s[2] for s in specs], dtype=float),
        as_int([s[3] for s in specs]),
    )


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


class Recursion:
    """One-step or free-run recursion of fixed terms on one record, set up once.

    The columns that do not depend on the fed-back signal, and the static multipliers of the terms
    that do, are computed here once; :meth:`run` then costs one product and the compiled loop, so a
    caller that runs the same terms on the same record for many θ (an estimator's line search, the
    initial-state fit) pays for the regressors only once.

    Parameters
    ----------
    terms : sequence of Term
        The model terms.
    record : Record
        Inputs (and measured outputs: the targets of one-step prediction, the warm start of the free run).
    start : int
        First predicted sample (at least the terms' largest lag).
    feedback : {"e", "z"}
        ``"e"``: one-step prediction (the model's own prediction errors fed back, measured outputs as
        regressors); ``"z"``: free run (the model's own outputs fed back, e = 0, so terms with e vanish).
    """

    def __init__(self, terms: Sequence[Term], record: Record, start: int, feedback: str) -> None:
        if feedback not in ("e", "z"):
            raise ValueError(f"feedback must be 'e' or 'z', got {feedback!r}")
        self.terms = list(terms)
        self.record = record
        self.start = int(start)
        self.feedback = feedback
        n = record.n_samples
        self.known = record_signals(record) if feedback == "e" else record_signals(record, np.zeros(n))
        cache: dict = {}
        self.fixed_idx: list[int] = []
        self.fb_idx: list[int] = []
        fixed_cols, static_cols, fb_atoms = [], [], []
        for j, term in enumerate(self.terms):
            if not term.involves(feedback):
                self.fixed_idx.append(j)
                fixed_cols.append(_term_column(term, self.known, self.start, n, cache))
                continue
            static = Term([(a, p) for a, p in term.factors if feedback not in a.signals])
            self.fb_idx.append(j)
            static_cols.append(_term_column(static, self.known, self.start, n, cache))
            fb_atoms.append([(a, p) for a, p in term.factors if feedback in a.signals])
        self.fixed = fixed_cols  # contiguous columns: x accumulates them term by term
        self.static = static_cols  # the static multiplier of every fed-back term
        self.fb_atoms = fb_atoms
        self.encoded = _compile_feedback(fb_atoms)
        self._cached = None if self.encoded is None else _cached_encoding(self.encoded)
        self.target = np.asarray(record.z, dtype=float)

    def run(self, theta: np.ndarray, initial: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Run the recursion at ``theta``.

        Parameters
        ----------
        theta : ndarray
            One coefficient per term.
        initial : ndarray, optional
            Free run only: the outputs at samples ``start − len(initial) … start − 1`` (default the
            measured ones).

        Returns
        -------
        prediction : ndarray, shape (N,)
            Predictions for ``n >= start`` (NaN before).
        buffer : ndarray, shape (N,)
            The fed-back signal: prediction errors (zero before ``start``) or the simulated outputs
            (the initial values before ``start``).
        """
        theta = np.asarray(theta, dtype=float)
        n = self.record.n_samples
        if self.feedback == "e":
            buf = np.zeros(n)
            mode = 0
        else:
            buf = np.array(self.record.z, dtype=float)  # warm start: measured outputs before `start`
            buf[self.start :] = 0.0
            if initial is not None:
                initial = np.asarray(initial, dtype=float).reshape(-1)
                if initial.size > self.start:
                    raise ValueError(f"{initial.size} initial values for a free run that starts at {self.start}")
                buf[self.start - initial.size : self.start] = initial
            mode = 1
        x = np.zeros(n - self.start)
        for k, j in enumerate(self.fixed_idx):  # term by term, in term order (summation order fixed)
            x += theta[j] * self.fixed[k]
        mult = np.empty((n - self.start, len(self.fb_idx)))
        for k, j in enumerate(self.fb_idx):
            mult[:, k] = theta[j] * self.static[k]
        with np.errstate(over="ignore", invalid="ignore"):
            if self.encoded is None:
                signals = {**self.known, self.feedback: buf}
                pred = _python_recurse(x, mult, self.fb_atoms, buf, self.target, self.start, mode, signals)
            else:
                pred = _recurse_cached(x, mult, *self._cached, buf, self.target, self.start, mode)
        pred[: self.start] = np.nan
        return pred, buf


def output_lag(terms: Sequence[Term]) -> int:
    """Largest lag of the output z over ``terms``: the length of the free run's initial state (0: none)."""
    return max((t.max_lag("z") for t in terms if t.involves("z")), default=0)


def one_step_record(terms: Sequence[Term], theta: np.ndarray, record: Record, start: int):
    """One-step-ahead prediction on one record.

    Returns
    -------
    prediction, errors : ndarray, shape (N,)
        ``prediction[n]`` for ``n >= start`` (NaN before), and the prediction errors
        ``z - prediction`` (zero before ``start``: the pre-sample convention).
    """
    return Recursion(terms, record, start, "e").run(theta)


def free_run_record(
    terms: Sequence[Term], theta: np.ndarray, record: Record, start: int, initial: np.ndarray | None = None
) -> np.ndarray:
    """Free-run simulation on one record (own past outputs, e = 0).

    Parameters
    ----------
    terms : sequence of Term
        Model terms.
    theta : ndarray
        Coefficients.
    record : Record
        Inputs (the measured outputs are used only before ``start``, as initial conditions).
    start : int
        First simulated sample.
    initial : ndarray, optional
        Outputs at samples ``start − len(initial) … start − 1`` to start from instead of the measured
        ones (an estimated initial state).

    Returns
    -------
    ndarray, shape (N,)
        Simulated output for ``n >= start`` (NaN before).
    """
    return Recursion(terms, record, start, "z").run(theta, initial)[0]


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

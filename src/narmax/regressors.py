"""Regressor matrix Ψ from candidate terms and records (vectorised, exact lag alignment).

Rows are the time instants ``n = L, …, N-1`` of every record, where ``L`` is the largest lag of
the candidate set; several records are stacked and no lag ever reaches across a record boundary.
The error signal ``e`` is supplied as the stacked prediction errors of those rows; before the
first row of each record it is zero (the usual pre-sample convention of ELS).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .data import Record, as_records, input_names_for
from .errors import DataError
from .terms import BasisCall, Lagged, Term

__all__ = ["evaluate_terms", "Design", "record_signals"]


def record_signals(record: Record, e: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Map canonical signal names (``u``/``u1``…, ``z``, optionally ``e``) to full-length arrays."""
    names = input_names_for(record.n_inputs)
    signals = {name: record.u[:, i] for i, name in enumerate(names)}
    signals["z"] = record.z
    if e is not None:
        signals["e"] = e
    return signals


def _atom_column(atom, signals, start: int, stop: int, cache: dict) -> np.ndarray:
    col = cache.get(atom)
    if col is not None:
        return col
    if isinstance(atom, Lagged):
        try:
            arr = signals[atom.signal]
        except KeyError:
            raise DataError(f"term needs signal {atom.signal!r}, which the data does not have") from None
        col = arr[start - atom.lag : stop - atom.lag]
    else:
        assert isinstance(atom, BasisCall)
        inner = _term_column(atom.inner, signals, start, stop, cache)
        col = np.asarray(atom.basis.func(inner, atom.param), dtype=float)
    cache[atom] = col
    return col


def _term_column(term: Term, signals, start: int, stop: int, cache: dict) -> np.ndarray:
    if term.is_constant:
        return np.ones(stop - start)
    col = None
    for atom, power in term.factors:
        a = _atom_column(atom, signals, start, stop, cache)
        if power > 1:
            a = a**power
        col = a.copy() if col is None else col * a
    return col


def evaluate_terms(
    terms: Sequence[Term], signals: dict[str, np.ndarray], start: int, stop: int | None = None
) -> np.ndarray:
    """Columns of ``terms`` for rows ``start…stop-1`` of one record.

    Parameters
    ----------
    terms : sequence of Term
        Terms to evaluate.
    signals : dict
        Full-length arrays keyed by canonical signal name.
    start, stop : int
        Row range (``start`` must be at least the largest lag of the terms).

    Returns
    -------
    ndarray, shape (stop - start, len(terms))
    """
    n = len(next(iter(signals.values())))
    stop = n if stop is None else stop
    cache: dict = {}
    out = np.empty((stop - start, len(terms)))
    for j, term in enumerate(terms):
        out[:, j] = _term_column(term, signals, start, stop, cache)
    return out


class Design:
    """Regressor-matrix builder for a fixed candidate list over one or more records.

    The columns that do not involve ``e`` are computed once; :meth:`matrix` only recomputes the
    noise columns from the supplied prediction errors, which is what every ELS iteration and every
    elimination step needs.

    Parameters
    ----------
    terms : sequence of Term
        Candidate terms (columns of Ψ, in this order).
    records : Record or sequence of Record
        Identification data.
    max_lag : int, optional
        First row of every record; defaults to the largest lag over ``terms``.
    """

    def __init__(self, terms: Sequence[Term], records, *, max_lag: int | None = None) -> None:
        self.terms = list(terms)
        self.records = as_records(records)
        self.n_inputs = self.records[0].n_inputs
        allowed = set(input_names_for(self.n_inputs)) | {"z", "e"}
        for t in self.terms:
            extra = t.signals - allowed
            if extra:
                raise DataError(
                    f"term {str(t)!r} uses signal {sorted(extra)[0]!r}, but the data has inputs "
                    f"{', '.join(input_names_for(self.n_inputs))}"
                )
        lag = max((t.max_lag() for t in self.terms), default=0)
        self.max_lag = lag if max_lag is None else max(int(max_lag), lag)
        for i, r in enumerate(self.records):
            if r.n_samples <= self.max_lag:
                raise DataError(
                    f"record {i} has {r.n_samples} samples, not more than the largest lag {self.max_lag}"
                )
        self.row_counts = [r.n_samples - self.max_lag for r in self.records]
        self.n_rows = int(sum(self.row_counts))
        if self.n_rows <= len(self.terms):
            raise DataError(
                f"too few samples: {self.n_rows} usable rows (after the largest lag {self.max_lag}) "
                f"for {len(self.terms)} terms"
            )
        self.offsets = np.concatenate([[0], np.cumsum(self.row_counts)]).astype(int)
        self.target = np.concatenate([r.z[self.max_lag :] for r in self.records])
        self.noise_mask = np.array([t.is_noise for t in self.terms], dtype=bool)
        self._fixed = np.empty((self.n_rows, len(self.terms)))
        self._caches: list[dict] = []
        fixed_terms = [t for t in self.terms if not t.is_noise]
        fixed_idx = np.flatnonzero(~self.noise_mask)
        for r, lo, hi in zip(self.records, self.offsets[:-1], self.offsets[1:], strict=True):
            cache: dict = {}
            sig = record_signals(r)
            for j, term in zip(fixed_idx, fixed_terms, strict=True):
                self._fixed[lo:hi, j] = _term_column(term, sig, self.max_lag, r.n_samples, cache)
            # keep only the caches of atoms that noise terms may multiply with
            self._caches.append({a: c for a, c in cache.items() if not a.signals & {"e"}})
        self._fixed[:, self.noise_mask] = 0.0

    @property
    def p(self) -> int:
        """Number of candidate terms."""
        return len(self.terms)

    @property
    def term_names(self) -> list[str]:
        """Canonical text of the candidate terms."""
        return [str(t) for t in self.terms]

    def pad_errors(self, eps: np.ndarray) -> list[np.ndarray]:
        """Full-length per-record error signals from stacked row errors (zero before the first row)."""
        eps = np.asarray(eps, dtype=float)
        if eps.shape != (self.n_rows,):
            raise DataError(f"error vector has shape {eps.shape}, expected ({self.n_rows},)")
        out = []
        for r, lo, hi in zip(self.records, self.offsets[:-1], self.offsets[1:], strict=True):
            full = np.zeros(r.n_samples)
            full[self.max_lag :] = eps[lo:hi]
            out.append(full)
        return out

    def matrix(self, eps: np.ndarray | None = None, columns: Sequence[int] | np.ndarray | None = None) -> np.ndarray:
        """Regressor matrix Ψ for the chosen columns, with noise columns built from ``eps``.

        Parameters
        ----------
        eps : ndarray, shape (n_rows,), optional
            Prediction errors of the rows; ``None`` means zero errors.
        columns : sequence of int, optional
            Column indices (default all).

        Returns
        -------
        ndarray, shape (n_rows, len(columns))
        """
        cols = np.arange(self.p) if columns is None else np.asarray(columns, dtype=int)
        out = self._fixed[:, cols]  # fancy indexing copies
        noise_pos = np.flatnonzero(self.noise_mask[cols])
        if noise_pos.size == 0 or eps is None:
            return out
        padded = self.pad_errors(eps)
        for r, e_full, lo, hi, base in zip(
            self.records, padded, self.offsets[:-1], self.offsets[1:], self._caches, strict=True
        ):
            sig = record_signals(r, e_full)
            cache = dict(base)
            for k in noise_pos:
                out[lo:hi, k] = _term_column(self.terms[cols[k]], sig, self.max_lag, r.n_samples, cache)
        return out

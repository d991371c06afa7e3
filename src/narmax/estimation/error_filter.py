"""The prediction-error gradient of a NARMAX sub-model: the error filter and the filtered regressors.

Pseudo-linear ELS converges only when the noise model satisfies a strictly-positive-real
condition (1/C(q) − 1/2 SPR for a linear MA part).  Output-additive noise on a lightly damped
structure violates it: the noise polynomial of the true model equals the AR polynomial (Eq. 21),
whose roots lie next to the unit circle, and ELS then oscillates (measured on the paper's
aeroelastic system: a relative residual change of ~0.1 per iteration after hundreds of
iterations, estimates 60–140 standard errors off).  The paper names PEM — the true gradient — as
the alternative.  This module holds its building blocks; the Gauss–Newton fit that uses them is
:func:`narmax.estimation.pem.pem_fit`, and the ELS covariance that uses them is
:mod:`narmax.estimation.sandwich`.

The gradient of ε(n; θ) = z(n) − Σ_j θ_j ψ_j(n; ε) is the recursion

    g(n) = −ψ(n) − Σ_l D_l(n) g(n − l),   D_l(n) = Σ_j θ_j ∂ψ_j(n)/∂ε(n − l),

a time-varying filter of the regressors (for a linear noise model, filtering by 1/C(q)).  The
covariance σ̂²(GᵀG)⁻¹ is the asymptotically correct one, where the ELS value σ̂²(ΨᵀΨ)⁻¹ is
optimistic for the AR terms.
"""

from __future__ import annotations

import numba
import numpy as np

from ..recursion import design_prediction_errors
from ..regressors import Design, _atom_column, _term_column, record_signals
from ..terms import BasisCall, Lagged

__all__ = [
    "prediction_errors",
    "term_derivative",
    "lag_coefficients",
    "gradient",
    "filter_coefficients",
    "ar_filter",
    "filtered",
    "basis_of_errors",
    "spectral_radius",
    "constant_filter",
    "FilteredColumns",
]


prediction_errors = design_prediction_errors


def term_derivative(
    term, lag: int, signals, start: int, stop: int, cache, signal: str = "e"
) -> np.ndarray | None:
    """∂term(n)/∂signal(n − lag) on rows start…stop−1 (None when the term does not depend on it).

    The one derivative of the library's recursions: with ``signal="e"`` it gives the prediction-error
    gradient's filter (:func:`filter_coefficients`), with ``signal="z"`` — evaluated on the simulated
    output — the free-run sensitivity filter of :mod:`narmax.estimation.simulation`.

    Parameters
    ----------
    term : Term
        The term.
    lag : int
        Lag of the signal value the derivative is taken with respect to.
    signals : dict
        Full-length signals by canonical name (``signal`` holds the fed-back values).
    start, stop : int
        Rows.
    cache : dict
        Atom columns of these signals and rows (shared between calls on the same signals).
    signal : {"e", "z"}, default "e"
        The fed-back signal.

    Returns
    -------
    ndarray or None
    """
    total = None
    factors = term.factors
    for i, (atom, power) in enumerate(factors):
        d = _atom_derivative(atom, lag, signals, start, stop, cache, signal)
        if d is None:
            continue
        v = _atom_column(atom, signals, start, stop, cache)
        part = d * (power * v ** (power - 1)) if power > 1 else d.copy()
        for j, (other, p2) in enumerate(factors):
            if j != i:
                part = part * _atom_column(other, signals, start, stop, cache) ** p2
        total = part if total is None else total + part
    return total


def _atom_derivative(atom, lag: int, signals, start: int, stop: int, cache, signal: str) -> np.ndarray | None:
    if isinstance(atom, Lagged):
        if atom.signal == signal and atom.lag == lag:
            return np.ones(stop - start)
        return None
    assert isinstance(atom, BasisCall)
    inner_d = term_derivative(atom.inner, lag, signals, start, stop, cache, signal)
    if inner_d is None:
        return None
    x = _term_column(atom.inner, signals, start, stop, cache)
    h = 1e-6 * np.maximum(1.0, np.abs(x))
    f = atom.basis.func
    slope = (np.asarray(f(x + h, atom.param), float) - np.asarray(f(x - h, atom.param), float)) / (2.0 * h)
    return slope * inner_d


def lag_coefficients(
    terms, theta: np.ndarray, signals, signal: str, lags, start: int, stop: int
) -> np.ndarray:
    """a_k(n) = Σ_j θ_j ∂ψ_j(n)/∂signal(n − lag_k) on rows start…stop−1 of one record.

    Parameters
    ----------
    terms : sequence of Term
        The terms ψ_j.
    theta : ndarray
        Their coefficients.
    signals : dict
        Full-length signals by canonical name (``signal`` holds the fed-back values).
    signal : {"e", "z"}
        The fed-back signal.
    lags : sequence of int
        The lags k.
    start, stop : int
        Rows.

    Returns
    -------
    ndarray, shape (len(lags), stop − start)
    """
    a = np.zeros((len(lags), stop - start))
    cache: dict = {}
    for li, lag in enumerate(lags):
        for term, th in zip(terms, theta, strict=True):
            d = term_derivative(term, lag, signals, start, stop, cache, signal)
            if d is not None:
                a[li] += th * d
    return a


def basis_of_errors(term) -> bool:
    """True when ``term`` applies a basis function to an argument that involves e (e.g. ``tanh[e(n-1)]``)."""

    def atom_has(atom, inside: bool) -> bool:
        if isinstance(atom, Lagged):
            return inside and atom.signal == "e"
        return any(atom_has(a, True) for a, _ in atom.inner.factors)

    return any(atom_has(a, False) for a, _ in term.factors)


def filter_coefficients(
    design: Design, cols: np.ndarray, theta: np.ndarray, eps: np.ndarray, *, smooth: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """a_k(n) = Σ_j θ_j ∂ψ_j(n)/∂e(n − k) over the noise terms of the sub-model ``cols``.

    With ``smooth=True`` the terms that pass e through a basis function (:func:`basis_of_errors`) are
    left out: they enter as pseudo-linear regressors, as in ELS.  For a saturating basis of errors much
    larger than its scale, ∂ψ/∂e is a train of spikes at the zero crossings of e, and through a
    lightly damped noise model it makes the exact prediction-error surface rough on the scale of
    10⁻⁵ of a coefficient (measured on the aeroelastic system), which defeats any Gauss–Newton step.

    Parameters
    ----------
    design : Design
        Candidate terms and records.
    cols : sequence of int
        Columns of the sub-model, in the order of ``theta``.
    theta : ndarray
        Coefficients.
    eps : ndarray, shape (n_rows,)
        Prediction errors the noise regressors are built from.
    smooth : bool, default False
        Leave out the terms that pass e through a basis function (see above).

    Returns
    -------
    lags : ndarray of int
        The e-lags k that occur.
    a : ndarray, shape (len(lags), n_rows)
    """
    noise = [
        (int(c), float(th))
        for c, th in zip(cols, theta, strict=True)
        if design.noise_mask[c] and not (smooth and basis_of_errors(design.terms[c]))
    ]
    lags = sorted({lag for c, _ in noise for lag in range(1, design.terms[c].max_lag("e") + 1)})
    a = np.zeros((len(lags), design.n_rows))
    if not noise:
        return np.array(lags, dtype=int), a
    padded = design.pad_errors(eps)
    terms = [design.terms[c] for c, _ in noise]
    coefs = np.array([th for _, th in noise])
    for r, e_full, lo, hi in zip(design.records, padded, design.offsets[:-1], design.offsets[1:], strict=True):
        a[:, lo:hi] = lag_coefficients(terms, coefs, record_signals(r, e_full), "e", lags, design.max_lag, r.n_samples)
    return np.array(lags, dtype=int), a


@numba.njit(cache=True)
def ar_filter(psi, lags, a, offsets):  # pragma: no cover - compiled
    """out(n) = psi(n) − Σ_k a_k(n) out(n − lag_k), restarted at every record (pre-sample terms 0)."""
    n, k = psi.shape
    out = np.empty_like(psi)
    for r in range(offsets.shape[0] - 1):
        lo = offsets[r]
        hi = offsets[r + 1]
        for i in range(lo, hi):
            for j in range(k):
                out[i, j] = psi[i, j]
            for li in range(lags.shape[0]):
                m = i - lags[li]
                if m < lo:
                    continue
                c = a[li, i]
                if c != 0.0:
                    for j in range(k):
                        out[i, j] -= c * out[m, j]
    return out


def gradient(design: Design, cols: np.ndarray, theta: np.ndarray, eps: np.ndarray) -> np.ndarray:
    """The gradient matrix G = ∂ε/∂θ (n_rows × len(cols)) at θ with prediction errors ``eps``.

    G = −Ψ̃ with Ψ̃(n) = Ψ(n) − Σ_k a_k(n) Ψ̃(n − k) (:func:`filter_coefficients`).
    """
    psi = design.matrix(eps, cols)
    lags, a = filter_coefficients(design, cols, theta, eps)
    if lags.size == 0:
        return -psi
    offsets = np.asarray(design.offsets, dtype=np.int64)
    return -ar_filter(np.ascontiguousarray(psi), lags.astype(np.int64), a, offsets)


def filtered(design: Design, x: np.ndarray, lags: np.ndarray, a: np.ndarray, keep=None) -> np.ndarray:
    """Columns ``x`` through the error filter (``lags``, ``a``), zero outside ``keep`` (a new array).

    Parameters
    ----------
    design : Design
        The design (its record boundaries restart the filter).
    x : ndarray, shape (n_rows, k)
        Columns to filter.
    lags, a : ndarray
        The filter of :func:`filter_coefficients`.
    keep : ndarray of bool, optional
        Rows to keep (the others are set to zero).
    """
    if lags.size:
        offsets = np.asarray(design.offsets, dtype=np.int64)
        with np.errstate(all="ignore"):
            x = ar_filter(np.ascontiguousarray(x), lags.astype(np.int64), a, offsets)
    else:
        x = x.copy()  # never alias the caller's buffer
    if keep is not None:
        x[~keep] = 0.0
    return x


def spectral_radius(design: Design, cols: np.ndarray, theta: np.ndarray, signal: str) -> float:
    """Largest root modulus of the linear lag polynomial 1 − Σ c_k q^-k of ``signal`` in the sub-model."""
    coef: dict[int, float] = {}
    for c, th in zip(cols, theta, strict=True):
        f = design.terms[c].factors
        if len(f) == 1 and isinstance(f[0][0], Lagged) and f[0][0].signal == signal and f[0][1] == 1:
            coef[f[0][0].lag] = th
    if not coef:
        return 0.0
    # z(n) = Σ a_k z(n−k) + …  has 1 − Σ a_k q⁻ᵏ;  the error recursion ε(n) = … − Σ c_k ε(n−k) has 1 + Σ c_k q⁻ᵏ
    sign = 1.0 if signal == "e" else -1.0
    poly = np.zeros(max(coef) + 1)
    poly[0] = 1.0
    for k, v in coef.items():
        poly[k] = sign * v
    return float(np.max(np.abs(np.roots(poly)))) if len(poly) > 1 else 0.0


def constant_filter(design: Design, cols: np.ndarray, theta: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
    """The smooth error filter of :func:`filter_coefficients` as constants, or None when it varies in time.

    When every noise term of the sub-model that is not a basis of errors is a plain lagged error
    ``e(n-k)``, a_k(n) is that term's coefficient at every row: the filter is 1/C(q) with constant
    coefficients.  Returns ``(lags, coefs)`` with the lags of :func:`filter_coefficients` (zero
    coefficients included), so that ``a[l, :] == coefs[l]``.
    """
    coefs: dict[int, float] = {}
    max_lag = 0
    for c, th in zip(cols, theta, strict=True):
        term = design.terms[int(c)]
        if not design.noise_mask[int(c)] or basis_of_errors(term):
            continue
        f = term.factors
        if len(f) != 1 or not isinstance(f[0][0], Lagged) or f[0][0].signal != "e" or f[0][1] != 1:
            return None
        lag = f[0][0].lag
        coefs[lag] = coefs.get(lag, 0.0) + float(th) * 1.0
        max_lag = max(max_lag, lag)
    lags = np.arange(1, max_lag + 1, dtype=np.int64)
    return lags, np.array([coefs.get(int(k), 0.0) for k in lags], dtype=float)


@numba.njit(cache=True)
def _filtered_columns(fixed, src, tvals, tid, tlag, lags, coefs, offsets, pad_base, zero_rows):  # pragma: no cover
    """Columns assembled from the fixed design columns and the transformed errors, filtered by a constant
    filter and zeroed on ``zero_rows``, in one pass (the arithmetic of :func:`ar_filter`, element by element)."""
    n = fixed.shape[0]
    k = src.shape[0]
    out = np.empty((n, k))
    for r in range(offsets.shape[0] - 1):
        lo = offsets[r]
        hi = offsets[r + 1]
        base = pad_base[r]
        for i in range(lo, hi):
            for j in range(k):
                t = tid[j]
                if t < 0:
                    out[i, j] = fixed[i, src[j]]
                else:
                    out[i, j] = tvals[t, base + i - tlag[j]]
            for li in range(lags.shape[0]):
                m = i - lags[li]
                if m < lo:
                    continue
                c = coefs[li]
                if c != 0.0:
                    for j in range(k):
                        out[i, j] -= c * out[m, j]
    for q in range(zero_rows.shape[0]):
        for j in range(k):
            out[zero_rows[q], j] = 0.0
    return out


class FilteredColumns:
    """Design columns (noise columns built from given errors) through a constant error filter, in one pass.

    What ``filtered(design, design.matrix(eps, cols), lags, a, keep)`` computes when the filter is constant
    (:func:`constant_filter`), bit for bit, without the intermediate matrices: the process columns are read
    from the design's fixed columns, every distinct transform of the errors (``e``, ``tanh[e/s]`` …) is
    evaluated once over the padded error signal with the same numpy operations as the regressor builder, and
    one compiled pass assembles, filters and zeroes the burn-in rows.  ``ok`` is False when a column is not
    of that form (a noise term that multiplies e with another signal, a user-defined basis): the caller then
    takes the general path.

    Parameters
    ----------
    design : Design
        Candidate terms and records.
    cols : sequence of int
        The columns.
    """

    def __init__(self, design: Design, cols) -> None:
        self.design = design
        self.cols = np.asarray(cols, dtype=int)
        self.ok = hasattr(design, "_fixed")
        k = self.cols.size
        self.src = np.zeros(k, dtype=np.int64)
        self.tid = np.full(k, -1, dtype=np.int64)
        self.tlag = np.zeros(k, dtype=np.int64)
        self.transforms: list[tuple] = []
        table: dict[tuple, int] = {}
        for j, c in enumerate(self.cols):
            c = int(c)
            if not design.noise_mask[c]:
                self.src[j] = c
                continue
            spec = _transform_spec(design.terms[c])
            if spec is None:
                self.ok = False
                return
            lag, key = spec
            self.tid[j] = table.setdefault(key, len(table))
            self.tlag[j] = lag
        self.transforms = list(table)
        rows = [r.n_samples for r in design.records]
        self.pad_off = np.concatenate([[0], np.cumsum(rows)]).astype(np.int64)
        self.offsets = np.asarray(design.offsets, dtype=np.int64)
        # padded index of row i of record r: pad_off[r] + max_lag + (i − offsets[r])
        self.pad_base = (self.pad_off[:-1] + design.max_lag - self.offsets[:-1]).astype(np.int64)

    def _transformed(self, eps: np.ndarray | None) -> np.ndarray:
        """Every transform of the errors over the padded signal (one row per transform)."""
        if not self.transforms:
            return np.zeros((0, 1))
        padded = np.zeros(int(self.pad_off[-1]))
        if eps is not None:
            for lo, hi, base in zip(self.offsets[:-1], self.offsets[1:], self.pad_base, strict=True):
                padded[base + lo : base + hi] = eps[lo:hi]
        tvals = np.empty((len(self.transforms), padded.size))
        for t, key in enumerate(self.transforms):
            tvals[t] = _apply_transform(key, padded)
        return tvals

    def columns(self, eps: np.ndarray | None, out: np.ndarray) -> np.ndarray:
        """The unfiltered columns (all noise columns: ``design.matrix(eps, cols)``'s values) written into ``out``."""
        tvals = self._transformed(eps)
        for j in range(self.cols.size):
            t = int(self.tid[j])
            for lo, hi, base in zip(self.offsets[:-1], self.offsets[1:], self.pad_base, strict=True):
                if t < 0:
                    out[lo:hi, j] = self.design._fixed[lo:hi, self.src[j]]
                else:
                    a = base + lo - int(self.tlag[j])
                    out[lo:hi, j] = tvals[t, a : a + (hi - lo)]
        return out

    def __call__(
        self, eps: np.ndarray | None, lags: np.ndarray, coefs: np.ndarray, zero_rows: np.ndarray
    ) -> np.ndarray:
        """The filtered columns (n_rows × k, C order) for errors ``eps`` (None: zero errors)."""
        design = self.design
        tvals = self._transformed(eps)
        with np.errstate(all="ignore"):
            return _filtered_columns(
                design._fixed, self.src, tvals, self.tid, self.tlag, np.asarray(lags, dtype=np.int64),
                np.asarray(coefs, dtype=float), self.offsets, self.pad_base, zero_rows,
            )


def _transform_spec(term) -> tuple[int, tuple] | None:
    """(lag, transform key) of a noise term that is one function of one lagged error, else None."""
    if len(term.factors) != 1:
        return None
    atom, power = term.factors[0]
    if isinstance(atom, Lagged):
        return (atom.lag, ("lag", int(power))) if atom.signal == "e" else None
    inner = atom.inner.factors
    if atom.basis.kernel_id == 0 or len(inner) != 1 or not isinstance(inner[0][0], Lagged):
        return None
    if inner[0][0].signal != "e":
        return None
    return inner[0][0].lag, ("basis", atom.basis, atom.param, int(inner[0][1]), int(power))


def _apply_transform(key: tuple, e: np.ndarray) -> np.ndarray:
    """The values of a transform over the whole padded error signal: the operations of the regressor builder."""
    if key[0] == "lag":
        power = key[1]
        return e**power if power > 1 else e
    _, basis, param, ipow, power = key
    inner = e**ipow if ipow > 1 else e
    col = np.asarray(basis.func(inner, param), dtype=float)
    return col**power if power > 1 else col

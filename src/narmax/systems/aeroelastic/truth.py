"""The exact NARMAX truth of the simulated aeroelastic system (Eq. 21), derived, never typed in.

With output-additive noise ``z = y + e`` and the discrete transfer function ``H(q) = B(q)/A(q)`` of
:mod:`.discretisation`, :func:`derive_truth` writes the NARMAX terms and coefficients
(z lags, u lags, tanh lags, e lags); :class:`NarmaxTruth` holds them with the regressor matrix and the
one-step right-hand side of the difference equation.
"""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from ...errors import DataError
from .discretisation import DiscreteModel
from .static_map import StaticMap

__all__ = ["NarmaxTruth", "derive_truth"]


def _format_scale(scale: float) -> str:
    return repr(float(scale))


def _term_text(signal: str, lag: int, basis: str = "linear", scale: float = 1.0) -> str:
    arg = f"{signal}(n)" if lag == 0 else f"{signal}(n-{lag})"
    if basis == "linear":
        return arg
    if scale == 1.0:
        return f"{basis}[{arg}]"
    return f"{basis}[{arg},{_format_scale(scale)}]"


@dataclass(frozen=True)
class NarmaxTruth:
    """Exact NARMAX representation of the simulated system (derived, never typed in).

    With output-additive noise ``z = y + e`` (Eq. 21) and ``y(n) = Σ a_k y(n-k) + Σ b_k f(u(n-k))``,

        z(n) = Σ a_k z(n-k) + Σ_k b_k [c_lin u(n-k) + c_tanh tanh(u(n-k)/ν)] + e(n) - Σ a_k e(n-k).

    Unpacks as ``terms, coefficients = system.narmax_truth()``.

    Attributes
    ----------
    terms : list of str
        Canonical terms: z lags, then u lags, then tanh lags, then e lags.
    coefficients : ndarray
        Coefficient of each term.
    num, den : ndarray
        Discrete transfer function from the static map's output to ``y`` (``z⁻ᵏ`` coefficients).
    static_map : StaticMap
        The static map whose weights were absorbed.
    structure : tuple of (str, int, str)
        ``(signal, lag, basis)`` of each term (basis ``"linear"`` or ``"tanh"``).
    """

    terms: list[str]
    coefficients: np.ndarray
    num: np.ndarray
    den: np.ndarray
    static_map: StaticMap
    structure: tuple[tuple[str, int, str], ...]

    def __iter__(self) -> Iterator[Any]:
        """Iterate over ``(terms, coefficients)`` so the truth unpacks as a pair."""
        return iter((self.terms, self.coefficients))

    def __len__(self) -> int:
        """Number of terms."""
        return len(self.terms)

    @property
    def max_lag(self) -> int:
        """Largest lag of any term."""
        return max(lag for _, lag, _ in self.structure)

    def as_dict(self) -> dict[str, float]:
        """Coefficients by term.

        Returns
        -------
        dict
            ``{term: coefficient}`` in term order.
        """
        return {t: float(c) for t, c in zip(self.terms, self.coefficients, strict=True)}

    def regressor_matrix(self, u: np.ndarray, z: np.ndarray, e: np.ndarray | None = None) -> np.ndarray:
        """Regressors of the true terms for samples ``n = max_lag … N-1``.

        Parameters
        ----------
        u : array_like, shape (N,)
            Input.
        z : array_like, shape (N,)
            Output (noisy or noise-free).
        e : array_like, shape (N,), optional
            Noise; zeros when omitted (then the e columns are zero).

        Returns
        -------
        ndarray, shape (N - max_lag, p)
            Column j holds term j evaluated at every sample.

        Raises
        ------
        DataError
            If the signals have different lengths or are too short.
        """
        u = np.asarray(u, dtype=float).ravel()
        z = np.asarray(z, dtype=float).ravel()
        e = np.zeros_like(z) if e is None else np.asarray(e, dtype=float).ravel()
        if not (u.size == z.size == e.size):
            raise DataError(f"u, z and e have different lengths ({u.size}, {z.size}, {e.size})")
        m = self.max_lag
        n = z.size
        if n <= m:
            raise DataError(f"{n} samples are too few for the true model's maximum lag {m}")
        signals = {"u": u, "z": z, "e": e}
        cols = []
        for sig, lag, basis in self.structure:
            x = signals[sig][m - lag : n - lag]
            cols.append(np.tanh(x / self.static_map.scale) if basis == "tanh" else x)
        return np.column_stack(cols)

    def one_step(self, u: np.ndarray, z: np.ndarray, e: np.ndarray | None = None) -> np.ndarray:
        """Right-hand side of the difference equation without ``e(n)``, for ``n = max_lag … N-1``.

        Parameters
        ----------
        u : array_like, shape (N,)
            Input.
        z : array_like, shape (N,)
            Output.
        e : array_like, shape (N,), optional
            Realised noise (zeros when omitted).

        Returns
        -------
        ndarray, shape (N - max_lag,)
            ``Ψ θ``; with the realised noise, ``z[max_lag:] = Ψ θ + e[max_lag:]`` to round-off.
        """
        return self.regressor_matrix(u, z, e) @ self.coefficients


def derive_truth(discrete: DiscreteModel, static_map: StaticMap) -> NarmaxTruth:
    """Derive the exact NARMAX terms and coefficients from a discrete transfer function.

    Parameters
    ----------
    discrete : DiscreteModel
        The discretised LTI block.
    static_map : StaticMap
        The static input map.

    Returns
    -------
    NarmaxTruth
        Terms in the order z lags, u lags, tanh lags, e lags.
    """
    a = discrete.ar
    structure: list[tuple[str, int, str]] = []
    coefs: list[float] = []
    for k, ak in enumerate(a, start=1):
        structure.append(("z", k, "linear"))
        coefs.append(float(ak))
    for basis, weight in static_map.parts():
        for k in discrete.input_lags:
            structure.append(("u", k, basis))
            coefs.append(float(discrete.num[k] * weight))
    for k, ak in enumerate(a, start=1):
        structure.append(("e", k, "linear"))
        coefs.append(float(-ak))
    terms = [_term_text(s, k, b, static_map.scale) for s, k, b in structure]
    return NarmaxTruth(
        terms=terms,
        coefficients=np.array(coefs),
        num=discrete.num.copy(),
        den=discrete.den.copy(),
        static_map=static_map,
        structure=tuple(structure),
    )

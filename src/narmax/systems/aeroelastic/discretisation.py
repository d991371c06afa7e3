"""Discretisation of the LTI block: zero-order hold or Tustin, and the treatment of the feedthrough.

:func:`discretise` turns the continuous acceleration model into a :class:`DiscreteModel` (state space and
the transfer function ``H(q)`` from the static map's output to the noise-free output) with
:func:`scipy.signal.cont2discrete` and :func:`scipy.signal.ss2tf`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import scipy.signal

from ...errors import ParameterError
from .parameters import FEEDTHROUGH_OPTIONS, _choices

__all__ = ["DiscreteModel", "discretise"]


@dataclass(frozen=True)
class DiscreteModel:
    """Discrete-time LTI block from the static map's output ``v`` to the noise-free output ``y``.

    Attributes
    ----------
    A, B, C, D : ndarray
        Discrete state space (for ``feedthrough="delay"`` augmented with one delay state).
    dt : float
        Sampling interval, s.
    method : str
        ``"zoh"`` or ``"tustin"``.
    feedthrough : str
        ``"drop"``, ``"include"`` or ``"delay"``.
    num : ndarray
        Numerator coefficients of ``z⁻ᵏ``, k = 0, 1, … (``scipy.signal.lfilter`` convention):
        ``y(n) = Σ_k num[k]·v(n-k) - Σ_{k≥1} den[k]·y(n-k)``.
    den : ndarray, shape (5,)
        Denominator coefficients of ``z⁻ᵏ`` with ``den[0] = 1``.
    input_lags : tuple of int
        Lags of ``v`` that are structurally present (1..4, 0..4 or 1..5).
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    dt: float
    method: str
    feedthrough: str
    num: np.ndarray
    den: np.ndarray
    input_lags: tuple[int, ...]

    @property
    def ar(self) -> np.ndarray:
        """AR coefficients ``a_k = -den[k]``, k = 1…4: ``y(n) = Σ a_k y(n-k) + …``."""
        return -self.den[1:]

    @property
    def poles(self) -> np.ndarray:
        """Roots of the AR polynomial ``z⁴ + den[1] z³ + … + den[4]`` (discrete poles)."""
        return np.roots(self.den)

    def filter(self, v: np.ndarray) -> np.ndarray:
        """Response to the static map's output from rest (``scipy.signal.lfilter``).

        Parameters
        ----------
        v : array_like, shape (N,)
            Static-map output samples.

        Returns
        -------
        ndarray, shape (N,)
            ``y``.
        """
        return scipy.signal.lfilter(self.num, self.den, np.asarray(v, dtype=float))


def discretise(
    a_mat: np.ndarray,
    b_mat: np.ndarray,
    c_mat: np.ndarray,
    d_mat: np.ndarray,
    dt: float,
    *,
    method: str = "zoh",
    feedthrough: str = "drop",
) -> DiscreteModel:
    """Discretise the acceleration output model with :func:`scipy.signal.cont2discrete`.

    Parameters
    ----------
    a_mat, b_mat, c_mat, d_mat : ndarray
        Continuous state space (``D`` is the physical feedthrough of the acceleration).
    dt : float
        Sampling interval, s (> 0).
    method : {"zoh", "tustin"}, default "zoh"
        Zero-order hold (exact for piecewise-constant inputs; the paper's choice) or the bilinear
        transform (always gives lag-0 terms).
    feedthrough : {"drop", "include", "delay"}, default "drop"
        * ``"drop"`` — the output is the state-driven part ``C x`` of the acceleration (``D`` set to
          zero before discretising).  With ZOH the transfer function is strictly proper, the input
          enters at lags 1…4, and with the ``"linear+tanh"`` map this is exactly the paper's 16-term
          true model.
        * ``"include"`` — the true physics ``C x + D v``: adds lag-0 terms ``u(n)``, ``tanh[u(n)]``.
        * ``"delay"`` — one-sample transport delay of the actuator in front of the true physics:
          ``y(n) = H(q) v(n-1)``; input lags 1…5.

    Returns
    -------
    DiscreteModel
        Discrete state space and transfer function.

    Raises
    ------
    ParameterError
        On a non-positive ``dt`` or an unknown method or feedthrough option.
    """
    if not (isinstance(dt, int | float | np.floating) and math.isfinite(dt) and dt > 0):
        raise ParameterError(f"sampling interval must be positive and finite, got {dt!r}")
    method_key = {"zoh": "zoh", "tustin": "bilinear", "bilinear": "bilinear"}.get(method)
    if method_key is None:
        raise ParameterError(f"unknown discretisation {method!r} (expected 'zoh' or 'tustin')")
    if feedthrough not in FEEDTHROUGH_OPTIONS:
        raise ParameterError(
            f"unknown feedthrough option {feedthrough!r} (expected one of {_choices(FEEDTHROUGH_OPTIONS)})"
        )
    d_used = np.zeros_like(d_mat) if feedthrough == "drop" else np.asarray(d_mat, dtype=float)
    ad, bd, cd, dd, _ = scipy.signal.cont2discrete(
        (a_mat, b_mat, c_mat, d_used), float(dt), method=method_key
    )
    num2, den = scipy.signal.ss2tf(ad, bd, cd, dd)
    num = np.asarray(num2[0], dtype=float)
    den = np.asarray(den, dtype=float)
    method_name = "zoh" if method_key == "zoh" else "tustin"
    if method_name == "zoh" and feedthrough == "drop":
        num[0] = 0.0  # structurally zero (D = 0 and ZOH): strictly proper
        lags: tuple[int, ...] = (1, 2, 3, 4)
    else:
        lags = (0, 1, 2, 3, 4)
    if feedthrough == "delay":
        num = np.concatenate([[0.0], num])
        lags = tuple(k + 1 for k in lags)
        n = ad.shape[0]
        ad_aug = np.zeros((n + 1, n + 1))
        ad_aug[:n, :n] = ad
        ad_aug[:n, n:] = bd
        bd_aug = np.zeros((n + 1, 1))
        bd_aug[n, 0] = 1.0
        cd = np.hstack([cd, dd])
        ad, bd, dd = ad_aug, bd_aug, np.zeros((1, 1))
    return DiscreteModel(
        A=ad,
        B=bd,
        C=cd,
        D=dd,
        dt=float(dt),
        method=method_name,
        feedthrough=feedthrough,
        num=num,
        den=den,
        input_lags=lags,
    )

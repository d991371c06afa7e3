"""The static input nonlinearity of the Hammerstein model (first block of Fig. 1).

:class:`StaticMap` is ``f(u) = c_lin·u + c_tanh·tanh(u/ν)`` (kinds ``"linear+tanh"``, ``"tanh"``,
``"linear"``); its weights are absorbed into the NARMAX coefficients by :func:`.truth.derive_truth`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ...errors import ParameterError
from .parameters import DEFAULT_C_LIN, DEFAULT_C_TANH, STATIC_MAPS, _choices

__all__ = ["StaticMap"]


@dataclass(frozen=True)
class StaticMap:
    """Static input nonlinearity of the Hammerstein model (first block of Fig. 1).

    ``f(u) = c_lin·u + c_tanh·tanh(u / scale)``, with:

    * ``"linear+tanh"`` — both parts (defaults ``c_lin = 0.3``, ``c_tanh = 1``);
    * ``"tanh"`` — ``c_tanh·tanh(u / scale)`` only (default ``c_tanh = 1``: ``tanh(u)``);
    * ``"linear"`` — ``c_lin·u`` only (default ``c_lin = 1``).

    The weights are absorbed into the NARMAX coefficients: term ``u(n-k)`` gets ``b_k·c_lin`` and
    ``tanh[u(n-k)]`` (or ``tanh[u(n-k),scale]``) gets ``b_k·c_tanh``.

    Default weights: with the paper's input (uniform, variance 8, ±√24) ``var(u) = 8`` and
    ``var(tanh u) = 1 - tanh(√24)/√24 = 0.796``, so ``c_lin = 0.3`` gives the linear part
    ``0.3²·8 = 0.72`` against 0.796 for the tanh part: a variance ratio of 0.90.  Both parts pass
    through the same linear system, so this is also their ratio in the output, and (by the shared
    correlation 0.937 between ``u`` and ``tanh u``) in the parts that are not explained by the other
    term.  Hence both term families are comparably detectable.

    Parameters
    ----------
    kind : {"linear+tanh", "tanh", "linear"}, default "linear+tanh"
        Form of the map.
    c_lin : float, optional
        Linear weight (default 0.3 for ``"linear+tanh"``, 1 for ``"linear"``; 0 for ``"tanh"``).
    c_tanh : float, optional
        Tanh weight (default 1; 0 for ``"linear"``).
    scale : float, default 1.0
        Input scale ν of the tanh, ``tanh(u/ν)`` = canonical ``tanh[u(n-k),ν]``.

    Raises
    ------
    ParameterError
        On an unknown kind, a non-finite weight, a zero weight of a part the kind requires, a
        non-zero weight of a part the kind excludes, or a non-positive scale.
    """

    kind: str = "linear+tanh"
    c_lin: float | None = None
    c_tanh: float | None = None
    scale: float = 1.0

    def __post_init__(self) -> None:
        if self.kind not in STATIC_MAPS:
            raise ParameterError(
                f"unknown static map {self.kind!r} (expected one of {_choices(STATIC_MAPS)})"
            )
        defaults = {"linear+tanh": (DEFAULT_C_LIN, DEFAULT_C_TANH), "tanh": (0.0, 1.0), "linear": (1.0, 0.0)}
        c_lin = defaults[self.kind][0] if self.c_lin is None else self.c_lin
        c_tanh = defaults[self.kind][1] if self.c_tanh is None else self.c_tanh
        for name, value in (("c_lin", c_lin), ("c_tanh", c_tanh), ("scale", self.scale)):
            try:
                v = float(value)
            except (TypeError, ValueError):
                raise ParameterError(f"static map {name} must be a number, got {value!r}") from None
            if not math.isfinite(v):
                raise ParameterError(f"static map {name} must be finite, got {value!r}")
        if not float(self.scale) > 0:
            raise ParameterError(f"static map tanh scale must be positive, got {self.scale!r}")
        needs_lin, needs_tanh = "linear" in self.kind, "tanh" in self.kind
        if needs_lin != (float(c_lin) != 0.0):
            raise ParameterError(
                f"static map {self.kind!r} needs c_lin {'!= 0' if needs_lin else '= 0'}, got {c_lin!r}"
            )
        if needs_tanh != (float(c_tanh) != 0.0):
            raise ParameterError(
                f"static map {self.kind!r} needs c_tanh {'!= 0' if needs_tanh else '= 0'}, got {c_tanh!r}"
            )
        object.__setattr__(self, "c_lin", float(c_lin))
        object.__setattr__(self, "c_tanh", float(c_tanh))
        object.__setattr__(self, "scale", float(self.scale))

    def __call__(self, u: np.ndarray) -> np.ndarray:
        """Evaluate the map.

        Parameters
        ----------
        u : array_like
            Input samples.

        Returns
        -------
        ndarray
            ``c_lin·u + c_tanh·tanh(u/scale)`` (parts with zero weight are skipped).
        """
        u = np.asarray(u, dtype=float)
        out = np.zeros_like(u)
        if self.c_lin:
            out += self.c_lin * u
        if self.c_tanh:
            out += self.c_tanh * np.tanh(u / self.scale)
        return out

    def parts(self) -> list[tuple[str, float]]:
        """Basis parts present in the map with their weights.

        Returns
        -------
        list of (str, float)
            ``("linear", c_lin)`` and/or ``("tanh", c_tanh)``, linear first.
        """
        out = []
        if self.c_lin:
            out.append(("linear", float(self.c_lin)))
        if self.c_tanh:
            out.append(("tanh", float(self.c_tanh)))
        return out

    def formula(self) -> str:
        """Human-readable formula, e.g. ``"f(u) = 0.3*u + 1.0*tanh(u)"``.

        Returns
        -------
        str
            The formula.
        """
        pieces = []
        if self.c_lin:
            pieces.append(f"{self.c_lin!r}*u")
        if self.c_tanh:
            arg = "u" if self.scale == 1.0 else f"u/{self.scale!r}"
            pieces.append(f"{self.c_tanh!r}*tanh({arg})")
        return "f(u) = " + " + ".join(pieces)

    def contributions(self, u: np.ndarray) -> dict[str, float]:
        """Variance contributed by each part of the map for a given input sample.

        Parameters
        ----------
        u : array_like
            Input samples.

        Returns
        -------
        dict
            ``var_linear`` = var(c_lin·u), ``var_tanh`` = var(c_tanh·tanh(u/scale)), ``ratio`` =
            var_linear / var_tanh (nan when a part is absent) and ``correlation`` between ``u``
            and ``tanh(u/scale)``.
        """
        u = np.asarray(u, dtype=float)
        t = np.tanh(u / self.scale)
        var_lin = float(np.var(self.c_lin * u))
        var_tanh = float(np.var(self.c_tanh * t))
        ratio = var_lin / var_tanh if var_lin > 0 and var_tanh > 0 else float("nan")
        return {
            "var_linear": var_lin,
            "var_tanh": var_tanh,
            "ratio": ratio,
            "correlation": float(np.corrcoef(u, t)[0, 1]),
        }

    def as_dict(self) -> dict[str, Any]:
        """JSON-serialisable description.

        Returns
        -------
        dict
            ``kind``, ``c_lin``, ``c_tanh``, ``scale`` and ``formula``.
        """
        return {
            "kind": self.kind,
            "c_lin": self.c_lin,
            "c_tanh": self.c_tanh,
            "scale": self.scale,
            "formula": self.formula(),
        }


def _as_static_map(
    static_map: str | StaticMap, c_lin: float | None, c_tanh: float | None, scale: float
) -> StaticMap:
    if isinstance(static_map, StaticMap):
        if c_lin is not None or c_tanh is not None or scale != 1.0:
            raise ParameterError(
                "give the static map weights either in the StaticMap or as arguments, not both"
            )
        return static_map
    if not isinstance(static_map, str):
        raise ParameterError(f"static_map must be a name or a StaticMap, got {type(static_map).__name__}")
    return StaticMap(kind=static_map, c_lin=c_lin, c_tanh=c_tanh, scale=scale)

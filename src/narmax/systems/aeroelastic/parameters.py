"""Parameters of the aeroelastic model: the physical coefficients (Table 1) and the modelling options.

* :class:`AeroelasticParameters` — the pitch–plunge wing section's continuous-time coefficients, each
  with its unit, description and source (the reading decisions are in :mod:`narmax.systems.aeroelastic`).
* The names and defaults of the modelling options: the sampling rate, the static map
  (:mod:`.static_map`), the discretisation and the treatment of the feedthrough (:mod:`.discretisation`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np

from ...errors import ParameterError

__all__ = [
    "DEFAULT_FS",
    "DEFAULT_C_LIN",
    "DEFAULT_C_TANH",
    "STATIC_MAPS",
    "DISCRETISATIONS",
    "FEEDTHROUGH_OPTIONS",
    "AeroelasticParameters",
]

DEFAULT_FS = 20.0
"""Default sampling rate in Hz: 10 samples per period of the ~2 Hz modes (see docs/aeroelastic.md)."""

DEFAULT_C_LIN = 0.3
"""Default linear weight of the ``"linear+tanh"`` static map (variance-balanced, see :class:`StaticMap`)."""

DEFAULT_C_TANH = 1.0
"""Default tanh weight of the ``"linear+tanh"`` and ``"tanh"`` static maps."""

STATIC_MAPS = ("linear+tanh", "tanh", "linear")
DISCRETISATIONS = ("zoh", "tustin")
FEEDTHROUGH_OPTIONS = ("drop", "include", "delay")

_EXTRACTION_NOTE = "Kukreja Table 1"
_RIG_SOURCE = (
    "Table 1 row lost in extraction; Texas A&M pitch-plunge apparatus "
    "(Ko, Kurdila & Strganac 1997; Platanitis & Strganac 2004)"
)


def _choices(options: Sequence[str]) -> str:
    return ", ".join(repr(o) for o in options)


def _param(default: float, unit: str, description: str, source: str = _EXTRACTION_NOTE) -> Any:
    return field(default=default, metadata={"unit": unit, "description": description, "source": source})


@dataclass(frozen=True)
class AeroelasticParameters:
    """Continuous-time coefficients of the pitch–plunge wing section (paper Table 1).

    All values are SI; angles are in radians.  Every field carries its unit, description and
    source in the dataclass field metadata (see :meth:`as_dict`).

    Parameters
    ----------
    U : float, default 18.0
        Free-stream velocity, m/s (Table 1).
    a : float, default -0.6
        Nondimensional distance from mid-chord to the elastic axis, in semichords (Table 1 prints
        "m"; Eq. 17 uses it as ``(1/2 - a)·b``, so it is nondimensional).
    b : float, default 0.135
        Semichord of the wing, m (Table 1).
    I_alpha : float, default 0.065
        Mass moment of inertia of the wing about the elastic axis, kg·m² (Table 1).
    k_h : float, default 2844.0
        Plunge structural spring constant, N/m (Table 1).
    k_alpha : float, default 2.82
        Pitch structural spring constant, N·m/rad (Table 1).
    x_alpha : float, default 0.247
        Nondimensional distance between elastic axis and centre of mass, in semichords (Table 1
        prints "m"; Eq. 16 uses ``m·x_α·b``, so it is nondimensional).
    c_h : float, default 27.4
        Plunge structural damping coefficient, kg/s = N·s/m (Table 1).
    c_alpha : float, default 0.180
        Pitch structural damping coefficient, kg·m²/s = N·m·s/rad (Table 1).
    rho : float, default 1.23
        Air density, kg/m³ (Table 1).
    c_l_alpha : float, default 6.28
        Lift coefficient per angle of attack, 1/rad.  2π; the extracted Table 1 reads 3.28, but
        ``c_mα = (1/2 + a)·c_lα = -0.628`` (the table's own ``c_mα``) requires 6.28.
    c_l_beta : float, default 3.36
        Lift coefficient per control-surface deflection, 1/rad (Table 1).
    c_m_alpha : float, default -0.628
        Moment coefficient per angle of attack, 1/rad (Table 1).
    c_m_beta : float, default -0.635
        Moment coefficient per control-surface deflection, 1/rad (Table 1).
    m_T : float, default 12.387
        Plunge (total moving) mass, kg, used in ``M[0, 0]``.  Lost from Table 1 in extraction;
        value of the Texas A&M pitch–plunge apparatus.
    m_W : float, default 2.049
        Wing mass, kg, used in the coupling entries ``m_W·x_α·b`` of ``M``.  Same source as ``m_T``.

    Raises
    ------
    ParameterError
        If a value is not finite, a mass, inertia, stiffness, semichord, density or velocity is not
        positive, a damping coefficient is negative, or the mass matrix is not positive definite.
    """

    U: float = _param(18.0, "m/s", "free-stream velocity")
    a: float = _param(
        -0.6,
        "1 (semichords)",
        "nondimensional distance from mid-chord to elastic axis (Table 1 prints 'm'; Eq. 17 uses (1/2-a)*b)",
    )
    b: float = _param(0.135, "m", "semichord of the wing")
    I_alpha: float = _param(0.065, "kg*m^2", "mass moment of inertia of the wing about the elastic axis")
    k_h: float = _param(2844.0, "N/m", "plunge structural spring constant")
    k_alpha: float = _param(2.82, "N*m/rad", "pitch structural spring constant")
    x_alpha: float = _param(
        0.247,
        "1 (semichords)",
        "nondimensional distance between elastic axis and centre of mass "
        "(Table 1 prints 'm'; Eq. 16 uses m*x_alpha*b)",
    )
    c_h: float = _param(27.4, "kg/s", "plunge structural damping coefficient (N*s/m)")
    c_alpha: float = _param(0.180, "kg*m^2/s", "pitch structural damping coefficient (N*m*s/rad)")
    rho: float = _param(1.23, "kg/m^3", "density of air")
    c_l_alpha: float = _param(
        6.28,
        "1/rad",
        "lift coefficient per angle of attack (2*pi; the extracted Table 1 reads 3.28, but "
        "c_m_alpha = (1/2+a)*c_l_alpha = -0.628 requires 6.28)",
        "Table 1 (extraction erratum corrected)",
    )
    c_l_beta: float = _param(3.36, "1/rad", "lift coefficient per control-surface deflection")
    c_m_alpha: float = _param(-0.628, "1/rad", "moment coefficient per angle of attack")
    c_m_beta: float = _param(-0.635, "1/rad", "moment coefficient per control-surface deflection")
    m_T: float = _param(12.387, "kg", "plunge (total moving) mass, used in M(1,1)", _RIG_SOURCE)
    m_W: float = _param(2.049, "kg", "wing mass, used in the coupling entries m_W*x_alpha*b", _RIG_SOURCE)

    def __post_init__(self) -> None:
        for f in fields(self):
            value = getattr(self, f.name)
            if isinstance(value, bool) or not isinstance(value, int | float | np.floating | np.integer):
                raise ParameterError(f"aeroelastic parameter {f.name} must be a number, got {value!r}")
            if not math.isfinite(float(value)):
                raise ParameterError(f"aeroelastic parameter {f.name} must be finite, got {value!r}")
            object.__setattr__(self, f.name, float(value))
        for name in ("U", "b", "I_alpha", "k_h", "k_alpha", "rho", "m_T", "m_W"):
            if getattr(self, name) <= 0:
                raise ParameterError(
                    f"aeroelastic parameter {name} must be positive, got {getattr(self, name)}"
                )
        for name in ("c_h", "c_alpha"):
            if getattr(self, name) < 0:
                raise ParameterError(
                    f"aeroelastic parameter {name} must be non-negative, got {getattr(self, name)}"
                )
        coupling = self.m_W * self.x_alpha * self.b
        if self.m_T * self.I_alpha - coupling**2 <= 0:
            raise ParameterError(
                "aeroelastic mass matrix is not positive definite (m_T*I_alpha <= (m_W*x_alpha*b)^2)"
            )

    @classmethod
    def units(cls) -> dict[str, str]:
        """Unit of every parameter.

        Returns
        -------
        dict
            ``{name: unit}`` in field order.
        """
        return {f.name: f.metadata["unit"] for f in fields(cls)}

    def as_dict(self) -> dict[str, dict[str, Any]]:
        """Every parameter with its value, unit, description and source.

        Returns
        -------
        dict
            ``{name: {"value": float, "unit": str, "description": str, "source": str}}`` in field
            order (JSON-serialisable).
        """
        return {
            f.name: {
                "value": float(getattr(self, f.name)),
                "unit": f.metadata["unit"],
                "description": f.metadata["description"],
                "source": f.metadata["source"],
            }
            for f in fields(self)
        }

    def replace(self, **changes: float) -> AeroelasticParameters:
        """Copy with some values changed (validated again).

        Parameters
        ----------
        **changes : float
            New values by field name, e.g. ``U=20.0``.

        Returns
        -------
        AeroelasticParameters
            The modified copy.

        Raises
        ------
        ParameterError
            On an unknown name or an invalid value.
        """
        known = {f.name for f in fields(self)}
        unknown = sorted(set(changes) - known)
        if unknown:
            raise ParameterError(f"unknown aeroelastic parameter(s): {', '.join(unknown)}")
        return replace(self, **changes)


def _params(p: AeroelasticParameters | None) -> AeroelasticParameters:
    if p is None:
        return AeroelasticParameters()
    if not isinstance(p, AeroelasticParameters):
        raise ParameterError(f"expected AeroelasticParameters, got {type(p).__name__}")
    return p

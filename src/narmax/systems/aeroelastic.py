"""The paper's simulated aeroelastic system: a pitch–plunge wing section as a Hammerstein model.

Kukreja, Sec. V: a two-degree-of-freedom wing section (plunge ``h``, pitch ``α``) with quasi-steady
aerodynamics and a control-surface input ``β`` (Eqs. 16–20, parameters of Table 1), preceded by a
static nonlinearity (Fig. 1) and discretised by a zero-order hold (Sec. V.A).  The measured output is
the plunge acceleration ``ḧ`` plus white measurement noise (Eq. 21).

Reading decisions (see ``docs/aeroelastic.md`` for the derivations and measurements):

* Masses: Table 1 lost the mass row in extraction.  The plunge (total) mass ``m_T = 12.387 kg`` is
  used in ``M[0, 0]`` and the wing mass ``m_W = 2.049 kg`` in the coupling entries ``m_W·x_α·b`` (the
  Texas A&M pitch–plunge apparatus).  With a single ``m = 12.387 kg`` the section flutters at
  ``U = 18 m/s``.
* ``c_lα = 6.28`` (2π) by default; the extracted table reads 3.28, but ``c_mα = (1/2 + a)·c_lα``
  ``= -0.1·6.28 = -0.628`` is the table's own ``c_mα``.
* The (2,1) entry of the damping matrix is ``-ρUb²c_mα`` (Eq. 18 prints ``+``; moving the moment of
  Eq. 17 to the left-hand side gives ``-``).
* ``a`` and ``x_α`` are nondimensional (in semichords) although Table 1 prints "m": Eqs. 16–17 use
  them as ``x_α·b`` and ``(1/2 - a)·b``.
* Input matrix: Eq. 18 has ``F·β`` on the right-hand side, so ``ẍ = ... + M⁻¹F β``; Eq. 20 prints
  ``-M⁻¹F``, which only flips the sign of every input coefficient.  ``+M⁻¹F`` is used.
* Output: plunge acceleration, the third row of the state equation: ``C = A[2, :]``, ``D = B[2, :]``
  (``D ≠ 0``: direct feedthrough).  How the feedthrough is treated is the ``feedthrough`` option;
  ``"drop"`` with the ``"linear+tanh"`` static map reproduces the paper's 16-term true model exactly.

The exact NARMAX representation (:meth:`AeroelasticSystem.narmax_truth`) is derived from the
discretised transfer function, never typed in.
"""

from __future__ import annotations

import math
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np
import scipy.signal

from ..data import Record
from ..errors import DataError, ParameterError
from .signals import add_noise_snr, as_generator, multisine, uniform_white

__all__ = [
    "DEFAULT_FS",
    "DEFAULT_C_LIN",
    "DEFAULT_C_TANH",
    "STATIC_MAPS",
    "DISCRETISATIONS",
    "FEEDTHROUGH_OPTIONS",
    "AeroelasticParameters",
    "mass_matrix",
    "damping_matrix",
    "stiffness_matrix",
    "forcing_vector",
    "state_space",
    "Mode",
    "modes",
    "check_stability",
    "StaticMap",
    "DiscreteModel",
    "discretise",
    "NarmaxTruth",
    "derive_truth",
    "SimulationResult",
    "AeroelasticSystem",
    "paper_preset",
    "FlightTestScenario",
    "flight_test_scenario",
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


# ============================================================================ physical parameters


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


def mass_matrix(p: AeroelasticParameters | None = None) -> np.ndarray:
    """Mass matrix **M** of Eq. 19 (with the plunge/wing mass reading).

    Parameters
    ----------
    p : AeroelasticParameters, optional
        Parameters (Table 1 defaults when omitted).

    Returns
    -------
    ndarray, shape (2, 2)
        ``[[m_T, m_W x_α b], [m_W x_α b, I_α]]`` in kg, kg·m, kg·m².
    """
    p = _params(p)
    s = p.m_W * p.x_alpha * p.b
    return np.array([[p.m_T, s], [s, p.I_alpha]])


def damping_matrix(p: AeroelasticParameters | None = None) -> np.ndarray:
    """Structural plus aerodynamic damping matrix **C** of Eqs. 18–19.

    The (2,1) entry is ``-ρUb²c_mα`` (the paper prints ``+``; see the module notes).

    Parameters
    ----------
    p : AeroelasticParameters, optional
        Parameters (Table 1 defaults when omitted).

    Returns
    -------
    ndarray, shape (2, 2)
        The damping matrix.
    """
    p = _params(p)
    rub = p.rho * p.U * p.b
    arm = 0.5 - p.a
    return np.array(
        [
            [p.c_h + rub * p.c_l_alpha, rub * p.b * p.c_l_alpha * arm],
            [-rub * p.b * p.c_m_alpha, p.c_alpha - rub * p.b**2 * p.c_m_alpha * arm],
        ]
    )


def stiffness_matrix(p: AeroelasticParameters | None = None) -> np.ndarray:
    """Structural plus aerodynamic stiffness matrix **K** of Eqs. 18–19.

    Parameters
    ----------
    p : AeroelasticParameters, optional
        Parameters (Table 1 defaults when omitted).

    Returns
    -------
    ndarray, shape (2, 2)
        ``[[k_h, ρU²b c_lα], [0, k_α - ρU²b² c_mα]]``.
    """
    p = _params(p)
    q = p.rho * p.U**2
    return np.array([[p.k_h, q * p.b * p.c_l_alpha], [0.0, p.k_alpha - q * p.b**2 * p.c_m_alpha]])


def forcing_vector(p: AeroelasticParameters | None = None) -> np.ndarray:
    """Control-surface forcing vector **F** of Eq. 19 (force and moment per rad of β).

    Parameters
    ----------
    p : AeroelasticParameters, optional
        Parameters (Table 1 defaults when omitted).

    Returns
    -------
    ndarray, shape (2,)
        ``[-ρU²b c_lβ, ρU²b² c_mβ]`` in N/rad and N·m/rad.
    """
    p = _params(p)
    q = p.rho * p.U**2
    return np.array([-q * p.b * p.c_l_beta, q * p.b**2 * p.c_m_beta])


def state_space(
    p: AeroelasticParameters | None = None, *, allow_unstable: bool = False
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Continuous state space of Eq. 20 with plunge acceleration as output.

    State ``x = [h, α, ḣ, α̇]``, input ``β`` (rad)::

        ẋ = [[0, I], [-M⁻¹K, -M⁻¹C]] x + [0; M⁻¹F] β,     ḧ = A[2, :] x + B[2, 0] β.

    Parameters
    ----------
    p : AeroelasticParameters, optional
        Parameters (Table 1 defaults when omitted).
    allow_unstable : bool, default False
        Return the matrices of a fluttering (unstable) parameter set instead of raising.

    Returns
    -------
    A : ndarray, shape (4, 4)
        State matrix.
    B : ndarray, shape (4, 1)
        Input matrix.
    C : ndarray, shape (1, 4)
        Output row (third row of ``A``).
    D : ndarray, shape (1, 1)
        Direct feedthrough of β to ḧ (third row of ``B``; non-zero).

    Raises
    ------
    ParameterError
        If the system is unstable (an eigenvalue with non-negative real part) and
        ``allow_unstable`` is False.
    """
    p = _params(p)
    m_inv = np.linalg.inv(mass_matrix(p))
    a_mat = np.zeros((4, 4))
    a_mat[0:2, 2:4] = np.eye(2)
    a_mat[2:4, 0:2] = -m_inv @ stiffness_matrix(p)
    a_mat[2:4, 2:4] = -m_inv @ damping_matrix(p)
    b_mat = np.zeros((4, 1))
    b_mat[2:4, 0] = m_inv @ forcing_vector(p)
    if not allow_unstable:
        _raise_if_unstable(np.linalg.eigvals(a_mat), p)
    return a_mat, b_mat, a_mat[2:3, :].copy(), b_mat[2:3, :].copy()


def _raise_if_unstable(eig: np.ndarray, p: AeroelasticParameters) -> None:
    worst = eig[np.argmax(eig.real)]
    if worst.real >= 0:
        raise ParameterError(
            f"aeroelastic system flutters/unstable at U = {p.U:g} m/s (eigenvalue with Re>0: "
            f"{worst.real:.4g}{worst.imag:+.4g}j); pass allow_unstable=True to use it anyway"
        )


@dataclass(frozen=True)
class Mode:
    """One structural mode (a complex-conjugate eigenvalue pair of the state matrix).

    Attributes
    ----------
    eigenvalue : complex
        The eigenvalue with positive imaginary part, 1/s.
    natural_frequency_hz : float
        Undamped natural frequency ``|λ| / 2π``, Hz.
    damped_frequency_hz : float
        Damped frequency ``Im(λ) / 2π``, Hz.
    damping_ratio : float
        ``-Re(λ) / |λ|`` (negative: the mode is unstable).
    """

    eigenvalue: complex
    natural_frequency_hz: float
    damped_frequency_hz: float
    damping_ratio: float

    def as_dict(self) -> dict[str, float]:
        """JSON-serialisable form.

        Returns
        -------
        dict
            Frequencies, damping ratio and the eigenvalue's real and imaginary parts.
        """
        return {
            "natural_frequency_hz": self.natural_frequency_hz,
            "damped_frequency_hz": self.damped_frequency_hz,
            "damping_ratio": self.damping_ratio,
            "eigenvalue_real": float(self.eigenvalue.real),
            "eigenvalue_imag": float(self.eigenvalue.imag),
        }


def modes(p: AeroelasticParameters | None = None) -> tuple[Mode, ...]:
    """Modal frequencies and damping ratios of the pitch–plunge section.

    Works for unstable parameter sets too (negative damping ratio).

    Parameters
    ----------
    p : AeroelasticParameters, optional
        Parameters (Table 1 defaults when omitted).

    Returns
    -------
    tuple of Mode
        One entry per oscillatory eigenvalue pair (real eigenvalues are reported with zero
        damped frequency), sorted by natural frequency.
    """
    a_mat = state_space(p, allow_unstable=True)[0]
    eig = np.linalg.eigvals(a_mat)
    out: list[Mode] = []
    for lam in eig:
        if lam.imag < 0 or (lam.imag == 0 and any(m.eigenvalue == lam for m in out)):
            continue
        wn = abs(lam)
        out.append(
            Mode(
                eigenvalue=complex(lam),
                natural_frequency_hz=float(wn / (2 * np.pi)),
                damped_frequency_hz=float(lam.imag / (2 * np.pi)),
                damping_ratio=float(-lam.real / wn) if wn > 0 else 1.0,
            )
        )
    return tuple(sorted(out, key=lambda m: m.natural_frequency_hz))


def check_stability(p: AeroelasticParameters | None = None) -> None:
    """Raise if the parameter set flutters (is unstable).

    Parameters
    ----------
    p : AeroelasticParameters, optional
        Parameters (Table 1 defaults when omitted).

    Raises
    ------
    ParameterError
        If an eigenvalue of the state matrix has a non-negative real part.
    """
    p = _params(p)
    _raise_if_unstable(np.linalg.eigvals(state_space(p, allow_unstable=True)[0]), p)


# ============================================================================ static map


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


# ============================================================================ discretisation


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


# ============================================================================ NARMAX truth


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


# ============================================================================ simulation results


@dataclass(frozen=True)
class SimulationResult:
    """One simulated input/output realisation.

    Attributes
    ----------
    u : ndarray
        Input (control-surface deflection β, rad).
    v : ndarray
        Static map output ``f(u)``.
    y : ndarray
        Noise-free output (plunge acceleration, m/s²).
    z : ndarray
        Measured output ``y + e``.
    e : ndarray
        Realised measurement noise (zeros for a noise-free simulation).
    fs : float
        Sampling rate, Hz.
    snr_db : float or None
        Requested SNR (``None``: noise-free).
    seed : int or None
        Seed the realisation was generated from (``None`` when a SeedSequence was given).
    input_kind : str
        ``"uniform"``, ``"multisine"`` or ``"array"``.
    """

    u: np.ndarray
    v: np.ndarray
    y: np.ndarray
    z: np.ndarray
    e: np.ndarray
    fs: float
    snr_db: float | None
    seed: int | None
    input_kind: str

    @property
    def n(self) -> int:
        """Number of samples."""
        return int(self.u.size)

    @property
    def t(self) -> np.ndarray:
        """Sample times in s."""
        return np.arange(self.n) / self.fs

    def to_record(self) -> Record:
        """The identification record ``Record(u, z, fs)``.

        Returns
        -------
        narmax.data.Record
            Input ``u`` and measured output ``z``.
        """
        return Record(self.u, self.z, self.fs)


def _seed_sequence(seed: int | np.random.SeedSequence) -> tuple[np.random.SeedSequence, int | None]:
    if isinstance(seed, np.random.SeedSequence):
        # a fresh copy: spawning from it must not depend on earlier spawns from the caller's object
        return np.random.SeedSequence(seed.entropy, spawn_key=seed.spawn_key, pool_size=seed.pool_size), None
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise ParameterError(f"seed must be a non-negative integer or a SeedSequence, got {seed!r}")
    return np.random.SeedSequence(int(seed)), int(seed)


def _check_snr(snr_db: float | None) -> float | None:
    if snr_db is None:
        return None
    try:
        snr = float(snr_db)
    except (TypeError, ValueError):
        raise ParameterError(f"snr_db must be a finite number of dB or None, got {snr_db!r}") from None
    if not math.isfinite(snr):
        raise ParameterError(f"snr_db must be finite, got {snr_db!r} (use snr_db=None for noise-free data)")
    return snr


# ============================================================================ the system


class AeroelasticSystem:
    """The paper's simulated aeroelastic Hammerstein system (Sec. V–VI).

    Static map ``f`` → 4th-order pitch–plunge LTI (output plunge acceleration), discretised at
    ``fs`` → output-additive Gaussian white noise.  The defaults are the paper preset: static map
    ``"linear+tanh"`` (0.3·u + tanh u), ZOH, ``feedthrough="drop"``, ``fs = 20 Hz``, which gives the
    paper's 16-term true model (z, u, tanh[u] and e at lags 1–4).

    Parameters
    ----------
    parameters : AeroelasticParameters, optional
        Physical parameters (Table 1 defaults).
    fs : float, default 20.0
        Sampling rate in Hz (the paper gives none; see docs/aeroelastic.md for the choice).
    static_map : {"linear+tanh", "tanh", "linear"} or StaticMap, default "linear+tanh"
        Static input nonlinearity.
    c_lin, c_tanh : float, optional
        Weights of the static map (defaults of :class:`StaticMap`).
    tanh_scale : float, default 1.0
        Input scale ν of the tanh: ``tanh(u/ν)``.
    discretisation : {"zoh", "tustin"}, default "zoh"
        Discretisation method.
    feedthrough : {"drop", "include", "delay"}, default "drop"
        Treatment of the acceleration's direct feedthrough (see :func:`discretise`).
    allow_unstable : bool, default False
        Accept a fluttering parameter set.

    Raises
    ------
    ParameterError
        On a non-positive ``fs``, unknown option names, invalid weights or an unstable system.
    """

    def __init__(
        self,
        *,
        parameters: AeroelasticParameters | None = None,
        fs: float = DEFAULT_FS,
        static_map: str | StaticMap = "linear+tanh",
        c_lin: float | None = None,
        c_tanh: float | None = None,
        tanh_scale: float = 1.0,
        discretisation: str = "zoh",
        feedthrough: str = "drop",
        allow_unstable: bool = False,
    ) -> None:
        try:
            fs_val = float(fs)
        except (TypeError, ValueError):
            raise ParameterError(f"sampling rate fs must be a positive number of Hz, got {fs!r}") from None
        if not (math.isfinite(fs_val) and fs_val > 0):
            raise ParameterError(f"sampling rate fs must be positive and finite, got {fs!r}")
        if discretisation not in DISCRETISATIONS:
            raise ParameterError(
                f"unknown discretisation {discretisation!r} (expected one of {_choices(DISCRETISATIONS)})"
            )
        if feedthrough not in FEEDTHROUGH_OPTIONS:
            raise ParameterError(
                f"unknown feedthrough option {feedthrough!r} (expected one of "
                f"{', '.join(map(repr, FEEDTHROUGH_OPTIONS))})"
            )
        self._parameters = _params(parameters)
        self._fs = fs_val
        self._static_map = _as_static_map(static_map, c_lin, c_tanh, tanh_scale)
        self._discretisation = discretisation
        self._feedthrough = feedthrough
        self._allow_unstable = bool(allow_unstable)
        self._continuous = state_space(self._parameters, allow_unstable=self._allow_unstable)
        self._discrete = discretise(
            *self._continuous, 1.0 / fs_val, method=discretisation, feedthrough=feedthrough
        )
        self._truth = derive_truth(self._discrete, self._static_map)

    # ------------------------------------------------------------------ presets and properties
    @classmethod
    def paper(cls, fs: float = DEFAULT_FS, **overrides: Any) -> AeroelasticSystem:
        """The preset that reproduces the paper's 16-term true model.

        ``"linear+tanh"`` static map with the default weights, ZOH, ``feedthrough="drop"``.

        Parameters
        ----------
        fs : float, default 20.0
            Sampling rate in Hz.
        **overrides : Any
            Any other constructor argument.

        Returns
        -------
        AeroelasticSystem
            The system.
        """
        kwargs: dict[str, Any] = {"static_map": "linear+tanh", "discretisation": "zoh", "feedthrough": "drop"}
        kwargs.update(overrides)
        return cls(fs=fs, **kwargs)

    def __repr__(self) -> str:
        """Short description."""
        return (
            f"AeroelasticSystem(fs={self._fs:g}, static_map={self._static_map.formula()!r}, "
            f"discretisation={self._discretisation!r}, feedthrough={self._feedthrough!r})"
        )

    @property
    def parameters(self) -> AeroelasticParameters:
        """The physical parameters."""
        return self._parameters

    @property
    def fs(self) -> float:
        """Sampling rate, Hz."""
        return self._fs

    @property
    def dt(self) -> float:
        """Sampling interval, s."""
        return 1.0 / self._fs

    @property
    def static_map(self) -> StaticMap:
        """The static input map."""
        return self._static_map

    @property
    def discretisation(self) -> str:
        """Discretisation method (``"zoh"`` or ``"tustin"``)."""
        return self._discretisation

    @property
    def feedthrough(self) -> str:
        """Feedthrough option (``"drop"``, ``"include"`` or ``"delay"``)."""
        return self._feedthrough

    @property
    def continuous(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Physical continuous state space ``(A, B, C, D)`` with the acceleration's true ``D``."""
        return tuple(m.copy() for m in self._continuous)  # type: ignore[return-value]

    @property
    def continuous_discretised(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The continuous model that is discretised: ``D`` is zero for ``feedthrough="drop"``."""
        a_mat, b_mat, c_mat, d_mat = self.continuous
        if self._feedthrough == "drop":
            d_mat = np.zeros_like(d_mat)
        return a_mat, b_mat, c_mat, d_mat

    @property
    def discrete(self) -> DiscreteModel:
        """The discretised LTI block (state space and transfer function)."""
        return self._discrete

    def modes(self) -> tuple[Mode, ...]:
        """Modal frequencies (Hz) and damping ratios.

        Returns
        -------
        tuple of Mode
            Sorted by natural frequency.
        """
        return modes(self._parameters)

    def narmax_truth(self) -> NarmaxTruth:
        """Exact NARMAX representation, derived from the discretised transfer function.

        Returns
        -------
        NarmaxTruth
            Terms (canonical text), coefficients and the discrete ``num``/``den``; unpacks as
            ``(terms, coefficients)``.
        """
        return self._truth

    @property
    def min_samples(self) -> int:
        """Smallest accepted record length: maximum lag + number of true terms + 1."""
        return self._truth.max_lag + len(self._truth) + 1

    # ------------------------------------------------------------------ simulation
    def _input(
        self,
        n: int | None,
        input: str | np.ndarray,
        options: Mapping[str, Any],
        ss_input: np.random.SeedSequence,
    ) -> tuple[np.ndarray, str]:
        if isinstance(input, str):
            if n is None:
                raise DataError(f"the number of samples n is required for input={input!r}")
            if input == "uniform":
                variance = options.get("variance", 8.0)
                extra = sorted(set(options) - {"variance"})
                if extra:
                    raise ParameterError(f"unknown option(s) for the uniform input: {', '.join(extra)}")
                return uniform_white(n, variance, rng=np.random.default_rng(ss_input)), "uniform"
            if input == "multisine":
                opts = {
                    "f_lo": 3.0,
                    "f_hi": min(35.0, 0.35 * self._fs),
                    "amplitude": 1.0,
                    "phases": "random",
                }
                extra = sorted(set(options) - set(opts))
                if extra:
                    raise ParameterError(f"unknown option(s) for the multisine input: {', '.join(extra)}")
                opts.update(options)
                ms = multisine(
                    fs_gen=2.0 * self._fs,
                    duration=n / self._fs,
                    decimate=2,
                    rng=np.random.default_rng(ss_input),
                    **opts,
                )
                return ms.signal[:n], "multisine"
            raise ParameterError(f"unknown input {input!r} (expected 'uniform', 'multisine' or an array)")
        u = np.asarray(input, dtype=float)
        if u.ndim != 1:
            raise DataError(f"input array must be 1-D, got shape {u.shape}")
        if n is not None and u.size != n:
            raise DataError(f"input array has {u.size} samples but n = {n}")
        if not np.all(np.isfinite(u)):
            raise DataError("input array contains non-finite values")
        return u.copy(), "array"

    def simulate(
        self,
        n: int | None,
        snr_db: float | None,
        seed: int | np.random.SeedSequence,
        input: str | np.ndarray = "uniform",
        input_options: Mapping[str, Any] | None = None,
    ) -> SimulationResult:
        """Simulate one realisation from rest.

        The input and the noise come from independent streams spawned from
        ``np.random.SeedSequence(seed)``: the same seed gives the same data.  The noise-free output
        is ``lfilter(num, den, f(u))`` (identical, to round-off, to the discrete state space), so
        the difference equation of :meth:`narmax_truth` holds from the first sample.

        Parameters
        ----------
        n : int or None
            Number of samples (``None``: the length of an input array).
        snr_db : float or None
            Output SNR ``10·log10(var(y)/var(e))`` in dB, realised exactly; ``None`` for noise-free.
        seed : int or SeedSequence
            Seed of the realisation.
        input : {"uniform", "multisine"} or array_like, default "uniform"
            ``"uniform"``: the paper's white uniform input (variance 8); ``"multisine"``: random-phase
            multisine generated at ``2·fs`` and decimated by 2 (band 3 Hz … min(35, 0.35·fs) Hz,
            peak 1); an array: that input.
        input_options : mapping, optional
            ``{"variance": …}`` for the uniform input; ``f_lo``, ``f_hi``, ``amplitude``, ``phases``
            for the multisine.

        Returns
        -------
        SimulationResult
            ``u``, ``v = f(u)``, ``y``, ``z``, ``e``, ``fs``, … with :meth:`SimulationResult.to_record`.

        Raises
        ------
        DataError
            If ``n`` is smaller than :attr:`min_samples` or an input array is invalid.
        ParameterError
            On a non-finite SNR, an invalid seed or an unknown input kind or option.
        """
        snr = _check_snr(snr_db)
        ss, seed_int = _seed_sequence(seed)
        if n is not None:
            if isinstance(n, bool) or not isinstance(n, int | np.integer):
                raise DataError(f"n must be an integer number of samples, got {n!r}")
            n = int(n)
        ss_input, ss_noise = ss.spawn(2)
        u, kind = self._input(n, input, dict(input_options or {}), ss_input)
        if u.size < self.min_samples:
            raise DataError(
                f"n = {u.size} samples is too few for the true model (maximum lag {self._truth.max_lag}, "
                f"{len(self._truth)} terms): need at least {self.min_samples}"
            )
        v = self._static_map(u)
        y = self._discrete.filter(v)
        if snr is None:
            e = np.zeros_like(y)
            z = y.copy()
        else:
            z, e = add_noise_snr(y, snr, rng=np.random.default_rng(ss_noise))
        return SimulationResult(
            u=u, v=v, y=y, z=z, e=e, fs=self._fs, snr_db=snr, seed=seed_int, input_kind=kind
        )

    # ------------------------------------------------------------------ reporting
    def to_json_dict(self, snr_db: float | None = None, seed: int | None = None) -> dict[str, Any]:
        """JSON-serialisable description (the ``simulate --json`` document of the contract).

        Parameters
        ----------
        snr_db : float or None, optional
            SNR of the realisation described.
        seed : int or None, optional
            Seed of the realisation described.

        Returns
        -------
        dict
            Keys ``parameters`` (value, unit, description, source of every physical parameter),
            ``fs``, ``continuous`` (``A``, ``B``, ``C``, ``D`` of the model that is discretised,
            ``D_physical``, ``state``, ``input``, ``output``), ``discrete`` (``num``, ``den``,
            ``dt``, ``method``, ``feedthrough``, ``input_lags``, ``convention``), ``true_terms``,
            ``true_coefficients``, ``snr_db``, ``seed``, ``static_map``, ``discretisation``,
            ``feedthrough``, ``modes``, ``noise``.
        """
        a_mat, b_mat, c_mat, d_mat = self.continuous_discretised
        d_phys = self._continuous[3]
        return {
            "system": "aeroelastic pitch-plunge Hammerstein model (Kukreja, Sec. V)",
            "parameters": self._parameters.as_dict(),
            "fs": self._fs,
            "continuous": {
                "A": a_mat.tolist(),
                "B": b_mat.tolist(),
                "C": c_mat.tolist(),
                "D": d_mat.tolist(),
                "D_physical": d_phys.tolist(),
                "state": ["h", "alpha", "h_dot", "alpha_dot"],
                "input": "static map output f(beta)",
                "output": "plunge acceleration h_ddot (m/s^2)",
            },
            "discrete": {
                "num": self._discrete.num.tolist(),
                "den": self._discrete.den.tolist(),
                "dt": self._discrete.dt,
                "method": self._discrete.method,
                "feedthrough": self._feedthrough,
                "input_lags": list(self._discrete.input_lags),
                "convention": "coefficients of z^-k, k = 0, 1, ... (scipy.signal.lfilter)",
            },
            "true_terms": list(self._truth.terms),
            "true_coefficients": self._truth.coefficients.tolist(),
            "snr_db": None if snr_db is None else float(snr_db),
            "seed": None if seed is None else int(seed),
            "static_map": self._static_map.as_dict(),
            "discretisation": self._discretisation,
            "feedthrough": self._feedthrough,
            "modes": [m.as_dict() for m in self.modes()],
            "noise": "Gaussian white, output-additive (z = y + e), realised SNR exact",
        }

    def conditioning(self, n: int = 20000, snr_db: float = 10.0, seed: int = 0) -> dict[str, Any]:
        """Numerical conditioning of the true model at this sampling rate.

        Parameters
        ----------
        n : int, default 20000
            Record length used for the regressor matrix.
        snr_db : float, default 10.0
            SNR of the realisation.
        seed : int, default 0
            Seed of the realisation (uniform input of variance 8).

        Returns
        -------
        dict
            ``fs``; ``samples_per_period`` (fs / damped frequency, per mode); ``max_pole_modulus``
            and ``min_pole_distance_to_1`` of the AR polynomial roots; ``b_over_a`` =
            ‖num‖₂ / ‖den[1:]‖₂; ``cond`` (2-norm condition number of the true-term regressor
            matrix with measured z and realised e), ``cond_normalised`` (same, unit-norm
            columns), and ``min_abs_t_oracle`` / ``weakest_term``: the smallest noncentrality
            ``|θ_true| / se(θ̂)`` (expected |t|) of the true coefficients in a least-squares fit of
            the true terms with the realised noise known — an optimistic detectability proxy, not
            a detection rate.
        """
        sim = self.simulate(n, snr_db, seed)
        psi = self._truth.regressor_matrix(sim.u, sim.z, sim.e)
        target = sim.z[self._truth.max_lag :]
        u_svd, sv, vt = np.linalg.svd(psi, full_matrices=False)
        theta = vt.T @ ((u_svd.T @ target) / sv)
        resid = target - psi @ theta
        sigma2 = float(resid @ resid) / (psi.shape[0] - psi.shape[1])
        var_theta = sigma2 * np.sum((vt.T / sv) ** 2, axis=1)  # diag of σ² (ΨᵀΨ)⁻¹
        # noncentrality |θ_true| / se(θ̂): the expected |t| of each true term, free of the draw's luck
        t_abs = np.abs(self._truth.coefficients) / np.sqrt(var_theta)
        sv_norm = np.linalg.svd(psi / np.linalg.norm(psi, axis=0), compute_uv=False)
        weakest = int(np.argmin(t_abs))
        poles = self._discrete.poles
        return {
            "fs": self._fs,
            "samples_per_period": [self._fs / m.damped_frequency_hz for m in self.modes()],
            "max_pole_modulus": float(np.max(np.abs(poles))),
            "min_pole_distance_to_1": float(np.min(np.abs(1.0 - poles))),
            "b_over_a": float(np.linalg.norm(self._discrete.num) / np.linalg.norm(self._discrete.den[1:])),
            "cond": float(sv[0] / sv[-1]),
            "cond_normalised": float(sv_norm[0] / sv_norm[-1]),
            "min_abs_t_oracle": float(t_abs[weakest]),
            "weakest_term": self._truth.terms[weakest],
        }


def paper_preset(fs: float = DEFAULT_FS, **overrides: Any) -> AeroelasticSystem:
    """The system that reproduces the paper's 16-term true model (see :meth:`AeroelasticSystem.paper`).

    Parameters
    ----------
    fs : float, default 20.0
        Sampling rate in Hz.
    **overrides : Any
        Any other :class:`AeroelasticSystem` argument.

    Returns
    -------
    AeroelasticSystem
        ``"linear+tanh"`` map (0.3·u + tanh u), ZOH, ``feedthrough="drop"``.
    """
    return AeroelasticSystem.paper(fs, **overrides)


# ============================================================================ flight-test scenario


FLIGHT_AMPLITUDE = 0.8
"""Peak multisine amplitude (rad) of the flight-test scenario: below 1, as in the paper's Fig. 4."""

FLIGHT_TANH_SCALE = 0.3
"""Tanh input scale ν of the flight-test scenario (the scale of Eq. 23's ``tanh[u(n),0.3]``)."""

FLIGHT_C_LIN = 2.4
"""Linear weight of the flight-test static map: variance-balanced against ``tanh(u/0.3)``."""


@dataclass(frozen=True)
class FlightTestScenario:
    """A flight-test-like identification/cross-validation pair (mirrors paper Sec. VII).

    Attributes
    ----------
    identification : narmax.data.Record
        Record for structure detection ("left-wing sensor").
    validation : narmax.data.Record
        Cross-validation record ("right-wing sensor": independent multisine phases and noise,
        sensor gain and filter differ).
    truth : NarmaxTruth
        Exact NARMAX model of the identification record (the validation sensor deviates from it).
    system : AeroelasticSystem
        The simulated system.
    identification_data, validation_data : SimulationResult
        Full simulation results (``y`` of the validation data is the validation sensor's noise-free
        output).
    info : dict
        Settings: amplitudes, crest factors, sensor gain and filter, SNR, seed.
    """

    identification: Record
    validation: Record
    truth: NarmaxTruth
    system: AeroelasticSystem
    identification_data: SimulationResult
    validation_data: SimulationResult
    info: dict[str, Any]


def flight_test_scenario(
    seed: int,
    n: int = 5200,
    fs: float = 200.0,
    snr_db: float = 20.0,
    *,
    amplitude: float = FLIGHT_AMPLITUDE,
    tanh_scale: float = FLIGHT_TANH_SCALE,
    c_lin: float = FLIGHT_C_LIN,
    c_tanh: float = 1.0,
    feedthrough: str = "include",
    validation_gain: float = 0.95,
    validation_cutoff_hz: float | None = 60.0,
    f_band: Sequence[float] = (3.0, 35.0),
    parameters: AeroelasticParameters | None = None,
) -> FlightTestScenario:
    """Flight-test-like data mirroring the AAW experiment of Sec. VII.

    Both records are random-phase multisines in 3–35 Hz generated at ``2·fs`` (400 Hz) over
    ``n/fs`` seconds (26 s) and decimated by 2, so ``n`` = 5,200 samples at 200 Hz each, scaled to a
    peak of ``amplitude`` (< 1, as in Fig. 4).  Because the input stays below 1, an unscaled tanh is
    nearly linear on it; the static map is therefore ``c_lin·u + c_tanh·tanh(u/0.3)``, whose
    canonical terms are ``tanh[u(n-k),0.3]`` (the scale of Eq. 23).  The default ``feedthrough``
    ``"include"`` keeps the acceleration's direct feedthrough, giving lag-0 terms ``u(n)`` and
    ``tanh[u(n),0.3]`` as in Eq. 23.

    The validation record plays the "sensor on the other wing": independent multisine phases and
    noise, the noise-free output multiplied by ``validation_gain`` and passed through a first-order
    Butterworth low-pass at ``validation_cutoff_hz`` (sensor/anti-alias dynamics) before the noise is
    added at the same SNR.  So the true model does not explain the validation data perfectly.

    Parameters
    ----------
    seed : int
        Seed; identification and validation streams are spawned from ``SeedSequence(seed)``.
    n : int, default 5200
        Samples per record.
    fs : float, default 200.0
        Sampling rate in Hz (after decimation).
    snr_db : float, default 20.0
        Output SNR of both records, dB.
    amplitude : float, default 0.8
        Peak input amplitude, rad.
    tanh_scale : float, default 0.3
        Tanh input scale ν.
    c_lin : float, default 2.4
        Linear weight of the static map (≈ variance balance with ``tanh(u/0.3)`` at peak 0.8).
    c_tanh : float, default 1.0
        Tanh weight.
    feedthrough : {"include", "drop", "delay"}, default "include"
        Feedthrough option of the system.
    validation_gain : float, default 0.95
        Gain of the validation sensor relative to the identification sensor.
    validation_cutoff_hz : float or None, default 60.0
        Cut-off of the validation sensor's first-order low-pass; ``None`` for no filter.
    f_band : (float, float), default (3.0, 35.0)
        Multisine band in Hz.
    parameters : AeroelasticParameters, optional
        Physical parameters.

    Returns
    -------
    FlightTestScenario
        Records, truth, system and settings.

    Raises
    ------
    ParameterError
        On invalid settings (non-finite SNR, non-positive gain, cut-off at or above Nyquist, …).
    DataError
        If ``n`` is too small.
    """
    snr = _check_snr(snr_db)
    if snr is None:
        raise ParameterError("flight_test_scenario needs a finite snr_db")
    ss, seed_int = _seed_sequence(seed)
    system = AeroelasticSystem(
        parameters=parameters,
        fs=fs,
        static_map="linear+tanh",
        c_lin=c_lin,
        c_tanh=c_tanh,
        tanh_scale=tanh_scale,
        feedthrough=feedthrough,
    )
    if not (math.isfinite(float(validation_gain)) and validation_gain > 0):
        raise ParameterError(f"validation_gain must be positive and finite, got {validation_gain!r}")
    if validation_cutoff_hz is not None and not (0 < validation_cutoff_hz < system.fs / 2):
        raise ParameterError(
            f"validation_cutoff_hz must lie in (0, {system.fs / 2:g}) Hz, got {validation_cutoff_hz!r}"
        )
    f_lo, f_hi = (float(x) for x in f_band)
    ss_ident, ss_valid, ss_valid_noise = ss.spawn(3)
    options = {"f_lo": f_lo, "f_hi": f_hi, "amplitude": amplitude, "phases": "random"}
    ident = system.simulate(n, snr, ss_ident, input="multisine", input_options=options)
    ident = replace(ident, seed=seed_int)
    clean = system.simulate(n, None, ss_valid, input="multisine", input_options=options)
    y_v = float(validation_gain) * clean.y
    if validation_cutoff_hz is not None:
        bf, af = scipy.signal.butter(1, validation_cutoff_hz, fs=system.fs)
        y_v = scipy.signal.lfilter(bf, af, y_v)
    z_v, e_v = add_noise_snr(y_v, snr, rng=as_generator(ss_valid_noise))
    valid = SimulationResult(
        u=clean.u,
        v=clean.v,
        y=y_v,
        z=z_v,
        e=e_v,
        fs=system.fs,
        snr_db=snr,
        seed=seed_int,
        input_kind="multisine",
    )
    info = {
        "n": int(ident.n),
        "fs": system.fs,
        "duration_s": ident.n / system.fs,
        "generation_fs": 2.0 * system.fs,
        "decimate": 2,
        "band_hz": [f_lo, f_hi],
        "amplitude": float(amplitude),
        "crest_factor_identification": float(np.max(np.abs(ident.u)) / np.sqrt(np.mean(ident.u**2))),
        "crest_factor_validation": float(np.max(np.abs(valid.u)) / np.sqrt(np.mean(valid.u**2))),
        "static_map": system.static_map.as_dict(),
        "feedthrough": feedthrough,
        "validation_gain": float(validation_gain),
        "validation_cutoff_hz": validation_cutoff_hz,
        "snr_db": snr,
        "seed": seed_int,
    }
    return FlightTestScenario(
        identification=ident.to_record(),
        validation=valid.to_record(),
        truth=system.narmax_truth(),
        system=system,
        identification_data=ident,
        validation_data=valid,
        info=info,
    )

"""The structure of the pitch–plunge wing section: Eqs. 16–20 as matrices, state space, modes, stability.

``M ẍ + C ẋ + K x = F β`` with the mass, damping and stiffness matrices and the forcing vector of
Eqs. 18–19, the state space of Eq. 20 with the plunge acceleration as output, and the modes (frequencies
and damping ratios) of the state matrix.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ...errors import ParameterError
from .parameters import AeroelasticParameters, _params

__all__ = [
    "mass_matrix",
    "damping_matrix",
    "stiffness_matrix",
    "forcing_vector",
    "state_space",
    "Mode",
    "modes",
    "check_stability",
]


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

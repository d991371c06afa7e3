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

Where things live (one module per seam):

* ``parameters.py`` — :class:`AeroelasticParameters` (Table 1) and the names and defaults of the options.
* ``structure.py`` — M, C, K and F (Eqs. 18–19), the state space (Eq. 20), modes and stability.
* ``static_map.py`` — :class:`StaticMap`, the Hammerstein input nonlinearity.
* ``discretisation.py`` — :func:`discretise` (ZOH or Tustin, feedthrough option), :class:`DiscreteModel`.
* ``truth.py`` — the exact NARMAX truth (Eq. 21): :class:`NarmaxTruth`, :func:`derive_truth`.
* ``simulator.py`` — :class:`AeroelasticSystem`, :class:`SimulationResult`, :func:`paper_preset`.
* ``flight_test.py`` — the Sec. VII scenario, :func:`flight_test_scenario`.
"""

from __future__ import annotations

from .discretisation import DiscreteModel, discretise
from .flight_test import (
    FLIGHT_AMPLITUDE,
    FLIGHT_C_LIN,
    FLIGHT_TANH_SCALE,
    FlightTestScenario,
    flight_test_scenario,
)
from .parameters import (
    DEFAULT_C_LIN,
    DEFAULT_C_TANH,
    DEFAULT_FS,
    DISCRETISATIONS,
    FEEDTHROUGH_OPTIONS,
    STATIC_MAPS,
    AeroelasticParameters,
)
from .simulator import AeroelasticSystem, SimulationResult, paper_preset
from .static_map import StaticMap
from .structure import (
    Mode,
    check_stability,
    damping_matrix,
    forcing_vector,
    mass_matrix,
    modes,
    state_space,
    stiffness_matrix,
)
from .truth import NarmaxTruth, derive_truth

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
    "FLIGHT_AMPLITUDE",
    "FLIGHT_TANH_SCALE",
    "FLIGHT_C_LIN",
]

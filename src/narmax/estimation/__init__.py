"""Estimation: least squares, ELS, prediction error, and the sub-model fitter of structure detection.

Where things live (each module has one job; every import points down this list):

================================  =====================================================================
``lstsq``                         least squares by pivoted QR and the one numerical-rank test
``statistics``                    t values, p values, intervals, significance levels (``check_alpha``)
``els_loop``                      the one ELS iteration (convergence, stall and divergence tests)
``switch``                        the estimator vocabulary ``auto | els | pem | simulation``, the ELS → PEM rule
``error_filter``                  the prediction-error gradient: error filter and filtered regressors
``sandwich``                      the ELS covariance that accounts for the estimated noise regressors
``bootstrap_kernel``              all bootstrap re-estimates in one blocked product
``results``                       typed public results naming their estimator (``ELSResult``, ``PEMResult``)
``fits``                          the interface of sub-model fits; the ELS fit ``SubsetFit``
``pem``                           the prediction-error (Gauss–Newton) fit ``pem_fit``, its ``PemFit``, burn-in
``cache``                         ``FitCache``: cold fits shared explicitly between fitters
``submodel``                      ``SubsetFitter``: compressed coordinates, and which estimator runs when
``simulation``                    simulation-error fit ``simulation_fit``, the free run's sensitivities, the
                                  initial-state estimate ``estimate_initial_state``
``els``                           ``extended_least_squares``, the core entry point
================================  =====================================================================
"""

from .cache import FitCache
from .els import extended_least_squares
from .els_loop import ConvergenceWarning, stalled
from .fits import SubModelFit, SubsetFit
from .lstsq import LSFit, lstsq_qr
from .pem import PemFit
from .results import ELSResult, EstimationResult, PEMResult
from .simulation import INITIAL, SimulationResult, check_initial, estimate_initial_state, simulation_fit
from .statistics import ParameterStats, check_alpha, parameter_stats
from .submodel import SubsetFitter
from .switch import ESTIMATORS

__all__ = [
    "LSFit",
    "ParameterStats",
    "ELSResult",
    "PEMResult",
    "EstimationResult",
    "lstsq_qr",
    "parameter_stats",
    "extended_least_squares",
    "check_alpha",
    "ConvergenceWarning",
    "stalled",
    "ESTIMATORS",
    "FitCache",
    "SubsetFitter",
    "SubsetFit",
    "PemFit",
    "SubModelFit",
    "SimulationResult",
    "simulation_fit",
    "estimate_initial_state",
    "check_initial",
    "INITIAL",
]

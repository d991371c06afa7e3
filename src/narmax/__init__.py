"""narmax — NARMAX models with structure detection for nonlinear dynamic systems.

The public API is re-exported here; the implementation lives in the submodules:
``terms`` (term algebra, notation), ``candidates`` (candidate sets), ``regressors`` (Ψ),
``estimation`` (QR least squares, ELS, statistics), ``selection`` (structure detection),
``model`` (the fitted model), ``estimator`` (scikit-learn-style front end), ``metrics``.
"""

from .candidates import CandidateSet, additive_candidates, parse_spec, polynomial_candidates
from .data import Record, as_records
from .errors import (
    DataError,
    DuplicateTermError,
    ELSDivergenceError,
    NarmaxError,
    ParameterError,
    RankDeficientError,
    SpecError,
    StoreError,
    TermSyntaxError,
)
from .estimation import ELSResult, LSFit, extended_least_squares, lstsq_qr, parameter_stats
from .estimator import NarmaxRegressor, fit_result_dict
from .metrics import correlation_tests, nrmse_fit, vaf
from .model import NarmaxModel
from .regressors import Design
from .selection import SelectionResult, method_names, select_structure
from .terms import Term, basis_names, parse_terms, register_basis

__version__ = "0.1.0"

__all__ = [
    "CandidateSet",
    "DataError",
    "Design",
    "DuplicateTermError",
    "ELSDivergenceError",
    "ELSResult",
    "LSFit",
    "NarmaxError",
    "NarmaxModel",
    "NarmaxRegressor",
    "ParameterError",
    "RankDeficientError",
    "Record",
    "SelectionResult",
    "SpecError",
    "StoreError",
    "Term",
    "TermSyntaxError",
    "additive_candidates",
    "as_records",
    "basis_names",
    "correlation_tests",
    "extended_least_squares",
    "fit_result_dict",
    "lstsq_qr",
    "method_names",
    "nrmse_fit",
    "parameter_stats",
    "parse_spec",
    "parse_terms",
    "polynomial_candidates",
    "register_basis",
    "select_structure",
    "vaf",
]

"""narmax — NARMAX models with structure detection for nonlinear dynamic systems.

The public API is re-exported here; the implementation lives in the submodules:
``terms`` (term algebra, notation), ``candidates`` (candidate sets), ``regressors`` (Ψ),
``estimation`` (QR least squares, ELS, statistics), ``selection`` (structure detection),
``model`` (the fitted model), ``estimator`` (scikit-learn-style front end), ``metrics``.

The names are imported on first use (PEP 562), so that ``import narmax`` — and with it the
command line's ``narmax --help`` — does not load SciPy, pandas or numba.  ``from narmax import X``,
``narmax.X`` and ``from narmax import *`` work as with eager imports; submodules such as
``narmax.estimation`` are importable as attributes too.
"""

from __future__ import annotations

import importlib
import importlib.util
from typing import Any

from ._version import __version__  # noqa: F401  (re-exported: narmax.__version__)

#: Public name -> submodule that defines it.  One line per name: a new export is a one-line addition.
_EXPORTS: dict[str, str] = {
    "CandidateSet": "candidates",
    "DataError": "errors",
    "Design": "regressors",
    "DuplicateTermError": "errors",
    "ELSDivergenceError": "errors",
    "ELSResult": "estimation",
    "LSFit": "estimation",
    "LimitError": "limits",
    "NarmaxError": "errors",
    "NarmaxModel": "model",
    "NarmaxRegressor": "estimator",
    "ParameterError": "errors",
    "RankDeficientError": "errors",
    "Record": "data",
    "SelectionResult": "selection",
    "SpecError": "errors",
    "StoreError": "errors",
    "Term": "terms",
    "TermSyntaxError": "errors",
    "additive_candidates": "candidates",
    "as_records": "data",
    "basis_names": "terms",
    "correlation_tests": "metrics",
    "count_spec": "candidates",
    "extended_least_squares": "estimation",
    "fit_result_dict": "estimator",
    "lstsq_qr": "estimation",
    "method_names": "selection",
    "nrmse_fit": "metrics",
    "override_limits": "limits",
    "parameter_stats": "estimation",
    "parse_spec": "candidates",
    "parse_terms": "terms",
    "polynomial_candidates": "candidates",
    "register_basis": "terms",
    "select_structure": "selection",
    "vaf": "metrics",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    """Import a public name (or a submodule) on first access and cache it in the module namespace."""
    module = _EXPORTS.get(name)
    if module is not None:
        value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    elif not name.startswith("_") and importlib.util.find_spec(f"{__name__}.{name}") is not None:
        value = importlib.import_module(f"{__name__}.{name}")
    else:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    """The public names and the loaded module attributes, as for an eagerly imported package."""
    return sorted(set(globals()) | set(__all__))

"""Structure detection: one interface (:func:`select_structure`) over every method.

Importing this package registers the built-in methods: ``bootstrap`` (default), ``ttest``,
``stepwise``, ``frols``, ``frols+bootstrap``, ``frols+ttest`` and ``none``.
"""

from . import bootstrap, frols, stepwise, ttest  # noqa: F401  (register the methods)
from ._fitter import SubsetFit, SubsetFitter
from .base import (
    SelectionResult,
    method_names,
    register_method,
    resolve_forced,
    select_structure,
    t_intervals,
)
from .elimination import SelectionWarning

__all__ = [
    "SelectionResult",
    "SelectionWarning",
    "SubsetFit",
    "SubsetFitter",
    "method_names",
    "register_method",
    "resolve_forced",
    "select_structure",
    "t_intervals",
]

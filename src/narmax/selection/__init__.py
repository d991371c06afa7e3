"""Structure detection: one interface (:func:`select_structure`) over every method."""

from .base import SelectionResult, method_names, register_method, select_structure, t_intervals

__all__ = ["SelectionResult", "method_names", "register_method", "select_structure", "t_intervals"]

"""The registry of structure-detection methods: name → function.

A method is a function ``method(design, *, alpha, n_bootstrap, seed, forced, cache, **options) ->
SelectionResult`` registered under a name with :func:`register_method` (usable as a decorator).
``cache`` is the :class:`~narmax.estimation.FitCache` of the call; a method that makes no cold fits may
ignore it (take ``**options``).  The built-in methods register themselves when :mod:`narmax.selection`
is imported — each next to the tester it uses (``ttest`` and ``frols+ttest`` in ``ttest.py``,
``bootstrap`` and ``frols+bootstrap`` in ``bootstrap.py``, ``stepwise``, ``frols``, ``none``).
"""

from __future__ import annotations

from collections.abc import Callable

from ..errors import ParameterError
from .results import SelectionResult

__all__ = ["MethodFunc", "register_method", "method_names", "get_method"]

MethodFunc = Callable[..., SelectionResult]
_METHODS: dict[str, MethodFunc] = {}


def register_method(name: str, func: MethodFunc | None = None):
    """Register a structure-detection method under ``name`` (usable as a decorator).

    Parameters
    ----------
    name : str
        Method name used by :func:`~narmax.selection.select_structure`, the estimator and the CLI.
    func : callable, optional
        The method; omit to use as a decorator.

    Returns
    -------
    callable
        The registered function (or the decorator).
    """

    def deco(f: MethodFunc) -> MethodFunc:
        _METHODS[name] = f
        return f

    return deco(func) if func is not None else deco


def method_names() -> list[str]:
    """Names of the registered methods."""
    return sorted(_METHODS)


def get_method(name: str) -> MethodFunc:
    """The method registered under ``name``.

    Parameters
    ----------
    name : str
        A registered name.

    Raises
    ------
    ParameterError
        If no method has that name (the message lists the known ones).
    """
    try:
        return _METHODS[name]
    except KeyError:
        raise ParameterError(
            f"unknown structure-detection method {name!r} (known: {', '.join(sorted(_METHODS))})"
        ) from None

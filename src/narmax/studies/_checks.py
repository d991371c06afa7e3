"""Argument checks shared by the studies (integer settings such as runs, seeds, lags and counts)."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..errors import ParameterError


def check_int(value: Any, name: str, minimum: int = 0) -> int:
    """``value`` as an ``int`` if it is an integer (not a bool) of at least ``minimum``.

    Parameters
    ----------
    value : object
        The setting.
    name : str
        Its name in the error message.
    minimum : int, default 0
        Smallest allowed value.

    Returns
    -------
    int
        The value.

    Raises
    ------
    ParameterError
        ``"{name} must be an integer >= {minimum}, got {value!r}"``.
    """
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < minimum:
        raise ParameterError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)

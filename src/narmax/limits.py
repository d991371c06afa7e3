"""Size limits: requests that would run for hours or exhaust memory are refused before any work starts.

Three limits, each with a documented default, an environment variable and a way to raise it for a block of
code (:func:`override_limits`; the commands' ``--max-candidates``, ``--max-memory`` and ``--max-grid``):

========================  ==========================  ==============================================================
limit                     default (environment)       what it bounds
========================  ==========================  ==============================================================
``max_candidates``        100,000                     terms of a candidate set, counted before one is generated
                          (``NARMAX_MAX_CANDIDATES``)  (:func:`narmax.candidates.count_spec`)
``max_memory``            2 GiB                       the regressor matrix Ψ = rows × candidate terms × 8 bytes
                          (``NARMAX_MAX_MEMORY``)      of a fit (the selection needs a few times more)
``max_grid``              100,000                     models of a scale search, realizations of a Monte-Carlo
                          (``NARMAX_MAX_GRID``)        study, values of a ``START:STOP:STEP`` range
========================  ==========================  ==============================================================

Memory sizes are bytes or a number with a suffix ``K``, ``M``, ``G``, ``T`` (powers of 1024; ``GB`` and
``GiB`` mean the same), e.g. ``NARMAX_MAX_MEMORY=8G``.  The limits in effect are those of the innermost
:func:`override_limits` block, else the environment, else the defaults; they are carried to the worker
processes of :func:`narmax.studies.runner.run_tasks`.
"""

from __future__ import annotations

import contextlib
import contextvars
import math
import os
import re
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any

from .errors import ParameterError

__all__ = [
    "Limits",
    "DEFAULT_LIMITS",
    "ENVIRONMENT",
    "LimitError",
    "current_limits",
    "override_limits",
    "parse_size",
    "format_size",
    "check_candidate_count",
    "check_design_memory",
    "check_design",
    "check_grid_size",
    "set_limits_for_context",
    "reset_limits",
]


class LimitError(ParameterError):
    """A request exceeds a size limit (candidate count, regressor memory, grid size)."""


@dataclass(frozen=True)
class Limits:
    """The size limits in effect.

    Parameters
    ----------
    max_candidates : int
        Most terms a candidate set may have.
    max_memory : int
        Most bytes the regressor matrix Ψ of a fit may take.
    max_grid : int
        Most points of a grid (scale-search models, Monte-Carlo realizations, range values).
    """

    max_candidates: int = 100_000
    max_memory: int = 2 * 1024**3
    max_grid: int = 100_000

    def to_dict(self) -> dict[str, int]:
        """The limits as a plain dict (picklable, JSON-able).

        Returns
        -------
        dict
            ``{"max_candidates": ..., "max_memory": ..., "max_grid": ...}``.
        """
        return {"max_candidates": self.max_candidates, "max_memory": self.max_memory, "max_grid": self.max_grid}


#: The defaults.
DEFAULT_LIMITS = Limits()
#: Environment variable of each limit.
ENVIRONMENT = {"max_candidates": "NARMAX_MAX_CANDIDATES", "max_memory": "NARMAX_MAX_MEMORY",
               "max_grid": "NARMAX_MAX_GRID"}
#: How each limit is raised on the command line.
OPTIONS = {"max_candidates": "--max-candidates", "max_memory": "--max-memory", "max_grid": "--max-grid"}

_OVERRIDE: contextvars.ContextVar[dict[str, int] | None] = contextvars.ContextVar("narmax_limits", default=None)
_SIZE_RE = re.compile(r"^\s*([0-9]+(?:\.[0-9]*)?|\.[0-9]+)\s*([kmgt]?)(i?b)?\s*$", re.IGNORECASE)
_UNITS = {"": 1, "k": 1024, "m": 1024**2, "g": 1024**3, "t": 1024**4}


def parse_size(text: str | int, what: str = "memory size") -> int:
    """Bytes of a size such as ``"2G"``, ``"512MiB"``, ``"1.5 GB"`` or ``"1000000"``.

    Parameters
    ----------
    text : str or int
        The size; suffixes K, M, G, T are powers of 1024 (``B``/``iB`` optional).
    what : str, default "memory size"
        What it is, for the message.

    Returns
    -------
    int
        The number of bytes (at least 1).

    Raises
    ------
    ParameterError
        If the text is not a positive size.
    """
    if isinstance(text, bool):
        raise ParameterError(f"{what} must be a size such as 2G or 512M, got {text!r}")
    if isinstance(text, int):
        value = float(text)
    else:
        m = _SIZE_RE.match(str(text))
        if not m:
            raise ParameterError(f"{what} must be a size such as 2G, 512M or a number of bytes, got {text!r}")
        value = float(m.group(1)) * _UNITS[m.group(2).lower()]
    if not (math.isfinite(value) and value >= 1):
        raise ParameterError(f"{what} must be at least 1 byte, got {text!r}")
    return int(value)


def format_size(n_bytes: float) -> str:
    """A byte count in readable binary units, e.g. ``"1.4 TiB"``.

    Parameters
    ----------
    n_bytes : float
        Bytes.

    Returns
    -------
    str
        The size with one decimal (no decimal for bytes).
    """
    value = float(n_bytes)
    for unit in ("B", "KiB", "MiB", "GiB", "TiB", "PiB"):
        if abs(value) < 1024 or unit == "PiB":
            return f"{value:.0f} {unit}" if unit == "B" else f"{value:.1f} {unit}"
        value /= 1024
    raise AssertionError("unreachable")


def _positive_int(value: Any, what: str) -> int:
    if isinstance(value, bool):
        raise ParameterError(f"{what} must be a positive integer, got {value!r}")
    try:
        number = int(str(value).replace("_", "").replace(",", "")) if isinstance(value, str) else int(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{what} must be a positive integer, got {value!r}") from None
    if isinstance(value, float) and value != number:
        raise ParameterError(f"{what} must be a positive integer, got {value!r}")
    if number < 1:
        raise ParameterError(f"{what} must be a positive integer, got {value!r}")
    return number


def _check(name: str, value: Any, what: str) -> int:
    if name == "max_memory":
        return parse_size(value, what)
    return _positive_int(value, what)


def current_limits() -> Limits:
    """The limits in effect: the innermost :func:`override_limits`, else the environment, else the defaults.

    Returns
    -------
    Limits
        The limits.

    Raises
    ------
    ParameterError
        If an environment variable holds no valid value (the message names it).
    """
    values = DEFAULT_LIMITS.to_dict()
    for name, variable in ENVIRONMENT.items():
        text = os.environ.get(variable)
        if text is not None and text.strip():
            values[name] = _check(name, text, f"environment variable {variable}")
    override = _OVERRIDE.get()
    if override:
        values.update(override)
    return Limits(**values)


@contextlib.contextmanager
def override_limits(**limits: Any) -> Iterator[Limits]:
    """Use other limits inside a ``with`` block (``None`` values keep the current limit).

    Parameters
    ----------
    **limits
        ``max_candidates`` (int), ``max_memory`` (bytes, or a size text such as ``"8G"``), ``max_grid`` (int).

    Yields
    ------
    Limits
        The limits in effect inside the block.

    Raises
    ------
    ParameterError
        For an unknown name or an invalid value.

    Examples
    --------
    >>> with override_limits(max_candidates=10**6, max_memory="16G"):  # doctest: +SKIP
    ...     NarmaxRegressor(candidates="poly:nu=10,nz=10,ne=10,degree=5").fit(u, z)
    """
    token = _OVERRIDE.set(_resolve(limits))
    try:
        yield current_limits()
    finally:
        _OVERRIDE.reset(token)


def _resolve(limits: dict[str, Any]) -> dict[str, int]:
    unknown = sorted(set(limits) - set(ENVIRONMENT))
    if unknown:
        raise ParameterError(f"unknown limit {unknown[0]!r} (known: {', '.join(ENVIRONMENT)})")
    merged = dict(_OVERRIDE.get() or {})
    merged.update({k: _check(k, v, k) for k, v in limits.items() if v is not None})
    return merged


def set_limits_for_context(**limits: Any) -> contextvars.Token:
    """Set limits for the rest of the current context (the command line's options); undo with :func:`reset_limits`.

    Parameters
    ----------
    **limits
        As :func:`override_limits`.

    Returns
    -------
    contextvars.Token
        The token for :func:`reset_limits`.
    """
    return _OVERRIDE.set(_resolve(limits))


def reset_limits(token: contextvars.Token) -> None:
    """Undo :func:`set_limits_for_context`.

    Parameters
    ----------
    token : contextvars.Token
        Its return value.
    """
    _OVERRIDE.reset(token)


def _how_to_raise(name: str) -> str:
    return f"raise it with {OPTIONS[name]} or the environment variable {ENVIRONMENT[name]}"


def check_candidate_count(count: int, what: str, *, log10_count: float | None = None) -> None:
    """Refuse a candidate set of more than ``max_candidates`` terms (call it before generating the set).

    Parameters
    ----------
    count : int
        Number of terms (ignored if ``log10_count`` is given).
    what : str
        The set, for the message (e.g. ``"candidate spec 'poly:…'"``).
    log10_count : float, optional
        The decimal logarithm of the count instead, for counts too large to compute.

    Raises
    ------
    LimitError
        Naming the count, the memory its terms would take, and how to raise the limit.
    """
    limit = current_limits().max_candidates
    if log10_count is None and count <= limit:
        return
    if log10_count is not None and log10_count <= math.log10(limit):
        return
    if log10_count is None and count < 10**15:
        shown, memory = f"{count:,}", f"about {format_size(count * _BYTES_PER_TERM)}"
    else:
        exponent = math.log10(count) if log10_count is None else log10_count
        shown, memory = f"about 10^{exponent:.0f}", "more memory than any computer has"
    raise LimitError(
        f"{what} has {shown} terms, more than the limit of {limit:,} (generating them alone would need "
        f"{memory}; {_how_to_raise('max_candidates')})"
    )


#: Approximate memory of one generated candidate term (measured on polynomial sets of 1,500 to 52,000 terms).
_BYTES_PER_TERM = 450


def check_design_memory(n_rows: int, n_terms: int) -> None:
    """Refuse a regressor matrix Ψ = ``n_rows`` × ``n_terms`` × 8 bytes above ``max_memory`` (before building it).

    Parameters
    ----------
    n_rows : int
        Rows of Ψ (samples of the identification data).
    n_terms : int
        Candidate terms.

    Raises
    ------
    LimitError
        Naming the shape, the memory it would need and how to raise the limit.
    """
    limit = current_limits().max_memory
    need = int(n_rows) * int(n_terms) * 8
    if need > limit:
        raise LimitError(
            f"the regressor matrix of {int(n_rows):,} samples x {int(n_terms):,} candidate terms would need "
            f"{format_size(need)}, more than the limit of {format_size(limit)} ({_how_to_raise('max_memory')}; "
            "the selection needs a few times more)"
        )


def check_design(n_rows: int, n_terms: int, what: str) -> None:
    """Refuse a fit whose candidate set exceeds ``max_candidates`` or whose Ψ exceeds ``max_memory``.

    One message names both the count and the memory of Ψ = ``n_rows`` × ``n_terms`` × 8 bytes.

    Parameters
    ----------
    n_rows : int
        Rows of Ψ (samples of the identification data).
    n_terms : int
        Candidate terms.
    what : str
        The candidate set, for the message.

    Raises
    ------
    LimitError
        If either limit is exceeded.
    """
    limits = current_limits()
    need = int(n_rows) * int(n_terms) * 8
    over = []
    if n_terms > limits.max_candidates:
        over.append(f"{limits.max_candidates:,} terms ({_how_to_raise('max_candidates')})")
    if need > limits.max_memory:
        over.append(f"{format_size(limits.max_memory)} ({_how_to_raise('max_memory')})")
    if over:
        raise LimitError(
            f"{what} has {int(n_terms):,} terms; its regressor matrix for {int(n_rows):,} samples would need "
            f"{format_size(need)}; the limit is " + " and ".join(over)
        )


def check_grid_size(count: int, what: str) -> None:
    """Refuse a grid of more than ``max_grid`` points (before building it).

    Parameters
    ----------
    count : int or float
        Number of points (``math.inf`` for a range too fine to count).
    what : str
        The grid, for the message (e.g. ``"the scale grid (1000 x 1000 x 1000)"``).

    Raises
    ------
    LimitError
        Naming the count and how to raise the limit.
    """
    limit = current_limits().max_grid
    if count > limit:
        shown = f"{int(count):,} points" if math.isfinite(count) else "more points than can be counted"
        raise LimitError(f"{what} has {shown}, more than the limit of {limit:,} ({_how_to_raise('max_grid')})")

"""The grid of a scale search: scale factors, combination keys, candidate specs and per-combination seeds.

Everything here is a function of one combination ``(ν_u, ν_z, ν_e)`` alone, so a combination's key, candidate
set and random stream do not depend on the grid it is part of.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from typing import Any

import numpy as np

from ...errors import ParameterError
from ...limits import check_grid_size
from ..runner import TaskSeed

__all__ = ["DEFAULT_SCALES", "parse_scales", "scale_grid", "scale_key", "candidate_spec", "combination_seed"]

#: The paper's scale factors ν = 0.1, 0.2, …, 1.0 (start:stop:step, stop included).
DEFAULT_SCALES = "0.1:1.0:0.1"

_SCALE_RE = re.compile(r"^\s*([^:]+):([^:]+):([^:]+)\s*$")


def _clean(value: float) -> float:
    """A float rounded to 10 significant digits, so that 0.1 + 2·0.1 prints as 0.3."""
    return float(f"{value:.10g}")


def _check_scale(value: Any, text: Any) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"scale {text!r} is not a number") from None
    if not (math.isfinite(v) and v > 0):
        raise ParameterError(f"scale factors must be positive and finite, got {text!r}")
    return _clean(v)


def parse_scales(scales: str | float | Sequence[float]) -> tuple[float, ...]:
    """Scale factors from ``start:stop:step`` text, a comma list, a number or a sequence.

    Parameters
    ----------
    scales : str, float or sequence of float
        ``"0.1:1.0:0.1"`` (``start`` to ``stop`` inclusive in steps of ``step``; a ``stop`` that is
        not reached exactly is not exceeded), ``"0.3"``, ``"0.1,0.5,0.9"``, ``0.3`` or ``[0.1, 0.5]``.

    Returns
    -------
    tuple of float
        Distinct positive scales in the given (for a range: increasing) order, each rounded to 10
        significant digits so that ``0.30000000000000004`` becomes ``0.3``.

    Raises
    ------
    ParameterError
        For malformed text, a non-positive step, ``stop < start``, a non-positive or non-finite scale,
        or a repeated scale.
    narmax.limits.LimitError
        If a range has more values than the grid limit (:mod:`narmax.limits`).
    """
    if isinstance(scales, str):
        text = scales.strip()
        if not text:
            raise ParameterError("no scale factors given")
        m = _SCALE_RE.match(text)
        if m:
            start, stop, step = (_parse_number(g, text) for g in m.groups())
            if not (step > 0):
                raise ParameterError(f"the step of scale range {text!r} must be positive")
            if stop < start:
                raise ParameterError(f"scale range {text!r} has stop < start")
            steps = (stop - start) / step + 1e-9
            if not math.isfinite(steps):
                check_grid_size(math.inf, f"scale range {text!r}")
            count = int(math.floor(steps)) + 1
            check_grid_size(count, f"scale range {text!r}")
            values: list[Any] = [start + i * step for i in range(count)]
        elif ":" in text:
            raise ParameterError(f"malformed scale range {text!r}: expected start:stop:step, e.g. 0.1:1.0:0.1")
        else:
            values = [t.strip() for t in text.split(",")]
            if any(not t for t in values):
                raise ParameterError(f"malformed scale list {text!r}: empty entry")
    elif isinstance(scales, (int, float, np.integer, np.floating)) and not isinstance(scales, bool):
        values = [scales]
    else:
        try:
            values = list(scales)
        except TypeError:
            raise ParameterError(f"scale factors must be text, a number or a sequence, got {scales!r}") from None
        if not values:
            raise ParameterError("no scale factors given")
    out = tuple(_check_scale(v, v) for v in values)
    if len(set(out)) != len(out):
        raise ParameterError(f"scale factors repeat a value: {', '.join(repr(v) for v in out)}")
    return out


def _parse_number(token: str, text: str) -> float:
    try:
        v = float(token)
    except ValueError:
        raise ParameterError(f"malformed scale range {text!r}: {token.strip()!r} is not a number") from None
    if not math.isfinite(v):
        raise ParameterError(f"malformed scale range {text!r}: {token.strip()!r} is not finite")
    return v


def scale_grid(
    su: str | float | Sequence[float] = DEFAULT_SCALES,
    sz: str | float | Sequence[float] = DEFAULT_SCALES,
    se: str | float | Sequence[float] = DEFAULT_SCALES,
) -> list[tuple[float, float, float]]:
    """Every combination ``(ν_u, ν_z, ν_e)`` of the three scale axes.

    Parameters
    ----------
    su, sz, se : str, float or sequence of float, default "0.1:1.0:0.1"
        Scales of the input, output and error tanh terms (see :func:`parse_scales`).

    Returns
    -------
    list of (float, float, float)
        In lexicographic order (``ν_u`` slowest); the default grid has 1,000 combinations.

    Raises
    ------
    narmax.limits.LimitError
        If the grid has more combinations than the grid limit (checked before it is built).
    """
    axes = [parse_scales(s) for s in (su, sz, se)]
    check_grid_size(math.prod(len(a) for a in axes), "the scale grid (" + " x ".join(str(len(a)) for a in axes) + ")")
    return [(u, z, e) for u in axes[0] for z in axes[1] for e in axes[2]]


def scale_key(scales: Sequence[float]) -> str:
    """Store key of a combination, e.g. ``"su=0.3,sz=1.0,se=0.7"``.

    Parameters
    ----------
    scales : (float, float, float)
        ``(ν_u, ν_z, ν_e)``.

    Returns
    -------
    str
        The key; the scales are written with ``repr`` after rounding to 10 digits.
    """
    su, sz, se = (_clean(float(s)) for s in scales)
    return f"su={su!r},sz={sz!r},se={se!r}"


def candidate_spec(
    nu: int, nz: int, ne: int, scales: Sequence[float], *, umin: int = 0, basis: str = "tanh"
) -> str:
    """The additive candidate-set spec (contract §2) of one combination.

    Parameters
    ----------
    nu, nz, ne : int
        Largest input, output and error lags.
    scales : (float, float, float)
        ``(ν_u, ν_z, ν_e)``.
    umin : int, default 0
        Smallest input lag (0: ``u(n)`` is a candidate, as in Eq. 23).
    basis : str, default "tanh"
        Basis function of the images.

    Returns
    -------
    str
        E.g. ``"additive:nu=4,nz=4,ne=4,basis=tanh,su=0.3,sz=1.0,se=0.7"`` (scales always written).
    """
    su, sz, se = (_clean(float(s)) for s in scales)
    text = f"additive:nu={int(nu)},nz={int(nz)},ne={int(ne)},basis={basis},su={su!r},sz={sz!r},se={se!r}"
    return text + (f",umin={int(umin)}" if umin else "")


def combination_seed(seed: int, scales: Sequence[float]) -> int:
    """Integer seed of the structure detection of one combination (see the module notes).

    Parameters
    ----------
    seed : int
        Study seed (non-negative).
    scales : (float, float, float)
        ``(ν_u, ν_z, ν_e)``.

    Returns
    -------
    int
        A 32-bit seed drawn from ``SeedSequence(seed, spawn_key=(round(1e6·ν) for each ν))``.
    """
    key = tuple(int(round(float(s) * 1e6)) for s in scales)
    state = TaskSeed(int(seed), key).seed_sequence().generate_state(1, np.uint32)
    return int(state[0])

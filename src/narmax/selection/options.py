"""Method options: typed parsing with one-line errors, the estimator options, and significance levels.

Significance levels (``correction``)
------------------------------------
With ``correction="bonferroni"`` (default) every test runs at the per-term level ``alpha / m``
where ``m`` is the number of candidate terms that were open to selection (the non-forced candidates
of the full set, also when a pre-selection shrinks it), so ``alpha`` bounds the probability of keeping
*any* spurious term.  ``correction="none"`` tests every term at ``alpha``, as the paper does; with many
candidates that keeps spurious terms in most realisations (measured in ``docs/selection.md``).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ..errors import ParameterError
from ..estimation import ESTIMATORS, FitCache, SubsetFitter
from ..regressors import Design

__all__ = ["OptionParser", "per_term_level", "CORRECTIONS"]

CORRECTIONS = ("bonferroni", "none")


def per_term_level(alpha: float, correction: str, m: int) -> float:
    """Per-term significance level for ``m`` tested candidates.

    Parameters
    ----------
    alpha : float
        Family-wise (``bonferroni``) or per-term (``none``) level.
    correction : {"bonferroni", "holm", "none"}
        Multiplicity correction (``holm``: the first step-down level, ``alpha/m``).
    m : int
        Number of candidate terms open to selection.

    Returns
    -------
    float
    """
    if correction == "none":
        return alpha
    if correction in ("bonferroni", "holm"):
        # holm: the level of the most significant rank, alpha/m (the step-down, selection/levels.py, relaxes it)
        return alpha / max(int(m), 1)
    raise ParameterError(f"correction must be 'bonferroni', 'holm' or 'none'; got {correction!r}")


class OptionParser:
    """Pop typed method options with defaults; complain about unknown ones in one line.

    Parameters
    ----------
    method : str
        Method name (for the messages).
    options : dict
        The options given.
    """

    def __init__(self, method: str, options: dict[str, Any]) -> None:
        self.method = method
        self.options = dict(options)
        self.known: list[str] = []

    def get(
        self, name: str, default: Any, *, choices: Sequence[Any] | None = None, kind: type | None = None
    ) -> Any:
        """Return option ``name`` (or ``default``), checking membership in ``choices`` / type ``kind``."""
        self.known.append(name)
        value = self.options.pop(name, default)
        if choices is not None and value not in choices:
            opts = ", ".join(repr(c) for c in choices)
            raise ParameterError(
                f"option {name!r} of method {self.method!r} must be one of {opts}; got {value!r}"
            )
        if kind is int:
            if isinstance(value, bool) or not isinstance(value, int | np.integer):
                raise ParameterError(
                    f"option {name!r} of method {self.method!r} must be an integer; got {value!r}"
                )
            value = int(value)
        elif kind is float:
            try:
                value = float(value)
            except (TypeError, ValueError):
                raise ParameterError(
                    f"option {name!r} of method {self.method!r} must be a number; got {value!r}"
                ) from None
            if not np.isfinite(value):
                raise ParameterError(
                    f"option {name!r} of method {self.method!r} must be finite; got {value!r}"
                )
        return value

    def els(self) -> dict[str, Any]:
        """Estimation options shared by every method: ``max_iter``, ``tol``, ``residuals``, ``estimator``."""
        max_iter = self.get("max_iter", 50, kind=int)
        tol = self.get("tol", 1e-6, kind=float)
        if max_iter < 1:
            raise ParameterError(f"max_iter must be >= 1, got {max_iter}")
        if not tol > 0:
            raise ParameterError(f"tol must be > 0, got {tol}")
        residuals = self.get("residuals", "regression", choices=("regression", "recursive"))
        estimator = self.get("estimator", "auto", choices=ESTIMATORS)
        return {"max_iter": max_iter, "tol": tol, "residuals": residuals, "estimator": estimator}

    def fitter(self, design: Design, els_kw: dict[str, Any], cache: FitCache | None = None) -> SubsetFitter:
        """The :class:`SubsetFitter` of the design; pops ``residuals`` and ``estimator`` from ``els_kw``."""
        return SubsetFitter(design, els_kw.pop("residuals"), estimator=els_kw.pop("estimator"), cache=cache)

    def finish(self) -> None:
        """Raise on options nobody asked for."""
        if self.options:
            unknown = ", ".join(sorted(self.options))
            known = ", ".join(sorted(set(self.known)))
            raise ParameterError(f"unknown option(s) for method {self.method!r}: {unknown} (known: {known})")

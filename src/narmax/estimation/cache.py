"""An explicit cache of cold sub-model fits, shared by the fitters that are given it.

The first fit of a selection under ``estimator="auto"`` or ``"pem"`` — the whole candidate set, or
the first pre-selected model — is the most expensive one (on the aeroelastic system, ELS that
stalls and then 10–15 Gauss–Newton steps), and it is the same computation in every method run on
the same data.  A :class:`FitCache` passed to several ``select_structure`` calls on one design
(the methods of one Monte-Carlo realization) lets them compute it once; the cached fit is exactly
what each would have computed, so results do not depend on sharing, only the time does.

Entries are keyed by the design (held weakly: they disappear with it) and by everything the fit
depends on (columns, residual form, iteration limits and tolerances, the start).  By default every
``select_structure`` call gets a fresh cache; nothing is ever stored on a :class:`~narmax.regressors.Design`.

*Warm* fits — a prediction-error fit started from another one (an elimination step) — are shared the
same way, keyed by the bits of their start: the bootstrap and the t test of one realization usually
remove the same terms from the same shared full-model fit, so the t test finds its steps computed.
Only the :data:`MAX_WARM` most recent warm fits per design are kept (each holds an N × k gradient).
"""

from __future__ import annotations

import copy
import threading
import weakref
from collections.abc import Hashable
from typing import Any

__all__ = ["FitCache", "MAX_WARM"]

MAX_WARM = 8
"""Warm fits kept per design (least recently stored dropped first)."""


class FitCache:
    """Cold sub-model fits keyed by design and settings (see the module docstring).

    Attributes
    ----------
    hits, misses : int
        Lookups that found / did not find a fit.

    Examples
    --------
    >>> cache = FitCache()
    >>> a = select_structure(design, "bootstrap", cache=cache)  # doctest: +SKIP
    >>> b = select_structure(design, "ttest", cache=cache)  # reuses the cold fit of "bootstrap"  # doctest: +SKIP
    """

    def __init__(self) -> None:
        self._fits: weakref.WeakKeyDictionary[Any, dict[Hashable, Any]] = weakref.WeakKeyDictionary()
        self._warm: weakref.WeakKeyDictionary[Any, list[Hashable]] = weakref.WeakKeyDictionary()
        self._lock = threading.Lock()
        self.hits = 0
        self.misses = 0

    def get(self, design: Any, key: Hashable) -> Any | None:
        """A shallow copy of the fit stored for ``design`` under ``key``, or None.

        Parameters
        ----------
        design : Design
            The design the fit belongs to.
        key : hashable
            Everything else the fit depends on.
        """
        with self._lock:
            fit = self._fits.get(design, {}).get(key)
            if fit is None:
                self.misses += 1
                return None
            self.hits += 1
        return copy.copy(fit)

    def put(self, design: Any, key: Hashable, fit: Any, *, warm: bool = False) -> Any:
        """Store ``fit`` for ``design`` under ``key``; return a shallow copy for the caller to use.

        Parameters
        ----------
        design : Design
            The design the fit belongs to.
        key : hashable
            Everything else the fit depends on.
        fit : object
            The fit (callers must not modify it; they get copies).
        warm : bool, default False
            A warm fit: only the :data:`MAX_WARM` most recent ones per design are kept.
        """
        with self._lock:
            fits = self._fits.setdefault(design, {})
            fits[key] = fit
            if warm:
                order = self._warm.setdefault(design, [])
                order.append(key)
                while len(order) > MAX_WARM:
                    fits.pop(order.pop(0), None)
        return copy.copy(fit)

    def __len__(self) -> int:
        """Number of stored fits."""
        with self._lock:
            return sum(len(v) for v in self._fits.values())

"""Structure detection: one interface (:func:`select_structure`) over every method.

Where things live:

=====================  ========================================================================
``base``               :func:`select_structure`, the one entry point; forced-term resolution
``registry``           name → method (:func:`register_method`, :func:`method_names`)
``results``            :class:`SelectionResult`, typed history steps and info
``options``            option parsing shared by the methods, per-term significance levels
``forward``            the forward FROLS / ERR algorithm (the ``frols`` method and pre-selection)
``elimination``        the backward-elimination driver and pipeline of ``ttest`` / ``bootstrap``
``ttest``              t tests; methods ``ttest`` and ``frols+ttest``
``bootstrap``          the residual bootstrap; methods ``bootstrap`` and ``frols+bootstrap``
``stepwise``           stepwise regression (F_in / F_out)
``frols``              the ``frols`` method
``none``               estimation of the whole candidate set
=====================  ========================================================================

The estimators of the sub-models (ELS, prediction error, the compressed-coordinate fitter) are
:mod:`narmax.estimation`; ``SubsetFit`` and ``SubsetFitter`` are re-exported here.  Importing this
package registers the built-in methods.
"""

from ..estimation import SubsetFit, SubsetFitter
from . import bootstrap, frols, none, stepwise, ttest  # noqa: F401  (register the methods)
from .base import resolve_forced, select_structure
from .registry import method_names, register_method
from .results import HistoryStep, SelectionInfo, SelectionResult, SelectionWarning, t_intervals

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
    "HistoryStep",
    "SelectionInfo",
]

"""The ``frols`` method: forward orthogonal regression (:mod:`narmax.selection.forward`) as a selection.

The forward pass (with its noise-term passes) chooses the terms; the final model is re-estimated by
the fitter's estimator and reported with t statistics on the ELS covariance.  The combined methods
``frols+bootstrap`` and ``frols+ttest`` live next to their testers (``bootstrap.py``, ``ttest.py``).

Options
-------
criterion : {"ftest", "bic", "aic", "err"}, default "ftest"
correction : {"bonferroni", "holm", "none"}, default "bonferroni"
    Level of the ``ftest`` stop (per-term ``alpha/m``; Holm's step-down ``alpha/(m − j + 1)`` for the
    ``j``-th free term to enter; or ``alpha``).
err_tol : float, default 1e-3
    Stop of the ``err`` criterion.
max_terms : int, optional
min_rows_per_term : float, default 10
noise_passes : int, default 4
    Most rounds of the noise-term search.
prune : bool, default True with ``criterion="ftest"``
    After every forward pass, drop terms whose partial F fails at the per-term level in the selected
    model (:func:`narmax.selection.forward.prune_path`): an early entry made redundant by later ones.
noise_search : {"joint", "alternate"}, default "joint"
    Noise passes over all candidates at once, or alternating noise and process stages (measured
    worse) (:mod:`narmax.selection.forward`).
max_iter, tol, residuals, estimator
    Estimation options.
"""

from __future__ import annotations

import numpy as np

from ..errors import ParameterError
from ..regressors import Design
from .elimination import finish_result
from .forward import frols_select
from .levels import CORRECTIONS_STEP_DOWN, holm_levels
from .options import OptionParser, per_term_level
from .registry import register_method
from .results import HistoryStep, SelectionInfo, SelectionResult
from .ttest import t_test_significance

__all__ = ["frols_method", "forward_prefixes", "PATH_TERMS_MIN"]


@register_method("frols")
def frols_method(
    design: Design, *, alpha: float, n_bootstrap: int, seed, forced, cache=None, **options
) -> SelectionResult:
    """FROLS structure detection (see the module docstring for the options)."""
    opts = OptionParser("frols", options)
    criterion = opts.get("criterion", "ftest", choices=("ftest", "bic", "aic", "err"))
    correction = opts.get("correction", "bonferroni", choices=CORRECTIONS_STEP_DOWN)
    err_tol = opts.get("err_tol", 1e-3, kind=float)
    max_terms = opts.get("max_terms", None)
    if max_terms is not None:
        max_terms = int(max_terms)
    min_rows = opts.get("min_rows_per_term", 10.0, kind=float)
    noise_passes = opts.get("noise_passes", 4, kind=int)
    record_path = bool(opts.get("record_path", False, choices=(False, True)))
    if noise_passes < 1:
        raise ParameterError(f"noise_passes must be >= 1, got {noise_passes}")
    noise_search = opts.get("noise_search", "joint", choices=("alternate", "joint"))
    prune = opts.get("prune", criterion == "ftest", choices=(True, False))
    els_kw = opts.els()
    opts.finish()
    fitter = opts.fitter(design, els_kw, cache)
    step_kw = dict(els_kw, warn=False)
    m = design.p - len(forced)
    level = holm_levels(alpha, m) if correction == "holm" else per_term_level(alpha, correction, m)
    sel, path, passes, eps = frols_select(
        fitter,
        forced,
        criterion=criterion,
        err_tol=err_tol,
        max_terms=max_terms,
        min_rows_per_term=min_rows,
        noise_passes=noise_passes,
        level=level,
        els_options=step_kw,
        noise_search=noise_search,
        prune=bool(prune),
    )
    cols = sorted(sel)
    fit = fitter.els(cols, initial_errors=eps, **els_kw)
    sig = t_test_significance(fit, float(np.min(level)), alpha, fitter, "els")
    err_of = dict(zip(path.order, path.err, strict=True))
    history = [
        HistoryStep(
            step=i + 1,
            action="add",
            added=[fitter.names[c]],
            statistic=float(err_of.get(c, float("nan"))),
            statistic_name="err",
            n_terms=i + 1,
            els_iterations=0,
        )
        for i, c in enumerate(sel)
    ]
    info = SelectionInfo(
        alpha=alpha,
        details={
            "criterion": criterion,
            "correction": correction,
            "per_term_alpha": float(np.min(level)) if criterion == "ftest" else None,
            "noise_search": noise_search,
            "prune": bool(prune),
            "err_tol": err_tol if criterion == "err" else None,
            "passes": passes,
        },
    )
    sig.extra["err"] = np.array([err_of.get(int(c), float("nan")) for c in fit.cols])
    result = finish_result("frols", fitter, fit, sig, history, info)
    if record_path:
        result.path = forward_prefixes(path.order, len(sel), len(forced))
    return result


PATH_TERMS_MIN = 40
"""A forward path recorded for ``select="free_run"`` is scored up to max(PATH_TERMS_MIN, 2 × the selected
size) terms (or its end)."""


def forward_prefixes(order: list[int], selected: int, n_forced: int) -> list[list[int]]:
    """The nested models of a forward path: its first k columns for k = 1 … max(40, 2 × selected)."""
    cap = min(len(order), max(PATH_TERMS_MIN, 2 * selected))
    return [sorted(int(c) for c in order[:k]) for k in range(max(n_forced, 1), cap + 1)]

"""One combination of a scale search: structure detection on the identification records, then cross-validation.

:func:`run_combination` is the task of :func:`~narmax.studies.scale_search.scale_search`; it runs with BLAS
limited to one thread, so that its result does not depend on the worker count, and records an estimation
failure as a result (``ok = False``) rather than stopping the search.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Mapping
from typing import Any

import numpy as np

from ...errors import NarmaxError, ParameterError, SpecError
from ...estimator import NarmaxRegressor, fit_result_dict
from ...parallel import single_threaded_blas

__all__ = ["run_combination"]


def run_combination(task: Mapping[str, Any]) -> dict[str, Any]:
    """Structure detection and cross-validation of one scale combination (the task of :func:`scale_search`).

    Parameters
    ----------
    task : mapping
        ``scales`` (ν_u, ν_z, ν_e), ``spec`` (candidate spec), ``identification`` and ``validation``
        (lists of :class:`~narmax.data.Record`), ``seed`` (int) and the estimator settings
        ``method``, ``alpha``, ``n_bootstrap``, ``max_iter``, ``tol``, ``method_options``.

    Returns
    -------
    dict
        ``scales`` ``{u, z, e}``, ``spec``, ``seed``, ``ok``; when ``ok``: ``n_terms``, ``terms``,
        ``fit`` and ``validation_fit`` (VAF and NRMSE fit, one-step and free-run), ``warnings`` and
        ``result`` — the complete fit JSON of contract §4 (with ``validation_fit``); otherwise
        ``error`` (one line).  ``elapsed_s`` (wall) and ``cpu_s`` (CPU time of this process) in both
        cases.
    """
    t0 = time.perf_counter()
    c0 = time.process_time()
    su, sz, se = (float(s) for s in task["scales"])
    out: dict[str, Any] = {
        "scales": {"u": su, "z": sz, "e": se},
        "spec": task["spec"],
        "seed": int(task["seed"]),
    }
    ident = list(task["identification"])
    valid = list(task["validation"])
    est = NarmaxRegressor(
        candidates=task["spec"],
        method=task["method"],
        alpha=task["alpha"],
        n_bootstrap=task["n_bootstrap"],
        seed=int(task["seed"]),
        max_iter=task["max_iter"],
        tol=task["tol"],
        method_options=dict(task.get("method_options") or {}) or None,
        select="significance",  # the scale search ranks the grid by cross-validated fit itself
    )
    with warnings.catch_warnings(record=True) as caught, single_threaded_blas():
        warnings.simplefilter("always")
        try:
            with np.errstate(all="ignore"):
                est.fit(ident)
                result = fit_result_dict(est, ident, valid)
        except (ParameterError, SpecError):
            raise  # a bad setting fails every combination: report it once, do not store it
        except (NarmaxError, np.linalg.LinAlgError, FloatingPointError) as exc:
            message = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
            out.update(ok=False, error=f"{type(exc).__name__}: {message}", elapsed_s=time.perf_counter() - t0,
                       cpu_s=time.process_time() - c0)
            return out
    messages = sorted({str(w.message) for w in caught})
    elapsed = time.perf_counter() - t0
    result["elapsed_s"] = elapsed
    result["warnings"] = messages
    out.update(
        ok=True,
        n_terms=len(result["terms"]),
        terms=result["terms"],
        fit=result["fit"],
        validation_fit=result["validation_fit"],
        warnings=messages,
        result=result,
        elapsed_s=elapsed,
        cpu_s=time.process_time() - c0,
    )
    return out

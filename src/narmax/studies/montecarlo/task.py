"""One realization: simulate a record of the system and run every method on the same regressors.

:func:`realization_task` is the unit of work of a study (run by :func:`~narmax.studies.runner.run_tasks` in
this process, in loky workers or on Dask workers).  It refuses to run other code than the study was
configured with (:func:`~narmax.studies.montecarlo.fingerprint.code_fingerprint`), limits BLAS to one thread
so that the result is bit-identical in every execution mode, and classifies each method's model against the
truth (:func:`~narmax.studies.classify.classify_structure`).
"""

from __future__ import annotations

import resource
import sys
import time
import warnings
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from ...errors import NarmaxError, ParameterError
from ...estimation import FitCache
from ...parallel import single_threaded_blas
from ...regressors import Design
from ...selection import select_structure
from ...systems.benchmarks import get_system
from ..classify import classify_structure
from ..runner import TaskSeed
from .config import _candidate_set, _canonical_term
from .fingerprint import code_fingerprint

__all__ = ["realization_task"]


def _peak_rss_mb() -> float:
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / 1024.0 if sys.platform != "darwin" else peak / 1024.0**2  # KiB on Linux, bytes on macOS


def _run_method(
    design: Design, method: str, arg: Mapping[str, Any], seed: TaskSeed, truth: Sequence[str], cache: FitCache
) -> tuple[dict[str, Any], float]:
    options = dict(arg["method_options"].get(method, {}))
    t0 = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            sel = select_structure(
                design,
                method,
                alpha=arg["alpha"],
                n_bootstrap=arg["n_bootstrap"],
                seed=seed.seed_sequence(),
                cache=cache,
                **options,
            )
        except ParameterError:
            raise  # a configuration error (e.g. an unknown method option), not an outcome of this realization
        except (NarmaxError, np.linalg.LinAlgError) as exc:
            out = {"outcome": "failed", "terms": [], "coefficients": [], "error": f"{type(exc).__name__}: {exc}"}
            sel = None
    messages = sorted({str(w.message) for w in caught})
    if sel is not None:
        terms = [design.term_names[int(i)] for i in sel.selected]
        out = {
            "outcome": classify_structure(terms, truth).verdict,
            "terms": terms,
            "coefficients": [float(c) for c in sel.fit.theta],
            "els_iterations": int(sel.fit.iterations),
            "els_converged": bool(sel.fit.converged),
            "steps": len(sel.history),
        }
    out["warnings"] = messages[:5]
    return out, time.perf_counter() - t0


def realization_task(arg: Mapping[str, Any]) -> dict[str, Any]:
    """Simulate one realization and run every method on it (the unit of work of a study).

    Parameters
    ----------
    arg : mapping
        One argument of :meth:`MonteCarloConfig.tasks`: ``system``, ``candidates``, ``methods``, ``alpha``,
        ``n_bootstrap``, ``method_options``, ``snr_db``, ``n``, ``run``, ``seed`` (a
        :class:`~narmax.studies.runner.TaskSeed`) and ``code`` (the expected :func:`code_fingerprint`).

    Returns
    -------
    dict
        ``snr_db``, ``n``, ``run``, ``seed``; ``methods`` — per method ``outcome``, selected ``terms`` and
        their ``coefficients``, ``els_iterations``, ``els_converged``, elimination ``steps``, ``warnings``
        (or ``error`` for a failed method); and ``timing`` (wall seconds per stage, the task's CPU seconds, the
        worker's peak RSS in MB).
        Everything except ``timing`` is reproducible bit for bit.

    Raises
    ------
    NarmaxError
        If this process runs other narmax code than ``arg["code"]`` (e.g. a Dask worker with another version).
    """
    t0 = time.perf_counter()
    cpu0 = time.process_time()
    expected = arg.get("code")
    if expected is not None and expected != code_fingerprint():
        raise NarmaxError(
            f"this worker runs different narmax code (fingerprint {code_fingerprint()[:12]}…) than the study was "
            f"configured with ({str(expected)[:12]}…); install the same narmax version on every worker"
        )
    with single_threaded_blas():
        system = get_system(arg["system"])
        seed: TaskSeed = arg["seed"]
        sim_seed, method_seed = seed.spawn(2)
        record, terms, _ = system.simulate(arg["n"], arg["snr_db"], sim_seed.seed_sequence())
        t_sim = time.perf_counter()
        truth = [_canonical_term(t) for t in terms]
        design = Design(_candidate_set(arg["candidates"]).terms, record)
        cache = FitCache()  # the methods of one realization share their cold fits (identical computations)
        t_design = time.perf_counter()
        methods: dict[str, Any] = {}
        method_s: dict[str, float] = {}
        for method in arg["methods"]:
            methods[method], method_s[method] = _run_method(design, method, arg, method_seed, truth, cache)
    return {
        "snr_db": arg["snr_db"],
        "n": int(arg["n"]),
        "run": int(arg["run"]),
        "seed": seed.to_dict(),
        "methods": methods,
        "timing": {
            "simulate_s": t_sim - t0,
            "design_s": t_design - t_sim,
            "methods_s": method_s,
            "total_s": time.perf_counter() - t0,
            "cpu_s": time.process_time() - cpu0,
            "peak_rss_mb": _peak_rss_mb(),
        },
    }

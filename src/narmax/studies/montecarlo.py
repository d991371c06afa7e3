"""Monte-Carlo study of structure detection: the paper's Sec. VI protocol and its Fig. 3.

For every realization — one (SNR, data length N, run index) of a known-structure system — a task simulates
one record and runs **every** structure-detection method on it (paired comparison: all methods see the same
input and noise, and even share the regressor matrix).  Each method's selected model is classified against the
true structure (Sec. VI):

* ``exact`` — the selected terms are exactly the true terms;
* ``over`` — all true terms plus spurious ones;
* ``under`` — at least one true term missing (spurious terms may be present too);
* ``failed`` — the method raised an estimation error on this realization (e.g. ELS diverged); not a paper
  category, reported separately so that exact + over + under + failed = 100 %.

The summary gives these rates per method, SNR and N (:func:`summarize`), the per-term selection
frequencies, and for exact models the bias and RMSE of every true coefficient.

Reproducibility
---------------
Realization ``r`` at SNR index ``i`` and length index ``j`` draws everything from
``SeedSequence(seed).spawn(S)[i].spawn(N)[j].spawn(R)[r]`` (``TaskSeed(seed, (i, j, r))`` of
:mod:`narmax.studies.runner`); child 0 of that stream drives the simulation (input and noise), child 1 the
random draws of every method (the same stream for each method, so a method's result does not depend on which
other methods run).  Every realization is therefore unique, and a realization's stream depends neither on the
number of runs nor on the worker count, scheduler or completion order.  Inside a task the BLAS thread pool is
limited to one thread, so results are bit-identical in serial, joblib and Dask runs.  Everything in the summary
except ``elapsed_s`` and ``timing`` is reproducible (:func:`reproducible_part`).

Durability
----------
With a store (:class:`~narmax.studies.store.ResultStore`), each finished realization is committed as soon as
it arrives; rerunning the same configuration computes only what is missing, and a store written by another
configuration (system, grids, methods, levels, seed, candidates, …) is refused.  The number of runs is not part
of a store's identity (:meth:`MonteCarloConfig.store_identity`): realization ``r`` does not depend on it, so a
study can be extended with more runs, or summarised with fewer, from the same store.  Tasks are ordered run-major
(all cells of run 0, then run 1, …), so a study interrupted at any point — or limited with ``max_tasks`` —
holds about the same number of runs in every cell, and its partial summary is meaningful.
"""

from __future__ import annotations

import functools
import io
import math
import resource
import sys
import time
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..candidates import CandidateSet, parse_spec
from ..errors import NarmaxError, ParameterError, StoreError
from ..estimation import check_alpha
from ..parallel import single_threaded_blas
from ..regressors import Design
from ..selection import method_names, select_structure
from ..systems.benchmarks import KnownSystem, get_system
from ..terms import Term
from .classify import classify_structure
from .runner import DEFAULT_CONNECT_TIMEOUT_S, TaskSeed, run_tasks
from .store import ResultStore

__all__ = [
    "STUDY_KIND",
    "ENGINE_VERSION",
    "OUTCOMES",
    "DEFAULT_METHODS",
    "LEVELS",
    "MonteCarloConfig",
    "realization_task",
    "run_montecarlo",
    "summarize",
    "reproducible_part",
    "format_table",
    "rates_csv",
    "frequencies_csv",
    "plot_rates",
    "load_results",
    "code_fingerprint",
]

#: ``kind`` recorded in the result store.
STUDY_KIND = "montecarlo"
#: Version of the task payload layout and of the seed scheme; part of the stored configuration.
ENGINE_VERSION = 1
#: Outcome categories, in report order.
OUTCOMES = ("exact", "over", "under", "failed")
#: The paper's three methods (Sec. VI).
DEFAULT_METHODS = ("bootstrap", "ttest", "stepwise")
#: ``levels`` settings: ``"paper"`` tests every term at ``alpha`` (Sec. VI: "each parameter was tested for
#: significance at the 95% confidence level"), ``"library"`` keeps each method's own default (the selection
#: methods default to a Bonferroni level ``alpha / m``).
LEVELS = ("paper", "library")
#: Methods that take the ``correction`` option and the value that gives the paper's per-term level.
_PAPER_LEVEL_OPTIONS = {m: {"correction": "none"} for m in ("bootstrap", "ttest", "stepwise")}

_SEED_SCHEME = (
    "realization (i_snr, j_n, r) uses SeedSequence(seed).spawn(S)[i].spawn(N)[j].spawn(R)[r]; "
    "child 0 drives the simulation, child 1 the random draws of every method"
)


# ============================================================================ configuration


#: Modules whose code determines a realization's result; their source is fingerprinted (see ``code_fingerprint``).
_RESULT_MODULES = ("data.py", "terms.py", "candidates.py", "regressors.py", "estimation", "recursion.py",
                   "selection", "systems")


def code_fingerprint() -> str:
    """SHA-256 of the source of every narmax module that determines a realization's result.

    The selection methods, estimation, regressors, term algebra and simulated systems (not the reports or the
    CLI), read when this module is imported — i.e. the code this process has loaded.  It is part of a study's
    configuration, so a store is never resumed with different code, and every worker checks that it runs the
    code the study was configured with.

    Returns
    -------
    str
        64 hexadecimal digits.
    """
    return _CODE_FINGERPRINT


def _compute_fingerprint() -> str:
    import hashlib
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    digest = hashlib.sha256()
    for name in _RESULT_MODULES:
        path = root / name
        files = sorted(path.rglob("*.py")) if path.is_dir() else [path]
        for f in files:
            digest.update(str(f.relative_to(root)).encode())
            digest.update(b"\0")
            digest.update(f.read_bytes())
            digest.update(b"\0")
    return digest.hexdigest()


_CODE_FINGERPRINT = _compute_fingerprint()


def _canonical_term(text: str) -> str:
    return str(Term.parse(text))


@functools.lru_cache(maxsize=32)
def _candidate_set(spec: str) -> CandidateSet:
    return parse_spec(spec)


@dataclass(frozen=True)
class MonteCarloConfig:
    """Settings of a Monte-Carlo structure-detection study.  The defaults are the paper's protocol (Sec. VI).

    Validation and normalisation happen on construction; every attribute below holds its normalised value
    (tuples, the system's canonical name, the canonical candidate spec, system defaults filled in).

    Parameters
    ----------
    system : str, default "aeroelastic"
        A known-structure system (:func:`narmax.systems.benchmarks.get_system`).
    snr_db : sequence of float or None, optional
        SNR grid in dB (``None`` entries: the system's stated noise level).  Default: the system's grid —
        20, 15, 10, 5 dB for the aeroelastic system.
    n : sequence of int, optional
        Data lengths.  Default: the system's grid — 10,000 … 80,000 in steps of 10,000 for the aeroelastic
        system.
    runs : int, default 100
        Realizations per (SNR, N) cell.
    methods : sequence of str, default ("bootstrap", "ttest", "stepwise")
        Registered structure-detection methods (:func:`narmax.method_names`).
    alpha : float, default 0.05
        Significance level γ (the paper's 95 % level).
    n_bootstrap : int, default 100
        Bootstrap replicates B.
    candidates : str, optional
        Candidate-set spec; default the system's (the paper's 27-term ``additive:nu=4,nz=4,ne=4,basis=tanh``
        for the aeroelastic system).
    seed : int, default 0
        Study seed (non-negative).
    method_options : mapping, optional
        ``{method: {option: value}}`` passed to :func:`narmax.select_structure` (they override ``levels``).
    levels : {"paper", "library"}, default "paper"
        ``"paper"``: every term is tested at ``alpha`` as in Sec. VI (``correction="none"`` for bootstrap,
        ttest and stepwise); ``"library"``: each method's default (a Bonferroni level ``alpha / m``).
        After construction ``method_options`` holds the resolved options of every method.

    Raises
    ------
    ParameterError
        On an unknown system or method, an empty, malformed or duplicated grid, ``runs < 1``, ``alpha``
        outside (0, 1), ``n_bootstrap < 1``, a negative seed, or a data length too short for the candidate set.
    SpecError
        On a malformed candidate spec.
    """

    system: str = "aeroelastic"
    snr_db: Sequence[float | None] | None = None
    n: Sequence[int] | None = None
    runs: int = 100
    methods: Sequence[str] = DEFAULT_METHODS
    alpha: float = 0.05
    n_bootstrap: int = 100
    candidates: str | None = None
    seed: int = 0
    method_options: Mapping[str, Mapping[str, Any]] | None = field(default=None)
    levels: str = "paper"

    def __post_init__(self) -> None:
        sys_obj = get_system(self.system)
        set_ = functools.partial(object.__setattr__, self)
        set_("system", sys_obj.name)
        set_("snr_db", _check_snr_grid(sys_obj.default_snr_db if self.snr_db is None else self.snr_db))
        set_("n", _check_n_grid(sys_obj.default_n if self.n is None else self.n))
        set_("runs", _check_int(self.runs, "runs", 1))
        set_("methods", _check_methods(self.methods))
        set_("alpha", check_alpha(self.alpha))
        set_("n_bootstrap", _check_int(self.n_bootstrap, "n_bootstrap", 1))
        set_("seed", _check_int(self.seed, "seed", 0))
        spec = sys_obj.default_candidates if self.candidates is None else self.candidates
        if not isinstance(spec, str) or not spec.strip():
            raise ParameterError(f"candidates must be a candidate-set spec string, got {spec!r}")
        cset = _candidate_set(spec.strip())
        set_("candidates", cset.spec)
        if self.levels not in LEVELS:
            raise ParameterError(f"levels must be one of {', '.join(LEVELS)}, got {self.levels!r}")
        user = _check_method_options(self.method_options, self.methods)
        resolved = {}
        for m in self.methods:
            opts = dict(_PAPER_LEVEL_OPTIONS.get(m, {})) if self.levels == "paper" else {}
            opts.update(user.get(m, {}))
            if opts:
                resolved[m] = dict(sorted(opts.items()))
        set_("method_options", resolved)
        min_n = max(sys_obj.min_samples, cset.max_lag() + len(cset) + 2)
        short = [n for n in self.n if n < min_n]
        if short:
            raise ParameterError(
                f"data length {short[0]} is too short for system {self.system!r} with {len(cset)} candidates "
                f"(need at least {min_n} samples)"
            )

    # ------------------------------------------------------------------ derived objects
    @property
    def system_object(self) -> KnownSystem:
        """The simulated system (:func:`~narmax.systems.benchmarks.get_system`)."""
        return get_system(self.system)

    @property
    def candidate_set(self) -> CandidateSet:
        """The candidate set."""
        return _candidate_set(self.candidates)

    @property
    def true_terms(self) -> list[str]:
        """Canonical text of the true terms."""
        return [_canonical_term(t) for t in self.system_object.truth()[0]]

    @property
    def true_coefficients(self) -> np.ndarray:
        """True coefficients, in the order of :attr:`true_terms`."""
        return np.asarray(self.system_object.truth()[1], dtype=float)

    @property
    def missing_true_terms(self) -> list[str]:
        """True terms that are not candidates (then no model can be exact or over)."""
        cands = set(self.candidate_set.texts)
        return [t for t in self.true_terms if t not in cands]

    @property
    def cells(self) -> list[tuple[float | None, int]]:
        """The (SNR, N) cells in report order."""
        return [(s, n) for s in self.snr_db for n in self.n]

    @property
    def n_tasks(self) -> int:
        """Number of realizations: ``len(snr_db) * len(n) * runs``."""
        return len(self.snr_db) * len(self.n) * self.runs

    def task_key(self, snr_db: float | None, n: int, run: int) -> str:
        """Store key of one realization, e.g. ``"snr=20/n=10000/run=0007"``.

        Parameters
        ----------
        snr_db : float or None
            SNR of the cell.
        n : int
            Data length of the cell.
        run : int
            Run index.

        Returns
        -------
        str
            The key.
        """
        return f"snr={_snr_label(snr_db)}/n={n}/run={run:04d}"

    def tasks(self) -> list[tuple[str, dict[str, Any]]]:
        """All realizations as ``(key, argument)`` pairs for :func:`~narmax.studies.runner.run_tasks`.

        Ordered run-major: every cell of run 0, then of run 1, …, so that a partial study has (almost) the
        same number of runs in every cell.

        Returns
        -------
        list of (str, dict)
            Arguments of :func:`realization_task`.
        """
        common = {
            "system": self.system,
            "candidates": self.candidates,
            "methods": list(self.methods),
            "alpha": self.alpha,
            "n_bootstrap": self.n_bootstrap,
            "method_options": {m: dict(o) for m, o in self.method_options.items()},
            "code": code_fingerprint(),
        }
        out = []
        for r in range(self.runs):
            for i, snr in enumerate(self.snr_db):
                for j, n in enumerate(self.n):
                    arg = dict(common, snr_db=snr, n=n, run=r, seed=TaskSeed(self.seed, (i, j, r)))
                    out.append((self.task_key(snr, n, r), arg))
        return out

    def to_dict(self) -> dict[str, Any]:
        """The configuration as JSON (what the store records and compares).

        Returns
        -------
        dict
            Every setting, the system's description with its true model, the candidate terms, the engine
            version and the seed scheme.
        """
        return {
            "study": STUDY_KIND,
            "engine_version": ENGINE_VERSION,
            "system": self.system_object.to_dict(),
            "candidates": {"spec": self.candidates, "terms": self.candidate_set.texts},
            "snr_db": list(self.snr_db),
            "n": list(self.n),
            "runs": self.runs,
            "methods": list(self.methods),
            "alpha": self.alpha,
            "n_bootstrap": self.n_bootstrap,
            "seed": self.seed,
            "levels": self.levels,
            "method_options": {m: dict(o) for m, o in sorted(self.method_options.items())},
            "seed_scheme": _SEED_SCHEME,
            "code": {"narmax_version": _narmax_version(), "fingerprint": code_fingerprint()},
        }

    def store_identity(self) -> dict[str, Any]:
        """What a result store must match: :meth:`to_dict` without ``runs``.

        Realization ``r`` is the same whatever the number of runs (its seed depends on ``r`` only), so a store
        may be extended with more runs, or summarised with fewer; anything else that changes a realization's
        result (system, grids, methods, levels, candidates, seed, options, engine version) must match.

        Returns
        -------
        dict
            The configuration without ``runs``.
        """
        return {k: v for k, v in self.to_dict().items() if k != "runs"}


def _narmax_version() -> str:
    from .. import __version__

    return __version__


def _snr_label(snr: float | None) -> str:
    return "none" if snr is None else f"{snr:g}"


def _check_int(value: Any, name: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < minimum:
        raise ParameterError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def _as_sequence(values: Any, name: str) -> list[Any]:
    if isinstance(values, str | bytes) or not isinstance(values, Sequence | np.ndarray):
        raise ParameterError(f"{name} must be a sequence of values, got {values!r}")
    out = list(values)
    if not out:
        raise ParameterError(f"the {name} grid is empty")
    return out


def _check_snr_grid(values: Any) -> tuple[float | None, ...]:
    out: list[float | None] = []
    for v in _as_sequence(values, "snr_db"):
        if v is None:
            out.append(None)
            continue
        if isinstance(v, bool) or not isinstance(v, int | float | np.integer | np.floating) or not math.isfinite(v):
            raise ParameterError(f"SNR values must be finite numbers of dB (or None), got {v!r}")
        out.append(float(v))
    if len(set(out)) != len(out):
        raise ParameterError(f"the snr_db grid repeats a value: {out}")
    return tuple(out)


def _check_n_grid(values: Any) -> tuple[int, ...]:
    out = [_check_int(v, "every data length n", 1) for v in _as_sequence(values, "n")]
    if len(set(out)) != len(out):
        raise ParameterError(f"the n grid repeats a value: {out}")
    return tuple(out)


def _check_methods(values: Any) -> tuple[str, ...]:
    methods = [str(m).strip() if isinstance(m, str) else m for m in _as_sequence(values, "methods")]
    known = method_names()
    for m in methods:
        if not isinstance(m, str) or not m:
            raise ParameterError(f"method names must be non-empty strings, got {m!r}")
        if m not in known:
            raise ParameterError(f"unknown structure-detection method {m!r} (registered: {', '.join(known)})")
    if len(set(methods)) != len(methods):
        raise ParameterError(f"the methods list repeats a method: {methods}")
    return tuple(methods)


def _check_method_options(options: Any, methods: Sequence[str]) -> dict[str, dict[str, Any]]:
    if options is None:
        return {}
    if not isinstance(options, Mapping):
        raise ParameterError(f"method_options must be a mapping {{method: {{option: value}}}}, got {options!r}")
    out: dict[str, dict[str, Any]] = {}
    for m, opts in options.items():
        if m not in methods:
            raise ParameterError(f"method_options names method {m!r}, which the study does not run")
        if not isinstance(opts, Mapping):
            raise ParameterError(f"method_options[{m!r}] must be a mapping of options, got {opts!r}")
        out[m] = {str(k): v for k, v in sorted(opts.items())}
    return out


# ============================================================================ one realization


def _peak_rss_mb() -> float:
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / 1024.0 if sys.platform != "darwin" else peak / 1024.0**2  # KiB on Linux, bytes on macOS


def _run_method(
    design: Design, method: str, arg: Mapping[str, Any], seed: TaskSeed, truth: Sequence[str]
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
            "coefficients": [float(c) for c in sel.els.theta],
            "els_iterations": int(sel.els.iterations),
            "els_converged": bool(sel.els.converged),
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
        t_design = time.perf_counter()
        methods: dict[str, Any] = {}
        method_s: dict[str, float] = {}
        for method in arg["methods"]:
            methods[method], method_s[method] = _run_method(design, method, arg, method_seed, truth)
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


# ============================================================================ running


def run_montecarlo(
    config: MonteCarloConfig,
    *,
    jobs: int = 1,
    scheduler: str | None = None,
    store_path: str | None = None,
    progress: bool = True,
    max_tasks: int | None = None,
    connect_timeout: float = DEFAULT_CONNECT_TIMEOUT_S,
) -> dict[str, Any]:
    """Run (or resume) a Monte-Carlo study and summarise it.

    Parameters
    ----------
    config : MonteCarloConfig
        The study.
    jobs : int, default 1
        ``1``: serial; ``> 1``: that many joblib (loky) worker processes; ``-1``: one per CPU.  With
        ``scheduler="local"``, the number of Dask workers.
    scheduler : str, optional
        Dask distributed instead of joblib: ``"local"`` / ``"local:N"`` (a LocalCluster on 127.0.0.1 for the
        duration of the call), a scheduler address (``tcp://host:8786``) or a scheduler JSON file.
    store_path : str or path-like, optional
        SQLite result store.  Finished realizations are committed one by one; realizations already in it
        are not recomputed.  Without a store nothing survives an interruption.
    progress : bool, default True
        Progress bar with ETA on stderr (when stderr is a terminal).
    max_tasks : int, optional
        Compute at most this many missing realizations (in run-major order), then summarise what exists;
        ``0`` only summarises the store — read-only, and also when the store was written by other narmax code
        (same configuration otherwise; the summary then carries a warning).
    connect_timeout : float, default 8.0
        Seconds to wait for a remote Dask scheduler.

    Returns
    -------
    dict
        The summary (:func:`summarize`); ``elapsed_s`` is the wall time of this call and ``timing.tasks_run``
        the number of realizations computed by it.

    Raises
    ------
    ParameterError
        On invalid arguments.
    StoreError
        If the store cannot be opened or written, or belongs to another configuration.
    NarmaxError
        If a remote scheduler cannot be reached.
    """
    t0 = time.perf_counter()
    if not isinstance(config, MonteCarloConfig):
        raise ParameterError(f"config must be a MonteCarloConfig, got {type(config).__name__}")
    if max_tasks is not None:
        max_tasks = _check_int(max_tasks, "max_tasks", 0)
    tasks = config.tasks()
    if max_tasks == 0 and store_path is not None:
        results, notes, stored_code = _read_only(store_path, config)
        summary = summarize(config, results, elapsed_s=time.perf_counter() - t0, tasks_run=0)
        summary["warnings"].extend(notes)
        summary["config"]["code"] = stored_code  # the code that computed the stored realizations
        return summary
    store = ResultStore(store_path, config.store_identity(), STUDY_KIND) if store_path is not None else None
    try:
        done = store.done_keys() if store is not None else set()
        pending = [(k, a) for k, a in tasks if k not in done]
        if max_tasks is not None:
            pending = pending[:max_tasks]
        label = f"montecarlo {config.system}"
        new = run_tasks(
            realization_task,
            pending,
            jobs=jobs,
            scheduler=scheduler,
            store=store,
            progress=progress,
            desc=label,
            connect_timeout=connect_timeout,
        )
        results = load_results(store, config) if store is not None else new
    finally:
        if store is not None:
            store.close()
    return summarize(config, results, elapsed_s=time.perf_counter() - t0, tasks_run=len(new))


def _read_only(store_path: Any, config: MonteCarloConfig) -> tuple[dict[str, dict[str, Any]], list[str], Any]:
    """Results of a store for a summary without computing: the code fingerprint may differ (with a note)."""
    with ResultStore(store_path) as store:
        if store.kind != STUDY_KIND:
            raise StoreError(f"result store {str(store_path)!r} holds {store.kind!r} results, not {STUDY_KIND!r}")
        stored, given = store.config, config.store_identity()
        differ = sorted(k for k in set(stored) | set(given) if k != "code" and stored.get(k) != given.get(k))
        if differ:
            raise StoreError(
                f"result store {str(store_path)!r} belongs to a different configuration (differs in: "
                f"{', '.join(differ)}); use another store path or the original settings"
            )
        notes = []
        if stored.get("code") != given.get("code"):
            old = str(stored.get("code", {}).get("fingerprint", "?"))[:12]
            new = code_fingerprint()[:12]
            notes.append(
                f"the stored realizations were computed by other narmax code (fingerprint {old}…, this is {new}…); "
                "summarised as stored, not extended"
            )
        return load_results(store, config), notes, stored.get("code")


def load_results(store: ResultStore, config: MonteCarloConfig) -> dict[str, dict[str, Any]]:
    """The stored realizations of ``config`` (in task order).

    Parameters
    ----------
    store : ResultStore
        An open store.
    config : MonteCarloConfig
        The study whose task keys are looked up.

    Returns
    -------
    dict
        ``{key: payload}`` for every realization of the study present in the store.
    """
    stored = dict(store.items())
    return {k: stored[k] for k, _ in config.tasks() if k in stored}


# ============================================================================ summary


def _wilson(k: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    if n == 0:
        return (math.nan, math.nan)
    p = k / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    lo = 0.0 if k == 0 else max(0.0, centre - half)
    hi = 1.0 if k == n else min(1.0, centre + half)
    return (100.0 * lo, 100.0 * hi)


def summarize(
    config: MonteCarloConfig,
    results: Mapping[str, Mapping[str, Any]],
    *,
    elapsed_s: float | None = None,
    tasks_run: int | None = None,
) -> dict[str, Any]:
    """Summarise realization results: rates, selection frequencies, coefficient accuracy, timing.

    Parameters
    ----------
    config : MonteCarloConfig
        The study.
    results : mapping
        ``{task key: payload of realization_task}``; keys that are not tasks of ``config`` are ignored, missing
        ones make the summary partial (``complete`` is false and each cell reports its own ``runs``).
    elapsed_s : float, optional
        Wall time to report.
    tasks_run : int, optional
        Number of realizations computed in this call (reported in ``timing``).

    Returns
    -------
    dict
        JSON-able summary with keys ``study``, ``config``, ``complete``, ``tasks`` (``total``, ``done``),
        ``truth`` (terms, coefficients), ``rates`` (list of ``{method, snr_db, n, runs, exact, over, under,
        failed, exact_ci_low, exact_ci_high, mean_terms}``, rates in percent, Wilson 95 % interval of the exact
        rate), ``term_frequencies`` (list of ``{method, snr_db, n, runs, selected}`` with ``selected`` the
        percentage of runs that kept each candidate), ``coefficients`` (for exact models: per true term
        ``true``, ``mean``, ``bias``, ``rmse`` and the number of exact runs), ``warnings``, ``elapsed_s`` and
        ``timing``.
    """
    truth = config.true_terms
    true_coef = dict(zip(truth, config.true_coefficients.tolist(), strict=True))
    cands = config.candidate_set.texts
    cells: dict[tuple[Any, int], list[Mapping[str, Any]]] = {cell: [] for cell in config.cells}
    for key, _ in config.tasks():
        payload = results.get(key)
        if payload is not None:
            cells[(payload["snr_db"], int(payload["n"]))].append(payload)

    rates, freqs, coefs = [], [], []
    for method in config.methods:
        for (snr, n), payloads in cells.items():
            runs = len(payloads)
            counts = dict.fromkeys(OUTCOMES, 0)
            selected = dict.fromkeys(cands, 0)
            n_terms = []
            exact_theta: list[dict[str, float]] = []
            for p in payloads:
                res = p["methods"][method]
                outcome = "failed" if res["outcome"] == "failed" else classify_structure(res["terms"], truth).verdict
                counts[outcome] += 1
                if outcome == "failed":
                    continue
                n_terms.append(len(res["terms"]))
                for t in res["terms"]:
                    selected[t] = selected.get(t, 0) + 1
                if outcome == "exact":
                    exact_theta.append(dict(zip(res["terms"], res["coefficients"], strict=True)))
            pct = {k: (100.0 * v / runs if runs else math.nan) for k, v in counts.items()}
            lo, hi = _wilson(counts["exact"], runs)
            rates.append(
                {
                    "method": method,
                    "snr_db": snr,
                    "n": n,
                    "runs": runs,
                    **pct,
                    "exact_ci_low": lo,
                    "exact_ci_high": hi,
                    "mean_terms": float(np.mean(n_terms)) if n_terms else math.nan,
                }
            )
            freqs.append(
                {
                    "method": method,
                    "snr_db": snr,
                    "n": n,
                    "runs": runs,
                    "selected": {t: (100.0 * c / runs if runs else math.nan) for t, c in selected.items()},
                }
            )
            per_term = []
            for t in truth:
                est = np.array([th[t] for th in exact_theta])
                err = est - true_coef[t]
                per_term.append(
                    {
                        "term": t,
                        "true": true_coef[t],
                        "mean": float(est.mean()) if est.size else math.nan,
                        "bias": float(err.mean()) if est.size else math.nan,
                        "rmse": float(np.sqrt(np.mean(err**2))) if est.size else math.nan,
                    }
                )
            coefs.append({"method": method, "snr_db": snr, "n": n, "exact_runs": len(exact_theta), "terms": per_term})

    done = sum(len(v) for v in cells.values())
    warn = []
    if config.missing_true_terms:
        warn.append(
            "the candidate set lacks the true term(s) "
            + ", ".join(config.missing_true_terms)
            + ": every model is undermodelled"
        )
    failed = sum(r["failed"] * r["runs"] / 100.0 for r in rates if r["runs"])
    if failed:
        warn.append(f"{int(round(failed))} method run(s) failed with an estimation error (counted as 'failed')")
    return {
        "study": STUDY_KIND,
        "config": config.to_dict(),
        "complete": done == config.n_tasks,
        "tasks": {"total": config.n_tasks, "done": done},
        "truth": {"terms": truth, "coefficients": [true_coef[t] for t in truth]},
        "rates": rates,
        "term_frequencies": freqs,
        "coefficients": coefs,
        "warnings": warn,
        "elapsed_s": elapsed_s,
        "timing": _timing(config, cells, tasks_run),
    }


def _timing(config: MonteCarloConfig, cells: Mapping[Any, list[Mapping[str, Any]]], tasks_run: int | None) -> dict:
    payloads = [p for ps in cells.values() for p in ps]
    timings = [p.get("timing", {}) for p in payloads]
    per_n: dict[str, dict[str, float]] = {}
    for n in config.n:
        ts = [p["timing"] for p in payloads if int(p["n"]) == n and "timing" in p]
        if not ts:
            continue
        entry = {
            "tasks": len(ts),
            "mean_total_s": float(np.mean([t["total_s"] for t in ts])),
            "mean_cpu_s": float(np.mean([t.get("cpu_s", math.nan) for t in ts])),
            "mean_simulate_s": float(np.mean([t["simulate_s"] for t in ts])),
            "mean_design_s": float(np.mean([t["design_s"] for t in ts])),
            "max_peak_rss_mb": float(np.max([t["peak_rss_mb"] for t in ts])),
        }
        for m in config.methods:
            entry[f"mean_{m}_s"] = float(np.mean([t["methods_s"][m] for t in ts]))
        per_n[str(n)] = entry
    return {
        "tasks_run": tasks_run,
        "compute_s": float(sum(t.get("total_s", 0.0) for t in timings)),
        "cpu_s": float(sum(t.get("cpu_s", 0.0) for t in timings)),
        "max_peak_rss_mb": float(max((t.get("peak_rss_mb", 0.0) for t in timings), default=0.0)),
        "per_n": per_n,
        "note": "compute_s (wall) and cpu_s (process CPU) sum task times over every stored realization, "
        "including those of earlier sessions",
    }


def reproducible_part(summary: Mapping[str, Any]) -> dict[str, Any]:
    """The summary without its timing (``elapsed_s``, ``timing``): identical for any jobs, scheduler, order.

    Parameters
    ----------
    summary : mapping
        A summary from :func:`run_montecarlo` or :func:`summarize`.

    Returns
    -------
    dict
        A shallow copy without the timing keys.
    """
    return {k: v for k, v in summary.items() if k not in ("elapsed_s", "timing")}


# ============================================================================ reports


def _fmt_pct(x: float) -> str:
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.0f}"


def format_table(summary: Mapping[str, Any]) -> str:
    """Plain-text table: per method, one row per SNR, one ``exact/over/under`` column per N (percent).

    Parameters
    ----------
    summary : mapping
        A study summary.

    Returns
    -------
    str
        The table (ends with a newline).
    """
    cfg = summary["config"]
    ns = cfg["n"]
    out = io.StringIO()
    runs = [r["runs"] for r in summary["rates"]]
    status = "complete" if summary["complete"] else "PARTIAL"
    out.write(
        f"Monte-Carlo study: system {cfg['system']['name']}, {len(cfg['candidates']['terms'])} candidates, "
        f"{len(summary['truth']['terms'])} true terms, alpha {cfg['alpha']:g} ({cfg.get('levels', 'paper')} "
        f"levels), B {cfg['n_bootstrap']}, seed {cfg['seed']}\n"
    )
    out.write(
        f"{summary['tasks']['done']}/{summary['tasks']['total']} realizations ({status}); "
        f"runs per cell {min(runs, default=0)}-{max(runs, default=0)}\n"
    )
    out.write("cells: exact/over/under in % (failed runs, if any, in brackets)\n")
    width = max(10, *(len(f"{n}") + 1 for n in ns))
    head = f"{'method':<11}{'SNR':>7}  " + "".join(f"{n:>{width}}" for n in ns)
    by_key = {(r["method"], r["snr_db"], r["n"]): r for r in summary["rates"]}
    for method in cfg["methods"]:
        out.write(head + "\n")
        for snr in cfg["snr_db"]:
            label = "stated" if snr is None else f"{snr:g} dB"
            cells = []
            for n in ns:
                r = by_key[(method, snr, n)]
                text = f"{_fmt_pct(r['exact'])}/{_fmt_pct(r['over'])}/{_fmt_pct(r['under'])}"
                if r["runs"] and r["failed"]:
                    text += f"[{_fmt_pct(r['failed'])}]"
                cells.append(f"{text:>{width}}")
            out.write(f"{method:<11}{label:>7}  " + "".join(cells) + "\n")
    for w in summary.get("warnings", []):
        out.write(f"warning: {w}\n")
    return out.getvalue()


def _csv_value(v: Any) -> str:
    if v is None:
        return ""
    if isinstance(v, float):
        return "" if math.isnan(v) else repr(v)
    return str(v)


def rates_csv(summary: Mapping[str, Any]) -> str:
    """The ``rates`` table as CSV text (header ``method,snr_db,n,runs,exact,over,under,failed,...``).

    Parameters
    ----------
    summary : mapping
        A study summary.

    Returns
    -------
    str
        CSV with one row per method, SNR and N; empty ``snr_db`` means the system's stated noise level.
    """
    cols = ["method", "snr_db", "n", "runs", "exact", "over", "under", "failed", "exact_ci_low", "exact_ci_high",
            "mean_terms"]
    lines = [",".join(cols)]
    for r in summary["rates"]:
        lines.append(",".join(_csv_value(r[c]) for c in cols))
    return "\n".join(lines) + "\n"


def frequencies_csv(summary: Mapping[str, Any]) -> str:
    """Per-term selection frequencies as CSV text (``method,snr_db,n,runs,term,true_term,selected``).

    Parameters
    ----------
    summary : mapping
        A study summary.

    Returns
    -------
    str
        CSV with one row per method, SNR, N and candidate term; ``selected`` in percent of the runs.
    """
    truth = set(summary["truth"]["terms"])
    lines = ["method,snr_db,n,runs,term,true_term,selected"]
    for f in summary["term_frequencies"]:
        for term, pct in f["selected"].items():
            row = [f["method"], f["snr_db"], f["n"], f["runs"], f'"{term}"', int(term in truth), pct]
            lines.append(",".join(_csv_value(v) if not isinstance(v, str) else v for v in row))
    return "\n".join(lines) + "\n"


def plot_rates(summary: Mapping[str, Any], path: str | None = None) -> Any:
    """Fig. 3-style figure: rows exact / over / under, a column per method, a line per SNR, N on the x axis.

    Parameters
    ----------
    summary : mapping
        A study summary.
    path : str or path-like, optional
        Write the figure here (PNG, or any format matplotlib infers from the suffix), atomically.

    Returns
    -------
    matplotlib.figure.Figure
        The figure.
    """
    from matplotlib.figure import Figure

    cfg = summary["config"]
    methods = cfg["methods"]
    fig = Figure(figsize=(3.3 * len(methods) + 0.8, 7.6), layout="constrained")
    axes = fig.subplots(3, len(methods), sharex=True, sharey=True, squeeze=False)
    by_key = {(r["method"], r["snr_db"], r["n"]): r for r in summary["rates"]}
    markers = "osD^vP*X"
    ns = np.array(cfg["n"], dtype=float)
    scale, unit = (1000.0, " (thousands)") if ns.max() >= 5000 else (1.0, "")
    for col, method in enumerate(methods):
        for row, outcome in enumerate(("exact", "over", "under")):
            ax = axes[row][col]
            for k, snr in enumerate(cfg["snr_db"]):
                cell = [by_key[(method, snr, n)] for n in cfg["n"]]
                pts = [(r["n"] / scale, r[outcome]) for r in cell if r["runs"]]
                if not pts:
                    continue
                x, y = zip(*sorted(pts), strict=True)
                label = "stated noise" if snr is None else f"{snr:g} dB"
                ax.plot(x, y, marker=markers[k % len(markers)], ms=4, lw=1.2, label=label)
            ax.set_ylim(-4, 104)
            ax.grid(alpha=0.3)
            if row == 0:
                ax.set_title(method)
            if col == 0:
                ax.set_ylabel(f"{outcome} (%)")
            if row == 2:
                ax.set_xlabel(f"data length N{unit}")
    axes[0][0].legend(title="SNR", fontsize=8, title_fontsize=8)
    runs = [r["runs"] for r in summary["rates"]]
    lo, hi = min(runs, default=0), max(runs, default=0)
    count = f"{lo}" if lo == hi else f"{lo}-{hi}"
    fig.suptitle(
        f"Structure detection on {cfg['system']['name']}: {count} realizations per point, alpha {cfg['alpha']:g} "
        f"({cfg.get('levels', 'paper')} levels), B {cfg['n_bootstrap']}",
        fontsize=10,
    )
    if path is not None:
        from ..io import atomic_open

        fmt = str(path).rsplit(".", 1)[-1].lower() if "." in str(path) else "png"
        with atomic_open(path, "wb") as f:
            fig.savefig(f, format=fmt, dpi=120)
    return fig

"""The configuration of a Monte-Carlo study: the settings, their checks, the levels and the task list.

:class:`MonteCarloConfig` validates and normalises the settings (defaults: the paper's Sec. VI protocol),
resolves the ``levels`` into per-method options, and lists the realizations with their seeds
(:meth:`MonteCarloConfig.tasks`, run-major order).  :meth:`MonteCarloConfig.store_identity` is what a result
store must match.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ...candidates import CandidateSet, parse_spec
from ...errors import ParameterError
from ...estimation import check_alpha
from ...limits import check_design_memory, check_grid_size
from ...selection import method_names
from ...systems.benchmarks import KnownSystem, get_system
from ...terms import Term
from .._checks import check_int
from ..runner import TaskSeed
from .fingerprint import code_fingerprint

__all__ = ["STUDY_KIND", "ENGINE_VERSION", "OUTCOMES", "DEFAULT_METHODS", "LEVELS", "MonteCarloConfig"]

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
    narmax.limits.LimitError
        If the study has more realizations than the grid limit, or the regressor matrix of its longest
        record exceeds the memory limit.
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
        set_("runs", check_int(self.runs, "runs", 1))
        check_grid_size(len(self.snr_db) * len(self.n) * self.runs, f"the study ({len(self.snr_db)} SNR value(s) x "
                        f"{len(self.n)} data length(s) x {self.runs:,} runs)")
        set_("methods", _check_methods(self.methods))
        set_("alpha", check_alpha(self.alpha))
        set_("n_bootstrap", check_int(self.n_bootstrap, "n_bootstrap", 1))
        set_("seed", check_int(self.seed, "seed", 0))
        spec = sys_obj.default_candidates if self.candidates is None else self.candidates
        if not isinstance(spec, str) or not spec.strip():
            raise ParameterError(f"candidates must be a candidate-set spec string, got {spec!r}")
        cset = _candidate_set(spec.strip())
        set_("candidates", cset.spec)
        check_design_memory(max(self.n), len(cset))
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
    from ..._version import __version__

    return __version__


def _snr_label(snr: float | None) -> str:
    return "none" if snr is None else f"{snr:g}"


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
    out = [check_int(v, "every data length n", 1) for v in _as_sequence(values, "n")]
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

"""Parallel, resumable execution of independent tasks.

:func:`run_tasks` runs ``func(argument)`` for every ``(key, argument)`` task and returns the results keyed
by task key.  Three execution modes share one code path for bookkeeping:

* ``jobs=1`` — a plain serial loop in this process;
* ``jobs>1`` (or ``-1`` for all CPUs) — :class:`joblib.Parallel` with the loky process backend,
  consuming results as they finish (``return_as="generator_unordered"``);
* ``scheduler=...`` — Dask distributed: ``"local"`` / ``"local:N"`` starts a
  :class:`distributed.LocalCluster` for the duration of the call, anything else is the address of a
  running scheduler (``tcp://host:8786``) or the path of a scheduler JSON file.  Tasks are submitted with
  ``client.map(..., pure=False)`` and collected with :func:`distributed.as_completed`.

In every mode the results are written to the optional :class:`~narmax.studies.store.ResultStore` by this
(parent) process as each one completes, one committed transaction per result, and keys already in the
store are skipped — so an interrupted run (Ctrl-C, ``kill -9``, a lost cluster) is resumed by calling
:func:`run_tasks` again with the same store.

Workers die with their parent: Ctrl-C (and, on the command line, ``SIGTERM``, which :func:`narmax.cli.main`
turns into the same interruption) stops the loky workers at once; if the parent is killed outright
(``kill -9``), every loky worker notices within :data:`WATCH_INTERVAL_S` seconds that its parent is gone and
exits (:func:`_watch_parent`, POSIX).  The size limits in effect (:mod:`narmax.limits`) are carried to the
workers with each task.

Reproducibility
---------------
Results must never depend on the number of workers or on completion order.  Give every task its own
random stream, derived from the study seed and the task's *index* only: task ``i`` of a study with seed
``s`` uses ``numpy.random.SeedSequence(s).spawn(n)[i]``, i.e. ``SeedSequence(entropy=s, spawn_key=(i,))``
(the two are identical, whatever ``n``).  :func:`spawn_seeds` and :func:`child_seed_sequences` return
these as :class:`TaskSeed` values: tiny, picklable and JSON-able (``{"entropy": s, "spawn_key": [i]}``),
turned into a generator in the worker with :meth:`TaskSeed.rng`.  Every result is also normalised through
a JSON round trip, so a freshly computed result is identical to the same result read back from a store.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import threading
import time
import warnings
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from tqdm.auto import tqdm

from ..errors import NarmaxError, ParameterError
from ..io import to_jsonable
from ..limits import current_limits, override_limits
from ._checks import check_int
from .store import ResultStore

__all__ = [
    "TaskSeed",
    "spawn_seeds",
    "child_seed_sequences",
    "numbered_keys",
    "run_tasks",
    "DEFAULT_CONNECT_TIMEOUT_S",
]

#: Seconds to wait for a remote Dask scheduler before giving up.
DEFAULT_CONNECT_TIMEOUT_S = 8.0


# ----------------------------------------------------------------------------------------------------------
# seeds
# ----------------------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class TaskSeed:
    """The random stream of one task: ``numpy.random.SeedSequence(entropy, spawn_key=spawn_key)``.

    Parameters
    ----------
    entropy : int
        The study seed (non-negative).
    spawn_key : tuple of int
        Position in the spawn tree; ``(i,)`` for task ``i``.
    """

    entropy: int
    spawn_key: tuple[int, ...]

    def seed_sequence(self) -> np.random.SeedSequence:
        """The :class:`numpy.random.SeedSequence` of this task.

        Returns
        -------
        numpy.random.SeedSequence
            Equal in state to ``SeedSequence(entropy).spawn(n)[i]`` for ``spawn_key == (i,)``.
        """
        return np.random.SeedSequence(self.entropy, spawn_key=self.spawn_key)

    def rng(self) -> np.random.Generator:
        """A fresh :class:`numpy.random.Generator` (PCG64) on this task's stream.

        Returns
        -------
        numpy.random.Generator
            ``numpy.random.default_rng(self.seed_sequence())``.
        """
        return np.random.default_rng(self.seed_sequence())

    def spawn(self, n: int) -> list[TaskSeed]:
        """Independent sub-streams of this task (e.g. one per bootstrap replicate).

        Parameters
        ----------
        n : int
            Number of children.

        Returns
        -------
        list of TaskSeed
            Children with spawn keys ``spawn_key + (j,)``, as ``SeedSequence.spawn`` would give.
        """
        return [TaskSeed(self.entropy, (*self.spawn_key, j)) for j in range(check_int(n, "n"))]

    def to_dict(self) -> dict[str, Any]:
        """JSON form ``{"entropy": ..., "spawn_key": [...]}``.

        Returns
        -------
        dict
            The JSON form.
        """
        return {"entropy": self.entropy, "spawn_key": list(self.spawn_key)}

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> TaskSeed:
        """Inverse of :meth:`to_dict`.

        Parameters
        ----------
        d : mapping
            ``{"entropy": int, "spawn_key": [int, ...]}``.

        Returns
        -------
        TaskSeed
            The seed.
        """
        return cls(check_int(d["entropy"], "seed"), tuple(int(k) for k in d["spawn_key"]))


def spawn_seeds(seed: int, n: int) -> list[TaskSeed]:
    """Per-task seeds ``SeedSequence(seed).spawn(n)`` in picklable, JSON-able form.

    Parameters
    ----------
    seed : int
        Study seed (non-negative).
    n : int
        Number of tasks.

    Returns
    -------
    list of TaskSeed
        Element ``i`` is ``TaskSeed(seed, (i,))``; its stream does not depend on ``n``.
    """
    s = check_int(seed, "seed")
    return [TaskSeed(s, (i,)) for i in range(check_int(n, "n"))]


def child_seed_sequences(seed: int, keys: Sequence[str]) -> dict[str, TaskSeed]:
    """Per-task seeds keyed by task key: the ``i``-th key (in the order given) gets spawn key ``(i,)``.

    Parameters
    ----------
    seed : int
        Study seed (non-negative).
    keys : sequence of str
        Task keys, in their canonical order (e.g. :func:`numbered_keys`).

    Returns
    -------
    dict
        ``{key: TaskSeed(seed, (i,))}``.

    Raises
    ------
    ParameterError
        If a key is repeated.
    """
    keys = list(keys)
    if len(set(keys)) != len(keys):
        raise ParameterError("task keys must be unique")
    return dict(zip(keys, spawn_seeds(seed, len(keys)), strict=True))


def numbered_keys(prefix: str, n: int) -> list[str]:
    """Zero-padded task keys ``prefix0000 ...`` that sort in numeric order.

    Parameters
    ----------
    prefix : str
        Key prefix, e.g. ``"run-"``.
    n : int
        Number of keys.

    Returns
    -------
    list of str
        ``[f"{prefix}{i:0{w}d}" for i in range(n)]`` with ``w = max(4, digits of n - 1)``.
    """
    n = check_int(n, "n")
    width = max(4, len(str(max(n - 1, 0))))
    return [f"{prefix}{i:0{width}d}" for i in range(n)]


# ----------------------------------------------------------------------------------------------------------
# execution
# ----------------------------------------------------------------------------------------------------------


def _normalise(key: str, result: Any) -> dict[str, Any]:
    """Result as plain JSON types (a JSON round trip), so fresh and stored results compare equal."""
    if not isinstance(result, Mapping):
        raise TypeError(f"task {key!r} returned {type(result).__name__}; tasks must return a dict")
    return json.loads(json.dumps(to_jsonable(dict(result), where=f"result of task {key!r}")))


def _keyed_call(
    func: Callable[[Any], Any], key: str, argument: Any, limits: Mapping[str, int] | None = None
) -> tuple[str, Any]:
    """Worker-side call: returns ``(key, func(argument))`` under the parent's size limits; names the key in errors."""
    try:
        with override_limits(**(limits or {})):
            return key, func(argument)
    except Exception as exc:
        exc.add_note(f"(in narmax task {key!r})")
        raise


def _serial(func: Callable[[Any], Any], pending: list[tuple[str, Any]]) -> Iterator[tuple[str, Any]]:
    for key, argument in pending:
        yield _keyed_call(func, key, argument)


#: Seconds between two looks of a worker process at its parent (see :func:`_watch_parent`).
WATCH_INTERVAL_S = 0.5
#: Exit status of a worker that found its parent gone.
ORPHAN_EXIT_STATUS = 70


def _watch_parent(parent_pid: int, interval: float = WATCH_INTERVAL_S) -> None:
    """Worker initializer: exit this process within ``interval`` seconds of the death of ``parent_pid``.

    A daemon thread looks every ``interval`` seconds whether this process was re-parented (its parent died,
    whatever killed it, ``kill -9`` included) or ``parent_pid`` is gone, and then ends the process at once
    with :func:`os._exit`: the result of an orphaned worker has nobody to go to.  POSIX only (elsewhere
    nothing is watched).
    """
    if os.name != "posix" or os.getpid() == parent_pid:
        return
    first_ppid = os.getppid()

    def gone() -> bool:
        if os.getppid() != first_ppid:
            return True
        if first_ppid == parent_pid:
            return False
        try:
            os.kill(parent_pid, 0)
        except ProcessLookupError:
            return True
        except OSError:  # exists, owned by someone else
            return False
        return False

    def watch() -> None:
        while True:
            time.sleep(interval)
            if gone():
                os._exit(ORPHAN_EXIT_STATUS)

    threading.Thread(target=watch, name="narmax-parent-watch", daemon=True).start()


def _joblib(func: Callable[[Any], Any], pending: list[tuple[str, Any]], jobs: int) -> Iterator[tuple[str, Any]]:
    from joblib import Parallel, delayed

    parallel = Parallel(n_jobs=jobs, backend="loky", return_as="generator_unordered",
                        initializer=_watch_parent, initargs=(os.getpid(),))
    limits = current_limits().to_dict()
    gen = parallel(delayed(_keyed_call)(func, key, argument, limits) for key, argument in pending)
    try:
        yield from gen
    finally:
        gen.close()  # aborts the remaining tasks if we stop early (error or Ctrl-C)


def _parse_local(scheduler: str, jobs: int) -> int | None:
    """Worker count of a ``local``/``local:N`` scheduler spec, or ``None`` for a remote address."""
    if scheduler == "local":
        return jobs if jobs > 1 else max(1, os.cpu_count() or 1)
    if scheduler.startswith("local:"):
        text = scheduler[len("local:") :]
        if not text.isdigit() or int(text) < 1:
            raise ParameterError(f"scheduler 'local:N' needs a positive worker count N, got {scheduler!r}")
        return int(text)
    return None


def _root_cause(exc: BaseException) -> str | None:
    """Message of the innermost ``OSError`` behind an exception (e.g. ``Connection refused``), if any."""
    chain: list[BaseException] = []
    seen: set[int] = set()
    cur: BaseException | None = exc
    while cur is not None and id(cur) not in seen:
        seen.add(id(cur))
        chain.append(cur)
        cur = cur.__cause__ or cur.__context__
    for e in reversed(chain[1:]):
        text = str(e).strip().splitlines()
        if isinstance(e, OSError) and text:
            return text[0]
    return None


def _check_address(address: str) -> None:
    """Refuse an address with an unknown protocol before distributed tries (and leaks a half-made client)."""
    if "://" not in address:
        return
    try:
        from distributed.comm.addressing import parse_address
        from distributed.comm.registry import get_backend
    except ImportError:  # layout of distributed changed: let Client report it
        return
    scheme, _ = parse_address(address, strict=False)
    try:
        get_backend(scheme)
    except ValueError:
        raise ParameterError(
            f"unknown protocol {scheme!r} in Dask scheduler address {address!r} (use e.g. tcp://HOST:8786)"
        ) from None


#: The Dask setting that starts worker processes with ``MALLOC_TRIM_THRESHOLD_`` (see :func:`_dask`).
_TRIM_KEY = "distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_"


class DaskWorkerWarning(UserWarning):
    """The workers of a Dask cluster are configured in a way that slows narmax's tasks down."""


@contextlib.contextmanager
def _without_env(name: str) -> Iterator[None]:
    """Remove an environment variable of this process for the duration of the block."""
    saved = os.environ.pop(name, None)
    try:
        yield
    finally:
        if saved is not None:
            os.environ[name] = saved


def _warn_if_trimming(client: Any) -> None:
    """Warn when the workers of a running cluster were started with Dask's memory-trimming default."""
    try:
        values = client.run(os.environ.get, "MALLOC_TRIM_THRESHOLD_")
    except Exception:  # noqa: BLE001 - a check, never a reason to fail the study
        return
    trimming = sorted(str(v) for v in values.values() if v is not None)
    if trimming:
        warnings.warn(
            f"{len(trimming)} of {len(values)} Dask workers run with MALLOC_TRIM_THRESHOLD_={trimming[0]} "
            "(Dask's default), which makes each realization take about twice the CPU time; start the "
            "workers with a Dask config that unsets it (docs/montecarlo.md, 'Running on a cluster')",
            DaskWorkerWarning,
            stacklevel=3,
        )


def _dask(
    func: Callable[[Any], Any],
    pending: list[tuple[str, Any]],
    scheduler: str,
    jobs: int,
    connect_timeout: float,
) -> Iterator[tuple[str, Any]]:
    try:
        import dask
        from distributed import Client, LocalCluster, as_completed
    except ImportError as exc:
        raise NarmaxError("a Dask scheduler needs the 'distributed' package (pip install 'narmax[dask]')") from exc
    import logging

    n_local = _parse_local(scheduler, jobs)
    cluster = None
    client = None
    futures: list[Any] = []
    try:
        if n_local is not None:
            # Dask's nanny starts workers with MALLOC_TRIM_THRESHOLD_=65536, which switches off glibc's
            # dynamic mmap threshold: every temporary array above 128 KiB is then mapped and faulted in
            # afresh, and a realization takes 2-2.5x the CPU time it takes in a loky worker (measured,
            # benchmarks/bench_dask_overhead.py).  Trimming returns memory between tasks, which a study does
            # not need.  The variable is also kept out of this process's environment while the workers start:
            # an earlier LocalCluster's nanny may have left it there, and spawned workers inherit it.
            with dask.config.set({_TRIM_KEY: None}), _without_env("MALLOC_TRIM_THRESHOLD_"):
                cluster = LocalCluster(
                    n_workers=n_local,
                    threads_per_worker=1,
                    processes=True,
                    host="127.0.0.1",
                    dashboard_address=None,
                    scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},  # health routes only, free port
                    silence_logs=logging.CRITICAL,  # task errors are re-raised here anyway
                )
            client = Client(cluster, set_as_default=False)
        else:
            _check_address(scheduler)
            try:
                if scheduler.endswith(".json") and os.path.isfile(scheduler):
                    client = Client(scheduler_file=scheduler, timeout=connect_timeout, set_as_default=False)
                else:
                    client = Client(scheduler, timeout=connect_timeout, set_as_default=False)
            except (OSError, TimeoutError, ValueError) as exc:
                cause = _root_cause(exc)
                detail = f"; last error: {cause}" if cause else ""
                raise NarmaxError(
                    f"cannot reach Dask scheduler at {scheduler} (no answer within {connect_timeout:g} s{detail})"
                ) from None
            _warn_if_trimming(client)
        keys = [k for k, _ in pending]
        args = [a for _, a in pending]
        limits = [current_limits().to_dict()] * len(pending)
        futures = client.map(_keyed_call, [func] * len(pending), keys, args, limits, pure=False)
        for _, result in as_completed(futures, with_results=True, loop=client.loop):
            yield result
    finally:
        if client is not None:
            try:
                if futures:
                    client.cancel([f for f in futures if not f.done()])
            except Exception:  # noqa: BLE001 - best effort while shutting down
                pass
            client.close()
        if cluster is not None:
            cluster.close()


def _as_task_list(tasks: Mapping[str, Any] | Iterable[tuple[str, Any]]) -> list[tuple[str, Any]]:
    items = list(tasks.items()) if isinstance(tasks, Mapping) else list(tasks)
    seen: set[str] = set()
    out: list[tuple[str, Any]] = []
    for item in items:
        if not isinstance(item, tuple) or len(item) != 2:
            raise ParameterError(f"tasks must be (key, argument) pairs, got {item!r}")
        key, argument = item
        if not isinstance(key, str) or not key:
            raise ParameterError(f"task keys must be non-empty strings, got {key!r}")
        if key in seen:
            raise ParameterError(f"task key {key!r} appears more than once")
        seen.add(key)
        out.append((key, argument))
    return out


def run_tasks(
    func: Callable[[Any], Mapping[str, Any]],
    tasks: Mapping[str, Any] | Sequence[tuple[str, Any]],
    *,
    jobs: int = 1,
    scheduler: str | None = None,
    store: ResultStore | None = None,
    progress: bool = True,
    desc: str = "",
    connect_timeout: float = DEFAULT_CONNECT_TIMEOUT_S,
) -> dict[str, dict[str, Any]]:
    """Run independent tasks serially, on local processes or on a Dask cluster, resumably.

    Parameters
    ----------
    func : callable
        ``func(argument) -> dict`` of JSON-able values (NumPy scalars/arrays are converted).  Must be
        picklable (a module-level function) for ``jobs > 1`` and Dask; must take its randomness from the
        argument (see :class:`TaskSeed`), never from global state.
    tasks : mapping or sequence of (str, object)
        ``{key: argument}`` or ``[(key, argument), ...]``; keys must be unique non-empty strings.
    jobs : int, default 1
        ``1``: serial loop in this process; ``> 1``: that many loky worker processes (joblib); ``-1``: one
        per CPU.  With ``scheduler="local"`` it is the number of Dask workers.
    scheduler : str, optional
        Use Dask distributed instead of joblib: ``"local"`` (``jobs`` workers, or one per CPU if
        ``jobs == 1``), ``"local:N"`` (N workers; both start a LocalCluster of single-threaded worker
        processes on 127.0.0.1 without dashboard, closed on return), a scheduler address such as
        ``"tcp://10.0.0.5:8786"``, or the path of a scheduler JSON file.
    store : ResultStore, optional
        Results already stored are not recomputed; new ones are committed as each task finishes.
    progress : bool, default True
        Show a tqdm progress bar with ETA on stderr (only when stderr is a terminal).
    desc : str, default ""
        Progress bar label.
    connect_timeout : float, default 8.0
        Seconds to wait for a remote Dask scheduler.

    Returns
    -------
    dict
        ``{key: result}`` for every task (stored and new), in task order.  Results are plain JSON types
        (lists, not arrays), identical whichever mode computed them and whether or not they came from the
        store.

    Raises
    ------
    ParameterError
        For malformed tasks, ``jobs`` or ``scheduler``.
    NarmaxError
        If a remote Dask scheduler cannot be reached (``cannot reach Dask scheduler at ADDRESS``).
    Exception
        The first exception raised by ``func`` (with a note naming the task key).  Results completed up
        to then are kept in the store, and so they are after ``KeyboardInterrupt``: each is its own
        committed transaction, so the store is always consistent.
    """
    if not callable(func):
        raise ParameterError(f"func must be callable, got {type(func).__name__}")
    if isinstance(jobs, bool) or not isinstance(jobs, (int, np.integer)) or not (jobs >= 1 or jobs == -1):
        raise ParameterError(f"jobs must be a positive integer or -1 (all CPUs), got {jobs!r}")
    jobs = int(jobs)
    if scheduler is not None and (not isinstance(scheduler, str) or not scheduler.strip()):
        raise ParameterError(f"scheduler must be 'local', 'local:N' or a scheduler address, got {scheduler!r}")
    if not (isinstance(connect_timeout, (int, float)) and math.isfinite(connect_timeout) and connect_timeout > 0):
        raise ParameterError(f"connect_timeout must be a positive number of seconds, got {connect_timeout!r}")
    if store is not None and not isinstance(store, ResultStore):
        raise ParameterError(f"store must be a ResultStore, got {type(store).__name__}")

    task_list = _as_task_list(tasks)
    done = store.done_keys() if store is not None else set()
    results: dict[str, dict[str, Any]] = {}
    if done:
        wanted = {k for k, _ in task_list} & done
        results.update((k, v) for k, v in store.items() if k in wanted)  # type: ignore[union-attr]
    pending = [(k, a) for k, a in task_list if k not in done]

    if pending:
        if scheduler is not None:
            stream = _dask(func, pending, scheduler.strip(), jobs, float(connect_timeout))
        elif jobs == 1 or len(pending) == 1:
            stream = _serial(func, pending)
        else:
            stream = _joblib(func, pending, jobs)
        bar = tqdm(
            total=len(task_list),
            initial=len(results),
            desc=desc or None,
            unit="task",
            disable=None if progress else True,
            dynamic_ncols=True,
        )
        try:
            for key, raw in stream:
                result = _normalise(key, raw)
                if store is not None:
                    store.put(key, result)
                results[key] = result
                bar.update(1)
        finally:
            close = getattr(stream, "close", None)
            if close is not None:
                close()
            bar.close()
    return {key: results[key] for key, _ in task_list}

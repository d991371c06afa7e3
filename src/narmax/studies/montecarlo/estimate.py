"""A run-time estimate of a Monte-Carlo study from a short calibration (``narmax montecarlo`` prints it).

Realizations of the study's shortest data length (at most :data:`CALIBRATION_N` samples) are run three times —
the first run pays the one-off compilation of the numba kernels — and the mean of the other two (different
runs: realizations differ by tens of percent) is taken.  The cost of a
realization grows about linearly with N (the regressor products and recursions are O(N) for a fixed candidate
set), so the estimate is that time × Σ N / N_cal over the realizations still to compute, divided by the workers.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, replace

from .config import MonteCarloConfig

__all__ = ["RunTimeEstimate", "estimate_run_time", "worth_estimating", "CALIBRATION_N", "MIN_SAMPLES"]

#: Longest record of the calibration realization.
CALIBRATION_N = 10_000

#: Studies with fewer samples in all (Σ N over the realizations) get no estimate: they take about a minute or
#: less, and the calibration (3 × :data:`CALIBRATION_N` samples) would be a noticeable part of them.
MIN_SAMPLES = 1_000_000


@dataclass(frozen=True)
class RunTimeEstimate:
    """The estimate and what it rests on.

    Attributes
    ----------
    seconds : float
        Estimated wall-clock time of the realizations.
    calibration_s : float
        Mean time of the timed calibration realizations.
    calibration_n : int
        Its data length.
    tasks : int
        Realizations counted.
    workers : int
        Workers assumed.
    """

    seconds: float
    calibration_s: float
    calibration_n: int
    tasks: int
    workers: int
    resumed: bool = False
    """Whether a result store already holds some of the realizations (they are not subtracted)."""

    def message(self) -> str:
        """One line: the estimate, the calibration and the workers."""
        most = "at most " if self.resumed else ""
        return (f"estimated run time: {most}about {format_duration(self.seconds)} for {self.tasks:,} realization(s) on "
                f"{self.workers} worker(s) (calibration: a realization of N = {self.calibration_n:,} took "
                f"{self.calibration_s:.2f} s; realizations and machine load vary, so take it within a factor of 2; "
                "--no-estimate skips this)")


def format_duration(seconds: float) -> str:
    """``42 s``, ``12 min``, ``3.4 h``.

    Parameters
    ----------
    seconds : float
        A duration.

    Returns
    -------
    str
    """
    if seconds < 90:
        return f"{max(seconds, 1):.0f} s"
    if seconds < 5400:
        return f"{seconds / 60:.0f} min"
    return f"{seconds / 3600:.1f} h"


def worth_estimating(config: MonteCarloConfig, tasks: int | None = None) -> bool:
    """Whether the study is long enough for an estimate (Σ N ≥ :data:`MIN_SAMPLES`).

    Parameters
    ----------
    config : MonteCarloConfig
        The study.
    tasks : int, optional
        Realizations to run (``--max-tasks``; default all).

    Returns
    -------
    bool
    """
    per_run = len(config.snr_db) * sum(config.n)
    total = per_run * config.runs
    if tasks is not None and config.n_tasks:
        total = total * min(tasks, config.n_tasks) / config.n_tasks
    return total >= MIN_SAMPLES


def workers_for(jobs: int) -> int:
    """Worker processes that run at once for ``--jobs`` (``-1``: one per CPU), at most the CPU count.

    Parameters
    ----------
    jobs : int
        The ``--jobs`` value.

    Returns
    -------
    int
    """
    cpus = os.cpu_count() or 1
    if jobs is None or jobs == 0:
        return 1
    if jobs < 0:
        return max(1, cpus + 1 + jobs)
    return max(1, min(jobs, cpus))


def estimate_run_time(config: MonteCarloConfig, *, jobs: int = 1, tasks: int | None = None) -> RunTimeEstimate:
    """Time one short realization and scale it to the study.

    Parameters
    ----------
    config : MonteCarloConfig
        The study.
    jobs : int, default 1
        Worker processes (``--jobs``).
    tasks : int, optional
        Realizations to run (default all of the study).

    Returns
    -------
    RunTimeEstimate
    """
    from .task import realization_task

    n_cal = min(min(config.n), CALIBRATION_N)
    short = replace(config, snr_db=config.snr_db[:1], n=(n_cal,), runs=3)
    args = [a for _, a in short.tasks()]
    realization_task(args[0])  # compiles the kernels
    t0 = time.perf_counter()
    for arg in args[1:]:
        realization_task(arg)
    took = (time.perf_counter() - t0) / (len(args) - 1)
    all_tasks = config.tasks()
    count = len(all_tasks) if tasks is None else min(tasks, len(all_tasks))
    samples = sum(a["n"] for _, a in all_tasks[:count])
    workers = workers_for(jobs)
    seconds = took * samples / n_cal / workers
    return RunTimeEstimate(seconds=seconds if math.isfinite(seconds) else float("nan"), calibration_s=took,
                           calibration_n=n_cal, tasks=count, workers=workers)

"""Per-task overhead of the Dask path against joblib, and one study on a real ``dask scheduler`` cluster.

What it measures (issue 15, scale-out)
    1. **Dispatch overhead.**  ``--tasks`` tasks that only sleep ``--sleep`` seconds (no CPU, so the figure
       is not disturbed by other load on the machine) through :func:`narmax.studies.runner.run_tasks` in
       each execution mode: joblib/loky with ``--jobs`` processes, a Dask ``LocalCluster`` (``local:N``),
       and a *real* cluster started the way one is started on other machines — ``dask scheduler`` and
       ``dask worker`` as separate processes, found through a scheduler file.  The pool or cluster start-up
       is timed separately (a one-task run); the per-task overhead is
       ``(wall(tasks) - startup - tasks * sleep / workers) / tasks * workers`` — the extra worker time each
       task costs beyond its own work.
    2. **A study on the real cluster.**  A small Monte-Carlo study (``--study-runs`` realizations per cell)
       with ``--jobs`` joblib workers, on the ``dask worker`` cluster started with the configuration
       docs/montecarlo.md recommends (:data:`DASK_WORKER_CONFIG`), and on one started with Dask's defaults
       (whose ``MALLOC_TRIM_THRESHOLD_=65536`` doubles a realization's CPU time): the summaries' rates must
       be identical; wall and task CPU times are printed beside each other.

Usage::

    .venv/bin/python benchmarks/bench_dask_overhead.py --jobs 2 --tasks 200 --sleep 0.02 --json dask.json
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

#: The Dask configuration docs/montecarlo.md recommends for narmax's worker nodes.
DASK_WORKER_CONFIG = """\
distributed:
  nanny:
    pre-spawn-environ:
      MALLOC_TRIM_THRESHOLD_: null
"""


def sleep_task(arg: dict[str, Any]) -> dict[str, Any]:
    """Sleep ``arg["sleep"]`` seconds and return the task index (no CPU work)."""
    time.sleep(float(arg["sleep"]))
    return {"i": int(arg["i"])}


def _tasks(n: int, sleep: float) -> list[tuple[str, dict[str, Any]]]:
    return [(f"t{i:05d}", {"i": i, "sleep": sleep}) for i in range(n)]


def _timed_run(n: int, sleep: float, **mode: Any) -> float:
    from narmax.studies.runner import run_tasks

    t0 = time.perf_counter()
    out = run_tasks(sleep_task, _tasks(n, sleep), progress=False, **mode)
    wall = time.perf_counter() - t0
    if sorted(v["i"] for v in out.values()) != list(range(n)):
        raise RuntimeError(f"mode {mode}: wrong results")
    return wall


class DaskProcessCluster:
    """A scheduler and workers started as separate ``dask`` processes, as on a real cluster."""

    def __init__(self, workers: int, folder: Path, *, dask_defaults: bool = False) -> None:
        exe = shutil.which("dask", path=os.path.dirname(sys.executable)) or shutil.which("dask")
        if exe is None:
            raise SystemExit("the 'dask' command is not installed (pip install 'narmax[dask]')")
        tag = "defaults" if dask_defaults else "narmax"
        self.scheduler_file = folder / f"scheduler-{tag}.json"
        env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
        env.pop("MALLOC_TRIM_THRESHOLD_", None)
        if not dask_defaults:  # the configuration docs/montecarlo.md gives for worker nodes
            config_dir = folder / "dask-config"
            config_dir.mkdir(exist_ok=True)
            (config_dir / "narmax.yaml").write_text(DASK_WORKER_CONFIG)
            env["DASK_CONFIG"] = str(config_dir)
        log = open(folder / f"cluster-{tag}.log", "w")  # noqa: SIM115 - closed in close()
        self._log = log
        t0 = time.perf_counter()
        self.scheduler = subprocess.Popen(
            [exe, "scheduler", "--scheduler-file", str(self.scheduler_file), "--host", "127.0.0.1",
             "--port", "0", "--dashboard-address", "127.0.0.1:0"],
            stdout=log, stderr=log, env=env,
        )
        self._wait(lambda: self.scheduler_file.exists(), "scheduler file")
        self.worker = subprocess.Popen(
            [exe, "worker", "--scheduler-file", str(self.scheduler_file), "--nworkers", str(workers),
             "--nthreads", "1", "--no-dashboard"],
            stdout=log, stderr=log, env=env,
        )
        from distributed import Client

        with Client(scheduler_file=str(self.scheduler_file), timeout=30) as client:
            client.wait_for_workers(workers, timeout=60)
        self.startup_s = time.perf_counter() - t0

    @staticmethod
    def _wait(ready: Any, what: str, timeout: float = 60.0) -> None:
        t0 = time.perf_counter()
        while not ready():
            if time.perf_counter() - t0 > timeout:
                raise RuntimeError(f"{what} did not appear within {timeout:g} s")
            time.sleep(0.1)

    def close(self) -> None:
        for proc in (self.worker, self.scheduler):
            proc.terminate()
            try:
                proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                proc.kill()
        self._log.close()


def dispatch_overhead(jobs: int, tasks: int, sleep: float, cluster: DaskProcessCluster) -> list[dict[str, Any]]:
    """Start-up and per-task overhead of each execution mode.

    The per-task overhead is the slope between a run of ``tasks`` and one of ``2 * tasks`` sleep tasks (so a
    start-up paid per call, such as a new LocalCluster, cancels), minus the sleeping; the start-up is what the
    ``tasks`` run took beyond its tasks' share.  A warm-up call comes first (loky keeps its worker pool
    between calls, so a study started right after another one pays no pool start).
    """
    modes = [
        ("serial (reference)", {"jobs": 1}, 1),
        (f"joblib loky, {jobs} processes", {"jobs": jobs}, jobs),
        (f"Dask LocalCluster, {jobs} workers", {"scheduler": f"local:{jobs}"}, jobs),
        (f"Dask scheduler + {jobs} dask-worker processes", {"scheduler": str(cluster.scheduler_file)}, jobs),
    ]
    rows = []
    for name, mode, workers in modes:
        n = tasks if workers > 1 else max(2, tasks // 10)
        first = _timed_run(2 * workers, 0.0, **mode)  # cold: includes the pool / cluster start
        wall_n = _timed_run(n, sleep, **mode)
        wall_2n = _timed_run(2 * n, sleep, **mode)
        per_task = max(0.0, (wall_2n - wall_n) - n * sleep / workers) / n * workers
        startup = max(0.0, wall_n - n * (sleep + per_task) / workers)
        rows.append({"mode": name, "tasks": n, "cold_call_s": round(first, 3), "wall_s": round(wall_n, 3),
                     "wall_2x_s": round(wall_2n, 3), "startup_s": round(startup, 3),
                     "overhead_per_task_ms": round(per_task * 1e3, 2)})
        print(f"  {name:46s} cold call {first:5.2f} s  start-up per call {startup:5.2f} s  "
              f"{n:4d}/{2 * n:4d} tasks {wall_n:6.2f}/{wall_2n:6.2f} s  overhead {per_task * 1e3:6.2f} ms/task",
              flush=True)
    return rows


def study_on_cluster(jobs: int, runs: int, clusters: dict[str, DaskProcessCluster], folder: Path) -> dict[str, Any]:
    """The same small study with joblib and on each process cluster; the summaries' rates must match."""
    from narmax.studies.montecarlo import MonteCarloConfig, run_montecarlo

    config = MonteCarloConfig(snr_db=[10.0, 5.0], n=[10_000, 20_000], runs=runs)
    tasks = 4 * runs
    out: dict[str, Any] = {"realizations": tasks}
    modes: dict[str, dict[str, Any]] = {"joblib": {"jobs": jobs}}
    modes.update({name: {"scheduler": str(c.scheduler_file)} for name, c in clusters.items()})
    rates = {}
    for name, mode in modes.items():
        t0 = time.perf_counter()
        summary = run_montecarlo(config, store_path=str(folder / f"{name}.db"), progress=False, **mode)
        wall = time.perf_counter() - t0
        timing = summary["timing"]
        rates[name] = summary["rates"]
        row = {"wall_s": round(wall, 2), "task_wall_sum_s": round(timing["compute_s"], 2),
               "task_cpu_sum_s": round(timing["cpu_s"], 2),
               # worker time not spent inside a task: dispatch, result transfer, worker start, first imports
               "outside_tasks_per_task_s": round((wall * jobs - timing["compute_s"]) / tasks, 3)}
        out[name] = row
        print(f"  study, {tasks} realizations, {name:22s}: wall {row['wall_s']:6.2f} s, task CPU sum "
              f"{row['task_cpu_sum_s']:6.2f} s, task wall sum {row['task_wall_sum_s']:6.2f} s, worker time "
              f"outside tasks {row['outside_tasks_per_task_s']:.3f} s/task", flush=True)
    out["rates_equal"] = all(r == rates["joblib"] for r in rates.values())
    print(f"  rates identical in every mode: {out['rates_equal']}", flush=True)
    if not out["rates_equal"]:
        raise RuntimeError("a Dask cluster's summary differs from joblib's")
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--jobs", type=int, default=2, help="workers of every parallel mode")
    parser.add_argument("--tasks", type=int, default=200, help="sleep tasks per parallel mode")
    parser.add_argument("--sleep", type=float, default=0.02, help="seconds each sleep task takes")
    parser.add_argument("--study-runs", type=int, default=2, help="runs per cell of the small study (0: skip)")
    parser.add_argument("--json", help="write the figures here")
    args = parser.parse_args()

    import distributed
    import joblib

    result: dict[str, Any] = {"jobs": args.jobs, "cpus": os.cpu_count(), "load_before": os.getloadavg()[0],
                              "joblib": joblib.__version__, "distributed": distributed.__version__}
    print(f"{args.jobs} workers, {os.cpu_count()} CPUs, load {result['load_before']:.1f}; "
          f"joblib {joblib.__version__}, distributed {distributed.__version__}", flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        cluster = DaskProcessCluster(args.jobs, folder)
        try:
            print(f"  dask scheduler + dask worker processes up in {cluster.startup_s:.1f} s", flush=True)
            result["process_cluster_startup_s"] = round(cluster.startup_s, 2)
            result["dispatch"] = dispatch_overhead(args.jobs, args.tasks, args.sleep, cluster)
            if args.study_runs > 0:
                defaults = DaskProcessCluster(args.jobs, folder, dask_defaults=True)
                try:
                    result["study"] = study_on_cluster(
                        args.jobs, args.study_runs,
                        {"dask, narmax config": cluster, "dask, Dask defaults": defaults}, folder)
                finally:
                    defaults.close()
        finally:
            cluster.close()
    result["load_after"] = os.getloadavg()[0]
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2) + "\n")


if __name__ == "__main__":
    main()

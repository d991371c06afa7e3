"""Worker processes die with their parent (issue 13, case 3): real loky workers, real signals, bounded waits.

Kept free of heavy imports: the worker processes import this module to find the task functions.
"""

from __future__ import annotations

import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import pytest

from narmax.limits import DEFAULT_LIMITS, current_limits, override_limits
from narmax.studies.runner import WATCH_INTERVAL_S, run_tasks

pytestmark = pytest.mark.skipif(not Path("/proc/self/stat").exists(), reason="needs /proc to find the workers")

#: Seconds the orphaned workers may take to exit (they look at their parent every WATCH_INTERVAL_S).
EXIT_BOUND_S = 10.0


def _worker_limits(_argument):
    return {"limits": current_limits().to_dict(), "pid": os.getpid()}


def test_the_limits_reach_the_worker_processes():
    with override_limits(max_candidates=123, max_memory="5M"):
        results = run_tasks(_worker_limits, [("a", 0), ("b", 1), ("c", 2)], jobs=2, progress=False)
    assert os.getpid() not in {r["pid"] for r in results.values()}  # ran in worker processes
    for r in results.values():
        assert r["limits"] == {"max_candidates": 123, "max_memory": 5 * 1024**2, "max_grid": DEFAULT_LIMITS.max_grid}


# --------------------------------------------------------------------------- processes


def _stat(pid: int) -> tuple[str, int] | None:
    """(state, parent pid) of a process, None if it is gone."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = text[text.rindex(")") + 2 :].split()
    return fields[0], int(fields[1])


def _alive(pid: int) -> bool:
    st = _stat(pid)
    return st is not None and st[0] not in ("Z", "X")


def _children(pid: int) -> set[int]:
    out = set()
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            st = _stat(int(entry.name))
            if st is not None and st[1] == pid and st[0] not in ("Z", "X"):
                out.add(int(entry.name))
    return out


def _wait(predicate, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout:g} s waiting for {what}")
        time.sleep(0.1)


def _start(args: list[str], tmp_path: Path) -> tuple[subprocess.Popen, Path]:
    err = tmp_path / "stderr.txt"
    proc = subprocess.Popen([sys.executable, *args], cwd=tmp_path, stdout=subprocess.DEVNULL,
                            stderr=err.open("w"), start_new_session=True)
    return proc, err


def _cleanup(proc: subprocess.Popen, pids: set[int]) -> None:
    """Kill (by pid) whatever the test started and is still running, so a failure leaves nothing behind."""
    for pid in [proc.pid, *pids]:
        if _alive(pid):
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass
    proc.wait(timeout=30)


#: A study of tasks that run far longer than the test (each worker sleeps in its task until it is stopped).
SLEEPING_STUDY = """
import time
from narmax.studies.runner import run_tasks
run_tasks(time.sleep, [(f"t{i}", 600) for i in range(4)], jobs=2, progress=False)
"""


def test_workers_exit_within_seconds_after_kill_9_of_the_parent(tmp_path):
    proc, _ = _start(["-c", SLEEPING_STUDY], tmp_path)
    workers: set[int] = set()
    try:
        _wait(lambda: len(_children(proc.pid)) >= 3, 60, "two loky workers and the resource tracker")
        time.sleep(4 * WATCH_INTERVAL_S)  # the workers are in their tasks
        workers = _children(proc.pid)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
        t0 = time.monotonic()
        _wait(lambda: not any(_alive(p) for p in workers), EXIT_BOUND_S, f"the orphaned workers {sorted(workers)}")
        assert time.monotonic() - t0 < EXIT_BOUND_S
    finally:
        _cleanup(proc, workers)


def test_sigterm_stops_a_montecarlo_study_like_ctrl_c(tmp_path):
    """The issue's command line: SIGTERM ends the parent cleanly (exit 143) and its workers with it."""
    store = tmp_path / "i.db"
    proc, err = _start(["-m", "narmax.cli", "montecarlo", "--system", "billings", "--snr-db", "none", "--n", "500",
                        "--runs", "60", "--jobs", "2", "--out", str(store), "--no-progress"], tmp_path)
    workers: set[int] = set()

    def results() -> int:
        try:
            with sqlite3.connect(f"file:{store}?mode=ro", uri=True, timeout=5) as conn:
                return conn.execute("SELECT COUNT(*) FROM results").fetchone()[0]
        except sqlite3.Error:
            return 0

    try:
        _wait(lambda: results() >= 1 or proc.poll() is not None, 120, "the first finished realization")
        assert proc.poll() is None, err.read_text()
        workers = _children(proc.pid)
        assert len(workers) >= 2, workers
        os.kill(proc.pid, signal.SIGTERM)
        assert proc.wait(timeout=30) == 143
        assert err.read_text().splitlines()[-1] == ("error: terminated by SIGTERM (no output file was written; "
                                                    "a --out store keeps the finished work)")
        _wait(lambda: not any(_alive(p) for p in workers), EXIT_BOUND_S, f"the workers {sorted(workers)}")
        with sqlite3.connect(store) as conn:
            assert conn.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
            assert 1 <= conn.execute("SELECT COUNT(*) FROM results").fetchone()[0] < 60
    finally:
        _cleanup(proc, workers)

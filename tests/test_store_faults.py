"""Fault injection on the result store (issue 13): a small Monte-Carlo study is killed with a real ``kill -9`` at
random moments, over and over; after every kill the SQLite file passes ``PRAGMA integrity_check`` and keeps every
result it had, and the study resumed to the end gives the summary of an uninterrupted run.

The study runs in processes forked from one helper process that has imported narmax and compiled the kernels
once, so a kill point costs milliseconds, not an interpreter start.  Each kill comes a random number of stored
results (0 to 4) and then a random few milliseconds after the start of a run — so kills land while a
realization is computed, while its result is written and synced, and while the store is opened or created —
drawn from a fixed seed.
"""

from __future__ import annotations

import contextlib
import json
import os
import queue
import signal
import sqlite3
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from narmax.studies.store import ResultStore

pytestmark = pytest.mark.skipif(not hasattr(os, "fork"), reason="needs fork")

#: Kill points (the issue asks for at least 20).
N_KILLS = 24
#: After the start of a run, wait for 0 … MAX_NEW new results, then 0 … MAX_DELAY_S seconds, then kill: at most
#: about N_KILLS x 6 of the study's 200 realizations are done before it is resumed, however fast the machine.
MAX_NEW = 4
MAX_DELAY_S = 0.015

HELPER = r"""
import json, os, sys
from narmax.studies.montecarlo import MonteCarloConfig, reproducible_part, run_montecarlo

config = MonteCarloConfig(system="poly-a", snr_db=[None, 10.0], n=[120], runs=100, methods=["none", "ttest"],
                          seed=5)
reference = reproducible_part(run_montecarlo(config, progress=False))  # uninterrupted, in memory (also warms up)
with open(sys.argv[1], "w") as f:
    json.dump(reference, f, allow_nan=True)
print("ready", config.n_tasks, flush=True)
for line in sys.stdin:
    store, summary = line.split()
    pid = os.fork()
    if pid == 0:  # the study on the store; killed from outside, or run to the end
        try:
            result = reproducible_part(run_montecarlo(config, store_path=store, progress=False))
            with open(summary, "w") as f:
                json.dump(result, f, allow_nan=True)
        except BaseException:
            os._exit(1)
        os._exit(0)
    print("pid", pid, flush=True)
    _, status = os.waitpid(pid, 0)
    print("status", os.WIFSIGNALED(status) and os.WTERMSIG(status) or 0, os.WIFEXITED(status) and
          os.WEXITSTATUS(status), flush=True)
"""


class Helper:
    """The helper process and a line reader with a timeout (a hang fails the test instead of blocking it)."""

    def __init__(self, tmp_path: Path) -> None:
        env = dict(os.environ, OPENBLAS_NUM_THREADS="1", OMP_NUM_THREADS="1", MKL_NUM_THREADS="1")
        self.reference = tmp_path / "reference.json"
        self.proc = subprocess.Popen([sys.executable, "-c", HELPER, str(self.reference)], stdin=subprocess.PIPE,
                                     stdout=subprocess.PIPE, text=True, bufsize=1, env=env, cwd=tmp_path)
        self.lines: queue.Queue[str] = queue.Queue()
        threading.Thread(target=self._read, daemon=True).start()
        self.child: int | None = None

    def _read(self) -> None:
        for line in self.proc.stdout:  # type: ignore[union-attr]
            self.lines.put(line.split())

    def expect(self, word: str, timeout: float = 120.0) -> list[str]:
        try:
            fields = self.lines.get(timeout=timeout)
        except queue.Empty:
            raise AssertionError(f"the helper sent no {word!r} line within {timeout:g} s") from None
        assert fields[0] == word, fields
        return fields[1:]

    def start_run(self, store: Path, summary: Path) -> int:
        self.proc.stdin.write(f"{store} {summary}\n")  # type: ignore[union-attr]
        self.proc.stdin.flush()  # type: ignore[union-attr]
        self.child = int(self.expect("pid")[0])
        return self.child

    def close(self) -> None:
        if self.child is not None:
            try:
                os.kill(self.child, signal.SIGKILL)
            except ProcessLookupError:
                pass
        self.proc.kill()
        self.proc.wait(timeout=30)


def count(path: Path) -> int:
    """Results in the store now (read while the study writes it)."""
    try:
        with contextlib.closing(sqlite3.connect(f"file:{path}?mode=ro", uri=True, timeout=30)) as conn:
            return int(conn.execute("SELECT COUNT(*) FROM results").fetchone()[0])
    except sqlite3.Error:  # not created yet
        return 0


def stored(path: Path) -> int:
    """Check the file as SQLite sees it after the kill, and count its results."""
    if not path.exists():
        return 0
    with contextlib.closing(sqlite3.connect(path, timeout=30)) as conn:
        assert conn.execute("PRAGMA integrity_check").fetchall() == [("ok",)]
        tables = {r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type='table'")}
        if "results" not in tables:
            return 0
        count = conn.execute("SELECT COUNT(*) FROM results").fetchone()[0]
    with ResultStore(path) as store:
        store.check()  # and every payload is a JSON object
    return int(count)


def test_kill_9_at_random_points_never_damages_the_store(tmp_path):
    rng = np.random.default_rng(2025)
    store, summary = tmp_path / "study.db", tmp_path / "summary.json"
    helper = Helper(tmp_path)
    try:
        n_tasks = int(helper.expect("ready")[0])
        counts = [0]
        kills = 0
        for _ in range(N_KILLS):
            target = counts[-1] + int(rng.integers(0, MAX_NEW + 1))
            delay = rng.uniform(0.0, MAX_DELAY_S)
            pid = helper.start_run(store, summary)
            deadline = time.monotonic() + 120
            while count(store) < target and time.monotonic() < deadline:
                time.sleep(0.002)
            time.sleep(delay)
            os.kill(pid, signal.SIGKILL)  # the real thing: no handler runs, nothing is flushed
            signalled, _ = helper.expect("status")
            helper.child = None
            assert signalled == str(int(signal.SIGKILL)), "a run ended before it was killed; make the study longer"
            kills += 1
            counts.append(stored(store))
            assert counts[-1] >= counts[-2]  # no committed result is ever lost
        assert kills >= 20 and 0 < counts[-1] < n_tasks and not summary.exists()
        helper.start_run(store, summary)  # resume to the end
        signalled, exit_status = helper.expect("status", timeout=600)
        helper.child = None
        assert (signalled, exit_status) == ("0", "0")
        assert stored(store) == n_tasks
        resumed = json.loads(summary.read_text())
        assert resumed == json.loads(helper.reference.read_text())
        assert resumed["complete"] and resumed["tasks"]["done"] == n_tasks
    finally:
        helper.close()

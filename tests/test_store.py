"""Tests of narmax.studies.store.ResultStore: durability, resumability, refusal of foreign stores."""

from __future__ import annotations

import math
import os
import pickle
import signal
import sqlite3
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from narmax.errors import StoreError
from narmax.studies.store import ResultStore, canonical_json, config_hash

CONFIG = {"n_runs": 100, "seed": 0, "alpha": 0.05, "system": {"snr_db": 20.0, "n": 10000}}


def test_create_put_get_reopen(tmp_path: Path) -> None:
    path = tmp_path / "sub" / "s.db"  # parent directories are created
    with ResultStore(path, CONFIG, "montecarlo") as store:
        assert len(store) == 0 and store.done_keys() == set()
        store.put("run-0002", {"terms": ["u(n-1)"], "theta": np.array([0.5, 1.5]), "n": np.int64(3)})
        store.put("run-0001", {"x": np.float32(0.25), "bad": float("nan"), "t": (1, 2)})
        assert store.done_keys() == {"run-0001", "run-0002"}
        assert store.get("run-0002") == {"terms": ["u(n-1)"], "theta": [0.5, 1.5], "n": 3}
        assert store.get("missing") is None and store.get("missing", {}) == {}
        assert "run-0001" in store and "nope" not in store
        with pytest.raises(KeyError):
            store["nope"]
        assert store.kind == "montecarlo" and store.config == CONFIG
        assert store.config_sha256 == config_hash(CONFIG)
    assert store.closed
    with ResultStore(path, dict(reversed(list(CONFIG.items()))), "montecarlo") as again:  # key order irrelevant
        items = again.items()
        assert [k for k, _ in items] == ["run-0001", "run-0002"]
        assert math.isnan(items[0][1]["bad"]) and items[0][1]["t"] == [1, 2]
        assert len(again) == 2
        again.put("run-0001", {"x": 1})  # replace
        assert again["run-0001"] == {"x": 1} and len(again) == 2
        again.check()


def test_file_layout_and_wal(tmp_path: Path) -> None:
    path = tmp_path / "s.db"
    ResultStore(path, CONFIG, "montecarlo").close()
    con = sqlite3.connect(path)
    try:
        assert con.execute("PRAGMA journal_mode").fetchone()[0] == "wal"
        meta = dict(con.execute("SELECT key, value FROM meta"))
        assert meta["config"] == canonical_json(CONFIG)
        assert meta["config"] == '{"alpha":0.05,"n_runs":100,"seed":0,"system":{"n":10000,"snr_db":20.0}}'
        assert meta["kind"] == "montecarlo" and meta["format"] == "narmax-result-store"
        cols = [r[1] for r in con.execute("PRAGMA table_info(results)")]
        assert cols == ["key", "payload", "created"]
    finally:
        con.close()


def test_foreign_config_refused_and_nothing_changed(tmp_path: Path) -> None:
    path = tmp_path / "s.db"
    with ResultStore(path, CONFIG, "montecarlo") as store:
        store.put("a", {"v": 1})
        store.put("b", {"v": 2})
    before = path.read_bytes()
    other = {**CONFIG, "alpha": 0.1, "system": {"snr_db": 10.0, "n": 10000}, "extra": 1}
    with pytest.raises(StoreError) as info:
        ResultStore(path, other, "montecarlo")
    msg = str(info.value)
    assert "\n" not in msg and "different configuration" in msg
    assert "alpha: stored 0.05, given 0.1" in msg
    assert "system.snr_db: stored 20.0, given 10.0" in msg
    assert "extra (not in the stored config)" in msg
    assert "n_runs" not in msg
    with pytest.raises(StoreError, match=r"holds 'montecarlo' results, not 'scale-search'"):
        ResultStore(path, CONFIG, "scale-search")
    with pytest.raises(StoreError, match="n_runs: stored 100, given 100.0"):
        ResultStore(path, {**CONFIG, "n_runs": 100.0}, "montecarlo")
    assert path.read_bytes() == before
    with ResultStore(path, CONFIG, "montecarlo") as store:
        assert store.items() == [("a", {"v": 1}), ("b", {"v": 2})]


def test_open_for_inspection(tmp_path: Path) -> None:
    path = tmp_path / "s.db"
    with pytest.raises(StoreError, match="no result store"):
        ResultStore(path)
    assert not path.exists()
    with ResultStore(path, CONFIG, "grid") as store:
        store.put("k", {"v": 1})
    with ResultStore(path) as store:
        assert store.kind == "grid" and store.config == CONFIG and store.items() == [("k", {"v": 1})]
    with pytest.raises(StoreError, match="both config and kind"):
        ResultStore(path, CONFIG)


def test_not_a_store(tmp_path: Path) -> None:
    text = tmp_path / "notes.db"
    text.write_text("this is not a database, it is a text file\n" * 50)
    with pytest.raises(StoreError, match="not a narmax result store or is corrupt"):
        ResultStore(text, CONFIG, "montecarlo")
    assert text.read_text().startswith("this is not a database")

    other = tmp_path / "other.db"
    con = sqlite3.connect(other)
    con.execute("CREATE TABLE customers(id INTEGER)")
    con.commit()
    con.close()
    before = other.read_bytes()
    with pytest.raises(StoreError, match="SQLite database but not a narmax result store"):
        ResultStore(other, CONFIG, "montecarlo")
    assert other.read_bytes() == before  # journal mode untouched, nothing created

    with pytest.raises(StoreError, match="is a directory"):
        ResultStore(tmp_path, CONFIG, "montecarlo")


def test_corrupt_store(tmp_path: Path) -> None:
    path = tmp_path / "s.db"
    with ResultStore(path, CONFIG, "montecarlo") as store:
        for i in range(200):
            store.put(f"k{i:04d}", {"v": "x" * 200})
    data = bytearray(path.read_bytes())
    data[:16] = b"garbage garbage!"  # destroy the SQLite header
    path.write_bytes(bytes(data))
    with pytest.raises(StoreError, match="not a narmax result store or is corrupt"):
        ResultStore(path, CONFIG, "montecarlo")


def test_unwritable_location(tmp_path: Path) -> None:
    blocker = tmp_path / "file"
    blocker.write_text("x")
    with pytest.raises(StoreError, match="cannot create the directory"):
        ResultStore(blocker / "s.db", CONFIG, "montecarlo")


def test_bad_inputs_and_closed(tmp_path: Path) -> None:
    store = ResultStore(tmp_path / "s.db", CONFIG, "montecarlo")
    with pytest.raises(StoreError, match="not JSON-serialisable"):
        store.put("k", {"f": object()})
    with pytest.raises(StoreError, match="must be a mapping"):
        store.put("k", [1, 2])  # type: ignore[arg-type]
    with pytest.raises(StoreError, match="non-empty string"):
        store.put("", {})
    assert len(store) == 0
    with pytest.raises(TypeError, match="cannot be sent"):
        pickle.dumps(store)
    store.close()
    store.close()
    with pytest.raises(StoreError, match="closed"):
        store.put("k", {})
    with pytest.raises(StoreError, match="not JSON-serialisable"):
        ResultStore(tmp_path / "t.db", {"f": object()}, "montecarlo")


def test_two_handles_see_each_other(tmp_path: Path) -> None:
    path = tmp_path / "s.db"
    with ResultStore(path, CONFIG, "montecarlo") as a, ResultStore(path, CONFIG, "montecarlo") as b:
        a.put("x", {"v": 1})
        b.put("y", {"v": 2})
        assert a.done_keys() == b.done_keys() == {"x", "y"}


WRITER = textwrap.dedent(
    """
    import sys
    from narmax.studies.store import ResultStore
    store = ResultStore(sys.argv[1], {"n_runs": 100000, "seed": 1}, "montecarlo")
    i = 0
    while True:
        key = f"run-{i:06d}"
        store.put(key, {"i": i, "blob": "x" * 5000, "values": list(range(50))})
        print(key, flush=True)
        i += 1
    """
)


def test_sigkill_keeps_committed_results(tmp_path: Path) -> None:
    path = tmp_path / "killed.db"
    proc = subprocess.Popen(
        [sys.executable, "-c", WRITER, str(path)], stdout=subprocess.PIPE, text=True, env={**os.environ}
    )
    committed: list[str] = []
    try:
        assert proc.stdout is not None
        deadline = time.monotonic() + 20
        while len(committed) < 40 and time.monotonic() < deadline:
            line = proc.stdout.readline()
            if not line:
                break
            committed.append(line.strip())
        assert len(committed) >= 40, "writer did not start"
        os.kill(proc.pid, signal.SIGKILL)  # in the middle of writing the next results
    finally:
        proc.wait(timeout=10)
    assert proc.returncode == -signal.SIGKILL
    # the -wal file of the killed writer is still there; opening recovers it
    with ResultStore(path, {"n_runs": 100000, "seed": 1}, "montecarlo") as store:
        store.check()
        done = store.done_keys()
        assert set(committed) <= done  # every result reported as committed survived
        keys = sorted(done)
        assert keys == [f"run-{i:06d}" for i in range(len(keys))]  # no holes
        for key, payload in store.items():
            assert payload["i"] == int(key[4:]) and len(payload["blob"]) == 5000
        store.put("after", {"ok": True})  # still writable
    con = sqlite3.connect(path)
    try:
        assert con.execute("PRAGMA integrity_check").fetchone()[0] == "ok"
    finally:
        con.close()

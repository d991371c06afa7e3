"""Tests of narmax.studies.runner: serial, joblib and Dask execution, resume, seeds."""

from __future__ import annotations

import json
import os
import pickle
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from narmax.errors import NarmaxError, ParameterError
from narmax.studies.runner import (
    TaskSeed,
    child_seed_sequences,
    numbered_keys,
    run_tasks,
    spawn_seeds,
)
from narmax.studies.store import ResultStore

SEED = 20240601
N_TASKS = 12


def draw(arg: dict[str, Any]) -> dict[str, Any]:
    """A small deterministic random task: all randomness comes from the task's own seed."""
    rng = arg["seed"].rng()
    x = rng.standard_normal(64)
    if arg.get("log"):
        with open(arg["log"], "a") as f:  # one short O_APPEND write per call, safe across processes
            f.write(arg["key"] + "\n")
    if arg.get("fail_on") == arg["key"]:
        raise RuntimeError(f"planned failure in {arg['key']}")
    if arg.get("interrupt_on") == arg["key"]:
        raise KeyboardInterrupt
    return {
        "mean": float(x.mean()),
        "first": x[:3],  # an ndarray: converted to a list
        "ints": rng.integers(0, 10**9, 4),
        "pid_free": True,
        "n": np.int64(len(x)),
    }


def make_tasks(n: int = N_TASKS, **extra: Any) -> list[tuple[str, dict[str, Any]]]:
    keys = numbered_keys("run-", n)
    seeds = child_seed_sequences(SEED, keys)
    return [(k, {"key": k, "seed": seeds[k], **extra}) for k in keys]


def expected(n: int = N_TASKS) -> dict[str, dict[str, Any]]:
    """Reference results computed directly from SeedSequence(SEED).spawn(n)."""
    out = {}
    for key, ss in zip(numbered_keys("run-", n), np.random.SeedSequence(SEED).spawn(n), strict=True):
        rng = np.random.default_rng(ss)
        x = rng.standard_normal(64)
        out[key] = {
            "mean": float(x.mean()),
            "first": x[:3].tolist(),
            "ints": rng.integers(0, 10**9, 4).tolist(),
            "pid_free": True,
            "n": 64,
        }
    return out


def calls(log: Path) -> list[str]:
    return log.read_text().split() if log.exists() else []


# -- seeds ---------------------------------------------------------------------------------------------------


def test_spawned_seeds_match_seed_sequence_spawn() -> None:
    seeds = spawn_seeds(7, 5)
    for ts, ss in zip(seeds, np.random.SeedSequence(7).spawn(5), strict=True):
        np.testing.assert_array_equal(ts.seed_sequence().generate_state(8), ss.generate_state(8))
    assert spawn_seeds(7, 50)[:5] == seeds  # a task's stream does not depend on the number of tasks
    assert seeds[2] == TaskSeed(7, (2,))
    assert pickle.loads(pickle.dumps(seeds[3])) == seeds[3]
    assert TaskSeed.from_dict(json.loads(json.dumps(seeds[3].to_dict()))) == seeds[3]
    child = seeds[1].spawn(3)[2]
    ref = np.random.SeedSequence(7).spawn(5)[1].spawn(3)[2]
    np.testing.assert_array_equal(child.seed_sequence().generate_state(4), ref.generate_state(4))
    with pytest.raises(ParameterError):
        spawn_seeds(-1, 3)
    with pytest.raises(ParameterError):
        child_seed_sequences(1, ["a", "a"])
    assert numbered_keys("r", 3) == ["r0000", "r0001", "r0002"]
    assert numbered_keys("r", 12345)[-1] == "r12344"


# -- execution modes ---------------------------------------------------------------------------------------------


def test_serial_joblib_and_dask_give_identical_results(dask_cluster: Any) -> None:
    ref = expected()
    serial = run_tasks(draw, make_tasks(), progress=False)
    assert serial == ref
    assert list(serial) == numbered_keys("run-", N_TASKS)  # task order
    parallel = run_tasks(draw, dict(make_tasks()), jobs=2, progress=False)
    assert parallel == ref and list(parallel) == list(serial)
    remote = run_tasks(draw, make_tasks(), scheduler=dask_cluster.scheduler_address, progress=False)
    assert remote == ref and list(remote) == list(serial)
    assert len(dask_cluster.scheduler_info["workers"]) == 2


def test_local_dask_scheduler_with_store(tmp_path: Path) -> None:
    with ResultStore(tmp_path / "s.db", {"seed": SEED}, "test") as store:
        res = run_tasks(draw, make_tasks(6), scheduler="local:2", store=store, progress=False)
        assert res == expected(6)
        assert dict(store.items()) == res  # written in the parent process as they completed


def test_resume_recomputes_only_missing(tmp_path: Path) -> None:
    log = tmp_path / "calls.log"
    path = tmp_path / "s.db"
    tasks = make_tasks(log=str(log), fail_on="run-0005")
    with ResultStore(path, {"seed": SEED}, "test") as store, pytest.raises(RuntimeError, match="planned") as info:
        run_tasks(draw, tasks, store=store, progress=False)
    assert "(in narmax task 'run-0005')" in getattr(info.value, "__notes__", [])
    assert calls(log) == numbered_keys("run-", 6)
    with ResultStore(path, {"seed": SEED}, "test") as store:
        assert store.done_keys() == set(numbered_keys("run-", 5))  # results before the failure are kept
        stored_before = dict(store.items())
    log.unlink()

    with ResultStore(path, {"seed": SEED}, "test") as store:
        res = run_tasks(draw, make_tasks(log=str(log)), jobs=2, store=store, progress=False)
        assert res == expected()
        assert sorted(calls(log)) == numbered_keys("run-", N_TASKS)[5:]  # only the missing keys ran
        assert len(store) == N_TASKS
        assert {k: v for k, v in store.items() if k in stored_before} == stored_before
    log.unlink()

    with ResultStore(path, {"seed": SEED}, "test") as store:
        assert run_tasks(draw, make_tasks(log=str(log)), jobs=2, store=store, progress=False) == expected()
    assert calls(log) == []  # everything was already done


def test_keyboard_interrupt_leaves_store_consistent(tmp_path: Path) -> None:
    path = tmp_path / "s.db"
    with ResultStore(path, {"seed": SEED}, "test") as store, pytest.raises(KeyboardInterrupt):
        run_tasks(draw, make_tasks(interrupt_on="run-0003"), store=store, progress=False)
    with ResultStore(path, {"seed": SEED}, "test") as store:
        store.check()
        assert store.done_keys() == set(numbered_keys("run-", 3))
        res = run_tasks(draw, make_tasks(), store=store, progress=False)
    assert res == expected()


def test_unreachable_scheduler_fails_fast() -> None:
    t0 = time.monotonic()
    with pytest.raises(NarmaxError, match=r"cannot reach Dask scheduler at tcp://127\.0\.0\.1:1") as info:
        run_tasks(draw, make_tasks(2), scheduler="tcp://127.0.0.1:1", connect_timeout=2.0, progress=False)
    assert time.monotonic() - t0 < 8
    assert "\n" not in str(info.value)
    with pytest.raises(ParameterError, match="unknown protocol"):
        run_tasks(draw, make_tasks(2), scheduler="foo://bar", progress=False)
    with pytest.raises(ParameterError, match="local:N"):
        run_tasks(draw, make_tasks(2), scheduler="local:zero", progress=False)


def test_invalid_arguments() -> None:
    with pytest.raises(ParameterError, match="jobs"):
        run_tasks(draw, make_tasks(2), jobs=0)
    with pytest.raises(ParameterError, match="more than once"):
        run_tasks(draw, [("a", 1), ("a", 2)])
    with pytest.raises(ParameterError, match="pairs"):
        run_tasks(draw, [("a", 1, 2)])  # type: ignore[list-item]
    with pytest.raises(TypeError, match="must return a dict"):
        run_tasks(lambda a: [a], [("a", 1)], progress=False)
    assert run_tasks(draw, [], progress=False) == {}


def test_progress_bar_runs() -> None:
    res = run_tasks(draw, make_tasks(3), progress=True, desc="demo")
    assert res == expected(3)


def worker_trim_setting(arg: dict[str, Any]) -> dict[str, Any]:
    """The glibc trim setting of the process that runs the task."""
    return {"trim": os.environ.get("MALLOC_TRIM_THRESHOLD_")}


def test_local_dask_workers_start_without_malloc_trimming(dask_cluster: Any) -> None:
    # Dask's default MALLOC_TRIM_THRESHOLD_=65536 makes a realization take ~2x the CPU time; the
    # LocalCluster that run_tasks starts must not pass it on, even after another LocalCluster (the
    # fixture's, started with Dask's defaults) has left it in this process's environment.
    res = run_tasks(worker_trim_setting, [("a", {}), ("b", {})], scheduler="local:2", progress=False)
    assert [r["trim"] for r in res.values()] == [None, None]


def test_remote_dask_workers_with_malloc_trimming_are_reported() -> None:
    import logging

    import distributed

    from narmax.studies.runner import DaskWorkerWarning

    # a cluster started with Dask's defaults, as `dask worker` does without narmax's recommended config;
    # its nanny leaves the variable in this process's environment, which must not reach other tests
    saved = os.environ.get("MALLOC_TRIM_THRESHOLD_")
    try:
        with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True, host="127.0.0.1",
                                      dashboard_address=None, silence_logs=logging.ERROR) as cluster:
            with pytest.warns(DaskWorkerWarning, match="MALLOC_TRIM_THRESHOLD_=65536"):
                res = run_tasks(worker_trim_setting, [("a", {})], scheduler=cluster.scheduler_address,
                                progress=False)
    finally:
        os.environ.pop("MALLOC_TRIM_THRESHOLD_", None)
        if saved is not None:
            os.environ["MALLOC_TRIM_THRESHOLD_"] = saved
    assert res["a"]["trim"] == "65536"

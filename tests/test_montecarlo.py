"""Tests of the Monte-Carlo study engine (narmax.studies.montecarlo), its CLI and the benchmark systems."""

from __future__ import annotations

import csv
import io
import json
import math
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import narmax
from narmax.cli import main
from narmax.errors import DataError, ELSDivergenceError, NarmaxError, ParameterError, StoreError
from narmax.estimation import extended_least_squares
from narmax.selection import base as selection_base
from narmax.selection import t_intervals
from narmax.selection.base import SelectionResult
from narmax.studies import montecarlo as mc
from narmax.studies.montecarlo import (
    DEFAULT_METHODS,
    MonteCarloConfig,
    driver,
    fingerprint,
    format_table,
    frequencies_csv,
    plot_rates,
    rates_csv,
    reproducible_part,
    run_montecarlo,
)
from narmax.studies.runner import TaskSeed
from narmax.studies.store import ResultStore
from narmax.systems.benchmarks import PAPER_CANDIDATES, Realization, get_system, system_names

# Every test uses tiny records: the engine, not the statistics, is under test here.
FAST_METHODS = ["none", "ttest"]


def small_config(**kw: Any) -> MonteCarloConfig:
    base: dict[str, Any] = {"system": "poly-a", "snr_db": [None, 10.0], "n": [150, 300], "runs": 3,
                            "methods": FAST_METHODS, "seed": 11}
    base.update(kw)
    return MonteCarloConfig(**base)


def payloads_without_timing(path: Path) -> dict[str, Any]:
    with ResultStore(path) as store:
        return {k: {kk: vv for kk, vv in v.items() if kk != "timing"} for k, v in store.items()}


# -- oracle / failing test methods (registered for the duration of one test, serial runs only) -------------------


def _oracle(design, *, alpha, n_bootstrap, seed, forced, terms=(), **options) -> SelectionResult:
    """Select exactly ``terms`` (the truth) and estimate them by ELS."""
    cols = np.array(sorted(design.term_names.index(t) for t in terms))
    els = extended_least_squares(design, cols, warn=False)
    se, lo, hi = t_intervals(els, alpha)
    return SelectionResult("oracle", cols, els, se, lo, hi, [], {})


def _flaky(design, *, alpha, n_bootstrap, seed, forced, **options) -> SelectionResult:
    """Fails on odd-length-ish realizations, otherwise returns the constant only."""
    if design.target[0] > 0:
        raise ELSDivergenceError("planned divergence")
    cols = np.array([0])
    els = extended_least_squares(design, cols, warn=False)
    se, lo, hi = t_intervals(els, alpha)
    return SelectionResult("flaky", cols, els, se, lo, hi, [], {})


@pytest.fixture
def test_methods(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(selection_base._METHODS, "oracle", _oracle)
    monkeypatch.setitem(selection_base._METHODS, "flaky", _flaky)


# -- classification and configuration ---------------------------------------------------------------------------


def test_defaults_reproduce_the_paper_protocol() -> None:
    assert set(DEFAULT_METHODS) <= set(narmax.method_names())  # the paper's methods are built in
    cfg = MonteCarloConfig()
    assert cfg.system == "aeroelastic"
    assert cfg.snr_db == (20.0, 15.0, 10.0, 5.0)
    assert cfg.n == tuple(range(10_000, 80_001, 10_000))
    assert (cfg.runs, cfg.alpha, cfg.n_bootstrap) == (100, 0.05, 100)
    assert cfg.methods == ("bootstrap", "ttest", "stepwise")
    assert len(cfg.candidate_set) == 27 and cfg.candidates == PAPER_CANDIDATES
    assert len(cfg.true_terms) == 16 and not cfg.missing_true_terms
    assert cfg.n_tasks == 3200
    assert cfg.levels == "paper"  # every term tested at the 95 % level, as in Sec. VI
    assert cfg.method_options == {m: {"correction": "none"} for m in DEFAULT_METHODS}
    assert MonteCarloConfig(levels="library").method_options == {}


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"n": []}, "n grid is empty"),
        ({"snr_db": []}, "snr_db grid is empty"),
        ({"n": [150, 150]}, "repeats"),
        ({"snr_db": [5, 5.0]}, "repeats"),
        ({"n": [150, -3]}, "integer >= 1"),
        ({"n": [150.5]}, "integer >= 1"),
        ({"n": "150"}, "sequence"),
        ({"snr_db": [float("nan")]}, "finite"),
        ({"snr_db": ["loud"]}, "finite"),
        ({"runs": 0}, "runs must be an integer >= 1"),
        ({"runs": 2.5}, "runs"),
        ({"methods": []}, "methods grid is empty"),
        ({"methods": ["no-such-method"]}, "unknown structure-detection method"),
        ({"methods": ["none", "none"]}, "repeats"),
        ({"alpha": 1.5}, "alpha"),
        ({"n_bootstrap": 0}, "n_bootstrap"),
        ({"seed": -1}, "seed"),
        ({"system": "nope"}, "unknown system"),
        ({"n": [15]}, "too short"),
        ({"method_options": {"bootstrap": {}}}, "does not run"),
        ({"candidates": "poly:nu=2"}, "nz"),
        ({"levels": "strict"}, "levels"),
    ],
)
def test_bad_config(kwargs: dict[str, Any], match: str) -> None:
    with pytest.raises(NarmaxError, match=match):
        small_config(**kwargs)


def test_config_dict_and_tasks() -> None:
    cfg = small_config()
    d = cfg.to_dict()
    json.dumps(d)  # JSON-able
    assert d["system"]["name"] == "poly-a" and d["candidates"]["spec"] == cfg.candidates
    assert d["system"]["true_terms"] == cfg.true_terms
    tasks = cfg.tasks()
    assert len(tasks) == cfg.n_tasks == 12
    keys = [k for k, _ in tasks]
    assert len(set(keys)) == 12 and keys[0] == "snr=none/n=150/run=0000"
    # run-major order: the first 4 tasks are run 0 of every cell
    assert [a["run"] for _, a in tasks[:4]] == [0, 0, 0, 0]
    assert {(a["snr_db"], a["n"]) for _, a in tasks[:4]} == set(cfg.cells)
    # seeds: SeedSequence(seed).spawn(S)[i].spawn(N)[j].spawn(R)[r]
    ref = np.random.SeedSequence(11).spawn(2)[1].spawn(2)[0].spawn(3)[2]
    arg = dict(tasks)["snr=10/n=150/run=0002"]
    assert arg["seed"] == TaskSeed(11, (1, 0, 2))
    np.testing.assert_array_equal(arg["seed"].seed_sequence().generate_state(4), ref.generate_state(4))
    assert cfg.missing_true_terms == []
    assert cfg.method_options == {"ttest": {"correction": "none"}}  # "none" takes no level option
    own = small_config(levels="library", method_options={"ttest": {"removal": "all"}}).method_options
    assert own == {"ttest": {"removal": "all"}}
    assert small_config(candidates="poly:nu=1,nz=1,ne=0,degree=1,umin=1").missing_true_terms


# -- the study ---------------------------------------------------------------------------------------------------


def test_realizations_are_unique_and_shared_by_all_methods(tmp_path: Path, test_methods: None) -> None:
    truth = small_config(system="billings").true_terms
    cfg = small_config(system="billings", runs=2, methods=["none", "oracle"],
                       method_options={"oracle": {"terms": truth}, "none": {"estimator": "els"}})
    run_montecarlo(cfg, store_path=str(tmp_path / "s.db"), progress=False)
    stored = payloads_without_timing(tmp_path / "s.db")
    system = get_system("billings")
    fingerprints = set()
    for key, arg in cfg.tasks():
        # rebuild the realization independently from its seed: every method saw exactly this record
        sim_seed = arg["seed"].spawn(2)[0].seed_sequence()
        record, terms, _ = system.simulate(arg["n"], arg["snr_db"], sim_seed)
        fingerprints.add(record.z[:20].tobytes())
        design = narmax.Design(cfg.candidate_set.terms, record)
        full = extended_least_squares(design, warn=False)
        cols = sorted(design.term_names.index(t) for t in terms)
        oracle = extended_least_squares(design, cols, warn=False)
        assert stored[key]["methods"]["none"]["coefficients"] == full.theta.tolist()
        assert stored[key]["methods"]["oracle"]["coefficients"] == oracle.theta.tolist()
        assert stored[key]["methods"]["oracle"]["outcome"] == "exact"
        assert stored[key]["methods"]["none"]["outcome"] == "over"
    assert len(fingerprints) == cfg.n_tasks  # every realization has its own input and noise


def test_rates_frequencies_and_coefficient_accuracy(test_methods: None) -> None:
    truth = small_config().true_terms
    cfg = small_config(methods=["oracle", "none", "flaky"], method_options={"oracle": {"terms": truth}})
    s = run_montecarlo(cfg, progress=False)
    assert s["complete"] and s["tasks"] == {"total": 12, "done": 12}
    assert s["truth"]["terms"] == truth
    by = {(r["method"], r["snr_db"], r["n"]): r for r in s["rates"]}
    assert len(s["rates"]) == 3 * 4
    for snr, n in cfg.cells:
        o, f, x = by[("oracle", snr, n)], by[("none", snr, n)], by[("flaky", snr, n)]
        assert (o["runs"], o["exact"], o["over"], o["under"], o["failed"]) == (3, 100.0, 0.0, 0.0, 0.0)
        assert (f["exact"], f["over"], f["under"]) == (0.0, 100.0, 0.0)
        assert f["mean_terms"] == len(cfg.candidate_set)
        assert math.isclose(x["under"] + x["failed"], 100.0) and x["exact"] == 0.0
        assert 0.0 <= o["exact_ci_low"] < 100.0 == o["exact_ci_high"]
    assert sum(r["failed"] for r in s["rates"] if r["method"] == "flaky") > 0
    assert any("failed" in w for w in s["warnings"])
    freq = {(f["method"], f["snr_db"], f["n"]): f["selected"] for f in s["term_frequencies"]}
    sel = freq[("oracle", None, 300)]
    assert all(sel[t] == 100.0 for t in truth) and sum(v > 0 for v in sel.values()) == len(truth)
    assert set(freq[("none", None, 300)].values()) == {100.0}
    coefs = {(c["method"], c["snr_db"], c["n"]): c for c in s["coefficients"]}
    c = coefs[("oracle", None, 300)]
    assert c["exact_runs"] == 3
    for entry, true in zip(c["terms"], s["truth"]["coefficients"], strict=True):
        assert entry["true"] == true and math.isclose(entry["bias"], entry["mean"] - true, abs_tol=1e-12)
        assert entry["rmse"] >= abs(entry["bias"]) and entry["rmse"] < 0.5
    assert math.isnan(coefs[("none", None, 300)]["terms"][0]["rmse"])  # no exact models: no statistics
    json.dumps(reproducible_part(s), allow_nan=True)


def test_serial_joblib_and_dask_cluster_give_identical_results(tmp_path: Path, dask_cluster: Any) -> None:
    cfg = small_config()
    serial = run_montecarlo(cfg, store_path=str(tmp_path / "serial.db"), progress=False)
    loky = run_montecarlo(cfg, jobs=2, store_path=str(tmp_path / "loky.db"), progress=False)
    dask = run_montecarlo(cfg, scheduler=dask_cluster.scheduler_address, store_path=str(tmp_path / "dask.db"),
                          progress=False)
    assert len(dask_cluster.scheduler_info["workers"]) == 2
    ref = reproducible_part(serial)
    assert reproducible_part(loky) == ref
    assert reproducible_part(dask) == ref
    stored = payloads_without_timing(tmp_path / "serial.db")
    assert payloads_without_timing(tmp_path / "loky.db") == stored
    assert payloads_without_timing(tmp_path / "dask.db") == stored
    assert reproducible_part(run_montecarlo(cfg, progress=False)) == ref  # no store: same numbers


def test_partial_run_then_resume_equals_uninterrupted(tmp_path: Path) -> None:
    cfg = small_config()
    reference = reproducible_part(run_montecarlo(cfg, progress=False))
    path = str(tmp_path / "s.db")
    part = run_montecarlo(cfg, store_path=path, progress=False, max_tasks=5)
    assert not part["complete"] and part["tasks"]["done"] == 5 and part["timing"]["tasks_run"] == 5
    assert sorted(r["runs"] for r in part["rates"] if r["method"] == "none") == [1, 1, 1, 2]  # run-major
    assert "PARTIAL" in format_table(part)
    only = run_montecarlo(cfg, store_path=path, progress=False, max_tasks=0)
    assert only["tasks"]["done"] == 5 and only["timing"]["tasks_run"] == 0
    full = run_montecarlo(cfg, store_path=path, progress=False)
    assert full["timing"]["tasks_run"] == cfg.n_tasks - 5
    assert reproducible_part(full) == reference
    again = run_montecarlo(cfg, store_path=path, progress=False)
    assert again["timing"]["tasks_run"] == 0 and reproducible_part(again) == reference


def test_interrupt_keeps_finished_realizations(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    cfg = small_config()
    reference = reproducible_part(run_montecarlo(cfg, progress=False))
    calls = {"n": 0}
    real_task = mc.realization_task

    def interrupted(arg: dict[str, Any]) -> dict[str, Any]:
        calls["n"] += 1
        if calls["n"] == 4:
            raise KeyboardInterrupt  # Ctrl-C while the 4th realization runs
        return real_task(arg)

    path = tmp_path / "s.db"
    monkeypatch.setattr(driver, "realization_task", interrupted)  # what run_montecarlo submits
    with pytest.raises(KeyboardInterrupt):
        run_montecarlo(cfg, store_path=str(path), progress=False)
    monkeypatch.setattr(driver, "realization_task", real_task)
    with ResultStore(path) as store:
        store.check()
        assert len(store) == 3
    assert reproducible_part(run_montecarlo(cfg, store_path=str(path), progress=False)) == reference


def test_foreign_store_is_refused_and_left_intact(tmp_path: Path) -> None:
    path = tmp_path / "s.db"
    run_montecarlo(small_config(), store_path=str(path), progress=False, max_tasks=4)
    before = payloads_without_timing(path)
    for other in (small_config(seed=12), small_config(methods=["none", "stepwise"]), small_config(alpha=0.01),
                  small_config(n=[150]), small_config(snr_db=[10.0, None]), small_config(n_bootstrap=50)):
        with pytest.raises(StoreError, match="different configuration"):
            run_montecarlo(other, store_path=str(path), progress=False)
    ResultStore(tmp_path / "o.db", {"x": 1}, "other").close()
    with pytest.raises(StoreError, match="'other' results"):
        run_montecarlo(small_config(), store_path=str(tmp_path / "o.db"), progress=False)
    assert payloads_without_timing(path) == before
    with ResultStore(path) as store:
        store.check()


def test_code_changes_are_detected(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = str(tmp_path / "s.db")
    run_montecarlo(small_config(), store_path=path, progress=False, max_tasks=2)
    (key, arg), *_ = small_config().tasks()
    with pytest.raises(NarmaxError, match="different narmax code"):
        mc.realization_task(dict(arg, code="0" * 64))  # a worker with other code refuses to compute
    monkeypatch.setattr(fingerprint, "_CODE_FINGERPRINT", "f" * 64)  # as if the selection code had changed
    with pytest.raises(StoreError, match="code.fingerprint"):
        run_montecarlo(small_config(), store_path=path, progress=False)
    # summarising only is still possible (read-only), with a note
    s = run_montecarlo(small_config(), store_path=path, progress=False, max_tasks=0)
    assert s["tasks"]["done"] == 2 and any("other narmax code" in w for w in s["warnings"])
    assert s["config"]["code"]["fingerprint"] != "f" * 64  # reports the code that computed the results
    with pytest.raises(StoreError, match="differs in: seed"):
        run_montecarlo(small_config(seed=99), store_path=path, progress=False, max_tasks=0)


def _package_copy(tmp_path: Path) -> Path:
    import shutil

    root = Path(fingerprint.__file__).resolve().parents[2]
    return Path(shutil.copytree(root, tmp_path / "narmax", ignore=shutil.ignore_patterns("__pycache__")))


def test_fingerprint_is_derived_from_the_task_imports(tmp_path: Path) -> None:
    root = _package_copy(tmp_path)
    files = set(fingerprint.fingerprinted_files(root))
    assert fingerprint.compute_fingerprint(root) == mc.code_fingerprint()  # independent of where the code lives
    # what a realization runs is covered (whole packages for the core parts) ...
    for part in ("selection/", "systems/", "estimation", "regressors.py", "recursion.py", "terms.py",
                 "candidates.py", "data.py", "parallel.py", "errors.py", "studies/classify.py", "studies/runner.py",
                 "studies/montecarlo/config.py", "studies/montecarlo/task.py", "studies/montecarlo/fingerprint.py"):
        assert any(f.startswith(part) for f in files), part
    assert {str(p.relative_to(root)) for p in (root / "selection").rglob("*.py")} <= files
    # ... but not the package root, the study's driver, summary and reports, the CLI or the plots
    for name in ("__init__.py", "studies/montecarlo/driver.py", "studies/montecarlo/summary.py",
                 "studies/montecarlo/report.py", "studies/montecarlo/__init__.py", "plots.py"):
        assert name not in files, name
    assert not any(f.startswith(("cli", "studies/scale_search")) or f.endswith("_cli.py") for f in files)
    before = fingerprint.compute_fingerprint(root)

    (root / "studies" / "montecarlo" / "report.py").write_text("# a new report\n", encoding="utf-8")
    assert fingerprint.compute_fingerprint(root) == before  # reports do not change results
    (root / "selection" / "_not_imported_yet.py").write_text("X = 1\n", encoding="utf-8")
    assert "selection/_not_imported_yet.py" in fingerprint.fingerprinted_files(root)  # a new file in a part
    after_new_file = fingerprint.compute_fingerprint(root)
    assert after_new_file != before
    # a module turned into a package, and a new top-level module it imports lazily, stay covered
    (root / "terms").mkdir()
    (root / "terms.py").rename(root / "terms" / "__init__.py")
    package = root / "terms" / "__init__.py"
    package.write_text(package.read_text(encoding="utf-8") + "\n\ndef _later():\n    from ..kernels import k\n",
                       encoding="utf-8")
    (root / "kernels.py").write_text("k = 2\n", encoding="utf-8")
    files = fingerprint.fingerprinted_files(root)
    assert {"terms/__init__.py", "kernels.py"} <= set(files) and "terms.py" not in files
    assert fingerprint.compute_fingerprint(root) != after_new_file


def test_fingerprint_covers_every_module_a_realization_loads() -> None:
    """Run one realization of every method in a fresh process: each narmax module it loads is fingerprinted.

    The package root (which re-exports the model and the estimator) is replaced by a bare module, so only what
    the study package and the realization load themselves is measured.
    """
    import subprocess
    import sys
    import textwrap

    code = textwrap.dedent("""
        import importlib.util, json, pathlib, sys, types
        spec = importlib.util.find_spec("narmax")
        root = types.ModuleType("narmax")
        root.__path__ = list(spec.submodule_search_locations)
        root.__version__ = "0"
        sys.modules["narmax"] = root
        from narmax.selection import method_names
        from narmax.studies.montecarlo import MonteCarloConfig, fingerprinted_files, realization_task
        config = MonteCarloConfig(system="billings", snr_db=[None], n=[200], runs=1, methods=method_names(),
                                  n_bootstrap=40)
        realization_task(config.tasks()[0][1])
        base = pathlib.Path(root.__path__[0]).resolve()
        loaded = sorted(pathlib.Path(m.__file__).resolve().relative_to(base).as_posix()
                        for name, m in list(sys.modules.items())
                        if name.startswith("narmax.") and getattr(m, "__file__", None))
        print(json.dumps({"loaded": loaded, "covered": fingerprinted_files()}))
    """)
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    out = json.loads(done.stdout.strip().splitlines()[-1])
    # loaded, but they only drive and report a study: changing them never changes a stored realization
    drivers = {"studies/__init__.py", "studies/montecarlo/__init__.py", "studies/montecarlo/driver.py",
               "studies/montecarlo/summary.py", "studies/montecarlo/report.py"}
    missing = set(out["loaded"]) - drivers - set(out["covered"])
    assert not missing, f"a realization loads modules the fingerprint does not cover: {sorted(missing)}"
    assert "selection/bootstrap.py" in out["loaded"]  # the methods really ran


def test_store_extends_to_more_runs_and_summarises_fewer(tmp_path: Path) -> None:
    path = str(tmp_path / "s.db")
    run_montecarlo(small_config(runs=2), store_path=path, progress=False)
    more = run_montecarlo(small_config(runs=3), store_path=path, progress=False)
    assert more["timing"]["tasks_run"] == 4  # only run 2 of each cell is new
    assert reproducible_part(more) == reproducible_part(run_montecarlo(small_config(runs=3), progress=False))
    fewer = run_montecarlo(small_config(runs=1), store_path=path, progress=False)
    assert fewer["timing"]["tasks_run"] == 0 and fewer["tasks"] == {"total": 4, "done": 4}
    assert reproducible_part(fewer) == reproducible_part(run_montecarlo(small_config(runs=1), progress=False))


def test_unreachable_scheduler_fails_within_seconds(tmp_path: Path) -> None:
    t0 = time.monotonic()
    with pytest.raises(NarmaxError, match="cannot reach Dask scheduler"):
        run_montecarlo(small_config(), scheduler="tcp://127.0.0.1:1", connect_timeout=1.0,
                       store_path=str(tmp_path / "s.db"), progress=False)
    assert time.monotonic() - t0 < 8
    with pytest.raises(ParameterError, match="max_tasks"):
        run_montecarlo(small_config(), max_tasks=-1, progress=False)
    with pytest.raises(ParameterError, match="MonteCarloConfig"):
        run_montecarlo({"system": "poly-a"}, progress=False)  # type: ignore[arg-type]


# -- reports -----------------------------------------------------------------------------------------------------


def test_reports(tmp_path: Path) -> None:
    s = run_montecarlo(small_config(), progress=False)
    text = format_table(s)
    assert "poly-a" in text and "stated" in text and "10 dB" in text and "complete" in text
    rows = list(csv.DictReader(io.StringIO(rates_csv(s))))
    assert len(rows) == len(s["rates"])
    assert {"method", "snr_db", "n", "runs", "exact", "over", "under"} <= set(rows[0])
    assert rows[0]["snr_db"] == "" and float(rows[0]["over"]) + float(rows[0]["under"]) <= 100.0
    terms = list(csv.DictReader(io.StringIO(frequencies_csv(s))))
    assert len(terms) == len(s["rates"]) * len(small_config().candidate_set)
    assert {t["term"] for t in terms} == set(small_config().candidate_set.texts)
    fig = plot_rates(s, tmp_path / "fig.png")
    assert (tmp_path / "fig.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert len(fig.axes) == 3 * len(small_config().methods)


def test_cli(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    store, js, cs, fig = (str(tmp_path / f) for f in ("s.db", "s.json", "s.csv", "s.png"))
    args = ["montecarlo", "--system", "poly-a", "--n", "120:240:120", "--snr-db", "none,10", "--runs", "2",
            "--methods", ",".join(FAST_METHODS), "--seed", "3", "--out", store, "--no-progress"]
    assert main([*args, "--json", js, "--csv", cs, "--plot", fig, "--terms-csv", str(tmp_path / "t.csv")]) == 0
    out = capsys.readouterr().out
    assert "poly-a" in out and "120" in out
    summary = json.loads(Path(js).read_text())
    assert {"rates", "elapsed_s", "config", "complete"} <= set(summary)
    rate = summary["rates"][0]
    assert {"method", "snr_db", "n", "runs", "exact", "over", "under"} <= set(rate)
    assert summary["config"]["n"] == [120, 240] and summary["config"]["runs"] == 2 and summary["complete"]
    assert Path(cs).read_text().startswith("method,snr_db,n,runs,exact,over,under")
    assert Path(fig).stat().st_size > 1000
    assert main([*args, "--json", js]) == 0  # resumes: nothing left to compute
    assert json.loads(Path(js).read_text())["timing"]["tasks_run"] == 0
    capsys.readouterr()

    bad = [
        (["--n", ""], "--n is empty"),
        (["--n", "12,x"], "not an integer"),
        (["--n", "9:1:1"], "START:STOP:STEP"),
        (["--snr-db", "10,,5"], "empty item"),
        (["--snr-db", "loud"], "not a number"),
        (["--runs", "0"], "--runs must be at least 1"),
        (["--methods", "nonsense"], "unknown structure-detection method"),
        (["--seed", "4"], "different configuration"),  # same store, other seed
        (["--plot", str(tmp_path / "f.xyz")], "unsupported file type"),
        (["--json", str(tmp_path / "missing" / "s.json")], "does not exist"),
        (["--method-option", "ttest"], "METHOD:KEY=VALUE"),
        (["--method-option", "frols:x=1"], "does not run method"),
        (["--method-option", "none:bogus=1", "--out", str(tmp_path / "o.db")], "bogus"),  # the method refuses it
    ]
    for extra, message in bad:
        assert main([*args, *extra]) == 2, extra
        err = capsys.readouterr().err.strip().splitlines()
        assert err[-1].startswith("error: ") and message in err[-1], (extra, err)
    assert main(["montecarlo", "--help"]) == 0


# -- benchmark systems -------------------------------------------------------------------------------------------


def test_benchmark_systems() -> None:
    assert system_names() == [
        "additive-tanh", "aeroelastic", "billings", "narmax-a", "narmax-b", "narmax-c", "narmax-d",
        "poly-a", "poly-b", "poly-d",
    ]
    assert get_system("poly-c") is get_system("billings")
    with pytest.raises(ParameterError, match="unknown system"):
        get_system("pendulum")
    for name in system_names():
        system = get_system(name)
        terms, coefs = system.truth()
        cands = narmax.parse_spec(system.default_candidates).texts
        assert all(t in cands for t in terms) and len(coefs) == len(terms)
        assert all(str(narmax.Term.parse(t)) == t for t in terms)  # canonical notation
        real = system.simulate(400, system.default_snr_db[0], 5)
        assert isinstance(real, Realization) and real.record.n_samples == 400
        record, t2, c2 = real
        assert t2 == terms and np.array_equal(c2, coefs)
        again = system.simulate(400, system.default_snr_db[0], np.random.SeedSequence(5))
        np.testing.assert_array_equal(again.record.z, record.z)  # int seed == SeedSequence(seed)
        assert not np.array_equal(system.simulate(400, system.default_snr_db[0], 6).record.z, record.z)
        json.dumps(system.to_dict())
    aero = get_system("aeroelastic")
    assert len(aero.truth()[0]) == 16 and len(narmax.parse_spec(aero.default_candidates)) == 27
    with pytest.raises(DataError):
        get_system("poly-a").simulate(3, None, 0)
    with pytest.raises(ParameterError):
        get_system("poly-a").simulate(100, float("inf"), 0)
    with pytest.raises(ParameterError):
        get_system("poly-a").simulate(100, None, -2)


@pytest.mark.parametrize("name", ["poly-a", "poly-b", "billings"])
def test_polynomial_systems_follow_their_equations(name: str) -> None:
    system = get_system(name)
    record, terms, coefs = system.simulate(3000, None, 1)
    design = narmax.Design([narmax.Term.parse(t) for t in terms], record)
    if design.noise_mask.any():
        fit = extended_least_squares(design, max_iter=100, warn=False)
        theta = fit.theta
    else:
        theta = np.linalg.lstsq(design.matrix(), design.target, rcond=None)[0]
    np.testing.assert_allclose(theta, coefs, atol=0.06)
    # the snr_db setting: var(noise-free output) / var(innovation) = 10^(snr/10) exactly
    rec10 = system.simulate(20000, 10.0, 2).record
    np.testing.assert_array_equal(rec10.u, system.simulate(20000, None, 2).record.u)  # same input stream
    if not design.noise_mask.any():
        d10 = narmax.Design([narmax.Term.parse(t) for t in terms], rec10)
        innovation = d10.target - d10.matrix() @ coefs
        y0 = system._spec.kernel(np.ascontiguousarray(rec10.u[:, 0]), np.zeros(20000))
        w = np.random.default_rng(np.random.SeedSequence(2).spawn(2)[1]).standard_normal(20000)
        std = math.sqrt(np.var(y0) / 10.0)
        np.testing.assert_allclose(innovation, std * w[design.max_lag:], atol=1e-12)


def test_public_api_is_documented() -> None:
    import inspect

    from narmax.cli import montecarlo as montecarlo_cli
    from narmax.cli import parsing
    from narmax.systems import benchmarks

    for module in (mc, montecarlo_cli, parsing, benchmarks):
        for name in module.__all__:
            obj = getattr(module, name)
            if not (inspect.isfunction(obj) or inspect.isclass(obj)):
                continue
            if hasattr(obj, "callback"):  # the click command: documented by --help
                continue
            doc = inspect.getdoc(obj) or ""
            assert len(doc.splitlines()[0]) > 5, f"{module.__name__}.{name} has no docstring"
            target = obj.__init__ if inspect.isclass(obj) else obj
            if target is object.__init__ or hasattr(obj, "_fields"):
                continue
            params = [p for p in inspect.signature(target).parameters if p not in ("self", "cls", "kwargs")]
            if params:
                assert "Parameters\n----------" in doc, f"{module.__name__}.{name}: no Parameters section"
                section = doc.split("Parameters\n----------", 1)[1].split("\n\n" + "Returns", 1)[0]
                missing = [p for p in params if p not in section]
                assert not missing, f"{module.__name__}.{name}: parameters {missing} are not documented"

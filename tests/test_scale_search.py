"""Scaled-tanh search with cross-validation (paper Sec. VII): grid, tasks, ranking, store, CLI."""

from __future__ import annotations

import json
import math

import numpy as np
import pandas as pd
import pytest

import narmax
from narmax.cli import main
from narmax.errors import ELSDivergenceError, NarmaxError, ParameterError, StoreError
from narmax.studies import scale_search as ss
from narmax.systems.aeroelastic import flight_test_scenario

CONTRACT_KEYS = ("method", "alpha", "n_bootstrap", "seed", "inputs", "output", "n_samples", "candidates", "terms",
                 "coefficients", "std_errors", "ci_low", "ci_high", "fit", "validation_fit", "history", "elapsed_s")
FIT_KEYS = {"one_step_vaf", "free_run_vaf", "one_step_nrmse_fit", "free_run_nrmse_fit", "initial", "skipped",
            "initial_samples", "one_step_skipped"}
GRID = {"su": "0.1,0.3", "sz": "0.5,1.0", "se": "0.5,1.0"}


@pytest.fixture(scope="module")
def scenario():
    return flight_test_scenario(seed=3, n=1500)


@pytest.fixture(scope="module")
def small_search(scenario):
    return ss.scale_search(scenario.identification, scenario.validation, method="none", progress=False, **GRID)


# --------------------------------------------------------------------------- grid


def test_parse_scales_range_is_inclusive_and_clean():
    assert ss.parse_scales("0.1:1.0:0.1") == (0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0)
    assert ss.parse_scales("0.2:1.0:0.3") == (0.2, 0.5, 0.8)  # stop not reached exactly is not exceeded
    assert ss.parse_scales("0.3") == (0.3,)
    assert ss.parse_scales(" 0.1, 0.5 ,0.9") == (0.1, 0.5, 0.9)
    assert ss.parse_scales(0.7) == (0.7,)
    assert ss.parse_scales([0.1, 0.30000000000000004]) == (0.1, 0.3)


@pytest.mark.parametrize("text", ["1.0:0.1:0.1", "0.1:1.0:0", "0.1:1.0:-0.1", "a:1:0.1", "0.1:1.0", "0,1", "-0.5",
                                  "0.1,0.1", "", "0.1,,0.2", "nan", "1e-9:1:1e-9", "inf:1:0.1"])
def test_parse_scales_rejects(text):
    with pytest.raises(ParameterError):
        ss.parse_scales(text)


def test_default_grid_is_the_papers_1000_models():
    grid = ss.scale_grid()
    assert len(grid) == 1000 and len(set(grid)) == 1000
    assert grid[0] == (0.1, 0.1, 0.1) and grid[1] == (0.1, 0.1, 0.2) and grid[-1] == (1.0, 1.0, 1.0)


def test_candidate_spec_is_the_27_term_set_with_scaled_tanh():
    spec = ss.candidate_spec(4, 4, 4, (0.3, 1.0, 0.7))
    cset = narmax.parse_spec(spec)
    assert len(cset) == 27
    assert "tanh[u(n),0.3]" in cset.texts and "tanh[e(n-4),0.7]" in cset.texts and "tanh[z(n-1)]" in cset.texts
    two = narmax.parse_spec(ss.candidate_spec(2, 4, 0, (1.0, 1.0, 1.0)), n_inputs=2)
    assert len(two) == 1 + 2 * (2 * 3 + 4)
    assert ss.candidate_spec(4, 4, 4, (0.1, 0.2, 0.30000000000000004), umin=1).endswith("se=0.3,umin=1")


def test_combination_seed_depends_only_on_seed_and_scales():
    a = ss.combination_seed(0, (0.1, 0.2, 0.3))
    assert a == ss.combination_seed(0, (0.1, 0.2, 0.30000000000000004))
    assert a != ss.combination_seed(1, (0.1, 0.2, 0.3)) and a != ss.combination_seed(0, (0.2, 0.1, 0.3))
    assert 0 <= a < 2**32


# --------------------------------------------------------------------------- search


def test_search_ranks_by_validation_vaf(small_search, scenario):
    res = small_search
    assert len(res.grid) == 8 and len(res.results) == 8 and res.n_failed == 0 and res.n_computed == 8
    ranked = res.ranked()
    vafs = [res.results[k]["validation_fit"]["free_run_vaf"] for k in ranked]
    assert vafs == sorted(vafs, reverse=True)
    one = [res.results[k]["validation_fit"]["one_step_vaf"] for k in res.ranked("one_step")]
    assert one == sorted(one, reverse=True)
    best = res.best
    assert best["scales"] == res.best_scales and set(best["scales"]) == {"u", "z", "e"}
    # the task's cross-validated figure is the model's own validation fit
    model = res.best_model()
    np.testing.assert_allclose(model.fit_metrics(scenario.validation)["free_run_vaf"],
                               best["validation_fit"]["free_run_vaf"], rtol=1e-10)
    frame = res.frame()
    assert list(frame[["su", "sz", "se"]].itertuples(index=False, name=None)) == res.grid
    assert frame["ok"].all() and (frame["n_terms"] == 27).all()


def test_best_json_has_contract_keys_scales_select_and_ranking(small_search):
    out = small_search.best_json(top=3)
    for key in CONTRACT_KEYS:
        assert key in out, key
    assert set(out["fit"]) == FIT_KEYS and set(out["validation_fit"]) == FIT_KEYS
    assert out["select"] == "free_run" and set(out["scales"]) == {"u", "z", "e"}
    assert [r["rank"] for r in out["ranking"]] == [1, 2, 3]
    top = out["ranking"][0]
    assert top["scales"] == out["scales"] and top["n_terms"] == len(out["terms"])
    assert top["validation_free_run_vaf"] == out["validation_fit"]["free_run_vaf"]
    assert out["search"]["n_models"] == 8 and out["search"]["grid"] == {"u": [0.1, 0.3], "z": [0.5, 1.0],
                                                                       "e": [0.5, 1.0]}
    json.dumps(out, allow_nan=True)  # JSON-able
    # the winner can be refitted with `narmax fit` from its own JSON
    assert f"su={out['scales']['u']!r}" in out["candidates_spec"]


def test_select_one_step_and_max_terms(scenario):
    res = ss.scale_search(scenario.identification, scenario.validation, method="ttest", select="one_step",
                          progress=False, su="0.3", sz="1.0", se="0.5,1.0")
    assert res.select == "one_step"
    assert res.best_key == res.ranked("one_step")[0]
    smallest = min(r["n_terms"] for r in res.results.values())
    capped = ss.rank_results(res.results, "one_step", max_terms=smallest)
    assert capped and all(res.results[k]["n_terms"] <= smallest for k in capped)
    with pytest.raises(NarmaxError, match="at most"):
        _ = ss.ScaleSearchResult(res.results, res.grid, max_terms=1).best_key


def test_collapsed_axes_without_error_terms(scenario):
    res = ss.scale_search(scenario.identification, scenario.validation, nz=2, ne=0, method="none", progress=False,
                          su="0.2,0.4", sz="0.5", se="0.1:1.0:0.1")
    assert len(res.grid) == 2  # se changes nothing without e terms
    assert all(not any(t.startswith(("e(", "tanh[e")) for t in r["terms"]) for r in res.results.values())


def test_failed_combinations_are_recorded_and_skipped(scenario, monkeypatch):
    real_fit = narmax.NarmaxRegressor.fit

    def fit(self, X, y=None):
        if "su=0.1," in self.candidates:
            raise ELSDivergenceError("extended least squares diverged (planned)")
        return real_fit(self, X, y)

    monkeypatch.setattr(narmax.NarmaxRegressor, "fit", fit)
    res = ss.scale_search(scenario.identification, scenario.validation, method="none", progress=False,
                          su="0.1,0.3", sz="1.0", se="1.0")
    assert res.n_failed == 1
    bad = res.results[ss.scale_key((0.1, 1.0, 1.0))]
    assert bad["ok"] is False and bad["error"].startswith("ELSDivergenceError: ")
    assert res.ranked() == [ss.scale_key((0.3, 1.0, 1.0))]
    assert res.frame()["ok"].tolist() == [False, True]
    only_bad = ss.ScaleSearchResult({k: v for k, v in res.results.items() if not v["ok"]}, res.grid[:1])
    with pytest.raises(NarmaxError, match="failed"):
        _ = only_bad.best_key


def test_store_resumes_extends_and_refuses_other_settings(scenario, tmp_path, monkeypatch):
    db = tmp_path / "search.db"
    kw = {"method": "none", "progress": False, "store": db, "sz": "1.0", "se": "1.0"}
    first = ss.scale_search(scenario.identification, scenario.validation, su="0.2,0.4", **kw)
    assert first.n_computed == 2

    def boom(task):
        raise AssertionError("a stored combination was recomputed")

    monkeypatch.setattr(ss, "run_combination", boom)
    again = ss.scale_search(scenario.identification, scenario.validation, su="0.2,0.4", select="one_step", **kw)
    assert again.n_computed == 0 and again.results == first.results
    monkeypatch.undo()
    more = ss.scale_search(scenario.identification, scenario.validation, su="0.2,0.4,0.6", **kw)
    assert more.n_computed == 1 and len(more.results) == 3
    assert ss.store_config(db)["method"] == "none"
    with pytest.raises(StoreError, match="different configuration"):
        ss.scale_search(scenario.identification, scenario.validation, su="0.2", **(kw | {"method": "ttest"}))
    with pytest.raises(StoreError, match="different configuration"):
        ss.scale_search(scenario.validation, scenario.identification, su="0.2", **kw)


def test_bad_method_option_is_raised_not_stored(scenario):
    with pytest.raises(ParameterError):
        ss.scale_search(scenario.identification, scenario.validation, method="none", progress=False, su="0.3",
                        sz="1.0", se="1.0", method_options={"no_such_option": 1})


def test_blas_threads_are_limited_and_restored():
    from threadpoolctl import threadpool_info

    from narmax.parallel import blas_threads, single_threaded_blas

    def counts():
        return [(d["filepath"], d["num_threads"]) for d in threadpool_info() if d["user_api"] == "blas"]

    before = counts()
    assert before, "no BLAS library found: the limit would be untested"
    with blas_threads(2):
        with single_threaded_blas():
            assert all(n == 1 for _, n in counts())
        assert all(n == min(2, b) or n == 2 for (_, n), (_, b) in zip(counts(), before, strict=True))
    assert counts() == before


def test_results_do_not_depend_on_workers(scenario):
    kw = {"method": "none", "progress": False, "su": "0.3", "sz": "0.5,1.0", "se": "1.0"}
    serial = ss.scale_search(scenario.identification, scenario.validation, **kw)
    parallel = ss.scale_search(scenario.identification, scenario.validation, jobs=2, **kw)
    assert serial.keys == parallel.keys
    for key in serial.keys:
        a, b = serial.results[key], parallel.results[key]
        for field in ("scales", "seed", "terms", "fit", "validation_fit"):
            assert a[field] == b[field], field
        assert a["result"]["coefficients"] == b["result"]["coefficients"]


@pytest.mark.parametrize("kwargs, match", [
    ({"select": "best"}, "select"),
    ({"method": "magic"}, "method"),
    ({"nu": -1}, "nu"),
    ({"umin": 5}, "umin"),
    ({"su": "0.1:0"}, "scale"),
    ({"max_terms": 0}, "max_terms"),
    ({"alpha": 1.5}, "alpha"),
])
def test_bad_parameters(scenario, kwargs, match):
    with pytest.raises(ParameterError, match=match):
        ss.scale_search(scenario.identification, scenario.validation, progress=False, **kwargs)


def test_bootstrap_detection_on_the_flight_test_scenario(scenario):
    res = ss.scale_search(scenario.identification, scenario.validation, method="bootstrap", n_bootstrap=40,
                          max_iter=5, progress=False, su="0.3", sz="1.0", se="1.0")
    best = res.best
    assert best["ok"] and best["n_terms"] < 27
    assert best["result"]["method"] == "bootstrap" and math.isfinite(best["validation_fit"]["one_step_vaf"])


# --------------------------------------------------------------------------- CLI


@pytest.fixture
def csv_pair(tmp_path, scenario):
    paths = []
    for name, rec in (("ident", scenario.identification), ("valid", scenario.validation)):
        p = tmp_path / f"{name}.csv"
        pd.DataFrame({"aileron": rec.u[:, 0], "accel": rec.z}).to_csv(p, index=False)
        paths.append(p)
    return paths


def run(args, capsys):
    code = main([str(a) for a in args])
    out = capsys.readouterr()
    return code, out.out, out.err


def test_cli_writes_best_json_store_and_plots(csv_pair, tmp_path, capsys):
    ident, valid = csv_pair
    best, db, plots = tmp_path / "best.json", tmp_path / "s.db", tmp_path / "plots"
    args = ["scale-search", ident, "--validation", valid, "--input", "aileron", "--output", "accel", "--fs", "200",
            "--su", "0.1,0.3", "--scales", "1.0", "--method", "none", "--top", "2", "--out", db, "--json", best,
            "--plots", plots, "--no-progress"]
    code, out, err = run(args, capsys)
    assert code == 0, err
    payload = json.loads(best.read_text())
    for key in (*CONTRACT_KEYS, "scales", "select", "ranking"):
        assert key in payload, key
    assert payload["inputs"] == ["aileron"] and payload["output"] == "accel"
    assert len(payload["ranking"]) == 2 and payload["select"] == "free_run"
    assert "z(n) = " in out and "winner" in out
    for name in ("records.png", "validation.png", "residuals.png", "residuals_validation.png", "scale_search.png"):
        assert (plots / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
    code, out, err = run(args, capsys)  # resumed: nothing recomputed
    assert code == 0 and "0 computed now" in out


def test_cli_split_one_file(csv_pair, tmp_path, capsys):
    ident, _ = csv_pair
    best = tmp_path / "best.json"
    code, out, err = run(["scale-search", ident, "--split", "1000", "--input", "0", "--output", "accel",
                          "--scales", "0.5", "--method", "none", "--nz", "2", "--ne", "0", "--json", best], capsys)
    assert code == 0, err
    payload = json.loads(best.read_text())
    assert payload["n_samples"] == 1000 and payload["search"]["validation_n_samples"] == 500


@pytest.mark.parametrize("extra, message", [
    (["--split", "100"], "either --validation or --split"),
    (["--scales", "1:0.1:0.1"], "--scales"),
    (["--su", "abc"], "--su"),
    (["--select", "best"], "best"),
    (["--jobs", "0"], "--jobs"),
    (["--output", "nope"], "column 'nope' not found"),
])
def test_cli_errors_are_one_line(csv_pair, capsys, extra, message):
    ident, valid = csv_pair
    args = ["scale-search", ident, "--validation", valid, "--input", "aileron", "--output", "accel", "--method",
            "none", *extra]
    code, out, err = run(args, capsys)
    assert code == 2
    assert err.startswith("error: ") and message in err and len(err.strip().splitlines()) == 1, err


def test_cli_needs_validation_data(csv_pair, capsys):
    code, _, err = run(["scale-search", csv_pair[0], "--input", "aileron", "--output", "accel"], capsys)
    assert code == 2 and "--validation VAL or --split N" in err

"""Joint removal (issue 11 item 1) and selection validated by simulation (item 2)."""

from __future__ import annotations

import json
import math
import warnings

import numpy as np
import pandas as pd
import pytest

from narmax import Design, NarmaxRegressor, Record, parse_spec
from narmax.cli import main
from narmax.errors import DataError, ParameterError
from narmax.selection import select_structure
from narmax.selection.free_run import PathScore, choose_on_path, holdout_split, score_free_run
from narmax.systems.benchmarks import get_system
from narmax.terms import parse_terms


def collinear_design() -> Design:
    """Four nearly identical lags of a slow input, each individually insignificant, jointly very significant."""
    rng = np.random.default_rng(3)
    n = 200
    u = np.sin(2 * np.pi * np.arange(n) / 400) + 0.001 * rng.standard_normal(n)
    z = np.zeros(n)
    z[4:] = 0.5 * (u[3:-1] + u[2:-2] + u[1:-3] + u[:-4]) + 0.3 * rng.standard_normal(n - 4)
    return Design(parse_spec("terms:1;u(n-1);u(n-2);u(n-3);u(n-4)").terms, Record(u[:, None], z))


@pytest.mark.parametrize("method", ["ttest", "bootstrap"])
def test_joint_removal_keeps_a_collinear_group_that_all_destroys(method):
    design = collinear_design()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        gone = select_structure(design, method, removal="all")
    assert [design.term_names[i] for i in gone.selected] == ["1"]
    assert any("removed every term" in str(w.message) for w in caught)
    kept = select_structure(design, method)  # removal="joint" is the default
    names = [design.term_names[i] for i in kept.selected]
    assert any(n.startswith("u(n-") for n in names), names
    assert kept.info["removal"] == "joint"
    joint = [h.to_dict()["joint"] for h in kept.history if h.joint is not None]
    assert joint and joint[0]["p_value"] >= kept.info["per_term_alpha"] and joint[0]["df"][0] >= 2
    assert joint[0]["kind"] == ("bootstrap_hotelling" if method == "bootstrap" else "wald_f")


def test_joint_wald_matches_statsmodels_f_test():
    """The t-test's joint statistic of a removal is the classical F test of the removed coefficients."""
    sm = pytest.importorskip("statsmodels.api")
    design = collinear_design()
    res = select_structure(design, "ttest", covariance="ls")
    step = next(h for h in res.history if h.joint is not None)
    cols = list(range(design.p))
    x = design.matrix(None, np.array(cols))
    ols = sm.OLS(design.target, x).fit()
    restriction = np.zeros((len(step.joint["terms"]), len(cols)))
    for i, t in enumerate(step.joint["terms"]):
        restriction[i, design.term_names.index(t)] = 1.0
    ref = ols.f_test(restriction)
    assert step.joint["statistic"] == pytest.approx(float(np.squeeze(ref.fvalue)), rel=1e-6)
    assert step.joint["p_value"] == pytest.approx(float(ref.pvalue), rel=1e-6)


def test_collapse_warning_when_a_removal_loses_the_explained_variance():
    design = collinear_design()
    with warnings.catch_warnings(record=True):
        warnings.simplefilter("always")
        res = select_structure(design, "ttest", removal="all", preselect="never")
    assert any("removed every term" in w for w in res.info.warnings)
    from narmax.selection.elimination import collapse_warning

    fitter = __import__("narmax.estimation", fromlist=["SubsetFitter"]).SubsetFitter(design)
    full, const = fitter.els(list(range(design.p))), fitter.els([0])
    msg = collapse_warning("ttest", full, const, design.target, 0.05)
    assert msg is not None and "explained variance" in msg
    assert collapse_warning("ttest", full, full, design.target, 0.05) is None


def test_demo_seed_is_not_constant_only():
    from narmax.studies.demo import run_demo

    res = run_demo("unused", n=5000, seed=0, plots=False)
    assert len(res["detected_terms"]) >= 8 and res["validation_fit"]["free_run_vaf"] > 80


def test_free_run_never_chooses_a_diverging_model():
    ok = PathScore([0], 1.0, 50.0, False, np.zeros(1), "ls")
    bad = PathScore([0, 1], math.inf, -math.inf, True, np.zeros(2), "ls")
    assert choose_on_path([bad, ok]) == 1
    assert choose_on_path([bad]) is None
    # parsimony: the smallest model within 2 % of the best
    big = PathScore([0, 1, 2], 0.99, 51.0, False, np.zeros(3), "ls")
    assert choose_on_path([big, ok]) == 1
    assert choose_on_path([big, ok], parsimony=0.0) == 0
    # an unstable model's free run is flagged as diverged
    rec = Record(np.random.default_rng(0).standard_normal((300, 1)), np.random.default_rng(1).standard_normal(300))
    rmse, v, diverged = score_free_run(parse_terms(["z(n-1)", "u(n-1)"]), np.array([1.5, 1.0]), [rec], 1)
    assert diverged and rmse == math.inf
    rmse, v, diverged = score_free_run(parse_terms(["z(n-1)", "u(n-1)"]), np.array([0.5, 1.0]), [rec], 1)
    assert not diverged and np.isfinite(rmse)


def test_free_run_selection_on_a_holdout_and_on_validation_records():
    system = get_system("poly-a")
    rec, terms, _ = system.simulate(1200, None, 0)
    design = Design(parse_spec(system.default_candidates).terms, rec)
    res = select_structure(design, "bootstrap", select="free_run", holdout=0.25)
    d = res.info.details
    assert d["select"] == "free_run" and d["validation"] == "holdout" and d["holdout"] == 0.25
    assert d["path"] and all({"n_terms", "free_run_rmse", "free_run_vaf", "diverged"} <= set(p) for p in d["path"])
    chosen = d["path"][d["chosen"]]
    assert chosen["n_terms"] == res.n_terms and not chosen["diverged"]
    assert res.fit.dof == design.n_rows - res.n_terms  # re-estimated on all identification data
    assert sorted(design.term_names[i] for i in res.selected) == sorted(str(t) for t in parse_terms(terms))
    val, *_ = system.simulate(600, None, 1)
    res_v = select_structure(design, "frols", select="free_run", validation=[val])
    assert res_v.info["validation"] == "validation" and res_v.info["validation_samples"] == 600
    with pytest.raises(ParameterError, match="holdout"):
        select_structure(design, "ttest", select="free_run", holdout=1.0)
    with pytest.raises(DataError, match="validation record 1 has 3"):
        select_structure(design, "ttest", select="free_run", validation=[val.slice(0, 3)])
    with pytest.raises(ParameterError, match="select"):
        select_structure(design, "ttest", select="best")
    first, last = holdout_split(design.records, 0.25, design.max_lag)
    assert first[0].n_samples == 900 and last[0].n_samples == 300


def test_regressor_auto_select_and_bad_holdout():
    system = get_system("poly-a")
    rec, _, _ = system.simulate(1200, None, 0)
    est = NarmaxRegressor(candidates=system.default_candidates, method="ttest").fit([rec])
    assert est.selection_.info["select"] == "free_run" and est.selection_.info["select_requested"] == "auto"
    short, _, _ = system.simulate(300, None, 0)
    est = NarmaxRegressor(candidates=system.default_candidates, method="ttest").fit([short])
    assert est.selection_.info["select"] == "significance"
    with pytest.raises(ParameterError, match="holdout"):
        NarmaxRegressor(candidates=system.default_candidates, holdout=0.0).fit([rec])
    with pytest.raises(ParameterError, match="select"):
        NarmaxRegressor(candidates=system.default_candidates, select="best").fit([rec])


def run(args, capsys):
    code = main(args)
    out = capsys.readouterr()
    return code, out.out, out.err


def test_cli_select_and_holdout(tmp_path, capsys):
    system = get_system("poly-a")
    rec, _, _ = system.simulate(1200, None, 0)
    path = tmp_path / "d.csv"
    pd.DataFrame({"u": rec.u[:, 0], "z": rec.z}).to_csv(path, index=False)
    out = tmp_path / "fit.json"
    base = ["fit", str(path), "--input", "u", "--output", "z", "--candidates", system.default_candidates,
            "--method", "ttest"]
    code, stdout, err = run([*base, "--select", "free-run", "--holdout", "0.3", "--json", str(out)], capsys)
    assert code == 0, err
    res = json.loads(out.read_text())
    assert res["select"] == "free_run" and res["selection_info"]["holdout"] == 0.3
    assert res["selection_info"]["path"] and "selection by free run" in stdout
    code, _, err = run([*base, "--select", "significance", "--json", str(out)], capsys)
    assert code == 0 and json.loads(out.read_text())["select"] == "significance"
    out.unlink()
    for bad in ("1.5", "0", "nan"):
        code, _, err = run([*base, "--holdout", bad, "--json", str(out)], capsys)
        assert code == 2 and len(err.strip().splitlines()) == 1 and "holdout" in err, err
        assert not out.exists()
    short = tmp_path / "v.csv"
    pd.DataFrame({"u": rec.u[:3, 0], "z": rec.z[:3]}).to_csv(short, index=False)
    code, _, err = run([*base, "--validation", str(short), "--json", str(out)], capsys)
    assert code == 2 and len(err.strip().splitlines()) == 1 and "validation" in err, err
    assert not out.exists()


@pytest.mark.parametrize("method", ["ttest", "bootstrap", "frols", "stepwise", "none"])
def test_methods_record_their_path(method):
    system = get_system("billings")
    rec, _, _ = system.simulate(600, None, 1)
    design = Design(parse_spec(system.default_candidates).terms, rec)
    plain = select_structure(design, method)
    res = select_structure(design, method, record_path=True)
    assert plain.path == [] and res.path
    np.testing.assert_array_equal(res.selected, plain.selected)  # recording the path changes nothing
    assert sorted(int(c) for c in res.selected) in [sorted(p) for p in res.path]
    if method in ("ttest", "bootstrap"):
        # past the significance stop: one process term fewer per model, noise terms kept
        tail = res.path[-3:]
        noise = design.noise_mask
        for a, b in zip(tail, tail[1:], strict=False):
            assert set(b) < set(a) and len(a) - len(b) == 1 and not noise[list(set(a) - set(b))[0]]

"""Free-run selection by blocked cross-validation, the simulation-error check of estimator="auto", and the
validation columns of narmax fit (issue 11 follow-up)."""

from __future__ import annotations

import json
import warnings

import numpy as np
import pandas as pd
import pytest

from narmax import Design, NarmaxRegressor, Record, parse_spec
from narmax.cli import main
from narmax.errors import DataError, ParameterError
from narmax.selection import select_structure
from narmax.selection.free_run import blocked_folds
from narmax.systems.benchmarks import get_system


def output_error_record(n: int, seed: int) -> Record:
    """A linear first-order system measured with white output noise: least squares of the ARX model is
    biased (the noise enters through z(n-1)), the simulation-error estimate is not."""
    rng = np.random.default_rng(seed)
    u = rng.standard_normal(n)
    y = np.zeros(n)
    for k in range(1, n):
        y[k] = 0.9 * y[k - 1] + 0.5 * u[k - 1]
    return Record(u[:, None], y + 0.8 * rng.standard_normal(n))


def test_blocked_folds_pieces_and_lengths():
    rec = Record(np.arange(1000.0)[:, None], np.arange(1000.0))
    folds = blocked_folds([rec], 4, 3)
    assert len(folds) == 4
    for k, (train, held) in enumerate(folds):
        assert [r.n_samples for r in held] == [250]
        assert held[0].z[0] == 250 * k
        assert sum(r.n_samples for r in train) == 750
        assert len(train) == (1 if k in (0, 3) else 2)  # a middle block cuts the record in two
        assert all(250 * k not in r.z for r in train)
    two = blocked_folds([rec, rec.slice(0, 400)], 2, 3)
    assert [[r.n_samples for r in held] for _, held in two] == [[500, 200], [500, 200]]
    with pytest.raises(DataError, match="blocks"):
        blocked_folds([rec.slice(0, 16)], 4, 3)
    with pytest.raises(ParameterError, match="folds"):
        blocked_folds([rec], 1, 3)


def test_free_run_selection_cross_validates_by_default():
    system = get_system("poly-a")
    rec, terms, _ = system.simulate(1200, 20.0, 0)
    design = Design(parse_spec(system.default_candidates).terms, rec)
    res = select_structure(design, "bootstrap", select="free_run")
    d = res.info.details
    assert d["validation"] == "blocked" and d["folds"] == 4 and d["holdout"] is None
    assert d["validation_samples"] == 1200  # every sample is held out once
    chosen = d["path"][d["chosen"]]
    assert chosen["n_terms"] == res.n_terms and not chosen["diverged"]
    assert set(str(t) for t in parse_spec("terms:" + ";".join(terms)).terms) <= {
        design.term_names[i] for i in res.selected}
    three = select_structure(design, "frols", select="free_run", folds=3)
    assert three.info.details["folds"] == 3
    with pytest.raises(ParameterError, match="holdout or folds"):
        select_structure(design, "frols", select="free_run", folds=3, holdout=0.25)
    with pytest.raises(ParameterError, match="folds"):
        select_structure(design, "frols", select="significance", folds=3)


def test_auto_estimator_keeps_the_simulation_estimate_only_when_it_simulates_better():
    rec = output_error_record(2000, 1)
    spec = "poly:nu=1,nz=1,ne=0,degree=1,umin=1"
    est = NarmaxRegressor(candidates=spec, method="frols").fit([rec])
    check = est.selection_.info.details["simulation_check"]
    assert check["kept"] and check["simulation_rmse"] < check["one_step_rmse"]
    assert est.model_.estimator == "simulation"
    coef = dict(zip(est.model_.term_names, est.model_.coefficients, strict=True))
    assert abs(coef["z(n-1)"] - 0.9) < 0.05  # least squares: about 0.55 with this much output noise
    ls = NarmaxRegressor(candidates=spec, method="frols", method_options={"estimator": "els"}).fit([rec])
    assert "simulation_check" not in ls.selection_.info.details and ls.model_.estimator == "ls"
    # an equation-error record: least squares is right, the simulation estimate is not clearly better
    system = get_system("poly-a")
    eq, _, _ = system.simulate(1200, None, 0)
    est = NarmaxRegressor(candidates=system.default_candidates, method="ttest").fit([eq])
    check = est.selection_.info.details["simulation_check"]
    assert not check["kept"] and est.model_.estimator == "ls"


def run(args, capsys):
    code = main(args)
    out = capsys.readouterr()
    return code, out.out, out.err


def test_cli_validation_columns_and_folds(tmp_path, capsys):
    ident, test = output_error_record(800, 2), output_error_record(800, 3)
    path = tmp_path / "both.csv"
    pd.DataFrame({"uEst": ident.u[:, 0], "uVal": test.u[:, 0], "yEst": ident.z, "yVal": test.z}).to_csv(
        path, index=False)
    out = tmp_path / "fit.json"
    base = ["fit", str(path), "--input", "uEst", "--output", "yEst", "--candidates",
            "poly:nu=1,nz=1,ne=0,degree=1,umin=1", "--method", "frols", "--json", str(out)]
    code, stdout, err = run([*base, "--validation", str(path), "--validation-input", "uVal",
                             "--validation-output", "yVal", "--folds", "4"], capsys)
    assert code == 0, err
    res = json.loads(out.read_text())
    assert "4 cross-validation blocks" in stdout
    assert res["selection_info"]["validation"] == "blocked"
    model = NarmaxRegressor(candidates="poly:nu=1,nz=1,ne=0,degree=1,umin=1", method="frols").fit([ident]).model_
    assert res["validation_fit"]["free_run_vaf"] == pytest.approx(model.fit_metrics(test)["free_run_vaf"])
    assert res["data"]["records"][1]["role"] == "validation"
    for extra, message in ((["--validation-input", "uVal"], "give --validation"),
                           (["--validation", str(path), "--validation-input", "uVal,yVal"], "names 2 column"),
                           (["--validation", str(path), "--validation-output", "nope"], "nope"),
                           (["--folds", "4", "--holdout", "0.25"], "not both"),
                           (["--folds", "1"], "folds")):
        code, _, err = run([*base, *extra], capsys)
        assert code != 0 and message in err, (extra, err)
        assert err.strip().count("\n") == 0


def test_free_run_choice_takes_the_significance_choice_noise_terms():
    """The free run cannot judge noise terms: FROLS and stepwise on a NARMAX record used to return the process
    terms alone (least squares) from the hold-out; the chosen process structure now takes the significance
    choice's noise terms when that simulates within the parsimony tolerance."""
    system = get_system("narmax-c")
    rec, terms, _ = system.simulate(2000, None, 0)
    design = Design(parse_spec(system.default_candidates).terms, rec)
    for method in ("frols", "stepwise"):
        sig = select_structure(design, method)
        noise = {design.term_names[i] for i in sig.selected if design.noise_mask[i]}
        assert noise
        res = select_structure(design, method, select="free_run", holdout=0.25)
        kept = {design.term_names[i] for i in res.selected if design.noise_mask[i]}
        assert kept == noise, method
        assert res.fit.estimator != "ls" and res.info.details["noise_terms"] is not None


def boost_converter_record(n: int, seed: int) -> Record:
    """Averaged model of a boost converter (L = 1 mH, C = 1 mF, R = 10 Ω, 12 V in, 5 kHz sampling): output voltage
    for a duty cycle held for 5–30 samples at a time, 50 mV measurement noise."""
    rng = np.random.default_rng(seed)
    d = np.empty(n)
    k = 0
    while k < n:
        m = int(rng.integers(5, 30))
        d[k:k + m] = rng.uniform(0.2, 0.6)
        k += m
    inductance, capacitance, load, vin, h = 1e-3, 1e-3, 10.0, 12.0, 2e-5

    def f(x, dk):
        return np.array([(vin - (1 - dk) * x[1]) / inductance, ((1 - dk) * x[0] - x[1] / load) / capacitance])

    x = np.array([1.2, 15.0])
    v = np.empty(n)
    for k, dk in enumerate(d):
        v[k] = x[1]
        for _ in range(10):  # RK4, 10 steps per sample
            k1 = f(x, dk)
            k2 = f(x + h / 2 * k1, dk)
            k3 = f(x + h / 2 * k2, dk)
            k4 = f(x + h * k3, dk)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return Record(d[:, None], v + rng.normal(0, 0.05, n))


def test_noise_terms_that_do_not_predict_held_out_data_are_dropped():
    """A held input aliases products of its lags with e(n−k): FROLS' noise passes found pairs of such terms with
    large opposite coefficients (±17) whose error recursion is unstable for other input levels — the fresh
    record's one-step VAF was −1,051 % while its free run fitted 99.5 %.  The one-step check on the held-out
    blocks drops them."""
    est = NarmaxRegressor(candidates="poly:nu=4,nz=2,ne=2,degree=3")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        est.fit(boost_converter_record(1000, 1))
    check = est.selection_.info.details["noise_check"]
    assert check is not None and not check["kept"] and check["one_step_rmse"] > check["one_step_rmse_without"]
    assert not any("e(n-" in str(t) for t in est.model_.terms)
    fresh = est.model_.fit_metrics(boost_converter_record(1000, 2))
    assert fresh["one_step_vaf"] > 99.0 and fresh["free_run_vaf"] > 98.0


def test_noise_terms_of_a_narmax_system_pass_the_one_step_check():
    system = get_system("narmax-c")
    rec, _, _ = system.simulate(2000, None, 0)
    design = Design(parse_spec(system.default_candidates).terms, rec)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = select_structure(design, "bootstrap", select="free_run")
    check = res.info.details["noise_check"]
    assert check is not None and check["kept"] and check["one_step_rmse"] < check["one_step_rmse_without"]
    assert any(design.noise_mask[i] for i in res.selected)

"""The model's free run: estimated initial state, the labelled metrics, operating points, the stability report."""

from __future__ import annotations

import json

import numpy as np
import pytest

from narmax import DataError, NarmaxModel, NarmaxRegressor, ParameterError, Record, fit_result_dict
from narmax.cli import main
from narmax.metrics import BAND_FACTOR, free_run_band

LIGHT = ["z(n-1)", "z(n-2)", "u(n-1)"]
LIGHT_THETA = np.array([1.94, -0.97, 0.05])  # poles at radius 0.985


def _light_record(n: int, seed: int, noise: float = 0.05) -> Record:
    """A lightly damped linear system with output noise, started mid-oscillation."""
    rng = np.random.default_rng(seed)
    u = rng.normal(size=n)
    y = np.zeros(n)
    y[0], y[1] = 2.0, 1.9
    for k in range(2, n):
        y[k] = 1.94 * y[k - 1] - 0.97 * y[k - 2] + 0.05 * u[k - 1]
    return Record(u, y + noise * rng.normal(size=n))


def test_estimated_initial_state_removes_the_transient_of_noisy_first_samples():
    model = NarmaxModel(LIGHT, LIGHT_THETA)
    rec = _light_record(600, 0, noise=0.1)
    z = rec.z.copy()
    z[:2] += [0.5, -0.5]  # two unlucky first samples: the transient they start rings for hundreds of samples
    rec = Record(rec.u, z)
    measured = model.fit_metrics(rec, initial="measured")
    estimated = model.fit_metrics(rec)
    assert estimated["initial"] == "estimate" and measured["initial"] == "measured"
    assert estimated["skipped"] == measured["skipped"] == 2
    assert estimated["initial_samples"] == 598 and measured["initial_samples"] == 0
    assert estimated["free_run_vaf"] > measured["free_run_vaf"] + 5.0
    assert estimated["one_step_vaf"] == measured["one_step_vaf"]
    # the window bounds the samples fitted
    assert model.fit_metrics(rec, window=100)["initial_samples"] == 100
    # the default of simulate() is the measured state (a computation, not a report)
    np.testing.assert_array_equal(model.simulate(rec), model.simulate(rec, initial="measured"))
    with pytest.raises(ParameterError, match="initial must be one of measured, estimate"):
        model.simulate(rec, initial="zeros")


def test_models_without_output_lags_report_a_measured_start():
    model = NarmaxModel(["u(n-1)", "u(n-2)"], [1.0, 0.5])
    fit = model.fit_metrics(_light_record(200, 1))
    assert fit["initial"] == "measured" and fit["initial_samples"] == 0


def test_estimator_predict_and_score_use_the_estimated_state():
    rec = _light_record(800, 2, noise=0.3)
    est = NarmaxRegressor(candidates="terms:" + ";".join(LIGHT), method="none").fit([rec])
    u, z = rec.u[:, 0], rec.z
    assert est.score(u, z) >= est.score(u, z, initial="measured")
    np.testing.assert_array_equal(est.predict(u, z), est.model_.simulate(rec, initial="estimate"))
    free = est.predict(u)  # no output: the free run starts at the operating point (zero here)
    np.testing.assert_array_equal(free, est.model_.simulate(Record(u, np.zeros_like(u))))


def _tank_record(n: int, seed: int, scale: float = 1.0, offset: float = 0.0) -> Record:
    """A simulated record around a dominant operating point (input 3 ± 1, output ≈ 6), like a tank level."""
    rng = np.random.default_rng(seed)
    u = 3.0 + np.repeat(rng.uniform(-1, 1, n // 20 + 1), 20)[:n]
    y = np.zeros(n)
    y[0] = 6.0
    for k in range(1, n):
        y[k] = y[k - 1] + 0.1 * (u[k - 1] - 0.5 * np.sqrt(max(y[k - 1], 0.0)) * 1.22)
    z = y + 0.01 * rng.normal(size=n)
    return Record(scale * u, scale * z + offset)


def test_operating_point_rule_and_model_in_user_units():
    rec = _tank_record(1500, 0)
    est = NarmaxRegressor(candidates="poly:nu=2,nz=2,ne=0,degree=2,umin=1", method="frols").fit([rec])
    m = est.model_
    assert m.has_operating_point
    np.testing.assert_allclose(m.input_offsets, [rec.u.mean()])
    np.testing.assert_allclose(m.output_offset, rec.z.mean())
    assert "(deviations from u = " in m.equation() and "Operating pt" in m.summary()
    # predictions are in the user's units: the same as the model of the centred data, shifted back
    centred = NarmaxModel(m.terms, m.coefficients)
    shifted = Record(rec.u - m.input_offsets, rec.z - m.output_offset)
    np.testing.assert_allclose(m.predict(rec), centred.predict(shifted) + m.output_offset, rtol=1e-12)
    np.testing.assert_allclose(m.simulate(rec), centred.simulate(shifted) + m.output_offset, rtol=1e-12)
    again = NarmaxModel.from_json(m.to_json())
    assert again.to_dict() == m.to_dict()
    np.testing.assert_array_equal(again.simulate(rec), m.simulate(rec))
    # zero-mean data is left alone by "auto"; "none" never centres; "mean" always
    zero_mean = _light_record(500, 3)
    assert not NarmaxRegressor(candidates="terms:" + ";".join(LIGHT), method="none").fit(
        [zero_mean]).model_.has_operating_point
    none = NarmaxRegressor(candidates="poly:nu=2,nz=2,ne=0,degree=2,umin=1", method="frols", operating_point="none")
    assert not none.fit([rec]).model_.has_operating_point
    mean = NarmaxRegressor(candidates="terms:" + ";".join(LIGHT), method="none", operating_point="mean")
    assert mean.fit([zero_mean]).model_.output_offset == zero_mean.z.mean()
    with pytest.raises(ParameterError, match="'operating_point' parameter of NarmaxRegressor must be one of"):
        NarmaxRegressor(operating_point="median").fit([rec])


def test_model_files_without_operating_point_load_with_zeros():
    legacy = {"format": "narmax-model", "version": 1, "terms": ["z(n-1)", "u(n-1)"], "coefficients": [0.5, 1.0],
              "n_inputs": 1}
    model = NarmaxModel.from_dict(legacy)
    assert not model.has_operating_point and model.output_offset == 0.0
    np.testing.assert_array_equal(model.input_offsets, [0.0])
    assert "deviations" not in model.equation()


def test_stability_report():
    rec = _light_record(500, 4)
    good = NarmaxModel(LIGHT, LIGHT_THETA).stability(rec)
    assert good.bounded and good.record is None and good.sample is None and good.peak <= good.bound
    centre, bound = free_run_band(rec.z)
    assert good.bound == bound and good.centre == centre
    assert bound == pytest.approx((BAND_FACTOR + 0.5) * np.ptp(rec.z))
    bad = NarmaxModel(["z(n-1)", "u(n-1)"], [1.05, 0.1]).stability([rec.slice(0, 250), rec.slice(250)])
    assert not bad.bounded and bad.record == 0 and bad.sample > 1 and bad.peak > bad.bound
    assert "unbounded" in bad.message() and f"sample {bad.sample} of record 0" in bad.message()
    assert bad.to_dict()["bounded"] is False


def test_fit_json_reports_stability_offsets_and_the_initial_state(tmp_path):
    rec = _tank_record(1200, 5)
    est = NarmaxRegressor(candidates="poly:nu=2,nz=2,ne=0,degree=2,umin=1", method="frols").fit([rec])
    out = fit_result_dict(est, [rec], [_tank_record(600, 6)])
    assert out["stability"]["bounded"] is True
    assert out["fit"]["initial"] == "estimate" and out["validation_fit"]["initial"] == "estimate"
    assert out["output_offset"] == est.model_.output_offset
    # a fit JSON loads as the model, offsets included
    again = NarmaxModel.from_dict(json.loads(json.dumps(out)))
    np.testing.assert_allclose(again.simulate(rec), est.model_.simulate(rec), rtol=1e-12)
    measured = fit_result_dict(est, [rec], initial="measured")
    assert measured["fit"]["initial"] == "measured"


def _write_csv(path, rec: Record) -> None:
    path.write_text("u,z\n" + "\n".join(f"{float(a)!r},{float(b)!r}" for a, b in zip(rec.u[:, 0], rec.z, strict=True)))


def test_cli_fit_with_the_simulation_estimator_and_an_operating_point(tmp_path, capsys):
    csv = tmp_path / "tank.csv"
    _write_csv(csv, _tank_record(1200, 7))
    out = tmp_path / "fit.json"
    code = main(["fit", str(csv), "--input", "u", "--output", "z", "--candidates",
                 "poly:nu=2,nz=2,ne=0,degree=2,umin=1", "--method", "frols", "--estimator", "simulation",
                 "--split", "900", "--json", str(out)])
    captured = capsys.readouterr()
    assert code == 0, captured.err
    res = json.loads(out.read_text())
    assert res["els"]["estimator"] == "simulation" and res["els"]["one_step_estimator"] == "ls"
    assert res["output_offset"] != 0.0 and res["stability"]["bounded"]
    assert "deviations from u = " in captured.out and "estimated initial state" in captured.out
    code = main(["fit", str(csv), "--input", "u", "--output", "z", "--candidates", "terms:z(n-1);u(n-1)",
                 "--method", "none", "--operating-point", "none", "--json", str(out)])
    assert code == 0 and json.loads(out.read_text())["output_offset"] == 0.0
    capsys.readouterr()
    code = main(["fit", str(csv), "--input", "u", "--output", "z", "--operating-point", "median"])
    assert code != 0 and "median" in capsys.readouterr().err


def test_cli_fit_warns_about_an_unbounded_free_run(tmp_path, capsys):
    rng = np.random.default_rng(5)  # a realization whose one-step fit has z(n-1) at 1.13: the free run explodes
    n = 400
    u = rng.normal(size=n)
    z = np.zeros(n)
    for k in range(1, n):
        z[k] = 0.999 * z[k - 1] + u[k - 1]
    z = z + 3.0 * rng.normal(size=n)  # a random walk measured with noise: one-step fits it, free run drifts
    csv = tmp_path / "walk.csv"
    _write_csv(csv, Record(u, z))
    out = tmp_path / "fit.json"
    code = main(["fit", str(csv), "--input", "u", "--output", "z", "--candidates",
                 "terms:z(n-1);z(n-1)^2;u(n-1)", "--method", "none", "--operating-point", "none", "--json", str(out)])
    captured = capsys.readouterr()
    assert code == 0
    res = json.loads(out.read_text())
    assert res["stability"]["bounded"] is False and res["stability"]["sample"] > 1
    assert "warning: the model's free run on the identification input is unbounded" in captured.err
    assert any("unbounded" in w for w in res["warnings"])


def test_records_too_short_to_score_are_one_line_errors():
    model = NarmaxModel(LIGHT, LIGHT_THETA)
    rec = _light_record(100, 9)
    with pytest.raises(DataError, match="too short to score"):
        model.fit_metrics(rec.slice(0, 3))
    with pytest.raises(DataError, match="not longer than the model's lag 2"):
        model.simulate(rec.slice(0, 2), initial="estimate")
    with pytest.raises(DataError, match="before the model's largest lag"):
        model.simulate(rec, start=1)


def test_the_estimator_records_the_stability_of_its_model():
    rec = _light_record(500, 10)
    est = NarmaxRegressor(candidates="terms:" + ";".join(LIGHT), method="none").fit([rec])
    assert est.stability_.bounded and est.model_.info["stability"]["bounded"] is True
    again = NarmaxModel.from_json(est.model_.to_json())
    assert again.info["stability"] == est.stability_.to_dict()

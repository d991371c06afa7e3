"""The fitted model: one-step and free-run recursions against plain loops, JSON, reports, estimator API."""

from __future__ import annotations

import json
import math
import warnings

import numpy as np
import pytest

from narmax import DataError, NarmaxModel, NarmaxRegressor, ParameterError, Record, parse_terms, register_basis
from narmax.systems.benchmarks import get_system

TERMS = ["1", "z(n-1)", "z(n-2)^2", "u(n)", "u(n-1)*z(n-1)", "tanh[z(n-2),0.5]", "tanh[u(n-1)]",
         "e(n-1)", "u(n-2)*e(n-2)", "tanh[e(n-1),0.3]", "z(n-1)*e(n-1)"]
THETA = np.array([0.05, 0.4, -0.1, 0.7, 0.2, 0.3, -0.4, 0.3, 0.1, 0.05, 0.02])
BILLINGS = get_system("billings")


def _reference_loops(theta, u, z, basis=math.tanh):
    """Obviously-correct per-sample loops for the TERMS model."""
    n = len(z)
    start = 2
    zh = np.full(n, np.nan)
    eps = np.zeros(n)
    for k in range(start, n):
        zh[k] = (theta[0] + theta[1] * z[k - 1] + theta[2] * z[k - 2] ** 2 + theta[3] * u[k]
                 + theta[4] * u[k - 1] * z[k - 1] + theta[5] * basis(z[k - 2] / 0.5) + theta[6] * basis(u[k - 1])
                 + theta[7] * eps[k - 1] + theta[8] * u[k - 2] * eps[k - 2] + theta[9] * basis(eps[k - 1] / 0.3)
                 + theta[10] * z[k - 1] * eps[k - 1])
        eps[k] = z[k] - zh[k]
    ys = np.array(z, dtype=float)
    for k in range(start, n):
        ys[k] = (theta[0] + theta[1] * ys[k - 1] + theta[2] * ys[k - 2] ** 2 + theta[3] * u[k]
                 + theta[4] * u[k - 1] * ys[k - 1] + theta[5] * basis(ys[k - 2] / 0.5) + theta[6] * basis(u[k - 1])
                 + theta[9] * basis(0.0))
    ys[:start] = np.nan
    return zh, eps, ys


@pytest.fixture
def data():
    rng = np.random.default_rng(4)
    u = rng.uniform(-1, 1, 500)
    z = rng.normal(scale=0.5, size=500)
    return u, z


def test_one_step_and_free_run_equal_plain_loops(data):
    u, z = data
    model = NarmaxModel(TERMS, THETA)
    zh, eps, ys = _reference_loops(THETA, u, z)
    rec = Record(u, z)
    np.testing.assert_allclose(model.predict(rec), zh, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(model.prediction_errors(rec)[2:], eps[2:], rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(model.simulate(rec), ys, rtol=1e-12, atol=1e-12)


def test_user_basis_runs_in_python_fallback(data):
    u, z = data
    register_basis("mytanh", lambda x, s: np.tanh(x / s), overwrite=True)
    terms = [t.replace("tanh", "mytanh") for t in TERMS]
    model = NarmaxModel(terms, THETA)
    zh, eps, ys = _reference_loops(THETA, u, z)
    np.testing.assert_allclose(model.predict(Record(u, z)), zh, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(model.simulate(Record(u, z)), ys, rtol=1e-12, atol=1e-12)


def test_several_records_are_predicted_separately(data):
    u, z = data
    model = NarmaxModel(TERMS, THETA)
    a, b = Record(u[:200], z[:200]), Record(u[200:], z[200:])
    both = model.simulate([a, b])
    np.testing.assert_array_equal(both[:200], model.simulate(a))
    np.testing.assert_array_equal(both[200:], model.simulate(b))
    assert np.isnan(both[200]) and np.isnan(both[201])


def test_json_round_trip_is_exact(tmp_path):
    real = BILLINGS.simulate(600, None, 1)
    u, z = real.u, real.z
    est = NarmaxRegressor(candidates="terms:z(n-1);u(n-2);u(n-2)^2;e(n-1);u(n-1)*e(n-2)", method="none").fit(u, z)
    model = est.model_
    path = tmp_path / "m.json"
    model.save(path)
    again = NarmaxModel.load(path)
    assert again.to_dict() == model.to_dict()
    assert again.term_names == model.term_names
    np.testing.assert_array_equal(again.coefficients, model.coefficients)
    np.testing.assert_array_equal(again.predict(Record(u, z)), model.predict(Record(u, z)))
    assert json.loads(path.read_text())["format"] == "narmax-model"


def test_summary_equation_and_frame():
    real = BILLINGS.simulate(800, None, 2)
    u, z = real.u, real.z
    est = NarmaxRegressor(candidates="terms:z(n-1);u(n-2);u(n-2)^2;e(n-1);u(n-1)*e(n-2)", method="none").fit(u, z)
    m = est.model_
    frame = m.summary_frame()
    assert list(frame.index) == m.term_names
    assert {"coef", "std_err", "t", "p"} <= set(frame.columns)
    text = m.summary()
    assert "u(n-1)*e(n-2)" in text and "NARMAX model" in text
    eq = m.equation()
    assert eq.startswith("z(n) = ") and eq.endswith("+ e(n)") and "*u(n-2)^2" in eq
    assert "\\hat{\\theta}_{0} z(n-1)" in m.equation(latex=True, symbolic=True)


def test_estimator_protocol():
    est = NarmaxRegressor(method="none", alpha=0.1)
    assert est.get_params()["alpha"] == 0.1
    assert est.set_params(alpha=0.2) is est and est.alpha == 0.2
    with pytest.raises(ParameterError, match="invalid parameter"):
        est.set_params(bogus=1)
    with pytest.raises(ParameterError, match="not fitted"):
        est.predict(np.zeros(10))
    real = BILLINGS.simulate(600, None, 3)
    u, z = real.u, real.z
    est = NarmaxRegressor(candidates="terms:z(n-1);u(n-2);u(n-2)^2;e(n-1);u(n-1)*e(n-2)", method="none").fit(u, z)
    assert 0.8 < est.score(u, z) <= 1.0
    assert est.predict(u, z, mode="one_step").shape == (600,)
    assert hasattr(est, "model_") and hasattr(est, "selection_")


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [({"alpha": 1.5}, "alpha"), ({"alpha": 0.0}, "alpha"), ({"n_bootstrap": 0}, "n_bootstrap"),
     ({"method": "magic"}, "method"), ({"max_iter": 0}, "max_iter"), ({"forced": ["u(n-7)"]}, "not a candidate")],
)
def test_bad_estimator_parameters(kwargs, match):
    real = BILLINGS.simulate(300, None, 0)
    u, z = real.u, real.z
    with pytest.raises(ParameterError, match=match):
        NarmaxRegressor(candidates="poly:nu=2,nz=1,ne=0,degree=1", **({"method": "none"} | kwargs)).fit(u, z)


def test_bad_data():
    real = BILLINGS.simulate(300, None, 0)
    u, z = real.u, real.z
    est = NarmaxRegressor(candidates="poly:nu=2,nz=1,ne=0,degree=1", method="none")
    with pytest.raises(DataError, match="different lengths"):
        est.fit(u[:-1], z)
    bad = z.copy()
    bad[5] = np.nan
    with pytest.raises(DataError, match="non-finite"):
        est.fit(u, bad)
    with pytest.raises(DataError, match="constant"):
        est.fit(np.ones(300), z)
    with pytest.raises(DataError, match="too few samples"):
        NarmaxRegressor(candidates="poly:nu=2,nz=2,ne=0,degree=3", method="none").fit(u[:12], z[:12])


def test_model_records_its_estimator_and_interval_kind():
    real = BILLINGS.simulate(800, None, 5)
    u, z = real.u, real.z
    spec = "terms:z(n-1);u(n-2);u(n-2)^2;u(n-1);e(n-1);u(n-1)*e(n-2)"
    # the interval kinds of the methods' own choices (select="free_run" reports t intervals of its re-estimate)
    # pem_margin=0: ELS decisions throughout (by default a borderline noise term hands over to prediction error)
    t_model = NarmaxRegressor(
        candidates=spec, method="ttest", select="significance", method_options={"pem_margin": 0}
    ).fit(u, z).model_
    assert t_model.estimator == "els" and t_model.interval == "t"
    handed = NarmaxRegressor(candidates=spec, method="ttest", select="significance").fit(u, z)
    assert handed.model_.estimator == handed.selection_.fit.estimator == "pem"
    assert handed.selection_.info["pem_handover"] is True
    assert {"t", "p"} <= set(t_model.summary_frame().columns)
    assert "95% Student t" in t_model.summary() and "els" in t_model.summary()
    est = NarmaxRegressor(candidates=spec, method="bootstrap", n_bootstrap=50, select="significance").fit(u, z)
    boot = est.model_
    assert boot.interval == "bootstrap_percentile" and boot.estimator == est.selection_.fit.estimator
    frame = boot.summary_frame()
    # no Student-t p values from bootstrap standard errors: the bootstrap statistics of the selection instead
    assert "p" not in frame.columns and "t" not in frame.columns and boot.stats() is None
    np.testing.assert_array_equal(frame["asl"], est.selection_.statistics["asl"])
    np.testing.assert_array_equal(frame["boot_z"], est.selection_.statistics["boot_z"])
    np.testing.assert_array_equal(frame["std_err"], est.selection_.std_errors)
    assert "bootstrap percentile" in boot.summary()
    again = NarmaxModel.from_json(boot.to_json())
    assert again.to_dict() == boot.to_dict() and again.interval == "bootstrap_percentile"
    np.testing.assert_array_equal(again.statistics["asl"], boot.statistics["asl"])


def test_model_files_written_before_the_estimator_was_recorded_still_load():
    legacy = {"format": "narmax-model", "version": 1, "terms": ["z(n-1)", "u(n-1)"], "coefficients": [0.5, 1.0],
              "std_errors": [0.01, 0.02], "ci_low": [0.48, 0.96], "ci_high": [0.52, 1.04], "sigma2": 0.04,
              "dof": 98, "n_inputs": 1, "inputs": ["u"], "output": "z", "alpha": 0.05,
              "info": {"method": "bootstrap", "n_samples": 100}}
    model = NarmaxModel.from_dict(legacy)
    assert model.estimator is None and model.interval == "bootstrap_percentile" and model.statistics is None
    assert "p" not in model.summary_frame().columns and "unknown" in model.summary()
    legacy["info"]["method"] = "ttest"
    model = NarmaxModel.from_dict(legacy)
    assert model.interval == "t" and {"t", "p"} <= set(model.summary_frame().columns)
    assert NarmaxModel.from_dict(model.to_dict()).to_dict() == model.to_dict()


def test_one_step_figures_leave_out_the_start_up_of_the_error_recursion():
    """A noise polynomial with a root at 0.98 rings for ⌈log 1e-4 / log 0.98⌉ = 456 samples from its zero start."""
    from narmax.terms import parse_terms

    rng = np.random.default_rng(1)
    n = 4000
    u = rng.standard_normal(n)
    e = rng.standard_normal(n)
    z = np.zeros(n)
    for i in range(1, n):
        z[i] = 0.98 * z[i - 1] + u[i - 1] + e[i] - 0.98 * e[i - 1]  # output noise: C = A
    z[:50] += 40.0  # a start the zero pre-sample errors cannot know: it rings through 1/C
    terms = parse_terms(["z(n-1)", "u(n-1)", "e(n-1)"])
    model = NarmaxModel(terms, np.array([0.98, 1.0, -0.98]))
    assert model.one_step_burn_in() == 456
    pred = model.evaluate((u, z))
    fit = pred.fit()
    assert fit["one_step_skipped"] == 456
    scored = pred.one_step_scored
    assert not scored[: 1 + 456].any() and scored[1 + 456 :].all()
    from narmax.metrics import vaf

    assert fit["one_step_vaf"] == pytest.approx(vaf(z[457:], pred.one_step[457:]))
    assert fit["one_step_vaf"] > vaf(z[1:], pred.one_step[1:]) + 5.0  # the start-up did dominate
    no_noise = NarmaxModel(terms[:2], np.array([0.98, 1.0]))
    assert no_noise.one_step_burn_in() == 0 and no_noise.fit_metrics((u, z))["one_step_skipped"] == 0


def test_a_recursion_that_diverges_to_nan_scores_minus_infinity():
    # inf − inf turns a diverging recursion into NaN, and NaN marks the samples that are not scored: when the
    # one-step predictor blew up inside the error recursion's start-up (left out of the one-step figures), every
    # scored sample was NaN and the figure came out nan, with numpy warnings, instead of -inf
    rng = np.random.default_rng(0)
    u = rng.standard_normal(4000)
    z = np.convolve(u, [0.0, 1.0, 0.5])[:4000] + 0.5 * rng.standard_normal(4000)
    one = NarmaxModel(parse_terms(["u(n-1)", "e(n-1)", "e(n-1)^2", "e(n-2)^2"]), np.array([1.0, 0.99, 3.0, -3.0]))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # and no numpy RuntimeWarning on the way
        ev = one.evaluate(Record(u, z), initial="measured")
        fit = ev.fit()
    scored = ev.one_step[ev.one_step_scored]
    assert np.isnan(scored).all()  # the case: nothing finite left among the scored samples
    assert fit["one_step_vaf"] == -np.inf and fit["one_step_nrmse_fit"] == -np.inf

"""Short segments of measured records: an unstable error filter inside a Gauss–Newton fit, and a free-run choice
that does not simulate (the real-record cases skip without ../shared/data)."""

from __future__ import annotations

import warnings

import numpy as np
import pandas as pd
import pytest

from narmax import Design, NarmaxRegressor, Record, parse_spec
from narmax.estimation.pem import _Gradient, _linearisation
from narmax.selection.free_run import PathScore, _linear_parts, _simulates, has_input_term


def _fit(ident: Record, valid: Record, **options) -> NarmaxRegressor:
    est = NarmaxRegressor(**options)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        est.fit(ident, validation=valid)
    return est


def test_linearisation_rejects_an_unstable_error_filter():
    rng = np.random.default_rng(0)
    u = rng.standard_normal(200)
    rec = Record(u[:, None], np.convolve(u, [0.0, 1.0, 0.5])[:200] + 0.1 * rng.standard_normal(200))
    design = Design(parse_spec("terms:u(n-1);e(n-1);e(n-2)").terms, rec)
    cols = np.arange(3)
    grad = _Gradient(design, cols, None)
    eps = rng.standard_normal(design.n_rows)
    names = list(design.term_names)
    assert _linearisation(grad, np.array([1.0, 0.3, 0.0]), eps, names) is not None
    # C(q) = 1 + 2.5 q^-1 + 1.5 q^-2 has its roots outside the unit circle: the filtered gradient grows like 2^n,
    # its columns collapse onto that mode (finite, but numerically of rank one)
    assert _linearisation(grad, np.array([1.0, 2.5, 1.5]), eps, names) is None


def test_linear_parts_and_what_simulates():
    rec = Record(np.zeros((50, 1)), np.zeros(50))
    design = Design(parse_spec("poly:nu=1,nz=1,ne=0,degree=2").terms, rec)
    idx = {name: i for i, name in enumerate(design.term_names)}
    path = [sorted(idx[n] for n in ("1", "u(n)", "z(n-1)", "z(n-1)^2", "u(n)*z(n-1)")), [idx["z(n-1)^2"]]]
    assert _linear_parts(design, path) == [sorted(idx[n] for n in ("1", "u(n)", "z(n-1)"))]
    assert has_input_term(design, [idx["u(n)"]]) and not has_input_term(design, [idx["z(n-1)^2"]])
    autonomous = PathScore([idx["z(n-1)^2"]], 1.0, 20.0, False, np.ones(1), "els")
    driven = PathScore([idx["u(n)"]], 1.0, 20.0, False, np.ones(1), "els")
    no_better = PathScore([idx["u(n)"]], 1.0, -0.1, False, np.ones(1), "els")
    assert not _simulates(design, [autonomous], 0) and _simulates(design, [driven], 0)
    assert not _simulates(design, [no_better], 0) and not _simulates(design, [driven], None)


@pytest.mark.parametrize("start", [0, 256])
def test_tanks_256_samples_default_fits(tanks, start):
    # the prediction-error gradient exploded mid-fit (an unstable error filter whose energy stayed finite on
    # 256 samples) and the fit exited with "prediction-error gradient is rank deficient"
    ident = Record(tanks.uEst.values[start:start + 256, None], tanks.yEst.values[start:start + 256])
    valid = Record(tanks.uVal.values[:, None], tanks.yVal.values)
    est = _fit(ident, valid)
    assert est.stability_.bounded and any("u(" in str(t) for t in est.model_.terms)
    assert est.model_.fit_metrics(valid)["free_run_vaf"] > 60.0


def test_f16_300_samples_default_fits(f16):
    seg, val = f16[8192:8492], f16[-4096:]
    est = _fit(Record(seg[:, :2], seg[:, 2]), Record(val[:, :2], val[:, 2]))
    assert est.stability_.bounded
    assert est.model_.fit_metrics(Record(val[:, :2], val[:, 2]))["free_run_vaf"] > 80.0


def test_tanks_cubic_set_falls_back_to_a_linear_part(tanks):
    # every path model with an input term diverged on the validation record (cubic terms extrapolated into the
    # overflow); free-run selection returned z(n) = 0.079·z(n-1)^2, free-run VAF 0 %, exit status 0
    ident = Record(tanks.uEst.values[256:512, None], tanks.yEst.values[256:512])
    valid = Record(tanks.uVal.values[:, None], tanks.yVal.values)
    est = _fit(ident, valid, candidates="poly:nu=2,nz=2,ne=0,degree=3")
    fallback = est.selection_.info.details["fallback"]
    assert fallback["taken"] and all(t in fallback["terms"] for t in map(str, est.model_.terms))
    assert any("linear part" in w for w in est.selection_.info.warnings)
    assert est.model_.fit_metrics(valid)["free_run_vaf"] > 60.0


def test_tanks_short_record_significance_choice_that_diverges_is_replaced(tanks):
    # 256 samples: too short for held-out scoring, so select="auto" takes the significance choice — whose free run
    # diverged on the identification input itself (13 terms, exit status 0)
    ident = Record(tanks.uEst.values[512:768, None], tanks.yEst.values[512:768])
    est = NarmaxRegressor(candidates="poly:nu=2,nz=2,ne=0,degree=3")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        est.fit(ident)
    assert any("in-sample" in str(w.message) for w in caught)
    assert est.stability_.bounded and est.selection_.info.details["validation"] == "identification"
    assert est.model_.fit_metrics(ident)["free_run_vaf"] > 90.0
    plain = NarmaxRegressor(candidates="poly:nu=2,nz=2,ne=0,degree=3", select="significance")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        plain.fit(ident)
    assert not plain.stability_.bounded  # asked for explicitly: the significance choice as it is


def test_tanks_simulation_estimate_that_diverges_on_the_identification_data_is_not_kept(tanks):
    # the simulation check kept a simulation-error estimate of u(n-4), z(n-1..3) that stopped unconverged with an
    # output root of modulus 1.02: 92 % on the validation record, a free run to 2e6 on the identification input
    ident = Record(tanks.uEst.values[:, None], tanks.yEst.values)
    valid = Record(tanks.uVal.values[:, None], tanks.yVal.values)
    est = _fit(ident, valid)
    assert est.stability_.bounded and est.model_.fit_metrics(valid)["free_run_vaf"] > 85.0


def test_f16_simulation_estimator_keeps_a_usable_sensitivity(f16):
    # the Levenberg–Marquardt fit accepted a step to where the free-run sensitivity was singular and the next
    # iteration raised numpy's LinAlgError("singular matrix") out of NarmaxRegressor.fit
    seg, val = f16[9000:11000], f16[-4096:]
    valid = Record(val[:, :2], val[:, 2])
    est = _fit(Record(seg[:, :2], seg[:, 2]), valid, method_options={"estimator": "simulation"})
    assert est.stability_.bounded and est.model_.fit_metrics(valid)["free_run_vaf"] > 90.0


def test_f16_simulation_estimate_gets_a_noise_model_for_its_process_part(f16):
    # the simulation-check estimate kept the one-step noise coefficients, e(n-1) −203.5 beside tanh[e(n-1)] +203.7:
    # free-run VAF 94.5 % on the validation record, one-step VAF −inf (the error filter of large errors has a root
    # of modulus 203); the noise part is now re-fitted for the new process part
    seg, val = f16[9000:11000], f16[-4096:]
    valid = Record(val[:, :2], val[:, 2])
    est = _fit(Record(seg[:, :2], seg[:, 2]), valid, method="frols")
    assert est.selection_.fit.estimator == "simulation" and est.selection_.fit.noise_refit
    metrics = est.model_.fit_metrics(valid)
    assert metrics["free_run_vaf"] > 90.0 and metrics["one_step_vaf"] > 95.0


def test_f16_els_estimate_whose_one_step_predictor_diverges_is_named(f16):
    from narmax.selection import SelectionWarning

    seg = f16[9000:11000]
    est = NarmaxRegressor(method_options={"estimator": "els"}, select="significance")
    with pytest.warns(SelectionWarning, match=r"one-step predictor diverges for large prediction errors.*root of "
                                              r"modulus \d+"):
        est.fit(Record(seg[:, :2], seg[:, 2]))
    assert any("diverges for large prediction errors" in w for w in est.selection_.info.warnings)


@pytest.mark.parametrize("scale", [1e-3, 1e-2])
def test_f16_in_other_units_fits_with_the_linear_bases_left_out(f16, scale):
    # in kilo-units the unit-scale tanh columns are linear to a few parts in 10⁷: the default fit stopped with
    # "prediction-error gradient is rank deficient: 'tanh[e(n-2)]' is (nearly) a combination of 'e(n-2)', …"
    seg, val = scale * f16[9000:11000], scale * f16[-4096:]
    valid = Record(val[:, :2], val[:, 2])
    est = _fit(Record(seg[:, :2], seg[:, 2]), valid)
    assert est.selection_.info.details["dropped_candidates"]
    assert est.stability_.bounded and est.model_.fit_metrics(valid)["free_run_vaf"] > 90.0


def test_tanks_simulation_estimator_does_not_return_a_model_that_leaves_the_band(tanks):
    # estimator="simulation" on 1,024 samples: the simulation-error refit of u(n-4), z(n-1..3) had an output root of
    # modulus 1.02 and a free run from the measured outputs to 2·10⁶ at sample 495 of its own record
    ident = Record(tanks.uEst.to_numpy()[:1024, None], tanks.yEst.to_numpy()[:1024])
    est = NarmaxRegressor(method_options={"estimator": "simulation"})
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        est.fit(ident)
    assert est.stability_.bounded
    if est.selection_.fit.estimator != "simulation":
        assert "leaves the bounded band" in est.selection_.info.details["simulation_failed"]


def test_f16_free_run_choice_returns_the_estimate_that_was_scored(f16):
    # stepwise on 600 samples with validation data: the path's five-term model was scored at 77.8 % with the path
    # fitter's estimate, and the method's own prediction-error fit of the same terms (its input terms at zero beside a
    # noise model that predicts one step ahead without them) was returned: 1.1 % on the same record
    seg, val = f16[2000:2600], f16[-4096:]
    valid = Record(val[:, :2], val[:, 2])
    est = _fit(Record(seg[:, :2], seg[:, 2]), valid, method="stepwise")
    assert est.selection_.info.details["validation"] == "validation"
    assert est.model_.fit_metrics(valid)["free_run_vaf"] > 70.0


def test_cli_turns_a_numerical_failure_into_one_line(tmp_path, capsys, monkeypatch):
    from narmax.cli import main

    rng = np.random.default_rng(0)
    pd.DataFrame({"u": rng.standard_normal(300), "y": rng.standard_normal(300)}).to_csv(tmp_path / "d.csv", index=False)

    def broken(self, *args, **kwargs):
        raise np.linalg.LinAlgError("singular matrix")

    monkeypatch.setattr(NarmaxRegressor, "fit", broken)
    assert main(["fit", str(tmp_path / "d.csv"), "--input", "u", "--output", "y"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err == ["error: numerical failure (LinAlgError: singular matrix)"]

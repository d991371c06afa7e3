"""``narmax predict``: a saved model on new records; the same metric functions as ``fit``; one-line errors."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

import narmax
from narmax.cli import main
from narmax.metrics import nrmse_fit, vaf
from narmax.systems.benchmarks import get_system

CANDS = "poly:nu=2,nz=2,ne=2,degree=2,umin=1"


def run(args, capsys):
    code = main([str(a) for a in args])
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.fixture(scope="module")
def fitted(tmp_path_factory):
    """A model fitted by ``narmax fit --model-out`` on one record, and two fresh records of the same system."""
    tmp = tmp_path_factory.mktemp("predict")
    system = get_system("billings")
    for name, seed in (("ident", 1), ("new1", 2), ("new2", 3)):
        real = system.simulate(800 if name == "ident" else 400, None, seed)
        pd.DataFrame({"force": real.u, "accel": real.z}).to_csv(tmp / f"{name}.csv", index=False)
    code = main(["fit", str(tmp / "ident.csv"), "--input", "force", "--output", "accel", "--candidates", CANDS,
                 "--method", "ttest", "--model-out", str(tmp / "model.json"), "--json", str(tmp / "fit.json")])
    assert code == 0
    return tmp


def record(path):
    df = pd.read_csv(path)
    return narmax.Record(df["force"].to_numpy(), df["accel"].to_numpy(), input_columns=("force",),
                         output_column="accel")


def test_free_run_matches_the_model_and_fit_metrics(fitted, capsys):
    out, js, fig = fitted / "pred.csv", fitted / "m.json", fitted / "p.png"
    code, stdout, err = run(["predict", fitted / "model.json", fitted / "new1.csv", fitted / "new2.csv",
                             "--input", "force", "--output", "accel", "--out", out, "--json", js, "--plot", fig],
                            capsys)
    assert code == 0, err
    model = narmax.NarmaxModel.load(fitted / "model.json")
    recs = [record(fitted / "new1.csv"), record(fitted / "new2.csv")]
    table = pd.read_csv(out)
    assert list(table.columns) == ["record", "sample", "force", "accel", "free_run", "residual"]
    assert len(table) == 800 and set(table["record"]) == {1, 2}
    for i, r in enumerate(recs):
        part = table[table["record"] == i + 1]
        expected = model.simulate(r, initial="estimate")
        np.testing.assert_allclose(part["free_run"].to_numpy(), expected, rtol=1e-12, equal_nan=True)
        assert part["free_run"].isna().sum() == model.max_lag  # the warm-up
    result = json.loads(js.read_text())
    assert result["mode"] == "free_run" and result["initial"] == "estimate" and result["n_records"] == 2
    assert result["fit"] == pytest.approx(model.fit_metrics(recs))
    for rec, r in zip(result["records"], recs, strict=True):
        zhat = model.simulate(r, initial="estimate")
        assert rec["fit"]["free_run_vaf"] == pytest.approx(vaf(r.z, zhat))
        assert rec["fit"]["free_run_nrmse_fit"] == pytest.approx(nrmse_fit(r.z, zhat))
        ok = np.isfinite(zhat)
        assert rec["rmse"] == pytest.approx(np.sqrt(np.mean((r.z[ok] - zhat[ok]) ** 2)))
    names = [t["name"] for t in result["residual_tests"]]
    assert names == [t.name for t in model.residual_tests(recs)]
    assert "free_run_vaf" in stdout and "residual correlation tests" in stdout
    assert fig.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_one_step_and_measured_initial_state(fitted, capsys):
    out = fitted / "one.csv"
    code, _, err = run(["predict", fitted / "model.json", fitted / "new1.csv", "--input", "force", "--output",
                        "accel", "--mode", "one-step", "--out", out], capsys)
    assert code == 0, err
    model = narmax.NarmaxModel.load(fitted / "model.json")
    r = record(fitted / "new1.csv")
    np.testing.assert_allclose(pd.read_csv(out)["one_step"].to_numpy(), model.predict(r), equal_nan=True)
    code, _, err = run(["predict", fitted / "model.json", fitted / "new1.csv", "--input", "force", "--output",
                        "accel", "--initial", "measured", "--out", out], capsys)
    assert code == 0, err
    np.testing.assert_allclose(pd.read_csv(out)["free_run"].to_numpy(), model.simulate(r, initial="measured"),
                               equal_nan=True)


def test_without_output_the_free_run_starts_at_the_operating_point(fitted, capsys):
    df = pd.read_csv(fitted / "new1.csv")[["force"]]
    df.to_csv(fitted / "inputs_only.csv", index=False)
    out = fitted / "io.csv"
    code, stdout, err = run(["predict", fitted / "model.json", fitted / "inputs_only.csv", "--input", "force",
                             "--out", out], capsys)
    assert code == 0, err
    model = narmax.NarmaxModel.load(fitted / "model.json")
    u = df["force"].to_numpy()
    expected = model.simulate(narmax.Record(u, np.full(u.size, model.output_offset)), initial="measured")
    table = pd.read_csv(out)
    assert list(table.columns) == ["record", "sample", "force", "free_run"]
    np.testing.assert_allclose(table["free_run"].to_numpy(), expected, equal_nan=True)
    assert stdout == ""


def test_a_fit_json_is_a_model_too(fitted, capsys):
    out = fitted / "fromfit.csv"
    code, _, err = run(["predict", fitted / "fit.json", fitted / "new1.csv", "--input", "force", "--output", "accel",
                        "--out", out], capsys)
    assert code == 0, err
    assert pd.read_csv(out)["free_run"].notna().sum() == 400 - narmax.NarmaxModel.load(fitted / "model.json").max_lag


def test_miso_model(tmp_path, capsys):
    rng = np.random.default_rng(5)
    n = 600
    u = rng.uniform(-1, 1, (n, 2))
    z = np.zeros(n)
    for k in range(2, n):
        z[k] = 0.5 * z[k - 1] + 0.8 * u[k - 1, 0] - 0.4 * u[k - 2, 1] ** 2 + 0.02 * rng.standard_normal()
    est = narmax.NarmaxRegressor(candidates="poly:nu=2,nz=1,ne=0,degree=2,umin=1", method="ttest").fit(u, z)
    est.model_.save(tmp_path / "m.json")
    pd.DataFrame({"a": u[:, 0], "b": u[:, 1], "y": z}).to_csv(tmp_path / "d.csv", index=False)
    code, _, err = run(["predict", tmp_path / "m.json", tmp_path / "d.csv", "--input", "a,b", "--output", "y",
                        "--out", tmp_path / "p.csv", "--json", tmp_path / "p.json"], capsys)
    assert code == 0, err
    assert json.loads((tmp_path / "p.json").read_text())["fit"]["free_run_vaf"] > 95


@pytest.mark.parametrize("args, message", [
    (["--input", "force,accel", "--output", "accel"], "the model has 1 input(s) (force) but --input names 2"),
    (["--input", "force", "--mode", "one-step"], "give --output COL"),
    (["--input", "force", "--initial", "estimate"], "give --output COL"),
    (["--input", "force", "--json", "{tmp}/x.json"], "--json holds the fits to the measured output"),
    (["--input", "nope", "--output", "accel"], "nope"),
])
def test_bad_input_is_one_line_and_writes_nothing(fitted, capsys, args, message):
    out = fitted / "never.csv"
    args = [a.replace("{tmp}", str(fitted)) for a in args]
    code, stdout, err = run(["predict", fitted / "model.json", fitted / "new1.csv", *args, "--out", out], capsys)
    assert code == 2 and stdout == ""
    assert err.startswith("error: ") and err.count("\n") == 1 and message in err, err
    assert not out.exists() and not (fitted / "x.json").exists()


def test_records_shorter_than_the_largest_lag_are_refused(fitted, capsys):
    model = narmax.NarmaxModel.load(fitted / "model.json")
    pd.read_csv(fitted / "new1.csv").head(model.max_lag).to_csv(fitted / "short.csv", index=False)
    out = fitted / "never.csv"
    code, stdout, err = run(["predict", fitted / "model.json", fitted / "new1.csv", fitted / "short.csv", "--input",
                             "force", "--output", "accel", "--out", out], capsys)
    assert code == 2 and stdout == "" and err.count("\n") == 1
    assert f"short.csv' has {model.max_lag} row(s)" in err and f"largest lag), so it needs more than {model.max_lag}" \
        in err
    assert not out.exists()


def test_not_a_model_file(fitted, capsys):
    (fitted / "junk.json").write_text('{"format": "other"}')
    code, _, err = run(["predict", fitted / "junk.json", fitted / "new1.csv", "--input", "force", "--out",
                        fitted / "never.csv"], capsys)
    assert code == 2 and "not a narmax model file" in err and not (fitted / "never.csv").exists()


def test_a_diverging_prediction_is_named(tmp_path, capsys):
    # z(n) = 0.5 z(n-1) + 0.2 z(n-1)^2 + u(n-1) is bounded for small inputs and runs away for large ones
    model = narmax.NarmaxModel(narmax.parse_terms(["z(n-1)", "z(n-1)^2", "u(n-1)"]), np.array([0.5, 0.2, 1.0]))
    model.save(tmp_path / "m.json")
    rng = np.random.default_rng(0)
    for name, scale in (("small", 0.1), ("large", 3.0)):
        u = scale * rng.standard_normal(300)
        z = np.zeros(300)
        for k in range(1, 300):
            z[k] = 0.5 * z[k - 1] + u[k - 1]  # measured: the linear part only
        pd.DataFrame({"u": u, "y": z}).to_csv(tmp_path / f"{name}.csv", index=False)
    code, _, err = run(["predict", tmp_path / "m.json", tmp_path / "small.csv", tmp_path / "large.csv", "--input", "u",
                        "--output", "y", "--initial", "measured", "--out", tmp_path / "p.csv", "--json",
                        tmp_path / "p.json"], capsys)
    assert code == 0
    res = json.loads((tmp_path / "p.json").read_text())
    assert len(res["warnings"]) == 1 and "large.csv" in res["warnings"][0] and "diverges" in res["warnings"][0]
    assert err.count("warning:") == 1 and "large.csv" in err

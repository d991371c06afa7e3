"""CLI: candidates and fit (contract §3-4), one-line errors and no partial output on bad input."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from narmax.cli import main
from narmax.systems.benchmarks import get_system

CANDS = "poly:nu=2,nz=2,ne=2,degree=2,umin=1"
BILLINGS = get_system("billings")


def run(args, capsys):
    code = main(args)
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.fixture
def csv(tmp_path):
    real = BILLINGS.simulate(1500, None, 7)
    u, z = real.u, real.z
    path = tmp_path / "data.csv"
    pd.DataFrame({"force": u, "accel": z}).to_csv(path, index=False)
    return path


def test_candidates_json(tmp_path, capsys):
    out = tmp_path / "c.json"
    code, stdout, _ = run(["candidates", "additive:nu=4,nz=4,ne=4,basis=tanh", "--json", str(out)], capsys)
    assert code == 0
    payload = json.loads(out.read_text())
    assert payload["count"] == 27 == len(payload["terms"]) and payload["spec"].startswith("additive:")
    assert stdout.splitlines()[0] == "1"
    code, _, _ = run(["candidates", "poly:nu=2,nz=2,ne=2,degree=3", "--json", str(out)], capsys)
    assert json.loads(out.read_text())["count"] == 120
    code, _, _ = run(["candidates", "poly:nu=1,nz=0,ne=0,degree=1", "--inputs", "2", "--json", str(out)], capsys)
    assert json.loads(out.read_text())["terms"] == ["1", "u1(n)", "u1(n-1)", "u2(n)", "u2(n-1)"]


def test_fit_none_writes_contract_json(csv, tmp_path, capsys):
    out = tmp_path / "fit.json"
    model = tmp_path / "model.json"
    code, stdout, err = run(["fit", str(csv), "--input", "force", "--output", "accel", "--candidates",
                             "terms:z(n-1);u(n-2);u(n-2)^2;e(n-1);u(n-1)*e(n-2)", "--method", "none",
                             "--split", "1000", "--json", str(out), "--model-out", str(model)], capsys)
    assert code == 0, err
    res = json.loads(out.read_text())
    for key in ("method", "alpha", "n_bootstrap", "seed", "inputs", "output", "n_samples", "candidates", "terms",
                "coefficients", "std_errors", "ci_low", "ci_high", "fit", "validation_fit", "history", "elapsed_s"):
        assert key in res, key
    assert res["inputs"] == ["force"] and res["output"] == "accel" and res["n_samples"] == 1000
    assert set(res["fit"]) == {"one_step_vaf", "free_run_vaf", "one_step_nrmse_fit", "free_run_nrmse_fit", "initial",
                               "skipped", "initial_samples", "one_step_skipped"}
    assert res["fit"]["initial"] == "estimate" and res["fit"]["skipped"] == 2
    assert res["stability"]["bounded"] is True
    np.testing.assert_allclose(res["coefficients"], [0.5, 1.0, 0.1, 0.5, 0.1], atol=0.08)
    assert res["validation_fit"]["one_step_vaf"] > 90
    assert "z(n) =" in stdout


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--input", "nope", "--output", "accel"], "nope"),
        (["--input", "force", "--output", "accel", "--candidates", "poly:nu=2"], "missing nz"),
        (["--input", "force", "--output", "accel", "--candidates", "terms:u(n-1);u(n-1)"], "duplicate"),
        (["--input", "force", "--output", "accel", "--candidates", "terms:u(n+1)"], "malformed"),
        (["--input", "force", "--output", "accel", "--alpha", "1.5"], "alpha"),
        (["--input", "force", "--output", "accel", "--method", "guess"], "method"),
        (["--input", "force", "--output", "accel", "--candidates", "terms:u(n-1);u(n-1)^2;1;u(n-1)*u(n-1)"],
         "duplicate"),
    ],
)
def test_fit_bad_input_one_line_error_no_output(csv, tmp_path, capsys, args, message):
    out = tmp_path / "fit.json"
    code, _, err = run(["fit", str(csv), *args, "--method", "none", "--json", str(out)]
                       if "--method" not in args else ["fit", str(csv), *args, "--json", str(out)], capsys)
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and message in lines[0].lower(), err
    assert not out.exists()


def test_fit_rejects_bad_data(tmp_path, capsys):
    path = tmp_path / "bad.csv"
    real = BILLINGS.simulate(300, None, 1)
    u, z = real.u, real.z
    z[10] = np.nan
    pd.DataFrame({"u": u, "z": z}).to_csv(path, index=False)
    out = tmp_path / "o.json"
    code, _, err = run(["fit", str(path), "--input", "u", "--output", "z", "--method", "none", "--json", str(out)],
                       capsys)
    assert code == 2 and err.startswith("error: ") and not out.exists()
    const = tmp_path / "const.csv"
    pd.DataFrame({"u": np.ones(300), "z": u}).to_csv(const, index=False)
    code, _, err = run(["fit", str(const), "--input", "u", "--output", "z", "--method", "none"], capsys)
    assert code == 2 and "constant" in err
    dep = tmp_path / "dep.csv"
    pd.DataFrame({"u": u, "v": 2 * u, "z": np.roll(u, 1)}).to_csv(dep, index=False)
    code, _, err = run(["fit", str(dep), "--input", "u,v", "--output", "z", "--method", "none", "--candidates",
                        "poly:nu=1,nz=0,ne=0,degree=1"], capsys)
    assert code == 2 and "rank deficient" in err and "u2(n)" in err


def test_console_script_help_and_error():
    exe = [sys.executable, "-m", "narmax.cli"]
    ok = subprocess.run([*exe, "--help"], capture_output=True, text=True)
    assert ok.returncode == 0 and "fit" in ok.stdout
    bad = subprocess.run([*exe, "candidates", "poly:"], capture_output=True, text=True)
    assert bad.returncode == 2 and bad.stderr.startswith("error: ") and "Traceback" not in bad.stderr

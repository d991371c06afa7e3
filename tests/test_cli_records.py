"""CLI: ``narmax fit`` on several records (DATA files), header-less files, --split per file, several --validation."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

import narmax
from narmax.cli import main
from narmax.systems.benchmarks import get_system

BILLINGS = get_system("billings")
TERMS = "terms:z(n-1);u(n-2);u(n-2)^2;e(n-1);u(n-1)*e(n-2)"


def run(args, capsys):
    code = main(args)
    out = capsys.readouterr()
    return code, out.out, out.err


def _write(path, n, seed, names=("force", "accel"), header=True):
    real = BILLINGS.simulate(n, None, seed)
    pd.DataFrame({names[0]: real.u, names[1]: real.z}).to_csv(path, index=False, header=header)
    return real


@pytest.fixture
def two(tmp_path):
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    ra, rb = _write(a, 800, 3), _write(b, 600, 4)
    return a, b, ra, rb


def _one_error(err):
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), err
    return lines[0]


def test_fit_two_records_equals_the_api_on_the_list(two, tmp_path, capsys):
    a, b, ra, rb = two
    out = tmp_path / "fit.json"
    code, stdout, err = run(["fit", str(a), str(b), "--input", "force", "--output", "accel", "--candidates", TERMS,
                             "--method", "none", "--json", str(out)], capsys)
    assert code == 0, err
    res = json.loads(out.read_text())
    assert res["n_records"] == 2 and res["n_samples"] == 1400
    assert res["data"]["files"] == [str(a), str(b)] and res["data"]["validation_files"] == []
    assert [(r["file"], r["role"], r["start"], r["n_samples"]) for r in res["data"]["records"]] == [
        (str(a), "identification", 0, 800), (str(b), "identification", 0, 600)]
    records = [narmax.Record(ra.u, ra.z), narmax.Record(rb.u, rb.z)]
    est = narmax.NarmaxRegressor(candidates=TERMS, method="none").fit(records)
    np.testing.assert_allclose(res["coefficients"], est.model_.coefficients, rtol=1e-9, atol=1e-12)
    # the two-record fit is not the fit of either record alone
    alone = narmax.NarmaxRegressor(candidates=TERMS, method="none").fit(records[:1])
    assert not np.allclose(res["coefficients"], alone.model_.coefficients, rtol=1e-6)
    assert res["fit"]["skipped"] == 4  # two samples of warm-up in each record
    assert "z(n) =" in stdout


def test_split_cuts_every_file(two, tmp_path, capsys):
    a, b, _, _ = two
    out = tmp_path / "fit.json"
    code, _, err = run(["fit", str(a), str(b), "--input", "force", "--output", "accel", "--candidates", TERMS,
                        "--method", "none", "--split", "500", "--json", str(out)], capsys)
    assert code == 0, err
    res = json.loads(out.read_text())
    assert res["n_samples"] == 1000 and res["data"]["split"] == 500
    roles = [(r["file"], r["role"], r["start"], r["n_samples"]) for r in res["data"]["records"]]
    assert roles == [(str(a), "identification", 0, 500), (str(b), "identification", 0, 500),
                     (str(a), "validation", 500, 300), (str(b), "validation", 500, 100)]
    assert res["validation_fit"]["skipped"] == 4 and res["validation_fit"]["one_step_vaf"] > 90
    # a split that leaves nothing of the shorter file names it
    code, _, err = run(["fit", str(a), str(b), "--input", "force", "--output", "accel", "--candidates", TERMS,
                        "--method", "none", "--split", "700", "--json", str(out)], capsys)
    assert code == 2 and "--split 700 leaves no validation samples" in _one_error(err) and "b.csv" in err


def test_several_validation_files_and_headerless_miso(tmp_path, capsys):
    rng = np.random.default_rng(0)
    files = []
    for k, n in enumerate((700, 500, 400, 300)):
        u = rng.uniform(-1, 1, (n, 2))
        z = np.zeros(n)
        for i in range(1, n):
            z[i] = 0.5 * z[i - 1] + u[i - 1, 0] + 0.3 * u[i - 1, 1] ** 2
        z += 0.01 * rng.standard_normal(n)
        path = tmp_path / f"r{k}.txt"
        np.savetxt(path, np.column_stack([u, z]), delimiter=",")
        files.append(str(path))
    out = tmp_path / "fit.json"
    spec = "poly:nu=1,nz=1,ne=0,degree=2,umin=1"
    code, _, err = run(["fit", files[0], files[1], "--columns", "x1,x2,y", "--input", "x1,x2", "--output", "y",
                        "--candidates", spec, "--method", "frols", "--validation", files[2], "--validation",
                        files[3], "--json", str(out)], capsys)
    assert code == 0, err
    res = json.loads(out.read_text())
    assert res["inputs"] == ["x1", "x2"] and res["n_records"] == 2 and res["n_samples"] == 1200
    assert set(res["terms"]) == {"z(n-1)", "u1(n-1)", "u2(n-1)^2"}
    assert res["data"]["validation_files"] == files[2:] and res["data"]["columns"] == ["x1", "x2", "y"]
    assert res["validation_fit"]["skipped"] == 2 and res["validation_fit"]["free_run_vaf"] > 99


def test_bad_records_one_line_error_naming_the_file(two, tmp_path, capsys):
    a, b, _, _ = two
    other = tmp_path / "other.csv"
    _write(other, 300, 5, names=("u", "z"))
    short = tmp_path / "short.csv"
    pd.DataFrame({"force": [0.1, -0.2], "accel": [0.0, 0.3]}).to_csv(short, index=False)
    out = tmp_path / "fit.json"
    base = ["--input", "force", "--output", "accel", "--candidates", TERMS, "--method", "none", "--json", str(out)]
    cases = [
        ([str(a), str(other)], "column 'force' not found in '" + str(other) + "'"),
        ([str(a), str(b)] + ["--validation", str(other)], "not found in '" + str(other) + "'"),
        ([str(a), str(a)], "names the same file"),
        ([str(a), str(b), "--validation", str(b), "--validation", str(b)], "names the same file"),
        ([str(a), str(short)], f"data '{short}' has 2 sample(s)"),
        ([str(a), str(b), "--split", "100", "--validation", str(b)], "either --validation or --split"),
        ([str(a), str(tmp_path / "missing.csv")], "missing.csv"),
    ]
    for files, message in cases:
        code, stdout, err = run(["fit", *files, *base], capsys)
        assert code == 2 and message.lower() in _one_error(err).lower(), (files, err)
        assert stdout == "" and not out.exists()
    # an output that is one of the inputs (any of them) is refused
    code, _, err = run(["fit", str(a), str(b), *base[:-1], str(b)], capsys)
    assert code == 2 and "is the input DATA 2" in _one_error(err)
    # no DATA at all
    code, _, err = run(["fit", *base], capsys)
    assert code == 2 and "DATA" in err


def test_headerless_file_without_columns_and_single_file_provenance(tmp_path, capsys):
    path = tmp_path / "h.csv"
    _write(path, 500, 8, header=False)
    out = tmp_path / "fit.json"
    code, _, err = run(["fit", str(path), "--input", "force", "--output", "accel", "--candidates", TERMS,
                        "--method", "none", "--json", str(out)], capsys)
    assert code == 2 and "not found" in _one_error(err)
    code, _, err = run(["fit", str(path), "--columns", "force,accel", "--input", "force", "--output", "accel",
                        "--candidates", TERMS, "--method", "none", "--split", "400", "--json", str(out)], capsys)
    assert code == 0, err
    data = json.loads(out.read_text())["data"]
    assert data["files"] == [str(path)] and data["split"] == 400
    assert [r["role"] for r in data["records"]] == ["identification", "validation"]


def test_free_run_selection_on_several_records(two, tmp_path, capsys):
    """--select free-run scores the path on the validation part of every file (or, with --holdout, on the
    held-out end of every identification record); the JSON names the files either way."""
    a, b, _, _ = two
    out = tmp_path / "fit.json"
    base = ["fit", str(a), str(b), "--input", "force", "--output", "accel", "--candidates",
            "poly:nu=2,nz=2,ne=0,degree=2,umin=1", "--method", "frols", "--select", "free-run", "--json", str(out)]
    code, stdout, err = run([*base, "--split", "450"], capsys)
    assert code == 0, err
    res = json.loads(out.read_text())
    assert "selection by free run on the validation data" in stdout
    assert res["selection_info"]["validation"] == "validation"
    assert [r["role"] for r in res["data"]["records"]].count("validation") == 2
    assert {"u(n-2)", "z(n-1)", "u(n-2)^2"} <= set(res["terms"])
    code, stdout, err = run([*base, "--holdout", "0.3"], capsys)
    assert code == 0, err
    res = json.loads(out.read_text())
    assert "of the identification data" in stdout and res["n_records"] == 2 and "validation_fit" not in res

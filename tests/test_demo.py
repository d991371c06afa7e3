"""``narmax simulate aeroelastic`` (contract §3-4) and ``narmax demo``."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd

from narmax.cli import main
from narmax.studies.classify import classify_structure


def test_simulate_writes_data_and_truth(tmp_path, capsys):
    out, truth = tmp_path / "sim.csv", tmp_path / "truth.json"
    code = main(["simulate", "aeroelastic", "--n", "3000", "--snr-db", "15", "--seed", "4", "--out", str(out),
                 "--json", str(truth)])
    assert code == 0, capsys.readouterr().err
    df = pd.read_csv(out)
    assert list(df.columns) == ["u", "z", "y"] and len(df) == 3000
    t = json.loads(truth.read_text())
    for key in ("parameters", "fs", "continuous", "discrete", "true_terms", "true_coefficients", "snr_db", "seed"):
        assert key in t, key
    assert set(t["continuous"]) >= {"A", "B", "C", "D"} and set(t["discrete"]) >= {"num", "den"}
    assert len(t["true_terms"]) == 16 and t["seed"] == 4 and t["snr_db"] == 15
    noise = df["z"] - df["y"]
    assert abs(10 * np.log10(df["y"].var() / noise.var()) - 15) < 0.1


def test_simulate_bad_input(tmp_path, capsys):
    out = tmp_path / "x.csv"
    for args in (["--fs", "-1"], ["--n", "3"], ["--snr-db", "nan"]):
        code = main(["simulate", "aeroelastic", *args, "--out", str(out)])
        err = capsys.readouterr().err
        assert code == 2 and err.startswith("error: ") and len(err.strip().splitlines()) == 1, err
        assert not out.exists()


def test_flight_test_scenario_files(tmp_path, capsys):
    a, b = tmp_path / "id.csv", tmp_path / "val.csv"
    code = main(["simulate", "aeroelastic", "--scenario", "flight-test", "--seed", "1", "--out", str(a),
                 "--validation-out", str(b)])
    assert code == 0, capsys.readouterr().err
    assert len(pd.read_csv(a)) == 5200 == len(pd.read_csv(b))


def test_demo_runs_end_to_end(tmp_path, capsys):
    out = tmp_path / "demo"
    code = main(["demo", "--out", str(out), "--n", "3000", "--snr-db", "20", "--n-bootstrap", "40"])
    text = capsys.readouterr().out
    assert code == 0
    assert "True model (16 terms)" in text and "Verdict:" in text and "validation (fresh data)" in text
    res = json.loads((out / "demo.json").read_text())
    assert len(res["candidates"]) == 27 and len(res["true_terms"]) == 16
    verdict = classify_structure(res["detected_terms"], res["true_terms"])
    assert (res["verdict"], res["missing"], res["spurious"]) == (
        verdict.verdict, list(verdict.missing), list(verdict.spurious))
    assert f"Verdict: {res['verdict'].upper()}" in text
    assert (out / "fig2_io_slice.png").stat().st_size > 1000 and (out / "validation_free_run.png").exists()

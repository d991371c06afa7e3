"""The flight-test workflow on real data: the F-16 ground-vibration test record (skips without ../shared/data)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import narmax
from narmax.cli import main
from narmax.io import load_record, split_record

ROOT = Path(__file__).resolve().parents[1]
RESULT = ROOT / "docs" / "results" / "f16_gvt"
N_HALF = 16384
CONTRACT_KEYS = ("method", "alpha", "n_bootstrap", "seed", "inputs", "output", "n_samples", "candidates", "terms",
                 "coefficients", "std_errors", "ci_low", "ci_high", "fit", "validation_fit", "history", "elapsed_s")


@pytest.fixture
def f16_file(shared_data: Path) -> Path:
    path = shared_data / "f16_gvt" / "f-16.txt"
    if not path.is_file():
        pytest.skip("../shared/data/f16_gvt/f-16.txt is not present")
    return path


@pytest.fixture
def halves(f16_file):
    record = load_record(f16_file, ["x1", "x2"], "y", columns=["x1", "x2", "y"])
    return split_record(record, N_HALF)


def test_customary_split(halves):
    ident, valid = halves
    assert ident.n_samples == valid.n_samples == N_HALF
    assert ident.input_columns == ("x1", "x2") and ident.output_column == "y"
    # the two shaker channels are almost perfectly anti-correlated (README)
    assert np.corrcoef(ident.u.T)[0, 1] < -0.99


def test_committed_model_reproduces_its_validation_fit(halves):
    ident, valid = halves
    payload = json.loads((RESULT / "model.json").read_text())
    for key in (*CONTRACT_KEYS, "scales", "select", "ranking"):
        assert key in payload, key
    assert payload["inputs"] == ["x1", "x2"] and payload["output"] == "y"  # the data's column order
    assert payload["n_samples"] == N_HALF and len(payload["terms"]) <= 20
    model = narmax.NarmaxModel.from_dict(payload)
    fit = model.fit_metrics(valid)
    np.testing.assert_allclose(fit["free_run_vaf"], payload["validation_fit"]["free_run_vaf"], rtol=1e-9)
    np.testing.assert_allclose(model.fit_metrics(ident)["free_run_vaf"], payload["fit"]["free_run_vaf"], rtol=1e-9)
    assert fit["free_run_vaf"] >= 94.0
    assert (RESULT / "COMMAND.md").read_text().count("narmax scale-search") >= 1
    for fig in ("records.png", "validation.png", "residuals.png"):
        assert (RESULT / fig).is_file(), fig


def test_scale_search_cli_on_the_f16_record(f16_file, tmp_path, capsys):
    best = tmp_path / "best.json"
    code = main(["scale-search", str(f16_file), "--columns", "x1,x2,y", "--input", "x1,x2", "--output", "y",
                 "--split", str(N_HALF), "--nu", "2", "--nz", "3", "--ne", "0", "--su", "1.0", "--sz", "0.3,1.0",
                 "--method", "bootstrap", "--json", str(best), "--no-progress"])
    err = capsys.readouterr().err
    assert code == 0, err
    payload = json.loads(best.read_text())
    assert payload["inputs"] == ["x1", "x2"] and payload["search"]["n_models"] == 2
    assert payload["validation_fit"]["free_run_vaf"] > 93.0 and len(payload["terms"]) <= 20

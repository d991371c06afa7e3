"""Bad input refused with the library's own errors and one-line messages (issue 13, cases 6, 7 and 9): model files
validated on loading, API calls with wrong data raise DataError naming the problem, and command lines print one
``error:`` line — no banner before it, no internal names, nothing accepted that should not be."""

from __future__ import annotations

import json

import numpy as np
import pandas as pd
import pytest

import narmax
from narmax import DataError, NarmaxModel, NarmaxRegressor
from narmax.cli import main
from narmax.systems.benchmarks import get_system

# --------------------------------------------------------------------------- case 6: model files


@pytest.fixture
def model_dict():
    model = NarmaxModel(["z(n-1)", "u(n-1)"], [0.5, 1.0], std_errors=[0.1, float("nan")], sigma2=0.1, dof=10)
    return json.loads(model.to_json())


@pytest.mark.parametrize(("change", "message"), [
    ({"format": "not-a-model"}, "not a narmax model file: format 'not-a-model'"),
    ({"version": 99}, "model file version 99 is newer than this narmax reads (version 1); upgrade narmax"),
    ({"version": "1"}, "invalid version '1'"),
    ({"version": 0}, "invalid version 0"),
    ({"coefficients": [float("nan"), 1.0]}, "'coefficients' of term 'z(n-1)' is nan"),
    ({"coefficients": [0.5, float("inf")]}, "'coefficients' of term 'u(n-1)' is inf"),
    ({"coefficients": [0.5, "1.0"]}, "is '1.0', not a number"),
    ({"coefficients": [0.5]}, "2 terms but 1 entries in 'coefficients'"),
    ({"coefficients": 0.5}, "'coefficients' must be a list"),
    ({"std_errors": [0.1]}, "entries in 'std_errors'"),
    ({"terms": "z(n-1)"}, "'terms' must be a list"),
    ({"terms": ["z(n-1)", "u(n+1)"]}, "malformed"),
    ({"n_inputs": 0}, "'n_inputs' must be a positive integer"),
    ({"inputs": ["a", "b"]}, "2 input names for n_inputs = 1"),
    ({"alpha": 2}, "'alpha' must be in (0, 1)"),
    ({"dof": -1}, "'dof'"),
    ({"estimator": "magic"}, "unknown estimator 'magic'"),
    ({"interval": "wide"}, "interval must be one of"),
    ({"info": []}, "'info' must be an object"),
])
def test_model_files_are_validated(tmp_path, model_dict, change, message):
    bad = dict(model_dict, **change)
    path = tmp_path / "model.json"
    path.write_text(json.dumps(bad))  # json.dumps writes NaN/Infinity tokens, as a careless writer would
    with pytest.raises(DataError) as info:
        NarmaxModel.load(path)
    assert message in str(info.value) and str(path) in str(info.value)


def test_model_files_that_are_not_models(tmp_path, model_dict):
    cases = {"list.json": "[1, 2]", "text.json": '"model"', "bad.json": "{", "deep.json": "[" * 100_000,
             "binary.json": b"\xff\xfe\x00garbage"}
    for name, content in cases.items():
        path = tmp_path / name
        path.write_bytes(content if isinstance(content, bytes) else content.encode())
        with pytest.raises(narmax.NarmaxError) as info:
            NarmaxModel.load(path)
        assert name in str(info.value)
    with pytest.raises(narmax.NarmaxError, match="cannot read model file"):
        NarmaxModel.load(tmp_path)
    good = tmp_path / "good.json"
    good.write_text(json.dumps(model_dict))
    model = NarmaxModel.load(good)  # a NaN standard error (null or NaN in the file) is allowed
    assert np.isnan(model.std_errors[1]) and model.term_names == ["z(n-1)", "u(n-1)"]
    del model_dict["format"], model_dict["version"]  # a `narmax fit --json` file has neither
    assert NarmaxModel.from_dict(model_dict).coefficients.tolist() == [0.5, 1.0]


# --------------------------------------------------------------------------- case 7: API input errors

REAL = get_system("billings").simulate(200, None, 0)
U, Z = REAL.u, REAL.z


@pytest.mark.parametrize(("u", "z", "message"), [
    (np.array([]), np.array([]), "the input has no samples"),
    (None, Z, "the input is missing"),
    (U, None, "the output y is missing"),
    (["a"] * 200, Z, "the input must be numbers, got text such as 'a'"),
    (U, "abc", "the output must be an array of numbers, got str"),
    (U + 1j, Z, "the input is complex"),
    (U, Z.astype(complex), "the output is complex"),
    (1.0, 2.0, "got the single value 1.0"),
    ([[1, 2], [3]], [1, 2], "rows have different lengths"),
    ({"u": 1}, Z, "got dict"),
    ([object()] * 200, Z, "the input must be numbers"),
    (U[:2], Z[:2], "the data has 2 sample(s); the candidate set reaches back 2 samples"),
    (np.r_[np.nan, U[1:]], Z, "index 0, 0-based"),
])
def test_api_fit_raises_data_errors(u, z, message):
    est = NarmaxRegressor(candidates="poly:nu=2,nz=2,ne=0,degree=1", method="none")
    with pytest.raises(DataError) as info:
        est.fit(u, z)
    assert message in str(info.value)


def test_string_and_complex_coefficients_are_data_errors():
    for coefficients, message in (([0.5, "a"], "got the text 'a'"), ([0.5, 1j], "complex"), ([0.5, None], "None"),
                                  ([0.5, [1.0]], "flat list")):
        with pytest.raises(DataError, match=message):
            NarmaxModel(["z(n-1)", "u(n-1)"], coefficients)
    with pytest.raises(DataError, match="std_errors must be numbers"):
        NarmaxModel(["z(n-1)"], [0.5], std_errors=["x"])


# --------------------------------------------------------------------------- case 9: command-line messages


@pytest.fixture
def files(tmp_path):
    real = get_system("billings").simulate(600, None, 7)
    data = tmp_path / "data.csv"
    pd.DataFrame({"u": real.u, "z": real.z}).to_csv(data, index=False)
    return tmp_path, data


INTERNAL = ("NarmaxRegressor", "n_ident", "n_bootstrap", "connect_timeout", "SeedSequence", "Errno", "Traceback")


def bad_command_lines(tmp, data):
    fit = ["fit", data, "--input", "u", "--output", "z"]
    mc = ["montecarlo", "--system", "billings", "--n", "500", "--runs", "1"]
    search = ["scale-search", data, "--split", "400", "--input", "u", "--output", "z"]
    return [
        ([*mc, "--jobs", "-5"], "--jobs must be a positive integer or -1"),
        ([*mc, "--scheduler", "local:x"], "--scheduler 'local:x'"),
        ([*mc, "--n-bootstrap", "0"], "--n-bootstrap"),
        ([*mc, "--methods", "none", "--method-option", "none:bogus=1"], "unknown option(s) for method 'none': bogus"),
        ([*mc, "--out", tmp / "nodir" / "s.db"], "does not exist"),
        ([*fit, "--alpha", "1.5"], "--alpha"),
        ([*fit, "--n-bootstrap", "0"], "--n-bootstrap"),
        ([*fit, "--seed", "-1"], "--seed"),
        ([*fit, "--method", "guess"], "--method 'guess' is not a structure-detection method"),
        ([*fit, "--candidates", "terms:u(n-1);;z(n-1)"], "empty term (item 2 of 3)"),
        ([*fit, "--candidates", "terms:u(n-1);z(n-1);"], "empty term (item 3 of 3)"),
        ([*fit, "--candidates", "poly:nu=2,,nz=2,ne=0,degree=2"], "empty item 2"),
        ([*fit, "--split", "598", "--method", "none"], "the part after --split 598 has 2 sample(s)"),
        ([*search, "--method", "guess"], "--method 'guess'"),
        ([*search, "--alpha", "2"], "--alpha"),
        ([*search, "--nu", "1", "--umin", "3"], "--umin 3 is larger than --nu 1"),
        ([*search, "--scheduler", "local:0"], "--scheduler 'local:0'"),
        (["demo", "--method", "guess", "--n", "300", "--out", tmp / "demo"], "--method 'guess'"),
        (["demo", "--snr-db", "inf", "--out", tmp / "demo"], "--snr-db must be finite"),
        (["demo", "--n", "1000000000", "--out", tmp / "demo"], "would need 201.2 GiB"),
        (["simulate", "aeroelastic", "--n", "300", "--out", tmp / "s.csv", "--validation-out", tmp / "v.csv"],
         "--validation-out needs --scenario flight-test"),
        (["simulate", "aeroelastic", "--scenario", "flight-test", "--out", tmp / "s.csv", "--validation-out",
          tmp / "v.csv", "--fs", "100"], "--fs does not apply to --scenario flight-test"),
        (["simulate", "aeroelastic", "--n", "300", "--seed", "-2", "--out", tmp / "s.csv"], "--seed"),
        (["candidates", "terms:u(n-1);;z(n-1)"], "empty term"),
    ]


def test_bad_command_lines_print_one_error_line_and_nothing_else(files, capsys):
    tmp, data = files
    for args, message in bad_command_lines(tmp, data):
        code = main([str(a) for a in args])
        out = capsys.readouterr()
        lines = out.err.splitlines()
        assert code == 2, (args, out.err)
        assert out.out == "" and len(lines) == 1 and lines[0].startswith("error: "), (args, out.out, out.err)
        assert message in lines[0], (args, lines[0])
        assert not any(word in lines[0] for word in INTERNAL), (args, lines[0])
    assert sorted(p.name for p in tmp.iterdir()) == ["data.csv"]  # nothing written, no folder created


def test_no_empty_error_line(monkeypatch, capsys):
    import narmax.cli.candidates as command

    def exhausted(*args, **kwargs):
        raise MemoryError()

    monkeypatch.setattr("narmax.candidates.parse_spec", exhausted)
    assert command is not None
    code = main(["candidates", "poly:nu=1,nz=1,ne=0,degree=1"])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith("error: out of memory") and len(err.splitlines()) == 1


def test_api_scale_search_refuses_a_too_short_record_before_the_grid():
    from narmax.studies.scale_search import scale_search

    rng = np.random.default_rng(0)
    long, short = narmax.Record(rng.normal(size=300), rng.normal(size=300)), narmax.Record(U[:3], Z[:3])
    with pytest.raises(DataError, match="a validation record has 3 sample"):
        scale_search(long, short, su="0.5", sz="0.5", se="0.5", method="none", progress=False)
    with pytest.raises(DataError, match="an identification record has 3 sample"):
        scale_search(short, long, su="0.5", sz="0.5", se="0.5", method="none", progress=False)


def test_as_records_refuses_what_is_not_records():
    from narmax.data import as_records

    record = narmax.Record(U, Z)
    assert as_records(iter([record])) == [record]
    for bad in (1.0, "abc", np.zeros(3), {"u": U}):
        with pytest.raises(DataError, match="expected a Record, a list of Records or a"):
            as_records(bad)

"""Tests of narmax.io: reading tables, building records, atomic writing, the package's lazy readers."""

from __future__ import annotations

import json
import math
import os
import stat
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
import scipy.io
import scipy.signal
from hypothesis import given, settings
from hypothesis import strategies as st

from narmax.data import Record
from narmax.errors import DataError, NarmaxError, ParameterError
from narmax.io import (
    atomic_open,
    atomic_write_json,
    atomic_write_text,
    load_record,
    load_records,
    read_table,
    split_record,
    to_jsonable,
    write_table,
)


@pytest.fixture
def frame() -> pd.DataFrame:
    rng = np.random.default_rng(0)
    n = 200
    return pd.DataFrame({"u": rng.standard_normal(n), "u2": rng.uniform(-1, 1, n), "z": rng.standard_normal(n)})


# -- read_table ---------------------------------------------------------------------------------------------


def test_csv_with_header_roundtrip_exact(tmp_path: Path, frame: pd.DataFrame) -> None:
    path = tmp_path / "d.csv"
    write_table(frame, path)
    back = read_table(path)
    assert list(back.columns) == ["u", "u2", "z"]
    np.testing.assert_array_equal(back.to_numpy(), frame.to_numpy())  # full float precision


def test_csv_without_header_gets_c_names(tmp_path: Path) -> None:
    path = tmp_path / "d.csv"
    path.write_text("1.0,2.5,3\n4,5,6e-3\n7,8,9\n")
    df = read_table(path)
    assert list(df.columns) == ["c0", "c1", "c2"]
    assert df.shape == (3, 3)
    assert df.iloc[1, 2] == pytest.approx(6e-3)


def test_explicit_column_names_with_and_without_header(tmp_path: Path) -> None:
    path = tmp_path / "d.csv"
    path.write_text("1,2\n3,4\n")
    assert list(read_table(path, columns=["a", "b"]).columns) == ["a", "b"]
    path2 = tmp_path / "h.csv"
    path2.write_text("x,y\n1,2\n3,4\n")
    df = read_table(path2, columns=["a", "b"])
    assert list(df.columns) == ["a", "b"] and len(df) == 2
    with pytest.raises(DataError, match="3 column names given but .* has 2 columns"):
        read_table(path, columns=["a", "b", "c"])


def test_whitespace_text_with_comments(tmp_path: Path) -> None:
    path = tmp_path / "d.txt"
    path.write_text("% exported from MATLAB\n%\n\n  0.1   0.2\n  0.3  -0.4\n")
    df = read_table(path)
    assert list(df.columns) == ["c0", "c1"]
    np.testing.assert_allclose(df.to_numpy(), [[0.1, 0.2], [0.3, -0.4]])


def test_semicolon_decimal_comma(tmp_path: Path) -> None:
    path = tmp_path / "d.csv"
    path.write_text("u;z\n0,5;1,25\n-1,5;2\n")
    df = read_table(path)
    np.testing.assert_allclose(df.to_numpy(), [[0.5, 1.25], [-1.5, 2.0]])


def test_tab_separated_header(tmp_path: Path) -> None:
    path = tmp_path / "d.tsv"
    path.write_text("time\tu\tz\n0\t1\t2\n1\t3\t4\n")
    assert list(read_table(path).columns) == ["time", "u", "z"]


def test_parquet_roundtrip(tmp_path: Path, frame: pd.DataFrame) -> None:
    path = tmp_path / "d.parquet"
    write_table(frame, path)
    back = read_table(path)
    pd.testing.assert_frame_equal(back, frame, check_like=False)


def test_mat_vectors_matrices_and_dropped(tmp_path: Path) -> None:
    path = tmp_path / "d.mat"
    n = 50
    u = np.arange(n, dtype=float)
    y = np.sin(u)
    both = np.column_stack([u, 2 * u])
    scipy.io.savemat(path, {"u": u[None, :], "y": y[:, None], "uv": both, "fs": 100.0, "b": np.ones(5)})
    df = read_table(path)
    assert list(df.columns) == ["u", "y", "uv_0", "uv_1"]
    np.testing.assert_array_equal(df["y"], y)
    np.testing.assert_array_equal(df["uv_1"], 2 * u)
    assert df.attrs["scalars"] == {"fs": 100.0}
    assert df.attrs["dropped"] == {"b": 5}
    with pytest.raises(DataError, match="variable 'b' .* has 5 samples, not 50"):
        load_record(df, ["u"], "b")


def test_mat_v73_refused(tmp_path: Path) -> None:
    path = tmp_path / "big.mat"
    header = b"MATLAB 7.3 MAT-file, Platform: GLNXA64, Created on: Mon Jan  1 00:00:00 2024 HDF5 schema 1.00 ."
    path.write_bytes(header.ljust(116, b" ") + b"\x00" * 8 + b"\x00\x02IM" + b"\x00" * 400)
    with pytest.raises(DataError, match=r"v7\.3 \(HDF5\).*-v7"):
        read_table(path)


def test_corrupt_mat(tmp_path: Path) -> None:
    path = tmp_path / "bad.mat"
    path.write_bytes(b"not a mat file at all" * 10)
    with pytest.raises(DataError, match="bad.mat"):
        read_table(path)


def test_unknown_extension_and_missing_file(tmp_path: Path) -> None:
    path = tmp_path / "d.xlsx"
    path.write_text("x")
    with pytest.raises(DataError, match=r"unknown data file type '\.xlsx'"):
        read_table(path)
    with pytest.raises(DataError, match="does not exist"):
        read_table(tmp_path / "nope.csv")
    empty = tmp_path / "e.csv"
    empty.write_text("# only a comment\n\n")
    with pytest.raises(DataError, match="contains no data"):
        read_table(empty)


# -- load_record --------------------------------------------------------------------------------------------


def test_load_record_basic(tmp_path: Path, frame: pd.DataFrame) -> None:
    path = tmp_path / "d.csv"
    write_table(frame, path)
    rec = load_record(path, ["u", "u2"], "z", fs=50.0)
    assert isinstance(rec, Record)
    assert rec.n_inputs == 2 and rec.n_samples == 200 and rec.fs == 50.0
    assert rec.input_columns == ("u", "u2") and rec.output_column == "z"
    np.testing.assert_array_equal(rec.u[:, 1], frame["u2"])
    # comma-separated string and positional indices
    rec2 = load_record(path, "u,u2", "2")
    np.testing.assert_array_equal(rec2.u, rec.u)
    np.testing.assert_array_equal(rec2.z, rec.z)
    rec3 = load_record(frame, ["0"], 2)
    assert rec3.input_columns == ("u",) and rec3.output_column == "z"


def test_unknown_column_lists_available(frame: pd.DataFrame) -> None:
    with pytest.raises(DataError, match=r"column 'v' not found .*available columns: u, u2, z"):
        load_record(frame, ["v"], "z")
    with pytest.raises(DataError, match="available columns"):
        load_record(frame, ["u"], "7")


@pytest.mark.parametrize(("bad", "kind"), [(np.nan, "NaN"), (np.inf, r"\+inf"), (-np.inf, "-inf")])
def test_non_finite_names_column_and_row(frame: pd.DataFrame, bad: float, kind: str) -> None:
    df = frame.copy()
    df.loc[17, "z"] = bad
    df.loc[40, "z"] = bad
    with pytest.raises(DataError, match=rf"column 'z' .*contains {kind}.* in row 18 \(position 17\) .*first of 2"):
        load_record(df, ["u"], "z")
    # slicing the bad rows away is allowed; rows are reported in the numbering of the whole table (from 1)
    assert load_record(df, ["u"], "z", start=41).n_samples == 200 - 41
    with pytest.raises(DataError, match=r"row 41 \(position 40\)"):
        load_record(df, ["u"], "z", start=20)


def test_non_numeric_and_empty_cells(tmp_path: Path) -> None:
    path = tmp_path / "d.csv"
    path.write_text("u,z\n1,2\n2,oops\n3,4\n")
    with pytest.raises(DataError, match=r"column 'z' .*non-numeric value 'oops' in row 2 \(line 3 of the file\)"):
        load_record(path, ["u"], "z")
    path.write_text("u,z\n1,2\n2,\n3,4\n")
    with pytest.raises(DataError, match=r"column 'z' .*NaN.*in row 2 \(line 3 of the file\)"):
        load_record(path, ["u"], "z")


def test_constant_input_and_reused_column(frame: pd.DataFrame) -> None:
    df = frame.assign(c=3.0)
    with pytest.raises(DataError, match="input column 'c' .*is constant"):
        load_record(df, ["u", "c"], "z")
    with pytest.raises(DataError, match="both as an input and as the output"):
        load_record(df, ["u", "z"], "z")
    with pytest.raises(DataError, match="given twice"):
        load_record(df, ["u", "0"], "z")


def test_start_stop(frame: pd.DataFrame) -> None:
    rec = load_record(frame, ["u"], "z", start=10, stop=60)
    np.testing.assert_array_equal(rec.z, frame["z"].to_numpy()[10:60])
    with pytest.raises(DataError, match="selects 0 sample"):
        load_record(frame, ["u"], "z", start=150, stop=100)
    with pytest.raises(ParameterError):
        load_record(frame, ["u"], "z", start=1.5)  # type: ignore[arg-type]


def test_decimation_matches_scipy_and_removes_alias() -> None:
    n, fs, q = 4000, 1000.0, 4
    t = np.arange(n) / fs
    low = np.sin(2 * np.pi * 10 * t)
    high = np.sin(2 * np.pi * 300 * t)  # above the new Nyquist frequency (125 Hz)
    df = pd.DataFrame({"u": low + high, "z": low})
    rec = load_record(df, ["u"], "z", fs=fs, decimate=q)
    assert rec.n_samples == math.ceil(n / q) and rec.fs == fs / q
    np.testing.assert_allclose(rec.u[:, 0], scipy.signal.decimate(low + high, q, ftype="fir", zero_phase=True))
    inner = slice(50, -50)  # away from the edge transients
    assert np.max(np.abs(rec.u[inner, 0] - low[::q][inner])) < 0.02  # the 300 Hz component is gone
    np.testing.assert_allclose(rec.z[inner], low[::q][inner], atol=0.01)  # zero phase: no delay
    with pytest.raises(ParameterError, match="decimate"):
        load_record(df, ["u"], "z", decimate=0)


def test_remove_mean(frame: pd.DataFrame) -> None:
    df = frame + 5.0
    rec = load_record(df, ["u", "u2"], "z", remove_mean=True)
    np.testing.assert_allclose(rec.u.mean(axis=0), 0.0, atol=1e-12)
    assert abs(rec.z.mean()) < 1e-12
    np.testing.assert_allclose(rec.z, frame["z"] - frame["z"].mean(), atol=1e-12)


def test_time_column_gives_fs(frame: pd.DataFrame) -> None:
    df = frame.assign(t=np.arange(len(frame)) * 0.01)
    assert load_record(df, ["u"], "z", time="t").fs == pytest.approx(100.0)
    assert load_record(df, ["u"], "z", time="t", decimate=2).fs == pytest.approx(50.0)
    with pytest.raises(DataError, match="disagrees"):
        load_record(df, ["u"], "z", time="t", fs=50.0)
    df.loc[100, "t"] = df.loc[100, "t"] + 0.005
    with pytest.raises(DataError, match="not uniformly sampled"):
        load_record(df, ["u"], "z", time="t")


def test_load_records_checks_rates(tmp_path: Path, frame: pd.DataFrame) -> None:
    a, b = tmp_path / "a.csv", tmp_path / "b.csv"
    write_table(frame, a)
    write_table(frame.iloc[:100], b)
    recs = load_records([a, b], ["u"], "z", fs=10.0)
    assert [r.n_samples for r in recs] == [200, 100]
    with pytest.raises(DataError, match=r"different sampling rates: '.*a.csv' at 10 Hz, '.*b.csv' at 20 Hz"):
        load_records([str(a), str(b)], ["u"], "z", fs=[10.0, 20.0])
    with pytest.raises(DataError, match="no data files"):
        load_records([], ["u"], "z")


def test_split_record(frame: pd.DataFrame) -> None:
    rec = load_record(frame, ["u"], "z")
    ident, valid = split_record(rec, 150)
    assert ident.n_samples == 150 and valid.n_samples == 50
    np.testing.assert_array_equal(np.concatenate([ident.z, valid.z]), rec.z)
    assert split_record(rec, 0.25)[0].n_samples == 50
    for bad in (0, 200, 1.5, -3):
        with pytest.raises(ParameterError):
            split_record(rec, bad)


# -- writing -------------------------------------------------------------------------------------------------


def test_atomic_write_failure_keeps_old_file(tmp_path: Path) -> None:
    path = tmp_path / "out.json"
    atomic_write_text(path, "old\n")
    with pytest.raises(RuntimeError), atomic_open(path) as f:
        f.write("half of the new cont")
        raise RuntimeError("boom")
    assert path.read_text() == "old\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.json"]  # no temp file left behind
    with pytest.raises(TypeError):
        atomic_write_json(path, {"x": object()})
    assert path.read_text() == "old\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out.json"]


def test_atomic_write_json_strict_and_numpy(tmp_path: Path) -> None:
    path = tmp_path / "r.json"
    atomic_write_json(path, {"a": np.float32(0.5), "b": np.arange(3), "c": (np.nan, np.inf), "d": np.bool_(True)})
    text = path.read_text()
    assert "NaN" not in text and "Infinity" not in text
    assert json.loads(text) == {"a": 0.5, "b": [0, 1, 2], "c": [None, None], "d": True}


def test_atomic_write_file_mode(tmp_path: Path) -> None:
    old = os.umask(0o022)
    try:
        path = tmp_path / "new.txt"
        atomic_write_text(path, "x")
        assert stat.S_IMODE(path.stat().st_mode) == 0o644
        os.chmod(path, 0o600)
        atomic_write_text(path, "y")  # replacing keeps the existing mode
        assert stat.S_IMODE(path.stat().st_mode) == 0o600
    finally:
        os.umask(old)


def test_write_errors(tmp_path: Path, frame: pd.DataFrame) -> None:
    with pytest.raises(NarmaxError, match="does not exist"):
        atomic_write_text(tmp_path / "missing-dir" / "x.txt", "x")
    with pytest.raises(DataError, match="xlsx"):
        write_table(frame, tmp_path / "x.xlsx")


def test_to_jsonable() -> None:
    from dataclasses import dataclass

    @dataclass
    class P:
        a: np.ndarray
        b: tuple[int, ...]

    out = to_jsonable({1: P(np.eye(2), (1, 2)), "s": {3, 1}, "p": Path("/x")})
    assert out == {"1": {"a": [[1.0, 0.0], [0.0, 1.0]], "b": [1, 2]}, "s": [1, 3], "p": "/x"}
    assert math.isnan(to_jsonable(np.float64("nan")))
    assert to_jsonable(float("inf"), allow_nan=False) is None
    with pytest.raises(TypeError, match=r"value\['k'\] of type complex"):
        to_jsonable({"k": 1j})


@settings(max_examples=25, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.floats(allow_nan=False, allow_infinity=False, width=64),
            st.floats(allow_nan=False, allow_infinity=False, width=64),
        ),
        min_size=1,
        max_size=30,
    )
)
def test_csv_roundtrip_property(tmp_path_factory: pytest.TempPathFactory, rows: list[tuple[float, float]]) -> None:
    path = tmp_path_factory.mktemp("rt") / "d.csv"
    df = pd.DataFrame(rows, columns=["a", "b"])
    write_table(df, path)
    np.testing.assert_array_equal(read_table(path).to_numpy(dtype=float), df.to_numpy())


# -- the package: writers without pandas, readers on first access -------------------------------------------------

# The package root is lazy (PEP 562), so the child process measures what the io writers, the result store and the
# runner import themselves.
_PRELUDE = "import sys\n"


def _run_child(code: str) -> None:
    done = subprocess.run([sys.executable, "-c", _PRELUDE + textwrap.dedent(code)], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr


def test_writers_store_and_runner_do_not_import_pandas() -> None:
    _run_child("""
        import narmax.io, narmax.io.atomic, narmax.io.jsonable, narmax.studies.store, narmax.studies.runner
        from narmax.io import atomic_write_json, to_jsonable
        assert "pandas" not in sys.modules, "the writers, the store or the runner import pandas"
        from narmax.io import load_record  # a reader: loaded on first access, with pandas
        assert "pandas" in sys.modules and load_record.__module__ == "narmax.io.records"
    """)


def test_every_name_of_narmax_io_resolves() -> None:
    import narmax.io as nio

    for name in nio.__all__:
        assert getattr(nio, name) is not None, name
        assert name in dir(nio)
    assert nio.read_table is read_table and nio.TEXT_SUFFIXES == (".csv", ".txt", ".tsv", ".dat")
    with pytest.raises(AttributeError, match="no attribute 'nonexistent'"):
        _ = nio.nonexistent

"""Figures (paper Figs. 2, 4, 5 and the residual tests): files are written, inputs are checked."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from narmax import plots
from narmax.data import Record
from narmax.errors import DataError, ParameterError
from narmax.metrics import correlation_tests

PNG = b"\x89PNG\r\n\x1a\n"


@pytest.fixture
def signals():
    rng = np.random.default_rng(0)
    n = 3000
    t = np.arange(n) / 20.0
    u = rng.uniform(-1, 1, n)
    y = np.convolve(u, [0.5, 0.3, 0.1], mode="same")
    z = y + 0.1 * rng.standard_normal(n)
    return t, u, z, y


def test_plot_io_slice_fig2(signals, tmp_path):
    t, u, z, y = signals
    out = plots.plot_io_slice(t, u, z, y, tmp_path / "fig2.png", seconds=50)
    assert out == tmp_path / "fig2.png" and out.read_bytes()[:8] == PNG
    assert plots.plot_io_slice(t, u, z, y, tmp_path / "fig2.svg", seconds=20, start=10).read_text().startswith("<?xml")


def test_plot_measured_vs_predicted(signals, tmp_path):
    t, _, z, y = signals
    zhat = y.copy()
    zhat[:4] = np.nan  # warm-up
    out = plots.plot_measured_vs_predicted(t, z, zhat, tmp_path / "mp.pdf", vaf=97.2)
    assert out.read_bytes()[:4] == b"%PDF"


def test_plot_records_fig4_several_inputs(tmp_path):
    rng = np.random.default_rng(1)
    rec = Record(rng.standard_normal((500, 2)), rng.standard_normal(500), fs=200.0, input_columns=("x1", "x2"),
                 output_column="y")
    assert plots.plot_records(rec, tmp_path / "fig4.png").read_bytes()[:8] == PNG
    no_fs = Record(rng.standard_normal(300), rng.standard_normal(300))
    assert plots.record_time(no_fs, start=10)[0][0] == 10 and plots.record_time(no_fs)[1] == "sample"
    assert plots.record_time(rec)[1] == "time (s)"
    assert plots.plot_records(no_fs, tmp_path / "fig4b.png", title="x").exists()
    with pytest.raises(ParameterError, match="input labels"):
        plots.plot_records(rec, tmp_path / "bad.png", input_labels=["only one"])


def test_plot_validation_fig5(signals, tmp_path):
    t, _, z, y = signals
    out = plots.plot_validation(t, z, y, tmp_path / "fig5.png", seconds=10, vaf=95.0)
    assert out.read_bytes()[:8] == PNG
    assert plots.plot_validation(t, z, y, tmp_path / "fig5b.png", seconds=10, start=0.0, kind="one_step").exists()


def test_plot_residual_tests(signals, tmp_path):
    _, u, z, y = signals
    tests = correlation_tests(z - y, u, max_lag=15)
    out = plots.plot_residual_tests(tests, tmp_path / "res.png")
    assert out.read_bytes()[:8] == PNG
    with pytest.raises(ParameterError, match="no correlation tests"):
        plots.plot_residual_tests([], tmp_path / "none.png")


def test_plot_scale_search(tmp_path):
    rows = [{"su": u, "sz": z, "se": e, "validation_free_run_vaf": 90 + u + z - e}
            for u in (0.1, 0.2) for z in (0.5, 1.0) for e in (0.3, 0.6)]
    frame = pd.DataFrame(rows)
    frame.loc[0, "validation_free_run_vaf"] = -np.inf  # a diverged model
    out = plots.plot_scale_search(frame, tmp_path / "grid.png", best={"u": 0.2, "z": 1.0, "e": 0.3})
    assert out.read_bytes()[:8] == PNG
    with pytest.raises(ParameterError, match="no column"):
        plots.plot_scale_search(frame, tmp_path / "grid2.png", select="one_step")


@pytest.mark.parametrize("call, error, match", [
    (lambda t, u, z, y, p: plots.plot_io_slice(t, u[:-1], z, y, p), DataError, "samples"),
    (lambda t, u, z, y, p: plots.plot_io_slice(t, u, z, y, p, seconds=0), ParameterError, "positive"),
    (lambda t, u, z, y, p: plots.plot_io_slice(t, u, z, y, p, start=1e6), ParameterError, "fewer than 2"),
    (lambda t, u, z, y, p: plots.plot_validation(t, z, np.c_[y, y], p), DataError, "one-dimensional"),
    (lambda t, u, z, y, p: plots.plot_measured_vs_predicted(t, z, y, p.with_suffix("")), ParameterError, "suffix"),
    (lambda t, u, z, y, p: plots.plot_measured_vs_predicted(t, z, y, p.with_suffix(".xyz")), ParameterError,
     "cannot write figures"),
])
def test_bad_inputs(signals, tmp_path, call, error, match):
    t, u, z, y = signals
    with pytest.raises(error, match=match):
        call(t, u, z, y, tmp_path / "x.png")
    assert not list(tmp_path.iterdir())  # nothing half-written


def test_missing_directory_is_a_narmax_error(signals, tmp_path):
    from narmax.errors import NarmaxError

    t, u, z, y = signals
    with pytest.raises(NarmaxError, match="does not exist"):
        plots.plot_io_slice(t, u, z, y, tmp_path / "no" / "such" / "dir.png")


def test_public_functions_have_numpydoc_parameters():
    import inspect

    from narmax.studies import scale_search
    from test_docstrings import _documented_params

    for module in (plots, scale_search):
        for name in module.__all__:
            obj = getattr(module, name)
            if not (inspect.isfunction(obj) or inspect.isclass(obj)):
                continue
            doc = inspect.getdoc(obj)
            assert doc and len(doc.splitlines()[0]) > 5, name
            if inspect.isclass(obj):
                continue
            params = [p for p in inspect.signature(obj).parameters if not p.startswith("_")]
            missing = [p for p in params if p not in _documented_params(doc)]
            assert not missing, f"{module.__name__}.{name}: {missing} not documented"

"""Size limits (issue 13, cases 1 and 2): candidate sets, regressor memory and grids refused before any work,
with messages naming the count and the memory, and options / environment variables to raise them."""

from __future__ import annotations

import os
import subprocess
import sys
import time

import pandas as pd
import pytest

import narmax
from narmax.candidates import count_spec, parse_spec, polynomial_candidates, polynomial_count
from narmax.cli import main
from narmax.limits import (
    DEFAULT_LIMITS,
    LimitError,
    current_limits,
    format_size,
    override_limits,
    parse_size,
)
from narmax.studies.scale_search import parse_scales, scale_grid
from narmax.systems.benchmarks import get_system

HUGE = "poly:nu=20,nz=20,ne=20,degree=5"  # 8,936,928 terms


def cli_subprocess(args, *, timeout=60, memory_bytes=3 * 1024**3):
    """Run the command in a fresh process with an address-space limit (an unbounded request fails fast)."""
    def limit():
        import resource

        resource.setrlimit(resource.RLIMIT_AS, (memory_bytes, memory_bytes))

    return subprocess.run([sys.executable, "-m", "narmax.cli", *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, preexec_fn=limit if os.name == "posix" else None)


def run(args, capsys):
    code = main([str(a) for a in args])
    out = capsys.readouterr()
    return code, out.out, out.err


@pytest.fixture
def csv(tmp_path):
    real = get_system("billings").simulate(400, None, 3)
    path = tmp_path / "data.csv"
    pd.DataFrame({"u": real.u, "z": real.z}).to_csv(path, index=False)
    return path


# --------------------------------------------------------------------------- the limits themselves


def test_sizes_and_environment(monkeypatch):
    assert parse_size("2G") == parse_size("2GiB") == parse_size("2 gb") == 2 * 1024**3
    assert parse_size("1.5M") == 1572864 and parse_size("4096") == 4096 and parse_size(10) == 10
    for bad in ("", "2X", "-1G", "0", "G", "nan", True):
        with pytest.raises(narmax.ParameterError):
            parse_size(bad)
    assert format_size(512) == "512 B" and format_size(3 * 1024**3) == "3.0 GiB"
    assert current_limits() == DEFAULT_LIMITS
    monkeypatch.setenv("NARMAX_MAX_CANDIDATES", "50")
    monkeypatch.setenv("NARMAX_MAX_MEMORY", "1M")
    assert current_limits().max_candidates == 50 and current_limits().max_memory == 1024**2
    with override_limits(max_candidates=60, max_memory=None) as inside:
        assert inside.max_candidates == 60 and inside.max_memory == 1024**2
        with override_limits(max_grid=7):
            assert current_limits().max_candidates == 60 and current_limits().max_grid == 7
    assert current_limits().max_candidates == 50
    monkeypatch.setenv("NARMAX_MAX_GRID", "lots")
    with pytest.raises(narmax.ParameterError, match="NARMAX_MAX_GRID"):
        current_limits()
    with pytest.raises(narmax.ParameterError, match="unknown limit"):
        with override_limits(max_terms=3):
            pass


def test_candidate_count_is_refused_before_generation():
    t0 = time.perf_counter()
    with pytest.raises(LimitError) as info:
        parse_spec(HUGE)
    assert time.perf_counter() - t0 < 1.0
    message = str(info.value)
    assert "8,936,928 terms" in message and "100,000" in message and "GiB" in message
    assert "--max-candidates" in message and "NARMAX_MAX_CANDIDATES" in message
    assert count_spec(HUGE, check=False) == 8_936_928 == polynomial_count(20, 20, 20, 5)
    with pytest.raises(LimitError, match="about 10\\^"):  # a count of millions of digits is never computed
        count_spec("poly:nu=999999999999,nz=1,ne=1,degree=999999", check=False)
    with pytest.raises(LimitError, match="1,000,000,000 inputs"):
        parse_spec("poly:nu=1,nz=1,ne=0,degree=1", 10**9)
    with pytest.raises(LimitError, match="200,007 terms"):
        parse_spec("additive:nu=100000,nz=1,ne=1,basis=tanh")
    with pytest.raises(LimitError):
        polynomial_candidates(30, 30, 30, 4)
    with override_limits(max_candidates=10):
        with pytest.raises(LimitError, match="11 terms"):
            parse_spec("terms:" + ";".join(f"u(n-{k})" for k in range(1, 12)))
        assert len(parse_spec("poly:nu=1,nz=1,ne=0,degree=2")) == 10
    for spec, n_inputs in (("poly:nu=2,nz=2,ne=2,degree=3", 1), ("additive:nu=4,nz=4,ne=4,basis=tanh", 1),
                           ("poly:nu=4,nu2=2,nz=2,ne=0,degree=2,umin=1", 2), ("additive:nu=3,nz=1,ne=0,basis=tanh", 3)):
        assert count_spec(spec, n_inputs) == len(parse_spec(spec, n_inputs)), spec


def test_api_fit_refuses_before_generating_and_names_count_and_memory():
    real = get_system("billings").simulate(500, None, 1)
    t0 = time.perf_counter()
    with pytest.raises(LimitError) as info:
        narmax.NarmaxRegressor(candidates=HUGE).fit(real.u, real.z)
    assert time.perf_counter() - t0 < 1.0
    message = str(info.value)
    assert "8,936,928 terms" in message and "500 samples" in message and "33.3 GiB" in message
    with override_limits(max_memory="100K"), pytest.raises(LimitError, match="--max-memory") as info:
        narmax.NarmaxRegressor(candidates="poly:nu=2,nz=2,ne=2,degree=2", method="none").fit(real.u, real.z)
    assert "--max-candidates" not in str(info.value)  # only the exceeded limit is named


def test_cli_refuses_the_issue_command_at_once():
    t0 = time.perf_counter()
    done = cli_subprocess(["candidates", HUGE])
    assert done.returncode == 2 and done.stdout == "", done.stderr
    assert done.stderr.startswith("error: ") and "8,936,928 terms" in done.stderr
    assert time.perf_counter() - t0 < 30


def test_cli_fit_and_options(csv, capsys):
    code, out, err = run(["fit", csv, "--input", "u", "--output", "z", "--candidates", HUGE], capsys)
    assert code == 2 and out == "" and "8,936,928 terms" in err and "GiB" in err and len(err.splitlines()) == 1
    spec = "poly:nu=2,nz=2,ne=0,degree=2,umin=1"  # 15 terms
    code, _, err = run(["fit", csv, "--input", "u", "--output", "z", "--candidates", spec, "--method", "none",
                        "--max-candidates", "10"], capsys)
    assert code == 2 and "15 terms" in err and "the limit is 10 terms" in err
    code, _, err = run(["fit", csv, "--input", "u", "--output", "z", "--candidates", spec, "--method", "none",
                        "--max-memory", "10K"], capsys)
    assert code == 2 and "46.9 KiB" in err and "10.0 KiB" in err
    code, _, err = run(["candidates", spec, "--max-candidates", "10"], capsys)
    assert code == 2 and "15 terms" in err
    code, out, err = run(["candidates", spec, "--max-candidates", "15"], capsys)
    assert code == 0 and len(out.splitlines()) == 15
    code, _, err = run(["candidates", spec, "--max-candidates", "ten"], capsys)
    assert code == 2 and "--max-candidates" in err and "positive integer" in err
    assert current_limits() == DEFAULT_LIMITS  # an option holds for its own call only


# --------------------------------------------------------------------------- grids


def test_scale_grid_is_refused_before_it_is_built(csv, capsys):
    with pytest.raises(LimitError, match="1,000,000,000 points"):
        scale_grid("0.01:10:0.01", "0.01:10:0.01", "0.01:10:0.01")
    with pytest.raises(LimitError, match="more points than can be counted"):
        parse_scales("0.01:10:1e-310")
    with override_limits(max_grid=8):
        assert len(scale_grid("0.1,0.2", "0.1,0.2", "0.1,0.2")) == 8
        with pytest.raises(LimitError, match="27 points"):
            scale_grid("0.1:0.3:0.1", "0.1:0.3:0.1", "0.1:0.3:0.1")
    code, out, err = run(["scale-search", csv, "--split", "300", "--input", "u", "--output", "z",
                          "--scales", "0.1,0.2", "--max-grid", "7"], capsys)
    assert code == 2 and out == "" and err.startswith("error: the scale grid (2 x 2 x 2) has 8 points"), err
    assert len(err.splitlines()) == 1  # no banner before the error


def test_scale_search_issue_command_fails_fast_with_a_message(csv):
    done = cli_subprocess(["scale-search", csv, "--split", "300", "--input", "u", "--output", "z",
                           "--scales", "0.01:10:0.01"])
    assert done.returncode == 2 and done.stdout == ""
    assert done.stderr.strip() == ("error: the scale grid (1000 x 1000 x 1000) has 1,000,000,000 points, more than "
                                   "the limit of 100,000 (raise it with --max-grid or the environment variable "
                                   "NARMAX_MAX_GRID)")


def test_montecarlo_grids(capsys):
    base = ["montecarlo", "--system", "poly-a", "--methods", "ttest"]
    code, out, err = run([*base, "--n", "1:100000000000:1"], capsys)
    assert code == 2 and err.startswith("error: --n '1:100000000000:1' has 100,000,000,000 points"), err
    code, out, err = run([*base, "--n", "300", "--runs", "1000000"], capsys)
    assert code == 2 and "1,000,000 points" in err and "1,000,000 runs" in err and len(err.splitlines()) == 1
    code, out, err = run([*base, "--n", "300,400", "--runs", "5", "--max-grid", "9"], capsys)
    assert code == 2 and "10 points" in err
    code, out, err = run([*base, "--n", "100000000", "--runs", "1"], capsys)
    assert code == 2 and "regressor matrix" in err and "--max-memory" in err

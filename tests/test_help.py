"""Help that teaches: the candidate-spec grammar and every method in ``fit --help``; montecarlo's estimate."""

from __future__ import annotations

import re

import pytest

import narmax
from narmax.cli import main
from narmax.cli.methods import METHOD_SUMMARIES


def test_fit_help_lists_every_registered_method_and_the_grammar(capsys):
    assert main(["fit", "--help"]) == 0
    text = capsys.readouterr().out
    assert sorted(METHOD_SUMMARIES) == narmax.method_names()
    for name in narmax.method_names():
        assert re.search(rf"^\s+{re.escape(name)}\s+\S", text, re.M), name
    for head in ("poly:nu=NU,nz=NZ,ne=NE,degree=L", "additive:nu=NU,nz=NZ,ne=NE,basis=B", "terms:T1;T2;..."):
        assert head in text


def test_every_example_of_the_help_is_a_valid_spec(capsys):
    assert main(["fit", "--help"]) == 0
    text = capsys.readouterr().out
    grammar = text[text.index("Candidate specs"):text.index("Methods (--method")]
    examples = re.findall(r"e\.g\. (\S+)(?:\s+\((\d+) terms)?", grammar)
    assert len(examples) >= 4
    for spec, count in examples:
        inputs = 2 if "nu2=" in spec else 1
        terms = narmax.parse_spec(spec, inputs)
        if count:
            assert len(terms) == int(count), spec


def test_montecarlo_estimate_is_printed_for_long_studies_only(capsys, monkeypatch):
    from narmax.studies.montecarlo import estimate

    args = ["montecarlo", "--system", "poly-a", "--n", "300", "--runs", "2", "--methods", "ttest", "--no-progress"]
    assert main(args) == 0
    assert "estimated run time" not in capsys.readouterr().err
    monkeypatch.setattr(estimate, "MIN_SAMPLES", 1)
    assert main(args) == 0
    err = capsys.readouterr().err
    line = next(ln for ln in err.splitlines() if ln.startswith("estimated run time"))
    assert "for 2 realization(s) on 1 worker(s)" in line and "N = 300" in line and "--no-estimate" in line
    assert main([*args, "--no-estimate"]) == 0
    assert "estimated run time" not in capsys.readouterr().err


def test_estimate_scales_with_the_study():
    from narmax.studies.montecarlo import MonteCarloConfig
    from narmax.studies.montecarlo.estimate import (
        MIN_SAMPLES,
        estimate_run_time,
        format_duration,
        workers_for,
        worth_estimating,
    )

    config = MonteCarloConfig(system="poly-a", n=(300, 600), snr_db=(None,), runs=3, methods=("ttest",))
    guess = estimate_run_time(config, jobs=1)
    assert guess.tasks == 6 and guess.calibration_n == 300 and guess.workers == 1
    # Σ N / N_cal = 3 × (300 + 600) / 300 = 9 calibration realizations
    assert guess.seconds == pytest.approx(9 * guess.calibration_s)
    assert estimate_run_time(config, jobs=1, tasks=2).tasks == 2
    assert not worth_estimating(config)
    big = MonteCarloConfig(n=(10_000, 20_000), runs=100)
    assert worth_estimating(big) and 100 * 4 * 30_000 >= MIN_SAMPLES
    assert not worth_estimating(big, tasks=1)
    assert workers_for(1) == 1 and workers_for(-1) >= 1 and workers_for(10_000) >= 1
    assert format_duration(30) == "30 s" and format_duration(600) == "10 min" and format_duration(7200) == "2.0 h"


@pytest.mark.parametrize(("command", "has_validation"), [("fit", True), ("scale-search", True), ("predict", False),
                                                          ("report", False)])
def test_data_options_of_each_command(capsys, command, has_validation):
    """``validation=False`` drops exactly the validation group (by name, not by position)."""
    assert main([command, "--help"]) == 0
    text = capsys.readouterr().out
    for common in ("--input", "--output", "--columns", "--decimate", "--remove-mean"):
        assert common in text, (command, common)
    for name in ("--validation ", "--validation-input", "--validation-output", "--split"):
        assert (name in text) == has_validation, (command, name)

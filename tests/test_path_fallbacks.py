"""Free-run selection that the method's own path cannot serve: FROLS' forward path as a fallback, models whose
output recursion is unstable, and in-sample choices that do not come back from outside the measured range."""

from __future__ import annotations

import functools
import warnings

import numpy as np
import pytest

from narmax import Design, NarmaxRegressor, Record, parse_spec
from narmax.estimation import SubsetFitter
from narmax.selection.elimination import finish_result
from narmax.selection.free_run import _edge_starts_bounded, free_run_selection, unstable_linear_recursion
from narmax.selection.registry import get_method
from narmax.selection.results import SelectionInfo
from narmax.selection.ttest import t_test_significance
from narmax.terms import parse_terms


def _arx_record(n: int, seed: int) -> Record:
    rng = np.random.default_rng(seed)
    u = rng.standard_normal(n)
    z = np.zeros(n)
    for i in range(2, n):
        z[i] = 0.5 * z[i - 1] - 0.2 * z[i - 2] + 1.0 * u[i - 1] + 0.05 * rng.standard_normal()
    return Record(u[:, None], z)


def _autonomous_method(design: Design, cache=None, record_path: bool = False, **_options):
    """A method whose path holds output lags only (as backward elimination's did on 300 F-16 samples with one input)."""
    fitter = SubsetFitter(design, "regression")
    cols = [c for c, t in enumerate(design.terms) if t.signals == frozenset({"z"})]
    fit = fitter.els(cols)
    result = finish_result("autonomous", fitter, fit, t_test_significance(fit, 0.05, 0.05, fitter, "els"), [],
                           SelectionInfo())
    result.path = [cols[:k] for k in range(1, len(cols) + 1)]
    return result


def test_forward_path_serves_when_no_path_model_simulates():
    design = Design(parse_spec("poly:nu=2,nz=2,ne=0,degree=1").terms, _arx_record(400, 0))
    valid = [_arx_record(400, 1)]
    frols = functools.partial(get_method("frols"), alpha=0.05, n_bootstrap=0, seed=0, forced=[])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        alone = free_run_selection(design, "autonomous", _autonomous_method, {}, alpha=0.05, validation=valid,
                                   holdout=None)
        served = free_run_selection(design, "autonomous", _autonomous_method, {}, alpha=0.05, validation=valid,
                                    holdout=None, forward=frols)
    assert all(design.terms[c].signals == frozenset({"z"}) for c in alone.selected)
    assert alone.info.details["fallback"]["taken"] is False
    names = [design.term_names[c] for c in served.selected]
    assert "u(n-1)" in names, names
    fallback = served.info.details["fallback"]
    assert fallback["taken"] and fallback["forward"]["scored"] > 0
    assert any("FROLS forward path" in str(w.message) for w in caught)
    chosen = served.info.details["path"][served.info.details["chosen"]]
    assert chosen["free_run_vaf"] > 90.0


def test_unstable_linear_output_recursion_is_named():
    rec = _arx_record(100, 0)
    design = Design(parse_terms(["u(n-1)", "z(n-1)", "z(n-2)", "e(n-1)", "tanh[z(n-1)]"]), rec)
    assert not unstable_linear_recursion(design, [0, 1, 2, 3], np.array([1.0, 0.5, -0.2, 5.0]))
    # 1 − 1.2 q⁻¹ + 0.1 q⁻² has a root at 1.11; the noise term's coefficient does not enter the free run
    assert unstable_linear_recursion(design, [0, 1, 2, 3], np.array([1.0, 1.2, -0.1, 0.0]))
    # another output term: not a linear recursion (the free run judges it)
    assert not unstable_linear_recursion(design, [1, 4], np.array([1.2, -0.5]))


def test_edge_starts_find_a_model_held_in_only_within_the_range():
    u = 0.1 * np.sin(2 * np.pi * np.arange(400) / 50)
    terms = parse_terms(["u(n-1)", "z(n-1)", "tanh[z(n-1)]"])
    # 0.7 for small outputs, 2.5 once tanh saturates: an unstable equilibrium at |z| = 0.74, outside the record's
    # range (|z| <= 0.39) and inside the edge starts (half a range beyond it)
    held = np.array([1.0, 2.5, -1.8])
    stable = np.array([1.0, 0.5, 0.2])
    z = np.zeros(400)
    for i in range(1, 400):
        z[i] = held[0] * u[i - 1] + held[1] * z[i - 1] + held[2] * np.tanh(z[i - 1])
    rec = Record(u[:, None], z)
    x0 = z[:1].copy()
    assert not _edge_starts_bounded(terms, held, rec, 1, x0)
    assert _edge_starts_bounded(terms, stable, rec, 1, x0)


@pytest.mark.parametrize("with_validation", [True, False])
def test_f16_one_input_300_samples_gets_a_model_with_an_input(f16, with_validation):
    # the force input alone, 300 samples: bootstrap, t test and stepwise removed every input term early and returned
    # z(n-1), free-run VAF 0.7 % on the validation record, exit status 0; without validation data the forward path's
    # in-sample choice was then an ARX model with an output root of modulus 1.0044 (a free run to 2e6)
    seg, val = f16[:300], f16[-4096:]
    valid = Record(val[:, :1], val[:, 2])
    est = NarmaxRegressor()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        est.fit(Record(seg[:, :1], seg[:, 2]), validation=valid if with_validation else None)
    assert any(s.startswith("u") for t in est.model_.terms for s in t.signals)
    assert est.model_.stability([valid]).bounded
    assert est.model_.fit_metrics(valid)["free_run_vaf"] > 60.0


def test_f16_voltage_input_600_samples_in_sample_choice_comes_back_from_the_edge(f16):
    # the voltage input alone, 600 samples, no validation data: the in-sample choice (21 terms, 72 % on its own
    # record) had output lags with a root of modulus 2.6 held in by tanh[z(n-k)] terms; on the validation record its
    # free run diverged at sample 22
    seg, val = f16[:600], f16[-4096:]
    valid = Record(val[:, 1:2], val[:, 2])
    est = NarmaxRegressor()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        est.fit(Record(seg[:, 1:2], seg[:, 2]))
    assert est.model_.stability([valid]).bounded
    assert est.model_.fit_metrics(valid)["free_run_vaf"] > 60.0


def test_edge_check_drives_the_model_with_a_wider_input(monkeypatch):
    import narmax.selection.free_run as free_run

    terms = parse_terms(["u(n-1)", "z(n-1)", "u(n-1)*z(n-1)"])
    u = np.where((np.arange(400) // 100) % 2 == 0, 0.2, 0.0)  # a square wave held for 100 samples
    for gain, expected in ((2.5, False), (1.0, True)):
        # the output pole is 0.4 + gain·u: 0.9 at u = 0.2, 1.025 once the input is stretched to 0.25
        theta = np.array([1.0, 0.4, gain])
        z = np.zeros(400)
        for i in range(1, 400):
            z[i] = theta[0] * u[i - 1] + theta[1] * z[i - 1] + theta[2] * u[i - 1] * z[i - 1]
        rec = Record(u[:, None], z)
        assert _edge_starts_bounded(terms, theta, rec, 1, z[:1].copy()) is expected
    monkeypatch.setattr(free_run, "INPUT_STRETCH", 0)
    assert _edge_starts_bounded(terms, np.array([1.0, 0.4, 2.5]), rec, 1, z[:1].copy())  # the edge starts come back


@pytest.mark.parametrize("degree, start", [(2, 0), (3, 0)])
def test_tanks_300_samples_without_validation_does_not_extrapolate_into_divergence(tanks, degree, start):
    # no validation data, 300 samples: the degree-2 set's significance choice simulated the segment better than the
    # in-sample choice and diverged on the validation record (-inf); the degree-3 set's choice gave -306 %.  The
    # significance choice now gives way when it does not come back from the edge starts or a 1.5x wider input
    ident = Record(tanks.uEst.values[start:start + 300, None], tanks.yEst.values[start:start + 300])
    valid = Record(tanks.uVal.values[:, None], tanks.yVal.values)
    est = NarmaxRegressor(candidates=f"poly:nu=2,nz=2,ne=0,degree={degree}")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        est.fit(ident)
    assert est.model_.stability([valid]).bounded
    assert est.model_.fit_metrics(valid)["free_run_vaf"] > 60.0

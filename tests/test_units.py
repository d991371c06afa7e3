"""Unit invariance: the same record in volts, millivolts and with an added offset gives the same model."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from narmax import NarmaxRegressor, Record, lstsq_qr
from narmax.systems.benchmarks import get_system

POLY = "poly:nu=2,nz=2,ne=0,degree=3,umin=1"


def _variants(ident: Record, valid: Record, offset: tuple[float, float]) -> dict[str, tuple[Record, Record]]:
    def conv(r: Record, scale: float, cu: float, cz: float) -> Record:
        return Record(scale * r.u + cu, scale * r.z + cz)

    return {
        "V": (ident, valid),
        "mV": (conv(ident, 1e3, 0.0, 0.0), conv(valid, 1e3, 0.0, 0.0)),
        "uV": (conv(ident, 1e-6, 0.0, 0.0), conv(valid, 1e-6, 0.0, 0.0)),
        "V+offset": (conv(ident, 1.0, *offset), conv(valid, 1.0, *offset)),
    }


def _check_invariant(ident: Record, valid: Record, method: str, spec: str, offset=(5.0, -3.0),
                     centred: bool = True) -> None:
    models = {}
    for name, (e, v) in _variants(ident, valid, offset).items():
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            est = NarmaxRegressor(candidates=spec, method=method).fit([e])
        models[name] = (est.model_, est.model_.fit_metrics([v]))
    ref, ref_fit = models["V"]
    assert ref.has_operating_point == centred
    for name, (m, fit) in models.items():
        assert m.term_names == ref.term_names, name
        for key in ("free_run_vaf", "one_step_vaf", "free_run_nrmse_fit"):
            assert fit[key] == pytest.approx(ref_fit[key], rel=1e-7, abs=1e-7), (name, key)
    # the coefficients are in the user's units: a term of degree d in the signals scales with s^(1 - d)
    for name, scale in (("mV", 1e3), ("uV", 1e-6)):
        m = models[name][0]
        degree = np.array([t.degree for t in m.terms])
        np.testing.assert_allclose(m.coefficients, ref.coefficients * scale ** (1 - degree), rtol=1e-6)
        np.testing.assert_allclose(m.output_offset, ref.output_offset * scale, rtol=1e-12)
    shifted = models["V+offset"][0]
    np.testing.assert_allclose(shifted.coefficients, ref.coefficients, rtol=1e-6, atol=1e-12)
    np.testing.assert_allclose(shifted.output_offset, ref.output_offset + offset[1], rtol=1e-12)


@pytest.mark.parametrize("method", ["ttest", "frols", "bootstrap"])
def test_cascaded_tanks_in_volts_millivolts_and_with_an_offset(shared_data, method):
    import pandas as pd

    df = pd.read_csv(shared_data / "cascaded_tanks" / "dataBenchmark.csv")
    ident = Record(df["uEst"].to_numpy(), df["yEst"].to_numpy())
    valid = Record(df["uVal"].to_numpy(), df["yVal"].to_numpy())
    _check_invariant(ident, valid, method, POLY)


def _tank(n: int, seed: int) -> Record:
    rng = np.random.default_rng(seed)
    u = 3.0 + np.repeat(rng.uniform(-1, 1, n // 20 + 1), 20)[:n]
    y = np.zeros(n)
    y[0] = 6.0
    for k in range(1, n):
        y[k] = y[k - 1] + 0.1 * (u[k - 1] - 0.61 * np.sqrt(max(y[k - 1], 0.0)))
    return Record(u, y + 0.01 * rng.normal(size=n))


@pytest.mark.parametrize("method", ["ttest", "stepwise"])
def test_simulated_record_around_an_operating_point(method):
    _check_invariant(_tank(1500, 1), _tank(800, 2), method, POLY)


def test_zero_mean_record_with_noise_terms_is_scale_invariant_and_not_centred():
    rec = get_system("billings").simulate(2000, None, 3).record
    ident, valid = rec.slice(0, 1500), rec.slice(1500)
    models = {}
    for name, scale in (("V", 1.0), ("mV", 1e3)):
        est = NarmaxRegressor(candidates="poly:nu=2,nz=2,ne=2,degree=2,umin=1", method="ttest").fit(
            [Record(scale * ident.u, scale * ident.z)])
        models[name] = (est.model_, est.model_.fit_metrics([Record(scale * valid.u, scale * valid.z)]))
    (a, fa), (b, fb) = models["V"], models["mV"]
    assert not a.has_operating_point and a.term_names == b.term_names
    assert fa["one_step_vaf"] == pytest.approx(fb["one_step_vaf"], rel=1e-8)
    assert fa["free_run_vaf"] == pytest.approx(fb["free_run_vaf"], rel=1e-8)


def test_rank_test_does_not_depend_on_column_units():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(500, 4))
    y = x @ np.array([1.0, -2.0, 0.5, 3.0]) + 0.1 * rng.normal(size=500)
    scales = np.array([1e-9, 1.0, 1e6, 1e12])
    a = lstsq_qr(x, y)
    b = lstsq_qr(x * scales, y)
    np.testing.assert_allclose(b.theta * scales, a.theta, rtol=1e-9)
    np.testing.assert_allclose(b.residuals, a.residuals, rtol=1e-8, atol=1e-12)


def _small_arx(scale: float, n: int = 1500, seed: int = 7) -> Record:
    """y(n) = 0.6 y(n−1) + u(n−1) + 0.3 tanh[u(n−2)] with noise, in units where the signals are ≈ ``scale``."""
    rng = np.random.default_rng(seed)
    u = rng.uniform(-1, 1, n)
    y = np.zeros(n)
    for k in range(2, n):
        y[k] = 0.6 * y[k - 1] + u[k - 1] + 0.3 * np.tanh(u[k - 2])
    return Record(scale * u, scale * (y + 0.05 * rng.normal(size=n)))


def test_a_basis_that_is_linear_at_the_signal_scale_is_left_out_with_a_warning():
    """Unit scales in the signal's units: at amplitude 10⁻⁴, tanh[x] = x to a few parts in 10⁹, the additive set is
    rank deficient, and the fit used to stop with that error (exit status 2 in the CLI).  The candidates that are
    numerical combinations of others are left out, named in a warning and in the selection's details."""
    from narmax.selection import SelectionWarning

    rec = _small_arx(1e-4)
    est = NarmaxRegressor(candidates="additive:nu=2,nz=2,ne=2,basis=tanh", select="significance")
    with pytest.warns(SelectionWarning, match=r"candidate\(s\) left out as numerical combinations") as rec_w:
        est.fit(rec)
    dropped = est.selection_.info.details["dropped_candidates"]
    assert "tanh[u(n-1)]" in dropped and "tanh[e(n-1)]" in dropped
    assert all(t.startswith("tanh[") for t in dropped)
    assert any("left out" in w for w in est.selection_.info.warnings)
    assert not any(str(t).startswith("tanh[") and "u(n-1)" in str(t) for t in est.model_.terms)
    assert {"z(n-1)", "u(n-1)"} <= set(est.model_.term_names)
    assert est.model_.coefficient("z(n-1)") == pytest.approx(0.6, abs=0.05)
    assert est.stability_.bounded and any("tanh[u(n-1)]" in str(w.message) for w in rec_w)


def test_redundant_candidates_are_found_in_candidate_order():
    from narmax import Design, Term
    from narmax.estimation.redundancy import redundant_candidates

    rec = _small_arx(1e-4, n=600)
    names = ["u(n-1)", "z(n-1)", "tanh[u(n-1)]", "tanh[u(n-1),1e-4]", "e(n-1)", "tanh[e(n-1)]"]
    design = Design([Term.parse(t) for t in names], [rec])
    found = redundant_candidates(design)
    assert [design.term_names[r.column] for r in found] == ["tanh[u(n-1)]", "tanh[e(n-1)]"]
    assert found[0].partners == [0] and found[0].residual < 1e-7
    # at unit amplitude every candidate has a direction of its own
    big = Design([Term.parse(t) for t in names], [_small_arx(1.0, n=600)])
    assert redundant_candidates(big) == []

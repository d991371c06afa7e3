"""Least squares, ELS and parameter statistics, pinned against statsmodels and a known NARMAX system."""

from __future__ import annotations

import numpy as np
import pytest
import statsmodels.api as sm

from narmax import (
    Design,
    ELSDivergenceError,
    ELSResult,
    ParameterError,
    RankDeficientError,
    Record,
    extended_least_squares,
    lstsq_qr,
)
from narmax.candidates import parse_spec
from narmax.estimation import PEMResult, parameter_stats
from narmax.systems.benchmarks import get_system
from narmax.terms import parse_terms

BILLINGS = get_system("billings")
# the true terms with z(n-1) first and the process terms before the noise terms (the LS checks index them)
BILLINGS_TERMS = ["z(n-1)", "u(n-2)", "u(n-2)^2", "e(n-1)", "u(n-1)*e(n-2)"]
BILLINGS_THETA = np.array([dict(zip(*BILLINGS.truth(), strict=True))[t] for t in BILLINGS_TERMS])


def test_ols_statistics_equal_statsmodels():
    rng = np.random.default_rng(1)
    u = rng.uniform(-1, 1, 600)
    z = np.zeros(600)
    for k in range(2, 600):
        z[k] = 0.3 * z[k - 1] + 0.8 * u[k - 1] - 0.2 * u[k - 2] ** 2 + 0.05 * rng.normal()
    design = Design(parse_spec("poly:nu=2,nz=2,ne=0,degree=2,umin=1").terms, Record(u, z))
    psi = design.matrix()
    fit = lstsq_qr(psi, design.target, design.term_names)
    st = parameter_stats(fit.theta, fit.covariance(), fit.dof, alpha=0.05)
    ref = sm.OLS(design.target, psi).fit()
    np.testing.assert_allclose(fit.theta, ref.params, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(st.std_errors, ref.bse, rtol=1e-8)
    np.testing.assert_allclose(st.t_values, ref.tvalues, rtol=1e-8)
    np.testing.assert_allclose(st.p_values, ref.pvalues, rtol=1e-6, atol=1e-300)
    ci = ref.conf_int(alpha=0.05)
    np.testing.assert_allclose(st.ci_low, ci[:, 0], rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(st.ci_high, ci[:, 1], rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(fit.sigma2, ref.scale, rtol=1e-10)
    assert fit.dof == ref.df_resid


def test_els_removes_least_squares_bias():
    """Billings' example, N = 2,000, 12 realizations: ELS unbiased and within 3 standard errors, LS biased.

    The ELS standard error of z(n-1) is optimistic (the pseudo-linear regression ignores that the
    noise regressors are themselves estimated; measured spread of its z-score ~1.4), so a few
    single realizations may sit just beyond 3 SE; the test allows one in twelve.
    """
    terms = parse_terms(BILLINGS_TERMS)
    els_z, ls_z = [], []
    for seed in range(12):
        design = Design(terms, BILLINGS.simulate(2000, None, seed).record)
        els = extended_least_squares(design)
        assert els.converged and els.iterations > 1
        se = np.sqrt(np.diag(els.covariance()))
        els_z.append((els.theta - BILLINGS_THETA) / se)
        ls = lstsq_qr(design.matrix(None, [0, 1, 2]), design.target)
        ls_z.append((ls.theta - BILLINGS_THETA[:3]) / np.sqrt(np.diag(ls.covariance())))
    els_z, ls_z = np.array(els_z), np.array(ls_z)
    within = np.all(np.abs(els_z) < 3, axis=1)
    assert within.sum() >= 11, els_z
    assert np.all(np.abs(els_z.mean(axis=0)) < 1.0), els_z.mean(axis=0)
    # LS puts z(n-1) several standard errors too high on average (it is correlated with e(n-1))
    assert ls_z[:, 0].mean() > 2.5, ls_z[:, 0]
    assert np.sum(np.abs(ls_z[:, 0]) > 3) >= 4


def test_els_records_iterations_and_convergence():
    design = Design(parse_terms(BILLINGS_TERMS), BILLINGS.simulate(800, None, 3).record)
    res = extended_least_squares(design, max_iter=2, warn=False)
    assert res.iterations == 2 and not res.converged and len(res.changes) == 2
    with pytest.warns(UserWarning, match="did not converge"):
        extended_least_squares(design, max_iter=1)
    full = extended_least_squares(design, tol=1e-8)
    assert full.converged and full.changes[-1] < 1e-8


def test_rank_deficient_names_dependent_terms():
    rng = np.random.default_rng(0)
    u = rng.normal(size=300)
    z = rng.normal(size=300)
    design = Design(parse_terms(["1", "u(n-1)", "u(n-1)^2"]), Record(np.ones(300) * 2.0, z))
    with pytest.raises(RankDeficientError, match="linear combination of") as info:
        extended_least_squares(design)
    # with u constant all three columns are proportional: one independent column; the QR pivots on the
    # equilibrated columns (all of norm 1: units do not decide), keeps the first, 1, and names the first
    # dependent column through it, listing every dependent one
    msg = str(info.value)
    assert "(1 of 3 independent columns)" in msg, msg
    assert set(info.value.dependent_terms) == {"u(n-1)", "1"}
    assert "dependent columns: 'u(n-1)', 'u(n-1)^2'" in msg, msg
    design = Design(parse_terms(["u(n-1)", "u(n-2)", "z(n-1)"]), Record(np.column_stack([u]), z))
    psi = design.matrix()
    psi[:, 2] = 2 * psi[:, 0] - psi[:, 1]
    with pytest.raises(RankDeficientError) as info:
        lstsq_qr(psi, design.target, design.term_names)
    msg = str(info.value)
    assert all(name in msg for name in ("u(n-1)", "u(n-2)", "z(n-1)")), msg


def test_els_divergence_is_reported():
    rng = np.random.default_rng(0)
    n = 400
    z = rng.normal(size=n) * 1e-3
    z[::7] = 50.0  # spikes the cubic noise term amplifies without bound
    design = Design(parse_terms(["e(n-1)^3", "e(n-1)^2", "z(n-1)"]), Record(rng.normal(size=n), z))
    with pytest.raises(ELSDivergenceError, match="diverged"):
        extended_least_squares(design, max_iter=200, warn=False, residuals="recursive")
    # the pseudo-linear form cannot blow up (its residual energy is bounded by the output's) but does not converge
    res = extended_least_squares(design, max_iter=20, warn=False)
    assert not res.converged


def test_recursive_and_regression_residuals_reach_the_same_fixed_point():
    design = Design(parse_terms(BILLINGS_TERMS), BILLINGS.simulate(1500, None, 5).record)
    a = extended_least_squares(design, tol=1e-10, max_iter=200)
    b = extended_least_squares(design, tol=1e-10, max_iter=200, residuals="recursive")
    np.testing.assert_allclose(a.theta, b.theta, rtol=1e-6)
    assert b.iterations < a.iterations


def test_multi_record_rows_never_cross_boundaries():
    rng = np.random.default_rng(0)
    a = Record(rng.normal(size=50), rng.normal(size=50))
    b = Record(rng.normal(size=40), rng.normal(size=40))
    d = Design(parse_terms(["u(n-2)", "z(n-1)"]), [a, b])
    psi = d.matrix()
    assert d.n_rows == 48 + 38
    np.testing.assert_array_equal(psi[:48, 0], a.u[:48, 0])
    np.testing.assert_array_equal(psi[48:, 0], b.u[:38, 0])
    np.testing.assert_array_equal(psi[48:, 1], b.z[1:39])
    np.testing.assert_array_equal(d.target[48:], b.z[2:])


def test_pem_recovers_aeroelastic_truth_where_els_oscillates():
    """Output noise on a lightly damped system breaks the SPR condition ELS needs; Gauss-Newton PEM does not."""
    from narmax.systems.aeroelastic import paper_preset

    system = paper_preset()
    sim = system.simulate(10000, snr_db=20.0, seed=3)
    truth = system.narmax_truth()
    design = Design(parse_terms(truth.terms), sim.to_record())
    with pytest.warns(UserWarning, match="stalled"):
        els = extended_least_squares(design, max_iter=100)
    assert not els.converged and els.iterations < 40  # stopped on stagnation, not at the limit
    assert els.estimator == "els"
    pem = extended_least_squares(design, estimator="pem")
    assert isinstance(pem, PEMResult) and pem.estimator == "pem" and pem.converged and pem.excluded_rows > 0
    assert pem.iterations == els.iterations and pem.pem_iterations >= 1  # ELS first, then Gauss-Newton
    z = (pem.theta - truth.coefficients) / pem.bse
    assert np.all(np.abs(z) < 4), z
    z_els = (els.theta - truth.coefficients) / np.sqrt(np.diag(els.covariance()))
    assert np.max(np.abs(z_els)) > 10
    # "auto": ELS stalls within its 4-iteration window, hands over to a cold prediction-error fit
    auto = extended_least_squares(design, estimator="auto", warn=False)
    assert auto.estimator == "pem" and auto.converged and 8 <= auto.iterations < els.iterations
    assert np.all(np.abs((auto.theta - truth.coefficients) / auto.bse) < 4)
    # the deprecated refine= spelling maps onto estimator= and gives the same estimate
    with pytest.warns(DeprecationWarning, match="refine='pem' is deprecated"):
        old = extended_least_squares(design, refine="pem")
    np.testing.assert_array_equal(old.theta, pem.theta)
    with pytest.warns(DeprecationWarning):
        assert old.refinement == "pem" and old.refine_iterations == pem.pem_iterations


def test_auto_keeps_els_where_it_converges_and_names_the_estimator():
    design = Design(parse_terms(BILLINGS_TERMS), BILLINGS.simulate(1500, None, 4).record)
    els = extended_least_squares(design)
    auto = extended_least_squares(design, estimator="auto")
    assert isinstance(auto, ELSResult) and auto.estimator == "els" and auto.converged
    np.testing.assert_array_equal(auto.theta, els.theta)
    with pytest.warns(DeprecationWarning):
        assert extended_least_squares(design, refine="none").estimator == "els"
    with pytest.warns(DeprecationWarning, match="auto_switch"):
        extended_least_squares(design, estimator="auto", auto_switch=10)
    ls = extended_least_squares(design, [0, 1, 2])
    assert ls.estimator == "ls" and ls.iterations == 0
    with pytest.raises(ParameterError, match="estimator must be one of"):
        extended_least_squares(design, estimator="newton")
    with pytest.raises(ParameterError, match="not both"):
        extended_least_squares(design, estimator="els", refine="pem")


def test_results_have_statsmodels_accessors():
    rng = np.random.default_rng(2)
    u = rng.uniform(-1, 1, 400)
    z = np.zeros(400)
    for k in range(1, 400):
        z[k] = 0.5 * z[k - 1] + 0.7 * u[k - 1] + 0.1 * rng.normal()
    design = Design(parse_terms(["z(n-1)", "u(n-1)", "1"]), Record(u, z))
    res = extended_least_squares(design)
    ref = sm.OLS(design.target, design.matrix()).fit()
    np.testing.assert_allclose(res.params, ref.params, rtol=1e-10)
    np.testing.assert_allclose(res.bse, ref.bse, rtol=1e-9)
    np.testing.assert_allclose(res.cov_params(), ref.cov_params(), rtol=1e-9)
    np.testing.assert_allclose(res.tvalues, ref.tvalues, rtol=1e-9)
    np.testing.assert_allclose(res.pvalues, ref.pvalues, rtol=1e-6, atol=1e-300)
    np.testing.assert_allclose(res.conf_int(0.1), ref.conf_int(alpha=0.1), rtol=1e-9)

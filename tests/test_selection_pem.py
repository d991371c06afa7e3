"""Prediction-error estimation inside structure detection (estimator="pem" / "auto").

On the paper's aeroelastic system the noise polynomial equals the AR polynomial (roots at radius
0.984), ELS's SPR condition fails and ELS stalls; these tests pin that the Gauss-Newton
prediction-error fit of the selection layer recovers the truth on the full 27-term candidate set.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from narmax import Design, ParameterError, parse_spec
from narmax.estimation import FitCache, PemFit
from narmax.estimation.pem import _ErrorRecursion, _gradient_matrix, burn_in_mask, pem_fit
from narmax.selection import SubsetFitter, select_structure
from narmax.systems.benchmarks import get_system

SPEC = "additive:nu=4,nz=4,ne=4,basis=tanh"


@pytest.fixture(scope="module")
def aero():
    """One 20 dB, N = 20,000 realization of the paper's aeroelastic system with its 27-term design."""
    rec, terms, coef = get_system("aeroelastic").simulate(20000, 20.0, 3)
    design = Design(parse_spec(SPEC).terms, [rec])
    true_cols = [design.term_names.index(t) for t in terms]
    return design, true_cols, np.asarray(coef)


def test_pem_fit_of_the_full_candidate_set_is_unbiased_where_els_stalls(aero):
    design, true_cols, coef = aero
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        els = SubsetFitter(design, estimator="els").els(np.arange(design.p))
    assert not els.converged  # the SPR failure this estimator exists for
    fitter = SubsetFitter(design, estimator="pem")
    fit = fitter.els(np.arange(design.p))
    assert isinstance(fit, PemFit) and fit.estimator == "pem" and fit.converged
    se = fit.std_errors()
    z_true = (fit.theta[true_cols] - coef) / se[true_cols]
    assert np.max(np.abs(z_true)) < 4.0, z_true
    spurious = np.setdiff1d(np.arange(design.p), true_cols)
    assert np.max(np.abs(fit.theta[spurious] / se[spurious])) < 4.0
    # the burn-in covers the ring-down of the AR poles (radius 0.984): hundreds of rows, far below N/5
    burn = int((~fitter.pem_keep).sum())
    assert 300 < burn < design.n_rows // 10


def test_pem_gradient_matches_finite_differences(aero):
    design, true_cols, coef = aero
    cols = np.array(true_cols)
    fitter = SubsetFitter(design, estimator="pem")
    fit = fitter.els(cols)
    errors = _ErrorRecursion(design, cols, fit.keep)
    g = _gradient_matrix(design, cols, fit.theta, fit.eps_in, fit.keep)[0]
    for j in (0, 4, 12):  # z(n-1), u(n-1), e(n-1)
        h = 1e-7 * max(1.0, abs(fit.theta[j]))
        up, dn = fit.theta.copy(), fit.theta.copy()
        up[j] += h
        dn[j] -= h
        fd = -(errors(up)[0] - errors(dn)[0]) / (2 * h) * fit.keep  # the criterion rows
        assert np.linalg.norm(fd - g[:, j]) < 1e-4 * np.linalg.norm(fd)
        # the fit keeps the gradient of the start of its last (sub-0.05-SE) step
        assert np.linalg.norm(fit.g[:, j] - g[:, j]) < 1e-2 * np.linalg.norm(g[:, j])


def test_fast_error_recursion_equals_the_reference_recursion(aero):
    design, true_cols, coef = aero
    cols = np.arange(design.p)
    theta = np.zeros(design.p)
    theta[true_cols] = coef
    theta[design.term_names.index("tanh[e(n-2)]")] = 0.3
    fast = _ErrorRecursion(design, cols, None)
    assert fast.encoded is not None
    from narmax.estimation.error_filter import prediction_errors

    np.testing.assert_allclose(fast(theta)[0], prediction_errors(design, cols, theta), rtol=1e-10, atol=1e-8)


def test_without_noise_terms_pem_is_least_squares_and_score_f_is_partial_f():
    s1 = get_system("poly-a").simulate(1000, None, 4)
    design = Design(parse_spec(s1.candidates).terms, s1.record)
    proc = np.flatnonzero(~design.noise_mask)
    model, others = proc[:3], proc[3:8]
    ls_fitter = SubsetFitter(design)
    ls = ls_fitter.ls(model, None, others)
    pem = pem_fit(ls_fitter, model, np.zeros(model.size))
    np.testing.assert_allclose(pem.theta, ls.theta, rtol=1e-7, atol=1e-10)
    np.testing.assert_allclose(pem.std_errors(), ls.std_errors(), rtol=1e-6)
    f_ls, dof_ls = ls.partial_f(ls_fitter, others)
    f_pem, dof_pem = pem.partial_f(ls_fitter, others)
    assert dof_ls == dof_pem
    np.testing.assert_allclose(f_pem, f_ls, rtol=1e-6)


def test_auto_switches_to_pem_only_where_els_fails(aero):
    design, _, _ = aero
    auto = SubsetFitter(design, estimator="auto")
    fit = auto.els(np.arange(design.p), warn=False)
    assert auto.use_pem and fit.estimator == "pem"
    s3 = get_system("billings").simulate(2000, None, 1)
    d3 = Design(parse_spec(s3.candidates).terms, s3.record)
    auto3 = SubsetFitter(d3, estimator="auto")
    fit3 = auto3.els(np.arange(d3.p))
    assert not auto3.use_pem and fit3.estimator == "els" and fit3.converged


def test_bootstrap_spread_of_a_pem_fit_matches_its_standard_errors(aero):
    design, true_cols, _ = aero
    from narmax.selection.bootstrap import BootstrapTester

    fitter = SubsetFitter(design, estimator="pem")
    fit = fitter.els(np.array(true_cols))
    tester = BootstrapTester(fitter, 400, 11, level=0.05, alpha=0.05)
    sd = tester.replicates(fit).std(axis=1, ddof=1)
    ratio = sd / fit.std_errors()
    assert np.all((ratio > 0.8) & (ratio < 1.2)), ratio


def test_detection_on_the_aeroelastic_system_finds_the_dominant_structure(aero):
    design, true_cols, _ = aero
    res = select_structure(design, method="ttest", alpha=0.05, estimator="pem", correction="none")
    sel = set(res.selected.tolist())
    strong = [c for c, n in zip(true_cols, range(16), strict=True) if n < 4 or n >= 12]  # z and e lags
    assert set(strong) <= sel
    assert res.fit.estimator == "pem" and res.info.estimator == "pem"
    assert res.info.els_iterations == res.fit.iterations and res.info.pem_iterations == res.fit.pem_iterations >= 1


def test_burn_in_mask_is_bounded_by_record_length(aero):
    design, true_cols, coef = aero
    theta = np.zeros(design.p)
    theta[true_cols] = coef
    keep = burn_in_mask(design, np.arange(design.p), theta)
    assert 10 * design.max_lag <= int((~keep).sum()) <= design.n_rows // 5


def test_unknown_estimator_is_a_one_line_error(aero):
    design, _, _ = aero
    with pytest.raises(ParameterError, match="estimator must be one of"):
        SubsetFitter(design, estimator="newton")
    with pytest.raises(ParameterError, match="option 'estimator'"):
        select_structure(design, method="ttest", estimator="newton")


def test_a_shared_cache_saves_the_cold_fit_and_changes_nothing(aero):
    """Methods given one FitCache share their cold fits; the results are those of separate caches."""
    design, _, _ = aero
    cache = FitCache()
    first = select_structure(design, method="bootstrap", estimator="auto", correction="none", seed=1, cache=cache)
    stored, hits = len(cache), cache.hits
    after = select_structure(design, method="ttest", estimator="auto", correction="none", cache=cache)
    assert first.fit.estimator == "pem"
    assert stored >= 1 and cache.hits > hits  # the ttest run found the cold fit of the bootstrap run
    fresh = Design(design.terms, design.records, max_lag=design.max_lag)
    alone = select_structure(fresh, method="ttest", estimator="auto", correction="none")
    np.testing.assert_array_equal(after.selected, alone.selected)
    np.testing.assert_array_equal(after.fit.theta, alone.fit.theta)
    np.testing.assert_array_equal(after.ci_low, alone.ci_low)
    assert "_auto_cold_fits" not in vars(design) and "_pem_cold_fits" not in vars(design)


def test_long_data_use_a_coarse_start_and_still_reach_the_truth():
    rec, terms, coef = get_system("aeroelastic").simulate(42000, 20.0, 7)
    design = Design(parse_spec(SPEC).terms, [rec])
    fitter = SubsetFitter(design, estimator="pem")
    fit = fitter.els(np.arange(design.p))
    assert fitter._coarse is not None and fitter._coarse.n == 10_000
    assert fit.converged and fit.iterations <= 8  # the coarse fit did the long walk
    true_cols = [design.term_names.index(t) for t in terms]
    z = (fit.theta[true_cols] - coef) / fit.std_errors()[true_cols]
    assert np.max(np.abs(z)) < 4.0, z


def test_cli_fit_reports_the_estimator(tmp_path):
    from narmax.cli import main

    csv = tmp_path / "sim.csv"
    assert main(["simulate", "aeroelastic", "--n", "6000", "--snr-db", "20", "--seed", "2", "--out", str(csv)]) == 0
    out = tmp_path / "fit.json"
    code = main(["fit", str(csv), "--input", "u", "--output", "z", "--method", "ttest", "--estimator", "pem",
                 "--json", str(out)])
    assert code == 0
    import json

    els = json.loads(out.read_text())["els"]
    assert els["estimator"] == "pem" and els["pem_iterations"] >= 1
    assert main(["fit", str(csv), "--input", "u", "--output", "z", "--estimator", "newton"]) == 2


def test_method_none_hands_over_to_prediction_error_where_els_fails(aero):
    design, true_cols, coef = aero
    res = select_structure(design, method="none")
    assert res.fit.estimator == "pem" and res.info["estimator"] == "pem"
    assert res.fit.iterations >= 1  # the ELS refits made before the switch rule handed over
    z = (res.fit.theta[true_cols] - coef) / res.std_errors[true_cols]
    assert np.max(np.abs(z)) < 4.0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        plain = select_structure(design, method="none", estimator="els")
    assert plain.fit.estimator == "els" and plain.info.estimator == "els" and not plain.fit.converged
    with pytest.raises(ParameterError, match="option 'estimator' of method 'none'"):
        select_structure(design, method="none", estimator="newton")


def test_pem_fit_leaves_a_start_whose_gradient_filter_is_unstable():
    """Small signals: e(n-1) and tanh[e(n-1)] nearly cancel, so the errors stay bounded while the
    gradient filter (which leaves the basis of e out) has its pole at -5: the fit starts quiet."""
    from narmax import Record

    rng = np.random.default_rng(0)
    n = 3000
    u = 0.05 * rng.standard_normal(n)
    z = np.zeros(n)
    w = 0.005 * rng.standard_normal(n)
    for i in range(1, n):
        z[i] = 0.5 * z[i - 1] + u[i - 1] + w[i] + 0.4 * w[i - 1]
    design = Design([parse_spec(f"terms:{t}").terms[0] for t in ("z(n-1)", "u(n-1)", "e(n-1)", "tanh[e(n-1)]")],
                    Record(u, z))
    fitter = SubsetFitter(design, estimator="pem")
    cols = np.arange(4)
    theta0 = np.array([0.5, 1.0, 5.0, -4.6])
    errors = _ErrorRecursion(design, cols, None)
    quiet = theta0.copy()
    quiet[2:] = 0.0
    assert errors(theta0)[1] < errors(quiet)[1]  # the start fits better than the quiet one
    assert not np.all(np.isfinite(_gradient_matrix(design, cols, theta0, errors(theta0)[0])[0]))
    fit = pem_fit(fitter, cols, theta0)
    assert np.all(np.isfinite(fit.theta))
    np.testing.assert_allclose(fit.theta[:2], [0.5, 1.0], atol=0.05)


def test_a_gradient_whose_gram_overflows_is_not_finite():
    from narmax.estimation.pem import _gram

    assert np.all(np.isfinite(_gram(np.ones((5, 2)))))
    assert not np.all(np.isfinite(_gram(np.full((5, 2), 1e200))))  # finite entries, GᵀG overflows
    assert not np.all(np.isfinite(_gram(np.array([[np.inf, 1.0], [0.0, 1.0]]))))


def test_fused_gradient_pass_gives_the_bits_of_the_general_path(aero):
    """FilteredColumns (one compiled pass) equals Ψ built, filtered and zeroed step by step — also over records."""
    from narmax.estimation.pem import _Gradient

    design, _, _ = aero
    two = Design(design.terms, [design.records[0].slice(0, 9000), design.records[0].slice(9000, 20000)])
    rng = np.random.default_rng(4)
    for d in (design, two):
        keep = SubsetFitter(d, estimator="pem").pem_rows()
        for _ in range(4):
            cols = np.sort(rng.choice(d.p, size=int(rng.integers(3, d.p + 1)), replace=False))
            theta = 0.1 * rng.standard_normal(cols.size)
            eps = rng.standard_normal(d.n_rows)
            grad = _Gradient(d, cols, keep)
            assert grad.plan.ok
            g_fast, lags, a, coefs = grad(theta, eps)
            g_ref, lags_ref, a_ref = _gradient_matrix(d, cols, theta, eps, keep)
            np.testing.assert_array_equal(g_fast, g_ref)
            np.testing.assert_array_equal(lags, lags_ref)
            assert a is None and coefs is not None
            np.testing.assert_array_equal(np.repeat(coefs[:, None], d.n_rows, axis=1), a_ref)


def test_cached_transform_recursion_gives_the_bits_of_the_plain_kernel(aero):
    from narmax.recursion import _cached_encoding, _compile_feedback, _recurse, _recurse_cached

    design, _, _ = aero
    rec = design.records[0]
    fb = [list(t.factors) for t in design.terms if t.is_noise]
    enc = _compile_feedback(fb)
    rng = np.random.default_rng(2)
    n, start = rec.n_samples, design.max_lag
    x = rng.standard_normal(n - start)
    mult = 0.05 * rng.standard_normal((n - start, len(fb)))
    b0, b1 = np.zeros(n), np.zeros(n)
    p0 = _recurse(x, mult, *enc, b0, rec.z, start, 0)
    p1 = _recurse_cached(x, mult, *_cached_encoding(enc), b1, rec.z, start, 0)
    np.testing.assert_array_equal(b0, b1)
    np.testing.assert_array_equal(p0[start:], p1[start:])


def test_a_shared_cache_also_shares_the_warm_elimination_steps(aero):
    design, _, _ = aero
    cache = FitCache()
    select_structure(design, method="bootstrap", estimator="pem", correction="none", seed=1, cache=cache)
    hits = cache.hits
    after = select_structure(design, method="ttest", estimator="pem", correction="none", cache=cache)
    alone = select_structure(Design(design.terms, design.records), method="ttest", estimator="pem", correction="none")
    assert cache.hits >= hits + 2  # the cold fit and at least one elimination step
    np.testing.assert_array_equal(after.selected, alone.selected)
    np.testing.assert_array_equal(after.fit.theta, alone.fit.theta)


def test_extrapolated_gauss_newton_reaches_the_same_estimate(aero):
    """On a misspecified model (an intermediate stepwise model) Gauss-Newton converges linearly; the scaled
    steps reach the same estimate in fewer steps."""
    design, _, _ = aero
    names = design.term_names
    sub = ["z(n-1)", "z(n-2)", "z(n-3)", "u(n-1)", "u(n-2)", "e(n-1)", "e(n-2)", "tanh[e(n-1)]"]
    cols = np.array(sorted(names.index(t) for t in sub))
    fitter = SubsetFitter(design, estimator="pem")
    keep = fitter.pem_rows()
    start = fitter.ls(cols[~design.noise_mask[cols]]).theta_on(cols)
    plain = pem_fit(fitter, cols, start, keep=keep)
    fast = pem_fit(fitter, cols, start, keep=keep, extrapolate=True)
    assert plain.converged and fast.converged
    assert plain.iterations >= 10  # the slow case this exists for
    assert fast.iterations < plain.iterations
    assert np.max(np.abs(fast.theta - plain.theta) / plain.std_errors()) < 0.1

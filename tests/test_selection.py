"""Structure detection: known structures, the vectorised bootstrap, determinism, bad input."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import warnings

import numpy as np
import pytest
import scipy.linalg
import statsmodels.api as sm

from narmax import Design, ParameterError, Record, Term, extended_least_squares, parse_spec
from narmax.estimation.sandwich import pem_gradient
from narmax.selection import SelectionWarning, SubsetFitter, method_names, select_structure
from narmax.selection.bootstrap import BootstrapTester, bootstrap_replicates, min_replicates
from narmax.selection.stepwise import f_thresholds
from narmax.systems.benchmarks import get_system

S1, S3, S4, SPEED = (get_system(name) for name in ("poly-a", "billings", "poly-d", "additive-tanh"))

METHODS = ["bootstrap", "ttest", "stepwise", "frols", "frols+bootstrap", "frols+ttest"]


def design_of(system) -> Design:
    return Design(parse_spec(system.candidates).terms, system.record)


def selected_names(design: Design, result) -> list[str]:
    return sorted(design.term_names[i] for i in result.selected)


@pytest.fixture(scope="module")
def s1_designs():
    return {seed: (design_of(S1.simulate(1000, None, seed)), sorted(S1.truth()[0])) for seed in (0, 1, 3)}


@pytest.fixture(scope="module")
def s3():
    system = S3.simulate(2000, None, 1)
    return design_of(system), system


# --------------------------------------------------------------------------- known structures


def test_registered_methods():
    assert set(METHODS) | {"none"} <= set(method_names())


@pytest.mark.parametrize("method", METHODS)
def test_s1_exact_structure(s1_designs, method):
    for seed, (design, truth) in s1_designs.items():
        res = select_structure(design, method, seed=seed)
        assert selected_names(design, res) == truth, (method, seed)


@pytest.mark.parametrize("method", ["bootstrap", "ttest", "stepwise", "frols+bootstrap"])
@pytest.mark.parametrize("seed", [0, 2])
def test_billings_narmax_exact_structure(method, seed):
    system = S3.simulate(2000, None, seed)
    design = design_of(system)
    res = select_structure(design, method, seed=seed)
    assert selected_names(design, res) == sorted(system.terms)
    theta = dict(
        zip(
            selected_names(design, res),
            res.fit.theta[np.argsort([design.term_names[i] for i in res.selected])],
            strict=True,
        )
    )
    for term, true in zip(system.terms, system.coefficients, strict=True):
        assert abs(theta[term] - true) < 0.06, (term, theta[term], true)


def test_result_records_history_and_statistics(s3):
    design, system = s3
    res = select_structure(design, "bootstrap", seed=0, pem_margin=0)  # ELS throughout (no hand-over)
    assert res.elapsed_s > 0
    assert res.info["els_iterations"] >= 1 and res.info["els_converged"]
    assert res.info["n_bootstrap"] == 100
    # typed info: the common fields are attributes, the method's own entries sit in details
    assert res.info.method == "bootstrap" and res.info.details["n_bootstrap"] == 100
    assert res.info.estimator == res.fit.estimator == "els" and res.info.alpha == 0.05
    assert res.info.to_dict()["seed_entropy"] == res.info["seed_entropy"]
    assert res.history, "elimination must record its steps"
    for h in res.history:
        keys = {"step", "action", "removed", "added", "statistic", "statistic_name", "n_terms", "els_iterations"}
        assert keys <= set(h.to_dict()) <= keys | {"joint"}  # "joint": the joint test of a joint removal
    removed = [t for h in res.history for t in h.removed]
    added = [t for h in res.history for t in h.added]
    assert set(removed) - set(added) == set(design.term_names) - set(selected_names(design, res))
    k = res.n_terms
    for arr in (res.std_errors, res.ci_low, res.ci_high, res.statistics["asl"], res.statistics["boot_z"]):
        assert arr.shape == (k,)
    assert np.all(res.ci_low < res.ci_high)
    assert np.all((res.ci_low > 0) | (res.ci_high < 0)), "every kept term's interval excludes zero"
    assert list(res.selected) == sorted(res.selected)


def test_none_method_and_estimator_options(s3):
    design, _ = s3
    res = select_structure(design, "none", max_iter=30, tol=1e-6)
    assert res.n_terms == design.p
    assert res.fit.estimator == "els" and res.info["estimator"] == "els" and res.fit.converged
    assert res.info.els_iterations == res.fit.iterations <= 30
    # NarmaxRegressor always passes max_iter and tol: where they do not bind, nothing changes
    for method in METHODS:
        given = select_structure(design, method, max_iter=40, tol=1e-6)
        default = select_structure(design, method)
        np.testing.assert_array_equal(given.selected, default.selected)
        np.testing.assert_array_equal(given.fit.theta, default.fit.theta)
        assert given.info.els_iterations <= 40 and given.fit.converged, method


# --------------------------------------------------------------------------- estimation pieces


def test_subset_fitter_matches_ols_and_core_els(s3):
    design, _ = s3
    fitter = SubsetFitter(design)
    cols = [0, 2, 5, 7, 11]
    proc = [c for c in cols if not design.noise_mask[c]]
    ls = fitter.ls(proc)
    ols = sm.OLS(design.target, design.matrix(None, proc)).fit()
    np.testing.assert_allclose(ls.theta, ols.params, rtol=1e-10, atol=1e-12)
    np.testing.assert_allclose(ls.std_errors(), ols.bse, rtol=1e-9)
    a = extended_least_squares(design, cols, tol=1e-9, max_iter=200)
    b = fitter.els(cols, tol=1e-9, max_iter=200)
    assert a.iterations == b.iterations
    np.testing.assert_allclose(b.theta, a.theta, atol=1e-12)
    np.testing.assert_allclose(b.residuals, a.residuals, atol=1e-12)
    els = fitter.result(b)
    assert els.estimator == a.estimator == "els"
    np.testing.assert_allclose(els.covariance(), a.covariance(), rtol=1e-8, atol=1e-16)
    np.testing.assert_allclose(els.psi[:, els.fit.perm], els.fit.q @ els.fit.r, atol=1e-12)


def test_refit_of_a_submodel_is_exact_least_squares(s3):
    design, _ = s3
    fitter = SubsetFitter(design)
    full = fitter.els(np.arange(design.p), tol=1e-8)
    sub = [c for c in range(design.p) if c not in (3, 9, 20)]
    down = fitter.refit(full, sub)
    direct = fitter.ls(sub, full.eps_in)
    np.testing.assert_allclose(down.theta, direct.theta, atol=1e-12)
    np.testing.assert_allclose(down.residuals, direct.residuals, atol=1e-12)


def test_vectorised_bootstrap_equals_per_replicate_lstsq_loop(s3):
    design, _ = s3
    fitter = SubsetFitter(design)
    cols = [design.term_names.index(t) for t in S3.truth()[0]] + [0, 4]
    cols = sorted(cols)
    fit = fitter.els(cols, tol=1e-9)
    psi = design.matrix(fit.eps_in, fit.cols)
    e = fit.residuals - fit.residuals.mean()
    rng = np.random.default_rng(3)
    idx = rng.integers(0, design.n_rows, size=(design.n_rows, 30), dtype=np.int32)
    fast = bootstrap_replicates(fitter, fit, e, idx)
    loop = np.column_stack(
        [np.linalg.lstsq(psi, psi @ fit.theta + e[idx[:, b]], rcond=None)[0] for b in range(idx.shape[1])]
    )
    np.testing.assert_allclose(fast, loop, rtol=1e-9, atol=1e-12)
    # the blocked, threaded product equals the one-block product exactly
    blocks = [(b0, b0 + 10, np.ascontiguousarray(idx[:, b0 : b0 + 10])) for b0 in (0, 10, 20)]
    one = fit.resampled_product(fitter, e, idx)
    many = fit.resampled_product(fitter, e, blocks, block_rows=333, workers=3)
    np.testing.assert_allclose(many, one, rtol=1e-12, atol=1e-14)


def test_linearised_bootstrap_equals_its_per_replicate_formula(s3):
    design, _ = s3
    fitter = SubsetFitter(design)
    cols = sorted(design.term_names.index(t) for t in S3.truth()[0])
    fit = fitter.els(cols, tol=1e-9)
    tester = BootstrapTester(fitter, 40, 5, 0.01, 0.05, noise_regressors="linearized")
    fast = tester.replicates(fit)
    psi = design.matrix(fit.eps_in, fit.cols)
    grad = pem_gradient(fitter, fit, psi)
    e = tester.resampling_residuals(fit)
    loop = np.column_stack(
        [fit.theta + np.linalg.solve(psi.T @ grad, psi.T @ e[tester.idx[:, b]]) for b in range(40)]
    )
    np.testing.assert_allclose(fast, loop, rtol=1e-7, atol=1e-10)


def test_refit_bootstrap_option_still_selects_the_truth(s1_designs):
    design, truth = s1_designs[0]
    res = select_structure(design, "bootstrap", noise_regressors="refit", n_bootstrap=40)
    assert selected_names(design, res) == truth and res.info["noise_regressors"] == "refit"
    assert res.interval == "bootstrap_percentile" and res.info.estimator == res.fit.estimator == "ls"


def test_pem_gradient_is_the_derivative_of_the_prediction_errors(s3):
    design, _ = s3
    fitter = SubsetFitter(design)
    cols = sorted(design.term_names.index(t) for t in S3.truth()[0])
    fit = fitter.els(cols, tol=1e-12, max_iter=300)
    terms = [design.terms[c] for c in cols]
    from narmax.recursion import one_step_record

    def errors(theta):
        _, e = one_step_record(terms, theta, design.records[0], design.max_lag)
        return e[design.max_lag :]

    grad = pem_gradient(fitter, fit)
    h = 1e-6
    for j in range(len(cols)):
        step = np.zeros(len(cols))
        step[j] = h
        num = -(errors(fit.theta + step) - errors(fit.theta - step)) / (2 * h)
        np.testing.assert_allclose(grad[:, j], num, rtol=1e-4, atol=1e-6)
    cov = fit.asymptotic_unscaled_covariance(fitter)
    assert np.all(np.diag(cov) > 0)


def test_f_thresholds_are_the_f_quantiles_and_f_out_never_exceeds_f_in(s3):
    from scipy import stats

    for n in (50, 500, 5000):
        for p in (1, 5, 20):
            for a_in in (1e-4, 0.01, 0.05):
                for a_out in (a_in, 2 * a_in, 0.2):
                    f_in, f_out = f_thresholds(a_in, a_out, n, p)
                    # the thresholds are the critical values of F(1, N - p - 1) and F(1, N - p) …
                    assert f_in == pytest.approx(stats.f.isf(a_in, 1, n - p - 1), rel=1e-12)
                    assert f_out == pytest.approx(stats.f.isf(a_out, 1, n - p), rel=1e-12)
                    # … and with a_out >= a_in that ordering holds without any capping
                    assert stats.f.isf(a_out, 1, n - p) <= stats.f.isf(a_in, 1, n - p - 1)
                # a_out < a_in would put F_out above F_in: the threshold is capped there
                uncapped = stats.f.isf(a_in / 10, 1, n - p)
                assert uncapped > f_thresholds(a_in, a_in, n, p)[0]
                assert f_thresholds(a_in, a_in / 10, n, p)[1] == f_thresholds(a_in, a_in / 10, n, p)[0]
    # the thresholds stepwise compared its statistics with: F(1 - alpha; 1, N - n_terms) for an entry (the
    # model after it has n_terms) and for a removal (with alpha_out = alpha_in the cap does not bind)
    design, _ = s3
    res = select_structure(design, "stepwise", correction="none", alpha=0.2)
    changes = [h for h in res.history if h.action in ("add", "remove")]
    assert changes
    for h in changes:
        assert list(h.to_dict()) == ["step", "action", "removed", "added", "statistic", "statistic_name",
                                     "threshold", "n_terms", "els_iterations"]
        assert h.threshold == pytest.approx(stats.f.isf(0.2, 1, design.n_rows - h.n_terms), rel=1e-12)
        assert (h.statistic >= h.threshold) if h.action == "add" else (h.statistic < h.threshold)


def test_frols_error_reduction_ratios(s3):
    design, _ = s3
    res = select_structure(design, "frols", criterion="bic")
    err = [h.statistic for h in res.history]
    assert all(0 <= v <= 1 for v in err) and sum(err) <= 1
    res_err = select_structure(design, "frols", criterion="err", err_tol=0.05)
    assert res_err.n_terms <= res.n_terms + 5


# --------------------------------------------------------------------------- determinism


def test_same_seed_same_result(s3):
    design, _ = s3
    a = select_structure(design, "bootstrap", seed=11)
    b = select_structure(design, "bootstrap", seed=11)
    assert np.array_equal(a.selected, b.selected)
    assert np.array_equal(a.fit.theta, b.fit.theta)
    assert np.array_equal(a.ci_low, b.ci_low) and np.array_equal(a.ci_high, b.ci_high)
    c = select_structure(design, "bootstrap", seed=12)
    assert not np.array_equal(a.ci_low, c.ci_low)
    seq = select_structure(design, "bootstrap", seed=np.random.SeedSequence(11))
    assert np.array_equal(seq.ci_low, a.ci_low)


_DETERMINISM_SCRIPT = """
import json, warnings
warnings.simplefilter("ignore")
from narmax import Design, parse_spec
from narmax.selection import select_structure
from narmax.systems.benchmarks import get_system
s = get_system("additive-tanh").simulate(6000, None, 4)
d = Design(parse_spec(s.candidates).terms, s.record)
r = select_structure(d, "bootstrap", seed=3)
print(json.dumps({"terms": [int(i) for i in r.selected], "theta": [float(x).hex() for x in r.fit.theta],
                  "lo": [float(x).hex() for x in r.ci_low]}))
"""


def test_identical_results_whatever_the_number_of_threads():
    outs = []
    for threads in ("1", "2"):
        env = dict(
            os.environ, OPENBLAS_NUM_THREADS=threads, NARMAX_NUM_THREADS=threads, NUMBA_NUM_THREADS=threads
        )
        proc = subprocess.run(
            [sys.executable, "-c", _DETERMINISM_SCRIPT],
            capture_output=True,
            text=True,
            env=env,
            timeout=120,
            check=True,
        )
        outs.append(json.loads(proc.stdout.strip().splitlines()[-1]))
    assert outs[0] == outs[1]


# --------------------------------------------------------------------------- bad input


@pytest.mark.parametrize("alpha", [0, 1, 1.5, -0.1, "x", None])
def test_alpha_outside_unit_interval(s3, alpha):
    design, _ = s3
    with pytest.raises(ParameterError, match="alpha"):
        select_structure(design, "ttest", alpha=alpha)


def test_bootstrap_replicates_too_few(s3):
    design, _ = s3
    assert min_replicates(0.05) == 40
    with pytest.raises(ParameterError, match="need at least 40"):
        select_structure(design, "bootstrap", n_bootstrap=39)
    select_structure(design, "bootstrap", n_bootstrap=40)
    with pytest.raises(ParameterError, match="per-term level"):
        select_structure(design, "bootstrap", interval="percentile")
    with pytest.raises(ParameterError, match="n_bootstrap must be an integer"):
        select_structure(design, "bootstrap", n_bootstrap=50.5)


def test_forced_terms_must_be_candidates(s3):
    design, _ = s3
    with pytest.raises(ParameterError, match="not a candidate"):
        select_structure(design, "bootstrap", forced=["u(n-7)"])
    with pytest.raises(ParameterError, match="not a candidate"):
        select_structure(design, "ttest", forced=[design.p])
    with pytest.raises(ParameterError, match="not a valid term"):
        select_structure(design, "ttest", forced=["u(n-"])


@pytest.mark.parametrize("method", ["bootstrap", "ttest", "stepwise", "frols"])
def test_forced_terms_are_kept(s3, method):
    design, _ = s3
    res = select_structure(design, method, forced=["1", Term.parse("z(n-2)")])
    names = selected_names(design, res)
    assert "1" in names and "z(n-2)" in names


def test_unknown_options_and_methods(s3):
    design, _ = s3
    with pytest.raises(ParameterError, match="unknown option"):
        select_structure(design, "bootstrap", colour="blue")
    with pytest.raises(ParameterError, match="unknown structure-detection method"):
        select_structure(design, "lasso")
    with pytest.raises(ParameterError, match="removal"):
        select_structure(design, "ttest", removal="some")


def test_candidate_set_too_large_preselects_with_a_warning():
    system = S4.simulate(500, None, 0)
    design = design_of(system)
    with pytest.warns(SelectionWarning, match="pre-selects"):
        res = select_structure(design, "bootstrap")
    assert res.info["preselected"] is not None
    assert res.history[0].action == "preselect"
    assert selected_names(design, res) == sorted(system.terms)


def test_rank_deficient_candidates_preselect():
    rng = np.random.default_rng(0)
    u = rng.uniform(-1, 1, 400)
    z = np.zeros(400)
    for k in range(1, 400):
        z[k] = 0.5 * z[k - 1] + u[k - 1] + rng.normal(0, 0.05)
    terms = [Term.parse(t) for t in ["1", "u(n-1)", "z(n-1)", "u(n-2)", "u(n-1)^2"]]
    design = Design(terms, Record(u, z))
    # make the design rank deficient: a duplicated regressor under another name
    design._fixed[:, 3] = design._fixed[:, 1]
    with pytest.warns(SelectionWarning, match="rank deficient"):
        res = select_structure(design, "ttest")
    assert {"u(n-1)", "z(n-1)"} <= set(selected_names(design, res))


@pytest.mark.parametrize("method", ["bootstrap", "ttest", "stepwise"])
def test_everything_removed_gives_constant_only_model(method):
    rng = np.random.default_rng(1)
    u = rng.normal(size=600)
    z = 3.0 + rng.normal(scale=1e-3, size=600)  # a constant plus tiny white noise: nothing else explains z
    design = Design(parse_spec("poly:nu=2,nz=0,ne=0,degree=1,umin=1").terms, Record(u, z))
    design_no_const = Design([Term.parse("u(n-1)"), Term.parse("u(n-2)")], Record(u, rng.normal(size=600)))
    with pytest.warns(SelectionWarning, match="removed every term"):
        res = select_structure(design_no_const, method)
    assert res.n_terms == 0
    res = select_structure(design, method)
    assert selected_names(design, res) == ["1"]
    z_null = rng.normal(size=600)
    design_null = Design(parse_spec("poly:nu=2,nz=0,ne=0,degree=1,umin=1").terms, Record(u, z_null))
    with pytest.warns(SelectionWarning, match="constant-only"):
        res = select_structure(design_null, method)
    assert selected_names(design_null, res) == ["1"]


def test_stepwise_levels_and_guards(s3):
    design, _ = s3
    with pytest.warns(SelectionWarning, match="alpha_out"):
        select_structure(design, "stepwise", alpha_in=0.05, alpha_out=0.01)
    with pytest.raises(ParameterError, match="alpha_in"):
        select_structure(design, "stepwise", alpha_in=2.0)
    with pytest.warns(SelectionWarning, match="max_steps"):
        res = select_structure(design, "stepwise", max_steps=2)
    assert res.info["stopped"] == "max_steps"


def test_stepwise_cycle_guard(monkeypatch, s3):
    """A term that would enter and leave forever is caught by the visited-model guard."""
    design, _ = s3
    import narmax.selection.stepwise as sw

    real = sw.f_thresholds
    # an inconsistent pair of thresholds (F_out far above F_in) forces enter/leave cycling
    monkeypatch.setattr(sw, "f_thresholds", lambda a_in, a_out, n, p: (real(a_in, a_out, n, p)[0], 1e12))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = select_structure(design, "stepwise")
    # every removal fails F_out: removals that would revisit a model are skipped, inclusions take a candidate that
    # leads to a new model, and the run ends (no entry left, cycling once every entry would revisit, or max_steps)
    assert res.info["stopped"] in ("no candidate reaches F_in", "cycling", "max_steps")
    assert res.info["removals_skipped"] >= 1
    model: set[str] = set()
    visited = [frozenset()]
    for step in res.history:
        model = (model | set(step.added)) - set(step.removed)
        visited.append(frozenset(model))
    assert len(visited) == len(set(visited))  # no model visited twice


def test_speed_system_structure_is_its_narmax_form():
    system = SPEED.simulate(4000, None, 0)
    assert len(system.terms) == 10
    design = design_of(system)
    assert design.p == 27
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = select_structure(design, "ttest")
    assert {"z(n-1)", "u(n-1)", "tanh[u(n-1)]"} <= set(selected_names(design, res))


def test_explicit_q_is_orthonormal(s3):
    design, _ = s3
    fitter = SubsetFitter(design)
    fit = fitter.els(np.arange(design.p), tol=1e-8)
    q = fit.explicit_q(fitter)
    np.testing.assert_allclose(q.T @ q, np.eye(fit.k), atol=1e-12)
    psi = design.matrix(fit.eps_in, fit.cols)
    np.testing.assert_allclose(psi[:, fit.pa], q @ fit.ra, atol=1e-10)
    r = scipy.linalg.qr(psi[:, fit.pa], mode="r")[0][: fit.k]
    np.testing.assert_allclose(np.abs(np.diag(r)), np.abs(np.diag(fit.ra)), rtol=1e-10)


@pytest.mark.parametrize("method", ["bootstrap", "ttest", "stepwise", "frols"])
def test_held_input_with_noise_candidates(method):
    """A held input aliases its lag products exactly; with noise candidates the prediction-error rows must still
    be found (the burn-in's least squares on every process candidate was rank deficient and raised)."""
    rng = np.random.default_rng(3)
    n = 800
    # held for 10 samples: u(n-1)² = u(n)u(n-1) + u(n-1)u(n-2) - u(n)u(n-2)
    u = np.repeat(rng.uniform(-1, 1, n // 10), 10)
    e = rng.normal(0, 0.02, n)
    z = np.zeros(n)
    for k in range(1, n):
        z[k] = 0.8 * z[k - 1] + 0.5 * u[k - 1] - 0.2 * u[k - 1] ** 2 + e[k] + 0.5 * e[k - 1]
    design = Design(parse_spec("poly:nu=2,nz=1,ne=1,degree=2").terms, Record(u, z))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SelectionWarning)
        res = select_structure(design, method)
    names = set(selected_names(design, res))
    assert {"z(n-1)", "u(n-1)"} <= names
    assert np.isfinite(res.fit.theta).all() and np.isfinite(res.std_errors).all()

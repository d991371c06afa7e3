"""Noise terms in structure detection (issue 12): known NARMAX structures, Holm step-down levels, options."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from statsmodels.stats.multitest import multipletests

from narmax import Design, ParameterError, parse_spec
from narmax.selection import select_structure
from narmax.selection.forward import ForwardPath
from narmax.selection.levels import holm_levels, step_down
from narmax.systems.benchmarks import NARMAX_CANDIDATES, get_system

# a smaller candidate set than the benchmark's 286 terms (fast), still with every kind of noise term
SMALL = "poly:nu=3,nz=2,ne=2,degree=2,umin=1"


def names(design: Design, res) -> set[str]:
    return {design.term_names[i] for i in res.selected}


@pytest.fixture(scope="module")
def narmax_c():
    system = get_system("narmax-c")
    real = system.simulate(500, None, 3)
    return Design(parse_spec(SMALL).terms, real.record), set(real.terms)


@pytest.mark.parametrize(
    ("method", "options"),
    [
        ("frols", {}),
        ("ttest", {}),
        ("bootstrap", {}),
        ("frols+ttest", {}),
        ("ttest", {"correction": "holm"}),
        ("frols", {"correction": "holm"}),
        ("frols", {"noise_search": "alternate"}),
    ],
)
def test_noise_terms_found(narmax_c, method, options):
    design, truth = narmax_c
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = select_structure(design, method, seed=0, **options)
    got = names(design, res)
    assert {"e(n-1)", "u(n-2)*e(n-2)"} <= got
    assert got == truth


def test_preselection_keeps_noise_terms_in_the_full_cubic_set():
    """286 candidates for 496 rows: auto pre-selection, and the MA and u·e terms survive it."""
    system = get_system("narmax-a")
    real = system.simulate(500, None, 11)
    design = Design(parse_spec(NARMAX_CANDIDATES).terms, real.record)
    assert design.p == 286
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = select_structure(design, "ttest", seed=0)
    pre = set(res.info["preselected"])
    assert {"e(n-2)", "u(n-2)*e(n-1)"} <= pre
    assert names(design, res) == set(real.terms)


@pytest.mark.parametrize("seed", range(5))
def test_holm_levels_match_statsmodels(seed):
    rng = np.random.default_rng(seed)
    m = 40
    p = np.concatenate([rng.uniform(0, 1e-3, 6), rng.uniform(0, 1, m - 6)])
    rng.shuffle(p)
    for alpha in (0.05, 0.1):
        ref = multipletests(p, alpha=alpha, method="holm")[0]
        assert np.array_equal(step_down(p, holm_levels(alpha, m)), ref)


def test_holm_on_the_current_model_is_holm_on_the_family():
    """k model terms of m candidates; the m − k terms outside are retained (p = 1 here)."""
    rng = np.random.default_rng(7)
    m, k = 30, 6
    p_model = np.array([1e-5, 0.0017, 0.00175, 0.00178, 0.03, 0.5])
    rng.shuffle(p_model)
    full = np.concatenate([p_model, np.ones(m - k)])
    ref = multipletests(full, alpha=0.05, method="holm")[0][:k]
    assert np.array_equal(step_down(p_model, holm_levels(0.05, m, k)), ref)
    # Bonferroni keeps fewer: 0.0017 > 0.05/30 but < 0.05/29, and so on
    assert ref.sum() == 4 and np.sum(p_model <= 0.05 / m) == 1


def test_holm_levels_arithmetic():
    assert np.allclose(holm_levels(0.05, 4), [0.0125, 0.05 / 3, 0.025, 0.05])
    assert np.allclose(holm_levels(0.05, 3, 5), [0.05 / 3, 0.025, 0.05, 0.05, 0.05])
    assert step_down(np.zeros(0), holm_levels(0.05, 3)).size == 0
    with pytest.raises(ParameterError):
        step_down(np.array([0.01, 0.02]), np.array([0.05]))


def test_forward_ftest_step_down_levels():
    # the third free term to enter has p ≈ 0.015: in at alpha/(m−2) = 0.0167, out at 0.0125
    n = 1000
    path = ForwardPath(order=[0, 1, 2, 3], err=np.zeros(4), rss=np.array([500.0, 300.0, 0, 0]), rss0=1000.0,
                       n_forced=0)
    from scipy import stats

    f3 = stats.f.isf(0.015, 1, n - 3)
    rss2 = 300.0
    rss3 = rss2 / (1 + f3 / (n - 3))
    path.rss = np.array([500.0, 300.0, rss3, rss3])
    assert path.size("ftest", n, 1e-3, 0.05 / 4) == 2
    assert path.size("ftest", n, 1e-3, holm_levels(0.05, 4)) == 3
    assert path.size("ftest", n, 1e-3, holm_levels(0.05, 4), rank_offset=1) == 3


def test_holm_result_terms_pass_holm(narmax_c):
    design, _ = narmax_c
    res = select_structure(design, "ttest", correction="holm", seed=0)
    assert res.info["correction"] == "holm" and res.info["step_down"] == "holm"
    p = np.sort(res.statistics["p_value"])
    m = design.p
    assert np.all(p <= 0.05 / (m - np.arange(p.size)))


def test_options_validation(narmax_c):
    design, _ = narmax_c
    with pytest.raises(ParameterError, match="correction"):
        select_structure(design, "stepwise", correction="holm")
    with pytest.raises(ParameterError, match="noise_search"):
        select_structure(design, "frols", noise_search="both")
    with pytest.raises(ParameterError, match="noise_passes"):
        select_structure(design, "frols", noise_passes=0)
    with pytest.raises(ParameterError, match="correction"):
        select_structure(design, "bootstrap", correction="hochberg")


def test_new_systems_are_stable_and_described():
    for name in ("narmax-a", "narmax-b", "narmax-c", "narmax-d"):
        system = get_system(name)
        terms, coefs = system.truth()
        assert any("e(" in t for t in terms) and any("u" in t and "e(" in t for t in terms)
        assert system.default_candidates == NARMAX_CANDIDATES
        real = system.simulate(20_000, None, 0)
        assert np.all(np.isfinite(real.z)) and np.abs(real.z).max() < 20
        short = system.simulate(400, None, 0)
        assert set(terms) <= set(Design(parse_spec(NARMAX_CANDIDATES).terms, short.record).term_names)


def test_frols_prunes_an_early_entry():
    """narmax-a: u(n-2) explains the output before z(n-1) (which carries 0.8·u(n-2)) enters; pruned later."""
    real = get_system("narmax-a").simulate(500, None, np.random.SeedSequence([20_240_613, 100, 500]).spawn(1)[0])
    design = Design(parse_spec(NARMAX_CANDIDATES).terms, real.record)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        plain = select_structure(design, "frols", prune=False)
        pruned = select_structure(design, "frols")
    assert "u(n-2)" in names(design, plain)
    assert names(design, pruned) == set(real.terms)
    assert pruned.info["prune"] is True


@pytest.fixture(scope="module")
def billings_4():
    """Billings' NARMAX, N = 2,000, seed 4: ELS statistics lose the weak u(n-1)e(n-2) (|t| near 3.1)."""
    real = get_system("billings").simulate(2000, None, 4)
    return Design(parse_spec(real.candidates).terms, real.record), set(real.terms)


def test_borderline_noise_decision_hands_over_to_prediction_error(billings_4):
    design, truth = billings_4
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = select_structure(design, "bootstrap", seed=4)
        els_only = select_structure(design, "bootstrap", seed=4, pem_margin=0)
        plain_els = select_structure(design, "bootstrap", seed=4, estimator="els")
    assert res.info["pem_handover"] is True and res.fit.estimator == "pem"
    assert names(design, res) == truth
    for other in (els_only, plain_els):
        assert other.info["pem_handover"] is False and other.fit.estimator == "els"
        assert truth - names(design, other) == {"u(n-1)*e(n-2)"}


def test_pem_handover_is_off_on_long_records(billings_4, monkeypatch):
    import narmax.selection.elimination as elimination

    design, _ = billings_4
    monkeypatch.setattr(elimination, "PEM_HANDOVER_MAX_ROWS", design.n_rows - 1)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = select_structure(design, "ttest", seed=4)
    assert res.info["pem_handover"] is False and res.fit.estimator == "els"


def test_exchange_replaces_a_collinear_noise_substitute():
    """narmax-a (benchmark realization 64): z(n-1)e(n-1) stands in for u(n-2)e(n-1); the exchange fixes it."""
    seed = np.random.SeedSequence([20_240_613, 100, 500]).spawn(65)[64]
    real = get_system("narmax-a").simulate(500, None, seed)
    design = Design(parse_spec(NARMAX_CANDIDATES).terms, real.record)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = select_structure(design, "bootstrap", seed=0)
        before = select_structure(design, "bootstrap", seed=0, exchange="never")
    assert names(design, before) ^ set(real.terms) == {"u(n-2)*e(n-1)", "z(n-1)*e(n-1)"}
    assert names(design, res) == set(real.terms)
    steps = [(h.action, h.added, h.removed) for h in res.history]
    i = steps.index(("remove", [], ["z(n-1)*e(n-1)"]))
    assert steps[i + 1] == ("add", ["u(n-2)*e(n-1)"], [])
    assert res.info["exchange"] == "final" and before.info["exchange"] == "never"


def test_pem_margin_and_exchange_options_are_checked(narmax_c):
    design, _ = narmax_c
    with pytest.raises(ParameterError, match="pem_margin"):
        select_structure(design, "ttest", pem_margin=-1)
    with pytest.raises(ParameterError, match="exchange"):
        select_structure(design, "bootstrap", exchange="always")


def test_narx_candidates_are_untouched_by_the_noise_rules():
    """Without noise candidates neither the hand-over nor the exchange can act: identical results."""
    real = get_system("poly-b").simulate(500, None, 2)
    design = Design(parse_spec(real.candidates).terms, real.record)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for method in ("bootstrap", "ttest"):
            new = select_structure(design, method, seed=2)
            old = select_structure(design, method, seed=2, pem_margin=0, exchange="never")
            assert list(new.selected) == list(old.selected)
            np.testing.assert_array_equal(new.fit.theta, old.fit.theta)
            assert new.info["pem_handover"] is False

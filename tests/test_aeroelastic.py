"""Tests of narmax.systems.aeroelastic: physics, discretisation, derived NARMAX truth, simulation."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import scipy.linalg
import scipy.signal

from narmax.data import Record
from narmax.errors import DataError, NarmaxError, ParameterError
from narmax.systems import (
    DEFAULT_FS,
    AeroelasticParameters,
    AeroelasticSystem,
    StaticMap,
    damping_matrix,
    discretise,
    flight_test_scenario,
    forcing_vector,
    mass_matrix,
    modes,
    paper_preset,
    state_space,
    stiffness_matrix,
)

PAPER_TERMS = (
    [f"z(n-{k})" for k in range(1, 5)]
    + [f"u(n-{k})" for k in range(1, 5)]
    + [f"tanh[u(n-{k})]" for k in range(1, 5)]
    + [f"e(n-{k})" for k in range(1, 5)]
)


@pytest.fixture(scope="module")
def paper() -> AeroelasticSystem:
    return paper_preset()


# the public names of the former single module narmax/systems/aeroelastic.py
FORMER_MODULE_NAMES = [
    "DEFAULT_FS", "DEFAULT_C_LIN", "DEFAULT_C_TANH", "STATIC_MAPS", "DISCRETISATIONS", "FEEDTHROUGH_OPTIONS",
    "AeroelasticParameters", "mass_matrix", "damping_matrix", "stiffness_matrix", "forcing_vector",
    "state_space", "Mode", "modes", "check_stability", "StaticMap", "DiscreteModel", "discretise",
    "NarmaxTruth", "derive_truth", "SimulationResult", "AeroelasticSystem", "paper_preset",
    "FlightTestScenario", "flight_test_scenario", "FLIGHT_AMPLITUDE", "FLIGHT_TANH_SCALE", "FLIGHT_C_LIN",
]


def test_package_keeps_every_name_of_the_former_module():
    import importlib

    import narmax.systems as systems
    import narmax.systems.aeroelastic as ae

    assert sorted(ae.__all__) == sorted(FORMER_MODULE_NAMES)
    for name in FORMER_MODULE_NAMES:
        obj = getattr(ae, name)
        if callable(obj):  # functions and classes: defined in one of the seam modules, the same object everywhere
            home = importlib.import_module(obj.__module__)
            assert home.__name__.startswith("narmax.systems.aeroelastic.") and getattr(home, name) is obj
        if name in systems.__all__:
            assert getattr(systems, name) is obj
    assert ae.NarmaxTruth.__module__ == "narmax.systems.aeroelastic.truth"
    assert ae.AeroelasticSystem.__module__ == "narmax.systems.aeroelastic.simulator"


# ============================================================================ parameters


def test_parameters_hold_table_1_with_resolved_errata():
    p = AeroelasticParameters()
    assert (p.U, p.a, p.b, p.I_alpha, p.k_h, p.k_alpha, p.x_alpha) == (
        18.0,
        -0.6,
        0.135,
        0.065,
        2844.0,
        2.82,
        0.247,
    )
    assert (p.c_h, p.c_alpha, p.rho, p.c_l_beta, p.c_m_alpha, p.c_m_beta) == (
        27.4,
        0.18,
        1.23,
        3.36,
        -0.628,
        -0.635,
    )
    assert p.c_l_alpha == 6.28
    assert (p.m_T, p.m_W) == (12.387, 2.049)
    # c_m_alpha = (1/2 + a) c_l_alpha holds with 6.28 (the extracted 3.28 would not)
    assert (0.5 + p.a) * p.c_l_alpha == pytest.approx(p.c_m_alpha)


def test_parameters_as_dict_documents_every_field():
    d = AeroelasticParameters().as_dict()
    assert len(d) == 16
    for name, entry in d.items():
        assert set(entry) >= {"value", "unit", "description"}, name
        assert entry["unit"] and entry["description"], name
        assert isinstance(entry["value"], float)
    assert d["k_h"]["unit"] == "N/m"
    assert d["a"]["unit"].startswith("1")  # nondimensional, although Table 1 prints "m"
    assert "3.28" in d["c_l_alpha"]["description"]
    json.dumps(d)
    assert AeroelasticParameters.units()["U"] == "m/s"


def test_parameters_are_frozen_and_validated():
    p = AeroelasticParameters()
    with pytest.raises(AttributeError):
        p.U = 10.0  # type: ignore[misc]
    assert p.replace(U=10.0).U == 10.0
    with pytest.raises(ParameterError, match="unknown"):
        p.replace(speed=3.0)
    for bad in ({"m_T": 0.0}, {"k_h": -1.0}, {"rho": float("nan")}, {"c_h": -0.1}, {"U": "fast"}):
        with pytest.raises(ParameterError):
            AeroelasticParameters(**bad)
    with pytest.raises(ParameterError, match="positive definite"):
        AeroelasticParameters(m_T=0.01)


# ============================================================================ physics


def test_matrices_follow_eqs_18_19():
    p = AeroelasticParameters()
    m = mass_matrix(p)
    assert m[0, 0] == p.m_T
    assert m[0, 1] == m[1, 0] == pytest.approx(p.m_W * p.x_alpha * p.b)
    assert m[1, 1] == p.I_alpha
    c = damping_matrix(p)
    assert c[0, 0] == pytest.approx(p.c_h + p.rho * p.U * p.b * p.c_l_alpha)
    assert c[0, 1] == pytest.approx(p.rho * p.U * p.b**2 * p.c_l_alpha * (0.5 - p.a))
    assert c[1, 0] == pytest.approx(-p.rho * p.U * p.b**2 * p.c_m_alpha)  # sign corrected
    assert c[1, 1] == pytest.approx(p.c_alpha - p.rho * p.U * p.b**3 * p.c_m_alpha * (0.5 - p.a))
    k = stiffness_matrix(p)
    np.testing.assert_allclose(
        k,
        [
            [p.k_h, p.rho * p.U**2 * p.b * p.c_l_alpha],
            [0.0, p.k_alpha - p.rho * p.U**2 * p.b**2 * p.c_m_alpha],
        ],
    )
    f = forcing_vector(p)
    np.testing.assert_allclose(
        f, [-(p.U**2) * p.rho * p.b * p.c_l_beta, p.U**2 * p.rho * p.b**2 * p.c_m_beta]
    )


def test_state_space_solves_the_equations_of_motion_and_outputs_plunge_acceleration():
    p = AeroelasticParameters()
    a, b, c, d = state_space(p)
    assert a.shape == (4, 4) and b.shape == (4, 1) and c.shape == (1, 4) and d.shape == (1, 1)
    np.testing.assert_array_equal(c, a[2:3])
    np.testing.assert_array_equal(d, b[2:3])
    assert d[0, 0] != 0.0  # acceleration has direct feedthrough
    rng = np.random.default_rng(0)
    for _ in range(5):
        x, beta = rng.standard_normal(4), rng.standard_normal()
        xdot = a @ x + b[:, 0] * beta
        np.testing.assert_allclose(xdot[:2], x[2:])
        lhs = mass_matrix(p) @ xdot[2:] + damping_matrix(p) @ x[2:] + stiffness_matrix(p) @ x[:2]
        np.testing.assert_allclose(lhs, forcing_vector(p) * beta, atol=1e-9)
        assert (c @ x + d[:, 0] * beta)[0] == pytest.approx(xdot[2])


def test_default_modes_are_stable_near_2_hz():
    ms = modes()
    assert len(ms) == 2
    for m in ms:
        assert 1.9 < m.natural_frequency_hz < 2.1
        assert m.damping_ratio > 0
    assert [round(m.damping_ratio, 3) for m in ms] == [0.026, 0.241]
    # with the extracted c_l_alpha = 3.28 the modes separate to ~1.8 and ~2.2 Hz
    alt = modes(AeroelasticParameters(c_l_alpha=3.28))
    assert [round(m.natural_frequency_hz, 2) for m in alt] == [1.83, 2.24]


def test_single_mass_reading_flutters():
    p = AeroelasticParameters(m_W=12.387)  # one m = 12.387 kg everywhere
    with pytest.raises(ParameterError, match=r"flutters/unstable .*eigenvalue with Re>0"):
        state_space(p)
    with pytest.raises(ParameterError, match="unstable"):
        AeroelasticSystem(parameters=p)
    sys_u = AeroelasticSystem(parameters=p, allow_unstable=True)
    assert min(m.damping_ratio for m in sys_u.modes()) < 0


# ============================================================================ discretisation


@pytest.mark.filterwarnings("ignore::scipy.signal.BadCoefficients")  # leading ~0 numerator of C x
@pytest.mark.parametrize("method", ["zoh", "tustin"])
@pytest.mark.parametrize("feedthrough", ["drop", "include"])
def test_discretisation_equals_cont2discrete_of_the_transfer_function(method, feedthrough):
    a, b, c, d = state_space()
    if feedthrough == "drop":
        d = np.zeros_like(d)
    dt = 1 / DEFAULT_FS
    dm = discretise(*state_space(), dt, method=method, feedthrough=feedthrough)
    num_c, den_c = scipy.signal.ss2tf(a, b, c, d)
    num_ref, den_ref, _ = scipy.signal.cont2discrete(
        (num_c[0], den_c), dt, method="zoh" if method == "zoh" else "bilinear"
    )
    num_ref = np.atleast_2d(num_ref)[0]
    np.testing.assert_allclose(dm.den, den_ref / den_ref[0], rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(dm.num, num_ref[-dm.num.size :] / den_ref[0], rtol=1e-7, atol=1e-9)


def test_zoh_state_space_equals_matrix_exponential():
    a, b, c, d = state_space()
    dt = 0.05
    dm = discretise(a, b, c, d, dt, method="zoh", feedthrough="include")
    aug = np.zeros((5, 5))
    aug[:4, :4], aug[:4, 4:] = a, b
    e = scipy.linalg.expm(aug * dt)
    np.testing.assert_allclose(dm.A, e[:4, :4], atol=1e-13)
    np.testing.assert_allclose(dm.B, e[:4, 4:], atol=1e-13)


@pytest.mark.parametrize("feedthrough", ["drop", "include"])
def test_zoh_step_response_matches_continuous_at_sample_instants(feedthrough):
    system = AeroelasticSystem(fs=50.0, feedthrough=feedthrough)
    a, b, c, d = system.continuous_discretised
    n = 200
    t = np.arange(n) * system.dt
    _, y_ct = scipy.signal.step((a, b, c, d), T=t)
    y_dt = scipy.signal.lfilter(system.discrete.num, system.discrete.den, np.ones(n))
    np.testing.assert_allclose(y_dt, y_ct, atol=1e-8 * np.max(np.abs(y_ct)))


def test_discrete_poles_are_exp_of_continuous_eigenvalues(paper):
    eig = np.linalg.eigvals(paper.continuous[0])
    z = np.sort_complex(np.exp(eig * paper.dt))
    np.testing.assert_allclose(np.sort_complex(paper.discrete.poles), z, atol=1e-10)


# ============================================================================ NARMAX truth


def test_paper_preset_gives_the_16_term_truth(paper):
    terms, coefs = paper.narmax_truth()
    assert terms == PAPER_TERMS
    assert coefs.shape == (16,)
    assert np.all(coefs != 0)
    truth = paper.narmax_truth()
    # e coefficients are the AR coefficients with opposite sign (Eq. 21)
    np.testing.assert_array_equal(coefs[12:], -coefs[:4])
    np.testing.assert_allclose(coefs[:4], -truth.den[1:])
    # the static map weights are absorbed: u ~ 0.3 b_k, tanh ~ 1.0 b_k
    np.testing.assert_allclose(coefs[4:8], 0.3 * truth.num[1:5])
    np.testing.assert_allclose(coefs[8:12], 1.0 * truth.num[1:5])
    assert truth.num[0] == 0.0
    assert AeroelasticSystem().narmax_truth().terms == PAPER_TERMS  # defaults = paper preset


def test_noise_free_output_satisfies_the_derived_difference_equation(paper):
    sim = paper.simulate(3000, None, seed=1)
    truth = paper.narmax_truth()
    np.testing.assert_array_equal(sim.z, sim.y)
    np.testing.assert_array_equal(sim.e, 0.0)
    res = sim.y[4:] - truth.one_step(sim.u, sim.y)
    assert np.max(np.abs(res)) / np.max(np.abs(sim.y)) < 1e-10


def test_lfilter_simulation_equals_state_space_dlsim(paper):
    sim = paper.simulate(1500, None, seed=2)
    dm = paper.discrete
    _, y_ss, _ = scipy.signal.dlsim((dm.A, dm.B, dm.C, dm.D, dm.dt), sim.v)
    np.testing.assert_allclose(sim.y, y_ss[:, 0], atol=1e-9 * np.max(np.abs(sim.y)))


@pytest.mark.parametrize("snr", [20.0, 5.0])
def test_full_truth_with_realised_noise_reproduces_noisy_output(paper, snr):
    sim = paper.simulate(3000, snr, seed=3)
    truth = paper.narmax_truth()
    res = sim.z[4:] - truth.one_step(sim.u, sim.z, sim.e) - sim.e[4:]
    assert np.max(np.abs(res)) / np.max(np.abs(sim.z)) < 1e-10
    # without the e terms it does not
    n_e = sum(t.startswith("e(") for t in truth.terms)
    psi = truth.regressor_matrix(sim.u, sim.z, sim.e)
    res_no_e = sim.z[4:] - psi[:, :-n_e] @ truth.coefficients[:-n_e] - sim.e[4:]
    assert np.max(np.abs(res_no_e)) / np.max(np.abs(sim.z)) > 1e-3


@pytest.mark.parametrize(
    ("kwargs", "u_lags"),
    [
        ({"feedthrough": "include"}, range(0, 5)),
        ({"feedthrough": "delay"}, range(1, 6)),
        ({"discretisation": "tustin"}, range(0, 5)),
        ({"discretisation": "tustin", "feedthrough": "delay"}, range(1, 6)),
    ],
)
def test_other_options_derive_consistent_truths(kwargs, u_lags):
    system = AeroelasticSystem(**kwargs)
    truth = system.narmax_truth()
    lag = lambda k: "u(n)" if k == 0 else f"u(n-{k})"  # noqa: E731
    expected = (
        [f"z(n-{k})" for k in range(1, 5)]
        + [lag(k) for k in u_lags]
        + [f"tanh[{lag(k)}]" for k in u_lags]
        + [f"e(n-{k})" for k in range(1, 5)]
    )
    assert truth.terms == expected
    sim = system.simulate(2000, 10.0, seed=4)
    m = truth.max_lag
    res = sim.z[m:] - truth.one_step(sim.u, sim.z, sim.e) - sim.e[m:]
    assert np.max(np.abs(res)) / np.max(np.abs(sim.z)) < 1e-10


def test_delay_is_a_one_sample_shift_of_include():
    inc = AeroelasticSystem(feedthrough="include").simulate(500, None, seed=5)
    dly = AeroelasticSystem(feedthrough="delay").simulate(None, None, seed=5, input=inc.u)
    np.testing.assert_allclose(dly.y[1:], inc.y[:-1], atol=1e-12)
    assert dly.y[0] == 0.0
    dm = AeroelasticSystem(feedthrough="delay").discrete
    _, y_ss, _ = scipy.signal.dlsim((dm.A, dm.B, dm.C, dm.D, dm.dt), dly.v)
    np.testing.assert_allclose(dly.y, y_ss[:, 0], atol=1e-9 * np.max(np.abs(dly.y)))


@pytest.mark.parametrize(
    ("static_map", "kwargs", "n_terms", "tanh_text"),
    [
        ("tanh", {}, 12, "tanh[u(n-1)]"),
        ("linear", {}, 12, None),
        ("linear+tanh", {"tanh_scale": 0.3}, 16, "tanh[u(n-1),0.3]"),
        ("tanh", {"tanh_scale": 0.5, "c_tanh": 2.0}, 12, "tanh[u(n-1),0.5]"),
    ],
)
def test_static_map_variants(static_map, kwargs, n_terms, tanh_text):
    system = AeroelasticSystem(static_map=static_map, **kwargs)
    truth = system.narmax_truth()
    assert len(truth) == n_terms
    assert ("u(n-1)" in truth.terms) == ("linear" in static_map)
    if tanh_text:
        assert tanh_text in truth.terms
    else:
        assert not any(t.startswith("tanh") for t in truth.terms)
    sim = system.simulate(1000, None, seed=6)
    assert np.max(np.abs(sim.y[4:] - truth.one_step(sim.u, sim.y))) < 1e-10 * np.max(np.abs(sim.y))


def test_static_map_evaluation_and_validation():
    f = StaticMap("linear+tanh", c_lin=0.5, c_tanh=2.0, scale=0.3)
    u = np.linspace(-2, 2, 9)
    np.testing.assert_allclose(f(u), 0.5 * u + 2.0 * np.tanh(u / 0.3))
    np.testing.assert_allclose(StaticMap("tanh")(u), np.tanh(u))
    np.testing.assert_allclose(StaticMap("linear")(u), u)
    assert StaticMap().formula() == "f(u) = 0.3*u + 1.0*tanh(u)"
    for bad in (
        {"kind": "cubic"},
        {"kind": "linear+tanh", "c_lin": 0.0},
        {"kind": "tanh", "c_lin": 1.0},
        {"kind": "tanh", "scale": 0.0},
        {"kind": "linear", "c_lin": float("inf")},
    ):
        with pytest.raises(ParameterError):
            StaticMap(**bad)


def test_default_weights_balance_linear_and_tanh_contributions():
    from narmax.systems import uniform_white

    u = uniform_white(200_000, rng=0)
    c = StaticMap().contributions(u)
    # analytic: var(0.3 u) = 0.72, var(tanh u) = 1 - tanh(sqrt 24)/sqrt 24 = 0.796
    assert c["var_linear"] == pytest.approx(0.72, rel=0.02)
    assert c["var_tanh"] == pytest.approx(1 - math.tanh(math.sqrt(24)) / math.sqrt(24), rel=0.01)
    assert 0.8 < c["ratio"] < 1.25


# ============================================================================ simulation


def test_simulate_is_reproducible_and_seeded(paper):
    a = paper.simulate(500, 10.0, seed=11)
    b = paper.simulate(500, 10.0, seed=11)
    c = paper.simulate(500, 10.0, seed=12)
    for name in ("u", "y", "z", "e"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))
    assert not np.allclose(a.u, c.u)
    ss = np.random.SeedSequence(11)
    d = paper.simulate(500, 10.0, seed=ss)
    e = paper.simulate(500, 10.0, seed=ss)  # reusing the object gives the same data
    np.testing.assert_array_equal(d.z, e.z)
    np.testing.assert_array_equal(d.z, a.z)


def test_simulate_result_fields_and_record(paper):
    sim = paper.simulate(1000, 15.0, seed=0)
    assert sim.fs == paper.fs == DEFAULT_FS
    assert sim.n == 1000 and sim.seed == 0 and sim.snr_db == 15.0 and sim.input_kind == "uniform"
    np.testing.assert_allclose(sim.z, sim.y + sim.e)
    assert 10 * np.log10(np.var(sim.y) / np.var(sim.e)) == pytest.approx(15.0, abs=1e-9)
    assert np.max(np.abs(sim.u)) <= np.sqrt(24)
    rec = sim.to_record()
    assert isinstance(rec, Record)
    assert rec.fs == sim.fs and rec.n_samples == 1000
    np.testing.assert_array_equal(rec.z, sim.z)
    np.testing.assert_array_equal(rec.u[:, 0], sim.u)
    assert sim.t[1] == pytest.approx(1 / DEFAULT_FS)


def test_simulate_multisine_and_array_inputs(paper):
    ms = paper.simulate(800, 10.0, seed=1, input="multisine", input_options={"f_lo": 0.5, "amplitude": 2.0})
    assert ms.u.size == 800 and ms.input_kind == "multisine"
    assert np.max(np.abs(ms.u)) == pytest.approx(2.0)
    arr = paper.simulate(None, None, seed=1, input=ms.u)
    np.testing.assert_allclose(arr.y, ms.y)
    assert arr.input_kind == "array"


@pytest.mark.parametrize(
    ("call", "exc"),
    [
        (lambda s: s.simulate(20, 10.0, 0), DataError),
        (lambda s: s.simulate(1000, float("inf"), 0), ParameterError),
        (lambda s: s.simulate(1000, float("nan"), 0), ParameterError),
        (lambda s: s.simulate(1000, 10.0, -3), ParameterError),
        (lambda s: s.simulate(1000, 10.0, 0, input="chirp"), ParameterError),
        (lambda s: s.simulate(1000, 10.0, 0, input_options={"amplitude": 1.0}), ParameterError),
        (lambda s: s.simulate(1000, 10.0, 0, input=np.ones(10)), DataError),
        (lambda s: s.simulate(3, 10.0, 0, input=np.ones(3)), DataError),
        (lambda s: s.simulate(None, 10.0, 0), DataError),
    ],
)
def test_simulate_rejects_bad_arguments(paper, call, exc):
    with pytest.raises(exc) as info:
        call(paper)
    assert "\n" not in str(info.value)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"fs": 0.0},
        {"fs": -20.0},
        {"fs": float("inf")},
        {"static_map": "cubic"},
        {"discretisation": "euler"},
        {"feedthrough": "maybe"},
        {"static_map": "linear", "c_tanh": 1.0},
    ],
)
def test_system_rejects_bad_configuration(kwargs):
    with pytest.raises(ParameterError) as info:
        AeroelasticSystem(**kwargs)
    assert isinstance(info.value, NarmaxError)
    assert "\n" not in str(info.value)


def test_min_samples_depends_on_lags(paper):
    assert paper.min_samples == 4 + 16 + 1
    paper.simulate(paper.min_samples, 10.0, 0)
    with pytest.raises(DataError, match="too few"):
        paper.simulate(paper.min_samples - 1, 10.0, 0)


# ============================================================================ JSON and conditioning


def test_to_json_dict_has_the_contract_keys(paper):
    d = paper.to_json_dict(snr_db=10.0, seed=3)
    for key in (
        "parameters",
        "fs",
        "continuous",
        "discrete",
        "true_terms",
        "true_coefficients",
        "snr_db",
        "seed",
    ):
        assert key in d
    assert set(d["continuous"]) >= {"A", "B", "C", "D"}
    assert set(d["discrete"]) >= {"num", "den"}
    assert d["true_terms"] == PAPER_TERMS
    assert d["continuous"]["D"] == [[0.0]]  # drop: the discretised model has no feedthrough
    assert d["continuous"]["D_physical"][0][0] != 0.0
    assert d["parameters"]["m_T"] == {
        "value": 12.387,
        "unit": "kg",
        "description": d["parameters"]["m_T"]["description"],
        "source": d["parameters"]["m_T"]["source"],
    }
    assert d["static_map"]["kind"] == "linear+tanh" and d["discretisation"] == "zoh"
    assert d["snr_db"] == 10.0 and d["seed"] == 3 and d["fs"] == DEFAULT_FS
    back = json.loads(json.dumps(d))
    np.testing.assert_allclose(back["true_coefficients"], paper.narmax_truth().coefficients)
    np.testing.assert_allclose(np.array(back["continuous"]["A"]), paper.continuous[0])


def test_conditioning_worsens_with_sampling_rate():
    rows = [AeroelasticSystem(fs=fs).conditioning(n=2000, seed=0) for fs in (10.0, 20.0, 50.0)]
    assert [r["fs"] for r in rows] == [10.0, 20.0, 50.0]
    conds = [r["cond_normalised"] for r in rows]
    assert conds[0] < conds[1] < conds[2]
    assert rows[0]["max_pole_modulus"] < rows[1]["max_pole_modulus"] < rows[2]["max_pole_modulus"] < 1.0
    assert rows[1]["samples_per_period"][0] == pytest.approx(20.0 / 2.0037, rel=1e-3)


# ============================================================================ flight-test scenario


def test_flight_test_scenario_mirrors_section_vii():
    sc = flight_test_scenario(seed=0)
    for rec in (sc.identification, sc.validation):
        assert isinstance(rec, Record)
        assert rec.n_samples == 5200 and rec.fs == 200.0
        assert np.max(np.abs(rec.u)) == pytest.approx(0.8)
    assert not np.allclose(sc.identification.u, sc.validation.u)  # independent multisine phases
    terms = sc.truth.terms
    assert "u(n)" in terms and "tanh[u(n),0.3]" in terms and "tanh[u(n-4),0.3]" in terms
    # identification data follow the truth exactly; validation sensor differs (gain 0.95, low-pass)
    ident = sc.identification_data
    res = ident.z[4:] - sc.truth.one_step(ident.u, ident.z, ident.e) - ident.e[4:]
    assert np.max(np.abs(res)) < 1e-9 * np.max(np.abs(ident.z))
    val = sc.validation_data
    y_model = sc.system.discrete.filter(sc.system.static_map(val.u))
    vaf = 100 * (1 - np.var(val.z - y_model) / np.var(val.z))
    assert 85.0 < vaf < 99.0
    assert 10 * np.log10(np.var(val.y) / np.var(val.e)) == pytest.approx(20.0, abs=1e-9)
    assert sc.info["validation_gain"] == 0.95 and sc.info["crest_factor_identification"] > 1.0


def test_flight_test_scenario_is_reproducible_and_validated():
    a = flight_test_scenario(seed=4, n=1000)
    b = flight_test_scenario(seed=4, n=1000)
    np.testing.assert_array_equal(a.validation.z, b.validation.z)
    np.testing.assert_array_equal(a.identification.z, b.identification.z)
    assert not np.array_equal(a.identification.z, flight_test_scenario(seed=5, n=1000).identification.z)
    with pytest.raises(ParameterError):
        flight_test_scenario(seed=0, snr_db=float("inf"))
    with pytest.raises(ParameterError):
        flight_test_scenario(seed=0, validation_cutoff_hz=150.0)
    with pytest.raises(ParameterError):
        flight_test_scenario(seed=0, validation_gain=0.0)

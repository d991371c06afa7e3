"""Simulation-error estimation: the free run's sensitivities, the Levenberg–Marquardt fit, the initial state."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from narmax import (
    DataError,
    Design,
    NarmaxRegressor,
    ParameterError,
    RankDeficientError,
    Record,
    Term,
    extended_least_squares,
    select_structure,
)
from narmax.errors import SimulationDivergenceError
from narmax.estimation import ConvergenceWarning, SimulationResult, estimate_initial_state, simulation_fit
from narmax.estimation.simulation import FreeRunProblem
from narmax.recursion import free_run_record

TERMS = [Term.parse(t) for t in ["z(n-1)", "z(n-2)", "u(n-1)", "z(n-1)^2", "tanh[z(n-2)*u(n-1),0.7]", "1",
                                 "e(n-1)", "sigmoid[z(n-1),2.0]*u(n-2)", "satlin[z(n-2),3.0]",
                                 "sigmoid[e(n-1)]*z(n-1)"]]
THETA = np.array([0.5, -0.2, 0.8, 0.1, 0.3, 0.01, 0.4, 0.05, 0.02, 0.03])


def _records(seed: int = 0, n: int = 300) -> list[Record]:
    rng = np.random.default_rng(seed)
    u = rng.normal(size=n)
    z = np.zeros(n)
    for k in range(2, n):
        z[k] = 0.5 * z[k - 1] - 0.2 * z[k - 2] + 0.8 * u[k - 1] + 0.1 * z[k - 1] ** 2
    z += 0.05 * rng.normal(size=n)
    return [Record(u[:140], z[:140]), Record(u[140:], z[140:])]


def _oe_system(n: int, seed: int, noise: float = 0.3):
    """An output-error system: y(n) = 0.6 y(n−1) − 0.2 y(n−2) + u(n−1) + 0.15 y(n−1)², z = y + white noise."""
    rng = np.random.default_rng(seed)
    u = rng.uniform(-1, 1, n)
    y = np.zeros(n)
    for k in range(2, n):
        y[k] = 0.6 * y[k - 1] - 0.2 * y[k - 2] + u[k - 1] + 0.15 * y[k - 1] ** 2
    return Record(u, y + noise * rng.normal(size=n)), ["z(n-1)", "z(n-2)", "u(n-1)", "z(n-1)^2"], \
        np.array([0.6, -0.2, 1.0, 0.15])


def test_sensitivities_match_central_differences():
    recs = _records()
    prob = FreeRunProblem(TERMS, recs, 3)
    traj = prob.simulate(THETA)
    cols = [j for j, t in enumerate(TERMS) if not t.involves("e")]
    s = prob.sensitivities(THETA, traj, cols, True)
    h = 1e-6

    def stacked(theta, states=None):
        return np.concatenate([t[3:] for t in prob.simulate(theta, states)])

    fd = np.zeros_like(s)
    for k, c in enumerate(cols):
        tp, tm = THETA.copy(), THETA.copy()
        tp[c] += h
        tm[c] -= h
        fd[:, k] = (stacked(tp) - stacked(tm)) / (2 * h)
    states = [prob.measured_state(i) for i in range(len(recs))]
    for i in range(len(recs)):
        for lag in range(prob.lz):
            sp, sm = [x.copy() for x in states], [x.copy() for x in states]
            sp[i][lag] += h
            sm[i][lag] -= h
            fd[:, len(cols) + i * prob.lz + lag] = (stacked(THETA, sp) - stacked(THETA, sm)) / (2 * h)
    scale = np.max(np.abs(fd), axis=0)
    assert np.all(scale > 0)
    np.testing.assert_array_less(np.max(np.abs(s - fd), axis=0) / scale, 1e-7)
    # a state of one record does not move the other record's free run
    n0 = recs[0].n_samples - 3
    assert np.all(s[n0:, len(cols) : len(cols) + prob.lz] == 0.0)


def test_simulation_fit_is_unbiased_on_output_error_data_where_least_squares_is_not():
    rec, names, truth = _oe_system(3000, 1)
    design = Design([Term.parse(t) for t in names], [rec])
    ls = extended_least_squares(design)
    sim = simulation_fit(names, [rec], ls.theta)
    assert sim.estimator == "simulation" and sim.converged
    z_ls = np.abs(ls.theta - truth) / ls.bse
    z_sim = np.abs(sim.theta - truth) / sim.bse
    assert np.max(z_ls) > 10  # equation error with output noise: biased
    assert np.max(z_sim) < 4
    assert sim.cost < sim.cost_start
    assert sim.conf_int().shape == (4, 2) and sim.cov_params().shape == (4, 4)
    assert sim.initial == "estimate" and sim.n_state == 2
    assert sim.dof == rec.n_samples - 2 - 4 - 2  # rows − coefficients − initial state


def test_joint_initial_state_and_several_records():
    rec, names, truth = _oe_system(1600, 2)
    parts = [rec.slice(0, 800), rec.slice(800)]
    start = simulation_fit(names, parts, truth * 0.9, initial="measured")
    joint = simulation_fit(names, parts, truth * 0.9)
    assert joint.n_state == 2 * 2 and len(joint.initial_states) == 2
    assert joint.dof == start.dof - 4
    assert joint.cost <= start.cost + 1e-9
    np.testing.assert_allclose(joint.theta, start.theta, atol=4 * start.bse.max())
    # the reported initial states are the ones the free run used
    for r, x0 in zip(parts, joint.initial_states, strict=True):
        assert x0.shape == (2,)
        y = free_run_record([Term.parse(t) for t in names], joint.theta, r, 2, x0)
        assert np.all(np.isfinite(y[2:]))


def test_noise_terms_are_re_estimated_for_the_new_process_part():
    """The noise coefficients are held during the free-run fit, then re-estimated by prediction error with the
    process part held: for one e(n-1), the MA(1) coefficient of w = z − Ψ_p θ_p, pinned against statsmodels'
    ARIMA(0, 0, 1)."""
    from statsmodels.tsa.arima.model import ARIMA

    rec, names, truth = _oe_system(1500, 3)
    terms = [*names, "e(n-1)"]
    design = Design([Term.parse(t) for t in terms], [rec])
    one_step = extended_least_squares(design, estimator="auto")
    res = extended_least_squares(design, estimator="simulation")
    assert isinstance(res, SimulationResult) and res.estimator == "simulation"
    assert res.start_estimator == one_step.estimator
    assert not res.free[-1] and res.noise_refit
    proc = design.matrix(None, np.arange(len(names))) @ res.theta[:-1]
    w = design.target - proc
    ma = ARIMA(w, order=(0, 0, 1), trend="n").fit()
    se = res.bse[-1]
    assert 0 < se < 0.1
    assert abs(res.theta[-1] - ma.params[0]) < 0.2 * se
    np.testing.assert_allclose(se, ma.bse[0], rtol=0.1)
    # the process part is the free-run estimate (the noise term is zero in the free run; the refit has a second,
    # least-squares start, so the two agree to the convergence test, not to the bit)
    ref = simulation_fit(terms, [rec], one_step.theta)
    assert np.all(np.abs(res.theta[:-1] - ref.theta[:-1]) < 0.05 * res.bse[:-1])


def test_a_diverging_start_is_a_one_line_error_naming_the_sample():
    rec, names, _ = _oe_system(500, 4)
    with pytest.raises(SimulationDivergenceError, match=r"record 0 leaves .* at sample \d+"):
        simulation_fit(names, [rec], np.array([1.3, 0.2, 1.0, 0.3]))


def test_steps_never_leave_the_bounded_band():
    # a start next to the stability boundary of a model with a strong quadratic feedback
    rec, names, truth = _oe_system(800, 5, noise=0.6)
    res = simulation_fit(names, [rec], np.array([0.72, -0.2, 1.0, 0.15]))
    prob = FreeRunProblem([Term.parse(t) for t in names], [rec], 2)
    assert prob.unbounded_at(prob.simulate(res.theta)) is None
    assert res.cost < res.cost_start


def test_bad_arguments_are_one_line_errors():
    rec, names, truth = _oe_system(300, 6)
    with pytest.raises(ParameterError, match="initial must be one of measured, estimate"):
        simulation_fit(names, [rec], truth, initial="zero")
    with pytest.raises(ParameterError, match="4 terms but 3"):
        simulation_fit(names, [rec], truth[:3])
    with pytest.raises(DataError, match="not more than the model's largest lag"):
        simulation_fit(names, [rec.slice(0, 2)], truth)


def test_initial_state_estimate_recovers_the_noise_free_pre_sample():
    rng = np.random.default_rng(7)
    n = 400
    u = rng.normal(size=n)
    y = np.zeros(n)
    y[0], y[1] = 3.0, -2.0  # a transient the measured samples below do not show
    for k in range(2, n):
        y[k] = 1.6 * y[k - 1] - 0.8 * y[k - 2] + 0.5 * u[k - 1]
    z = y.copy()
    z[:2] += np.array([1.0, -1.5])  # badly measured first samples
    terms = [Term.parse(t) for t in ["z(n-1)", "z(n-2)", "u(n-1)"]]
    theta = np.array([1.6, -0.8, 0.5])
    rec = Record(u, z)
    x0, fitted = estimate_initial_state(terms, theta, rec, 2, window=100)
    assert fitted == 100
    np.testing.assert_allclose(x0, y[:2], atol=1e-9)
    np.testing.assert_allclose(free_run_record(terms, theta, rec, 2, x0)[2:], y[2:], atol=1e-8)
    # without output lags there is no state to estimate
    x0, fitted = estimate_initial_state([Term.parse("u(n-1)")], np.array([0.5]), rec, 1)
    assert x0.size == 0 and fitted == 0


def test_selection_with_the_simulation_estimator_returns_a_simulation_fit():
    rec, names, truth = _oe_system(2000, 8)
    design = Design([Term.parse(t) for t in [*names, "u(n-2)", "z(n-2)*u(n-1)"]], [rec])
    sel = select_structure(design, "ttest", estimator="simulation")
    assert sel.fit.estimator == "simulation" and sel.interval == "t"
    assert sel.info.estimator == "simulation" and sel.info.details["one_step_estimator"] in ("ls", "els", "pem")
    assert list(sel.fit.columns) == list(sel.selected)
    est = NarmaxRegressor(candidates="poly:nu=2,nz=2,ne=0,degree=2,umin=1", method="frols",
                          method_options={"estimator": "simulation"})
    with warnings.catch_warnings():  # FROLS keeps collinear spurious terms here: 100 iterations may not converge
        warnings.simplefilter("ignore", ConvergenceWarning)
        est.fit(rec.u[:, 0], rec.z)
    assert est.model_.estimator == "simulation"
    assert est.score(rec.u[:, 0], rec.z) > 0.5


def test_alternative_starts_keep_the_lowest_free_run_error():
    rec, names, truth = _oe_system(800, 9)
    diverging = np.array([1.3, 0.2, 1.0, 0.3])
    res = simulation_fit(names, [rec], diverging, alternatives=[truth * 0.8])
    assert res.start_index == 1 and res.stop == "converged"
    np.testing.assert_allclose(res.theta, simulation_fit(names, [rec], truth * 0.8).theta, rtol=1e-12)
    both = simulation_fit(names, [rec], truth * 0.8, alternatives=[truth * 0.95])
    alone = [simulation_fit(names, [rec], s) for s in (truth * 0.8, truth * 0.95)]
    assert both.cost == min(a.cost for a in alone)
    with pytest.raises(SimulationDivergenceError):
        simulation_fit(names, [rec], diverging, alternatives=[diverging * 1.01])


def test_coefficients_the_free_run_cannot_tell_apart_are_a_one_line_error():
    rng = np.random.default_rng(10)
    n = 300
    z = np.zeros(n)
    for k in range(1, n):
        z[k] = 0.5 * z[k - 1] + 1.0
    rec = Record(np.ones(n), z + 0.01 * rng.normal(size=n))  # a constant input: u(n-1) is the constant
    with pytest.raises(RankDeficientError, match="the free run does not identify"):
        simulation_fit(["1", "u(n-1)", "z(n-1)"], [rec], np.array([0.5, 0.5, 0.5]))

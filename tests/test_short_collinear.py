"""Short and collinear simulated records: estimates whose error filter is admissible, dependent terms of a
pre-selection, and the in-sample free-run choice of ``select="auto"`` on records too short to hold out."""

from __future__ import annotations

import warnings

import numpy as np
from scipy import signal

from narmax import NarmaxRegressor, Record


def wiener_hammerstein(n: int, seed: int) -> Record:
    """Chebyshev I filter, tanh plus square, Chebyshev II filter; white input, small output noise."""
    rng = np.random.default_rng(seed)
    u = rng.normal(size=n)
    b1, a1 = signal.cheby1(3, 0.5, 0.2)
    b2, a2 = signal.cheby2(3, 40, 0.3)
    x = signal.lfilter(b1, a1, u)
    y = signal.lfilter(b2, a2, x + 0.3 * np.tanh(2 * x) - 0.1 * x**2)
    return Record(u, y + 0.01 * rng.normal(size=n))


def servo(n: int, seed: int) -> Record:
    """Position of a mass under P control with Coulomb-like friction, sampled at 1 kHz (highly collinear lags)."""
    rng = np.random.default_rng(seed)
    ref = np.repeat(rng.uniform(-0.1, 0.1, n // 200 + 1), 200)[:n]
    ref = signal.lfilter([0.02], [1, -0.98], ref)
    y = np.zeros(n)
    v = x = 0.0
    for k in range(n):
        v += (50 * (ref[k] - x) - 2 * v - 0.5 * np.tanh(v / 0.01)) * 0.05
        x += v * 1e-3
        y[k] = x
    return Record(ref, y + 1e-5 * rng.normal(size=n))


def _fit(rec: Record, **options) -> NarmaxRegressor:
    est = NarmaxRegressor(**options)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        est.fit(rec)
    return est


def test_a_step_below_the_test_does_not_end_in_an_unstable_error_filter():
    # 400 samples, stepwise: near-collinear e(n-k) / tanh[e(n-k)] pairs have standard errors so large that a step of
    # under 0.05 of them, taken without a new linearisation, ended at a plain-lag filter root of 1.003
    est = _fit(wiener_hammerstein(400, 1), method="stepwise", select="significance")
    from narmax.estimation.pem import _admissible

    fit = est.selection_.fit
    assert fit.estimator == "pem"
    assert _admissible(est.design_, np.asarray(fit.columns), np.asarray(fit.theta))


def test_dependent_terms_of_a_pre_selection_leave_it():
    # a cubic set on a 1 kHz servo position: the prediction-error fit of the FROLS pre-selection (and of the
    # bootstrap's start) stopped with "prediction-error gradient is rank deficient"
    for n in (1000, 2000):
        est = _fit(servo(n, 1), candidates="poly:nu=3,nz=3,ne=2,degree=3", select="significance")
        assert est.model_.n_terms > 3 and est.stability_.bounded


def test_short_records_are_chosen_by_their_in_sample_free_run():
    # 400 samples are too short for held-out scoring; the significance choice (6 terms) simulated the unseen
    # validation record with VAF 57 %, the in-sample free-run choice on the same path with 99 %
    rec, valid = wiener_hammerstein(400, 1), wiener_hammerstein(2000, 2)
    est = _fit(rec)
    details = est.selection_.info.details
    assert details["select"] == "free_run" and details["validation"] == "identification"
    assert details["significance_in_sample_vaf"] < 70.0
    assert est.model_.fit_metrics(valid)["free_run_vaf"] > 95.0
    # asked for explicitly, the significance choice is kept
    sig = _fit(rec, select="significance")
    assert sig.selection_.info.details["select"] == "significance"


def test_in_sample_scores_are_chosen_by_the_bic_of_the_free_run_error():
    from narmax.selection.free_run import PathScore, choose_on_path

    def score(k: int, rmse: float) -> PathScore:
        return PathScore(list(range(k)), rmse, 0.0, False, np.zeros(k), "pem")

    # each term lowers the in-sample RMSE by 1 %: within 2 % of the best only at 21–22 terms, but not worth
    # log(n)/(2n) ≈ 1.1 % of RMSE per term at n = 256
    scores = [score(k, 1.0 * 0.99 ** k) for k in range(3, 23)]
    assert scores[choose_on_path(scores)].n_terms == 21
    assert scores[choose_on_path(scores, in_sample=256)].n_terms == 3
    # a term that halves the error is taken either way
    scores = [score(3, 1.0), score(4, 0.5), score(5, 0.499)]
    assert scores[choose_on_path(scores, in_sample=256)].n_terms == 4

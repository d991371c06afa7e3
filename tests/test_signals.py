"""Tests of narmax.systems.signals: uniform white input, multisine, noise at an exact SNR."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from narmax.errors import DataError, ParameterError
from narmax.systems.signals import (
    add_noise_snr,
    as_generator,
    check_snr,
    crest_factor,
    fresh_seed_sequence,
    multisine,
    realised_snr_db,
    uniform_white,
)

# ----------------------------------------------------------------------------- random sources


def test_as_generator_accepts_seed_sequence_and_generator():
    g = np.random.default_rng(3)
    assert as_generator(g) is g
    a = as_generator(np.random.SeedSequence(5)).standard_normal(3)
    b = as_generator(5).standard_normal(3)
    np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("bad", [None, -1, 1.5, "x", True])
def test_as_generator_rejects_missing_or_bad_sources(bad):
    with pytest.raises(ParameterError):
        as_generator(bad)


def test_fresh_seed_sequence_copies_and_ignores_earlier_spawns():
    parent = np.random.SeedSequence([7, 3])
    first = fresh_seed_sequence(parent).spawn(2)
    parent.spawn(5)  # the caller's own spawns must not shift the realization's streams
    again = fresh_seed_sequence(parent).spawn(2)
    assert [c.generate_state(2).tolist() for c in first] == [c.generate_state(2).tolist() for c in again]
    assert fresh_seed_sequence(parent) is not parent
    assert fresh_seed_sequence(4).generate_state(3).tolist() == np.random.SeedSequence(4).generate_state(3).tolist()
    assert fresh_seed_sequence(np.int64(4)).entropy == 4


@pytest.mark.parametrize("bad", [None, -1, 1.5, "x", True])
def test_fresh_seed_sequence_rejects_missing_or_bad_seeds(bad):
    with pytest.raises(ParameterError, match="seed must be"):
        fresh_seed_sequence(bad)


def test_check_snr():
    assert check_snr(None) is None
    assert check_snr(10) == 10.0 and isinstance(check_snr(10), float)
    assert check_snr(np.float32(-5.0)) == -5.0
    with pytest.raises(ParameterError, match="None"):
        check_snr(None, allow_none=False)
    for bad in (float("inf"), float("nan"), "loud", [1.0]):
        with pytest.raises(ParameterError, match="snr_db"):
            check_snr(bad)


# ----------------------------------------------------------------------------- uniform white


def test_uniform_white_is_the_papers_input():
    u = uniform_white(200_000, rng=0)
    half = np.sqrt(24.0)
    assert u.shape == (200_000,)
    assert np.all(np.abs(u) <= half)
    assert np.max(np.abs(u)) > 0.999 * half
    assert abs(np.mean(u)) < 0.02
    assert np.var(u) == pytest.approx(8.0, rel=0.01)
    # whiteness: lag-1 autocorrelation ~ 0
    assert abs(np.corrcoef(u[:-1], u[1:])[0, 1]) < 0.01


def test_uniform_white_variance_and_reproducibility():
    u = uniform_white(50_000, variance=2.0, rng=7)
    assert np.var(u) == pytest.approx(2.0, rel=0.02)
    assert np.max(np.abs(u)) <= np.sqrt(6.0)
    np.testing.assert_array_equal(u, uniform_white(50_000, variance=2.0, rng=7))
    assert not np.array_equal(u, uniform_white(50_000, variance=2.0, rng=8))


def test_uniform_white_does_not_touch_global_state():
    # the legacy global state is used on purpose: it must be left alone
    np.random.seed(123)  # noqa: NPY002
    before = np.random.random()  # noqa: NPY002
    np.random.seed(123)  # noqa: NPY002
    uniform_white(10, rng=1)
    multisine(rng=2)
    add_noise_snr(np.arange(10.0), 3.0, rng=3)
    assert np.random.random() == before  # noqa: NPY002


@pytest.mark.parametrize(
    ("kwargs", "exc"),
    [
        ({"n": 0}, DataError),
        ({"n": 10, "variance": 0.0}, ParameterError),
        ({"n": 10, "variance": float("nan")}, ParameterError),
        ({"n": 2.5}, ParameterError),
    ],
)
def test_uniform_white_rejects_bad_arguments(kwargs, exc):
    with pytest.raises(exc):
        uniform_white(rng=0, **kwargs)


def test_uniform_white_requires_rng():
    with pytest.raises(ParameterError, match="explicit rng"):
        uniform_white(10, rng=None)


# ----------------------------------------------------------------------------- multisine


def test_multisine_defaults_mirror_the_flight_test():
    ms = multisine(rng=0)
    u, cf = ms  # unpacks as (signal, crest factor)
    assert u.shape == (5200,)
    assert ms.fs == 200.0
    assert ms.fs_gen == 400.0
    assert cf == pytest.approx(crest_factor(u))
    assert np.max(np.abs(u)) == pytest.approx(1.0)
    assert ms.frequencies[0] == pytest.approx(3.0)
    assert ms.frequencies[-1] == pytest.approx(35.0)
    assert ms.frequencies.size == 833  # 3..35 Hz at 1/26 Hz resolution
    # the energy is in the band
    spec = np.abs(np.fft.rfft(u)) ** 2
    f = np.fft.rfftfreq(u.size, 1 / ms.fs)
    in_band = (f >= 2.9) & (f <= 35.1)
    assert spec[in_band].sum() / spec.sum() > 0.999


def test_multisine_random_phases_are_seeded():
    a = multisine(rng=1, amplitude=0.5)
    b = multisine(rng=1, amplitude=0.5)
    c = multisine(rng=2, amplitude=0.5)
    np.testing.assert_array_equal(a.signal, b.signal)
    assert not np.allclose(a.signal, c.signal)
    assert np.max(np.abs(a.signal)) == pytest.approx(0.5)
    # a random-phase multisine with many lines has a Gaussian-like crest factor
    assert 2.5 < a.crest_factor < 5.0


def test_multisine_schroeder_phases_need_no_rng_and_have_low_crest_factor():
    ms = multisine(phases="schroeder")
    assert ms.crest_factor < 2.2
    assert ms.crest_factor < multisine(rng=0).crest_factor


def test_multisine_without_decimation_is_periodic_sum_of_cosines():
    ms = multisine(fs_gen=100.0, f_lo=1.0, f_hi=3.0, duration=2.0, decimate=1, rng=4)
    t = np.arange(200) / 100.0
    ref = sum(np.cos(2 * np.pi * f * t + p) for f, p in zip(ms.frequencies, ms.phases, strict=True))
    ref = ref / np.max(np.abs(ref))
    np.testing.assert_allclose(ms.signal, ref, atol=1e-12)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"f_hi": 90.0},  # above the pass band of the 200 Hz output
        {"f_lo": 40.0, "f_hi": 35.0},
        {"duration": 0.0},
        {"fs_gen": -1.0},
        {"decimate": 0},
        {"phases": "chirp"},
        {"amplitude": 0.0},
        {"f_lo": 3.01, "f_hi": 3.02},  # no line at 1/26 Hz resolution
    ],
)
def test_multisine_rejects_bad_arguments(kwargs):
    with pytest.raises(ParameterError):
        multisine(rng=0, **kwargs)


def test_multisine_random_phases_require_rng():
    with pytest.raises(ParameterError, match="explicit rng"):
        multisine()


def test_crest_factor_of_a_sine():
    t = np.arange(1000) / 1000
    assert crest_factor(np.sin(2 * np.pi * 5 * t)) == pytest.approx(np.sqrt(2), rel=1e-6)
    with pytest.raises(DataError):
        crest_factor(np.zeros(4))


# ----------------------------------------------------------------------------- noise at an SNR


@settings(max_examples=25, deadline=None)
@given(snr=st.floats(-10.0, 60.0), seed=st.integers(0, 2**31), n=st.integers(20, 2000))
def test_add_noise_snr_is_exact(snr, seed, n):
    y = np.sin(np.arange(n) * 0.3) + 0.1 * np.arange(n) / n
    z, e = add_noise_snr(y, snr, rng=seed)
    np.testing.assert_allclose(z, y + e)
    assert realised_snr_db(y, e) == pytest.approx(snr, abs=1e-9)


def test_add_noise_snr_is_gaussian_white_and_reproducible():
    y = uniform_white(100_000, rng=0)
    z, e = add_noise_snr(y, 10.0, rng=1)
    z2, e2 = add_noise_snr(y, 10.0, rng=1)
    np.testing.assert_array_equal(e, e2)
    assert np.var(e) == pytest.approx(np.var(y) / 10.0, rel=1e-12)
    assert abs(np.corrcoef(e[:-1], e[1:])[0, 1]) < 0.01
    kurtosis = np.mean((e - e.mean()) ** 4) / np.var(e) ** 2
    assert kurtosis == pytest.approx(3.0, abs=0.1)


@pytest.mark.parametrize("snr", [float("inf"), float("-inf"), float("nan"), "loud", None])
def test_add_noise_snr_rejects_non_finite_snr(snr):
    with pytest.raises(ParameterError):
        add_noise_snr(np.arange(10.0), snr, rng=0)


@pytest.mark.parametrize("y", [np.ones(10), np.array([1.0]), np.array([1.0, np.nan, 2.0]), np.ones((3, 3))])
def test_add_noise_snr_rejects_bad_signals(y):
    with pytest.raises(DataError):
        add_noise_snr(y, 10.0, rng=0)

"""The known-structure systems of narmax.systems.benchmarks: streams, reproducibility, equations."""

from __future__ import annotations

import numpy as np
import pytest

import narmax
from narmax.systems.benchmarks import Realization, get_system, system_names

# a length every system accepts and that is quick for the aeroelastic one; its noise level where None
# would mean noise-free
N = 600


def _snr(name: str) -> float | None:
    return get_system(name).default_snr_db[0]


@pytest.mark.parametrize("name", system_names())
def test_realization_is_reproducible_from_its_seed_and_seeds_differ(name: str) -> None:
    system = get_system(name)
    a = system.simulate(N, _snr(name), 11)
    b = system.simulate(N, _snr(name), 11)
    for x, y in ((a.record.u, b.record.u), (a.record.z, b.record.z), (a.noise, b.noise)):
        np.testing.assert_array_equal(x, y)
    # an integer seed and SeedSequence(seed) are the same seed, whatever the caller spawned before
    seq = np.random.SeedSequence(11)
    seq.spawn(3)
    c = system.simulate(N, _snr(name), seq)
    np.testing.assert_array_equal(c.record.z, a.record.z)
    # another seed: another input and another noise sequence
    d = system.simulate(N, _snr(name), 12)
    assert not np.any(d.record.u == a.record.u)
    assert not np.any(d.noise[50:] == a.noise[50:])


@pytest.mark.parametrize("name", system_names())
def test_input_and_noise_come_from_the_two_spawned_streams(name: str) -> None:
    """seed -> SeedSequence(seed).spawn(2) = (input stream, noise stream): same input at every SNR."""
    system = get_system(name)
    if system.default_snr_db[0] is None:
        quiet, loud = system.simulate(N, 30.0, 5), system.simulate(N, 5.0, 5)
    else:
        quiet, loud = system.simulate(N, 20.0, 5), system.simulate(N, 5.0, 5)
    np.testing.assert_array_equal(quiet.record.u, loud.record.u)
    # the noise is the same standard-normal draw, scaled
    ratio = loud.noise[10:] / quiet.noise[10:]
    np.testing.assert_allclose(ratio, ratio[0], rtol=1e-9)
    assert ratio[0] > 1.0


@pytest.mark.parametrize("name", system_names())
def test_realization_satisfies_its_true_model(name: str) -> None:
    """z(n) = (true terms with the realised e)·θ + e(n) on every row whose lagged e lies in the record."""
    system = get_system(name)
    real = system.simulate(N, _snr(name), 3)
    assert isinstance(real, Realization)
    record, terms, coefs = real
    assert (terms, list(coefs)) == (system.truth()[0], list(system.truth()[1]))
    assert real.candidates == system.default_candidates
    assert set(terms) <= set(narmax.parse_spec(real.candidates).texts)
    design = narmax.Design([narmax.Term.parse(t) for t in terms], record)
    m = design.max_lag
    eps = real.noise[m:]
    lhs = design.target[m:]
    rhs = (design.matrix(eps) @ coefs + eps)[m:]
    np.testing.assert_allclose(lhs, rhs, rtol=0, atol=1e-9 * np.max(np.abs(lhs)))


def test_new_systems_definitions() -> None:
    d = get_system("poly-d")
    assert len(narmax.parse_spec(d.default_candidates)) == 165 and d.default_n == (500,)
    assert sorted(d.truth()[0]) == sorted(["z(n-1)", "z(n-3)", "u(n-1)", "u(n-2)*z(n-2)", "u(n-4)^3"])
    s = get_system("additive-tanh")
    assert len(narmax.parse_spec(s.default_candidates)) == 27 and s.default_n == (20_000,)
    terms, coefs = s.truth()
    truth = dict(zip(terms, coefs, strict=True))
    assert len(truth) == 10
    # AR part: poles 0.8e^(±0.5i), 0.6e^(±1.4i); noise model C(q) = 1 + 0.3q^-1 - 0.15q^-2
    ar = [truth[f"z(n-{k})"] for k in range(1, 5)]
    np.testing.assert_allclose(np.sort(np.abs(np.roots([1.0, *(-a for a in ar)]))), [0.6, 0.6, 0.8, 0.8])
    assert (truth["e(n-1)"], truth["e(n-2)"], truth["tanh[u(n-1)]"], truth["tanh[u(n-3)]"]) == (0.3, -0.15, 1.0, 0.5)
    u = s.simulate(20_000, None, 0).record.u
    assert -2.5 <= u.min() < -2.49 and 2.49 < u.max() <= 2.5
    assert s.to_dict()["input"] == "uniform on [-2.5, 2.5]"
    assert get_system("poly-a").to_dict()["input"] == "uniform on [-1, 1]"
    assert get_system("billings").to_dict()["input"] == "Gaussian, unit variance"

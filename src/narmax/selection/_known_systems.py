"""Simulated systems with known structure, used by the selection tests and benchmarks.

Each function returns a :class:`KnownSystem`: one realization (input, output, noise), the true
terms and coefficients, and the candidate spec the issue prescribes for it.  Every realization is
drawn from ``np.random.default_rng(np.random.SeedSequence(seed))``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.signal

from ..data import Record

__all__ = ["KnownSystem", "system_s1", "system_s2", "system_s3", "system_s4", "speed_system", "SYSTEMS"]


@dataclass
class KnownSystem:
    """One realization of a system with known structure."""

    name: str
    record: Record
    true_terms: list[str]
    true_theta: np.ndarray
    spec: str
    e: np.ndarray


def _rng(seed: int | np.random.SeedSequence) -> np.random.Generator:
    if isinstance(seed, np.random.SeedSequence):
        return np.random.default_rng(seed)
    return np.random.default_rng(np.random.SeedSequence(seed))


def system_s1(seed: int | np.random.SeedSequence, n: int = 1000) -> KnownSystem:
    """z(n) = 0.2z(n−1) + 0.1z(n−1)u(n−1) + 0.9u(n−2) + e(n); u ~ U(−1,1), e ~ N(0, 0.05²)."""
    rng = _rng(seed)
    u = rng.uniform(-1.0, 1.0, n)
    e = rng.normal(0.0, 0.05, n)
    z = np.zeros(n)
    for k in range(2, n):
        z[k] = 0.2 * z[k - 1] + 0.1 * z[k - 1] * u[k - 1] + 0.9 * u[k - 2] + e[k]
    return KnownSystem(
        "S1",
        Record(u, z),
        ["z(n-1)", "u(n-1)*z(n-1)", "u(n-2)"],
        np.array([0.2, 0.1, 0.9]),
        "poly:nu=2,nz=2,ne=0,degree=2,umin=1",
        e,
    )


def system_s2(seed: int | np.random.SeedSequence, n: int = 500) -> KnownSystem:
    """z(n) = −0.605z(n−1) − 0.163z(n−2)² + 0.588u(n−1) − 0.24u(n−2) + e(n); u ~ U(−1,1), e ~ N(0, 0.1²)."""
    rng = _rng(seed)
    u = rng.uniform(-1.0, 1.0, n)
    e = rng.normal(0.0, 0.1, n)
    z = np.zeros(n)
    for k in range(2, n):
        z[k] = -0.605 * z[k - 1] - 0.163 * z[k - 2] ** 2 + 0.588 * u[k - 1] - 0.24 * u[k - 2] + e[k]
    return KnownSystem(
        "S2",
        Record(u, z),
        ["z(n-1)", "z(n-2)^2", "u(n-1)", "u(n-2)"],
        np.array([-0.605, -0.163, 0.588, -0.24]),
        "poly:nu=2,nz=2,ne=0,degree=3,umin=1",
        e,
    )


def system_s3(seed: int | np.random.SeedSequence, n: int = 2000) -> KnownSystem:
    """Billings' NARMAX example: z(n)=0.5z(n−1)+u(n−2)+0.1u(n−2)²+0.5e(n−1)+0.1u(n−1)e(n−2)+e(n).

    u ~ N(0, 1), e ~ N(0, 0.2²).
    """
    rng = _rng(seed)
    u = rng.normal(0.0, 1.0, n)
    e = rng.normal(0.0, 0.2, n)
    z = np.zeros(n)
    for k in range(2, n):
        z[k] = (
            0.5 * z[k - 1]
            + u[k - 2]
            + 0.1 * u[k - 2] ** 2
            + 0.5 * e[k - 1]
            + 0.1 * u[k - 1] * e[k - 2]
            + e[k]
        )
    return KnownSystem(
        "S3",
        Record(u, z),
        ["z(n-1)", "u(n-2)", "u(n-2)^2", "e(n-1)", "u(n-1)*e(n-2)"],
        np.array([0.5, 1.0, 0.1, 0.5, 0.1]),
        "poly:nu=2,nz=2,ne=2,degree=2,umin=1",
        e,
    )


def system_s4(seed: int | np.random.SeedSequence, n: int = 500) -> KnownSystem:
    """z(n) = 0.5z(n−1) − 0.3z(n−3) + 0.6u(n−1) + 0.4u(n−2)z(n−2) − 0.35u(n−4)³ + e(n).

    u ~ U(−1,1), e ~ N(0, 0.1²); candidates: 4 lags, degree 3 (165 terms), N = 500 — the full
    model leaves 331 of 496 rows as degrees of freedom.
    """
    rng = _rng(seed)
    u = rng.uniform(-1.0, 1.0, n)
    e = rng.normal(0.0, 0.1, n)
    z = np.zeros(n)
    for k in range(4, n):
        z[k] = (
            0.5 * z[k - 1]
            - 0.3 * z[k - 3]
            + 0.6 * u[k - 1]
            + 0.4 * u[k - 2] * z[k - 2]
            - 0.35 * u[k - 4] ** 3
            + e[k]
        )
    return KnownSystem(
        "S4",
        Record(u, z),
        ["z(n-1)", "z(n-3)", "u(n-1)", "u(n-2)*z(n-2)", "u(n-4)^3"],
        np.array([0.5, -0.3, 0.6, 0.4, -0.35]),
        "poly:nu=4,nz=4,ne=0,degree=3,umin=1",
        e,
    )


# the speed benchmark: a 4th-order linear system driven through u and tanh(u), with coloured noise
_POLES = np.array([0.8 * np.exp(0.5j), 0.8 * np.exp(-0.5j), 0.6 * np.exp(1.4j), 0.6 * np.exp(-1.4j)])
_A = np.real(np.poly(_POLES))  # 1, a1..a4 of A(q) = 1 + a1 q^-1 + ...
_C = np.array([1.0, 0.3, -0.15])  # noise model C(q); 1/C - 1/2 is strictly positive real, so ELS converges


def speed_system(seed: int | np.random.SeedSequence, n: int = 80_000, noise_std: float = 0.5) -> KnownSystem:
    """A(q)z(n) = 0.6u(n−1) − 0.3u(n−2) + tanh u(n−1) + 0.5 tanh u(n−3) + C(q)e(n).

    Poles of 1/A at 0.8e^(±0.5i) and 0.6e^(±1.4i); C(q) = 1 + 0.3q⁻¹ − 0.15q⁻²; u ~ U(−2.5, 2.5),
    e ~ N(0, noise_std²).  In NARMAX form it has 10 of the 27 terms of
    ``additive:nu=4,nz=4,ne=4,basis=tanh``: z(n−1…4), u(n−1), u(n−2), tanh[u(n−1)], tanh[u(n−3)],
    e(n−1) and e(n−2).
    """
    rng = _rng(seed)
    u = rng.uniform(-2.5, 2.5, n)
    e = rng.normal(0.0, noise_std, n)
    x = np.zeros(n)
    x[1:] += 0.6 * u[:-1] + np.tanh(u[:-1])
    x[2:] += -0.3 * u[:-2]
    x[3:] += 0.5 * np.tanh(u[:-3])
    x += scipy.signal.lfilter(_C, [1.0], e)
    z = scipy.signal.lfilter([1.0], _A, x)
    a = -_A[1:]
    terms = [
        "z(n-1)",
        "z(n-2)",
        "z(n-3)",
        "z(n-4)",
        "u(n-1)",
        "u(n-2)",
        "tanh[u(n-1)]",
        "tanh[u(n-3)]",
        "e(n-1)",
        "e(n-2)",
    ]
    theta = np.concatenate([a, [0.6, -0.3, 1.0, 0.5], _C[1:]])
    return KnownSystem("speed", Record(u, z), terms, theta, "additive:nu=4,nz=4,ne=4,basis=tanh", e)


def system_s5(seed: int | np.random.SeedSequence, n: int = 20_000) -> KnownSystem:
    """The speed-benchmark system (:func:`speed_system`) at N = 20,000 (accuracy check)."""
    out = speed_system(seed, n=n)
    out.name = "S5"
    return out


SYSTEMS = {"S1": system_s1, "S2": system_s2, "S3": system_s3, "S4": system_s4, "S5": system_s5}

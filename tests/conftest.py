"""Shared fixtures: small known systems with known structure."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

SHARED_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"


def billings_narmax(n: int = 2000, seed: int = 0):
    """z(n) = 0.5z(n-1) + u(n-2) + 0.1u(n-2)^2 + 0.5e(n-1) + 0.1u(n-1)e(n-2) + e(n)."""
    rng = np.random.default_rng(seed)
    u = rng.normal(size=n)
    e = rng.normal(scale=0.2, size=n)
    z = np.zeros(n)
    for k in range(2, n):
        z[k] = 0.5 * z[k - 1] + u[k - 2] + 0.1 * u[k - 2] ** 2 + 0.5 * e[k - 1] + 0.1 * u[k - 1] * e[k - 2] + e[k]
    return u, z, e


BILLINGS_TERMS = ["z(n-1)", "u(n-2)", "u(n-2)^2", "e(n-1)", "u(n-1)*e(n-2)"]
BILLINGS_THETA = np.array([0.5, 1.0, 0.1, 0.5, 0.1])


@pytest.fixture
def billings():
    return billings_narmax()


@pytest.fixture
def shared_data() -> Path:
    if not SHARED_DATA.is_dir():
        pytest.skip("../shared/data is not present")
    return SHARED_DATA

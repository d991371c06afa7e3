"""Shared fixtures: small known systems with known structure, a local Dask cluster."""

from __future__ import annotations

import logging
from collections.abc import Iterator
from pathlib import Path
from typing import Any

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


@pytest.fixture(scope="module")
def dask_cluster() -> Iterator[Any]:
    """A LocalCluster of two single-threaded worker processes on 127.0.0.1 (distributed is a test dependency)."""
    import distributed

    cluster = distributed.LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=True,
        host="127.0.0.1",
        dashboard_address=None,
        scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},  # health routes only, free port
        silence_logs=logging.ERROR,
    )
    try:
        yield cluster
    finally:
        cluster.close()

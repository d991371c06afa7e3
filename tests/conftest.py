"""Shared fixtures: the shared real-data folder and a local Dask cluster.

Systems of known structure come from :mod:`narmax.systems.benchmarks` (``get_system``), not from here.
"""

from __future__ import annotations

import logging
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

SHARED_DATA = Path(__file__).resolve().parents[1].parent / "shared" / "data"


@pytest.fixture
def shared_data() -> Path:
    if not SHARED_DATA.is_dir():
        pytest.skip("../shared/data is not present")
    return SHARED_DATA


@pytest.fixture
def f16(shared_data: Path) -> Any:
    """The F-16 ground-vibration record as an (N, 3) array: force, voltage, acceleration (skips when absent)."""
    import numpy as np

    path = shared_data / "f16_gvt" / "f-16.txt"
    if not path.is_file():
        pytest.skip("../shared/data/f16_gvt/f-16.txt is not present")
    return np.loadtxt(path, delimiter=",")


@pytest.fixture
def tanks(shared_data: Path) -> Any:
    """The Cascaded Tanks benchmark table (uEst, yEst, uVal, yVal; skips when absent)."""
    import pandas as pd

    path = shared_data / "cascaded_tanks" / "dataBenchmark.csv"
    if not path.is_file():
        pytest.skip("../shared/data/cascaded_tanks/dataBenchmark.csv is not present")
    return pd.read_csv(path)


@pytest.fixture(scope="module")
def dask_cluster() -> Iterator[Any]:
    """A LocalCluster of two single-threaded worker processes on 127.0.0.1 (distributed is a test dependency)."""
    import dask
    import distributed

    # started as docs/montecarlo.md tells a cluster to be started: without Dask's malloc trimming
    with dask.config.set({"distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None}):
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

"""Fixtures for the Dask executor tests: a real cluster on loopback (one `dask scheduler`, two
`dask worker` processes, started with the `dask` command), the demo's rendered images, and the
local executor's results on them: the oracle every Dask result is checked against."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest


@pytest.fixture(scope="session")
def gate_dir(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("gate")


@pytest.fixture(scope="session")
def cluster(tmp_path_factory, gate_dir):
    pytest.importorskip("distributed", reason="the Dask executor tests need `distributed` "
                                              "(pip install 'camsensor[dask]'; CI installs it with .[dev])")
    from cluster import LocalDaskCluster   # bench/cluster.py, which bench/bench_dask.py also runs

    with LocalDaskCluster(tmp_path_factory.mktemp("dask"), n_workers=2, env={"CAMSENSOR_TEST_GATE_DIR": str(gate_dir)},
                          preload=Path(__file__).parent / "gate_preload.py") as c:
        yield c


@pytest.fixture(scope="session")
def dask_client(cluster):
    with cluster.client() as client:
        yield client


@pytest.fixture(scope="session")
def demo():
    """Three range-tagged sessions of 4 rendered VGA images each (core.synthetic), and their truth."""
    from camsensor.core.synthetic import demo_sessions

    return demo_sessions(np.random.default_rng(7), n_per_session=4)

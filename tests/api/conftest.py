"""Fixtures for API tests: the real app on a temporary data dir, demo seeding off,
and rendered synthetic images (known truth from camsensor.core.synthetic)."""

from __future__ import annotations

from contextlib import contextmanager

import numpy as np
import pytest
from fastapi.testclient import TestClient

from camsensor.app import create_app
from camsensor.settings import Settings



@pytest.fixture(scope="session")
def demo():
    """Three range-tagged sessions of 4 rendered VGA images each, and their truth."""
    from camsensor.core.synthetic import demo_sessions

    sessions, truth = demo_sessions(np.random.default_rng(7), n_per_session=4)
    return sessions, truth


@pytest.fixture
def data_dir(tmp_path):
    return tmp_path / "data"


@pytest.fixture
def make_client(data_dir):
    """make_client(**settings) -> a TestClient context on the shared data dir (lifespan runs)."""
    @contextmanager
    def make(**overrides):
        settings = Settings(**{"data_dir": data_dir, "demo": False, "workers": 2, **overrides})
        with TestClient(create_app(settings)) as client:
            yield client
    return make


@pytest.fixture
def client(make_client):
    with make_client() as c:
        yield c

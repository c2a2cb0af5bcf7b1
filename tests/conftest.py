"""Fixtures shared across folders: the real app on a temporary data dir (API and hardening
tests; each folder's conftest sets `client_settings`), and one headless Chromium for every
browser test module (Playwright's sync API allows one running instance per thread).

Without /usr/bin/chromium (or Playwright) browser tests are skipped, unless
CAMSENSOR_REQUIRE_BROWSER=1 (CI), then they fail."""

from __future__ import annotations

import os
from contextlib import contextmanager

import pytest
from fastapi.testclient import TestClient

from camsensor.api.app import create_app
from camsensor.settings import Settings

CHROMIUM = "/usr/bin/chromium"
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
                 "--disable-component-update", "--disable-sync", "--no-first-run"]


@pytest.fixture
def client_settings() -> dict:
    """Settings overrides for `make_client`; demo seeding is always off unless a test asks."""
    return {}


@pytest.fixture
def data_dir(tmp_path):
    return tmp_path / "data"


@pytest.fixture
def make_client(data_dir, client_settings):
    """make_client(**settings) -> a TestClient context on the shared data dir (lifespan runs)."""
    @contextmanager
    def make(**overrides):
        settings = Settings(**{"data_dir": data_dir, "demo": False, **client_settings, **overrides})
        with TestClient(create_app(settings), base_url="http://127.0.0.1") as client:
            yield client
    return make


@pytest.fixture
def client(make_client):
    with make_client() as c:
        yield c


def _require_browser():
    required = os.environ.get("CAMSENSOR_REQUIRE_BROWSER") == "1"
    problem = None
    if not os.access(CHROMIUM, os.X_OK):
        problem = f"{CHROMIUM} is missing (apt-get install chromium)"
    else:
        try:
            import playwright.sync_api  # noqa: F401
        except ImportError:
            problem = "playwright is not installed (pip install -e '.[dev]')"
    if problem:
        if required:
            pytest.fail(f"browser tests are required (CAMSENSOR_REQUIRE_BROWSER=1) but {problem}")
        pytest.skip(problem)


@pytest.fixture(scope="session")
def browser_available():
    """Skips (or, in CI, fails) the test when there is no Chromium or Playwright."""
    _require_browser()


@pytest.fixture(scope="module")
def browser(browser_available):
    """Per module: Playwright's sync API keeps an event loop running in this thread while it is
    open, and tests that call asyncio.run (tests/hardening) must not run inside it."""
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        yield b
        b.close()


TINY_INDEX_HTML = "<!doctype html><title>dash</title>"


@pytest.fixture
def tiny_frontend(tmp_path):
    """make(app_js) -> a frontend dir holding index.html (TINY_INDEX_HTML) and js/app.js (app_js)."""
    def make(app_js: str = "export {};"):
        frontend = tmp_path / "frontend"
        (frontend / "js").mkdir(parents=True)
        (frontend / "index.html").write_text(TINY_INDEX_HTML)
        (frontend / "js" / "app.js").write_text(app_js)
        return frontend
    return make


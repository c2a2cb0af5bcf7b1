"""Browser tests: a real camsensor server (uvicorn in a subprocess, temporary data dir) and
Debian's headless chromium driven by Playwright's sync API.

Without /usr/bin/chromium (or Playwright) the tests are skipped, unless
CAMSENSOR_REQUIRE_BROWSER=1 (CI), then they fail. Screenshots go to test-artifacts/screenshots/.
"""

from __future__ import annotations

import socket
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
SCREENSHOTS = REPO / "test-artifacts" / "screenshots"
VIEWPORT = {"width": 1280, "height": 800}
START_TIMEOUT_S = 60

pytestmark = pytest.mark.browser


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class Server:
    """`camsensor serve` in a subprocess on a free port; stopped at the end of the test session."""

    def __init__(self, data_dir: Path, demo: bool):
        self.port = _free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.log_path = data_dir.parent / f"server-{self.port}.log"
        code = ("from camsensor.api.serve import serve; "
                f"serve(host='127.0.0.1', port={self.port}, data_dir={str(data_dir)!r}, demo={demo!r}, "
                "workers=2, log_level='warning')")
        self.log = open(self.log_path, "w")
        self.proc = subprocess.Popen([sys.executable, "-c", code], stdout=self.log, stderr=subprocess.STDOUT,
                                     cwd=str(REPO))
        deadline = time.monotonic() + START_TIMEOUT_S
        while True:
            try:
                with urllib.request.urlopen(self.url + "/api/health", timeout=2) as r:
                    if r.status == 200:
                        return
            except OSError:
                pass
            if self.proc.poll() is not None or time.monotonic() > deadline:
                self.stop()
                raise RuntimeError(f"the server did not start; its log:\n{self.log_path.read_text()}")
            time.sleep(0.2)

    def api(self, path: str):
        import json

        with urllib.request.urlopen(self.url + path, timeout=10) as r:
            return json.loads(r.read())

    def stop(self):
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=15)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self.log.close()


@pytest.fixture(scope="session")
def servers(tmp_path_factory, browser_available):
    """servers(demo=True|False) -> a running Server (one of each kind per test session); without a
    browser (tests/conftest.py) they skip, or fail in CI, before starting servers."""
    running: dict[bool, Server] = {}

    def get(demo: bool) -> Server:
        if demo not in running:
            running[demo] = Server(tmp_path_factory.mktemp("demo-data" if demo else "data") / "data", demo)
        return running[demo]

    yield get
    for server in running.values():
        server.stop()


class Problems:
    """Everything the page should never do: console errors, uncaught exceptions, dialogs."""

    def __init__(self):
        self.errors: list[str] = []
        self.dialogs: list[str] = []
        self.allowed: list[str] = []

    def allow(self, url_part: str):
        """A 4xx the test provokes on purpose: chromium logs it as a console error; ignore those."""
        self.allowed.append(url_part)

    def console(self, msg):
        if msg.type != "error":
            return
        url = (msg.location or {}).get("url", "")
        if msg.text.startswith("Failed to load resource") and any(a in url for a in self.allowed):
            return
        self.errors.append(f"console.error: {msg.text} ({url})")

    def check(self):
        assert not self.dialogs, f"a dialog fired (user text executed?): {self.dialogs}"
        assert not self.errors, "browser console errors:\n" + "\n".join(self.errors)


# Every wait is on a DOM condition or the server's answer; these are only deadlines for them (a
# loaded 2-core machine can take seconds per step), never fixed pauses.
WAIT_MS = 60_000


@pytest.fixture
def page(browser):
    from playwright.sync_api import expect

    expect.set_options(timeout=WAIT_MS)   # expect(...) waits for its condition up to this (Playwright's default: 5 s)
    context = browser.new_context(viewport=VIEWPORT, accept_downloads=True)
    pg = context.new_page()
    pg.set_default_timeout(WAIT_MS)
    problems = Problems()
    pg.on("console", problems.console)
    pg.on("pageerror", lambda e: problems.errors.append(f"pageerror: {e}"))

    def on_dialog(d):
        problems.dialogs.append(f"{d.type}: {d.message}")
        d.dismiss()

    pg.on("dialog", on_dialog)
    pg.problems = problems
    yield pg
    context.close()
    problems.check()


FRAMES_DRAWN_JS = "() => new Promise((done) => requestAnimationFrame(() => requestAnimationFrame(done)))"


@pytest.fixture(scope="session")
def shot():
    """shot(page, name): a full-page screenshot in test-artifacts/screenshots/<name>.png."""
    SCREENSHOTS.mkdir(parents=True, exist_ok=True)

    def take(pg, name: str):
        pg.evaluate(FRAMES_DRAWN_JS)   # the frames already asked for are painted (plotly's last draw included)
        pg.screenshot(path=str(SCREENSHOTS / f"{name}.png"), full_page=True)

    return take

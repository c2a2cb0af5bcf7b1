"""The web process never imports OpenCV: detection, demo rendering, analyses and camera checks run in workers.

Oracle: the server process's own memory map (/proc/PID/maps), which lists every shared
library it loaded; OpenCV's extension module lives in site-packages/cv2/."""

from __future__ import annotations

import sys
import time
from pathlib import Path

import httpx
import pytest

sys.path.insert(0, str(Path(__file__).parents[1] / "hardening"))
from realserver import RealServer  # noqa: E402

pytestmark = [pytest.mark.slow, pytest.mark.skipif(not Path("/proc/self/maps").exists(), reason="needs Linux /proc")]
DEADLINE_S = 300   # a deadline, not a timing assertion: the demo renders and analyses 36 images


def _wait_for(url: str, predicate, what: str):
    deadline = time.monotonic() + DEADLINE_S
    while time.monotonic() < deadline:
        value = httpx.get(url, timeout=10).json()
        if predicate(value):
            return value
        time.sleep(0.5)
    raise AssertionError(f"{what} not reached after {DEADLINE_S} s")


def _loads_cv2(pid: int) -> bool:
    maps = Path(f"/proc/{pid}/maps").read_text()
    return any("/cv2/" in line for line in maps.splitlines())


def test_the_web_process_never_loads_opencv(tmp_path):
    with RealServer(tmp_path / "data", demo=True, env={"CAMSENSOR_WORKERS": "2"}) as server:
        projects = _wait_for(server.url + "/api/projects", lambda ps: ps and ps[0]["latest_analysis"],
                             "the demo project with its analysis")
        project_id = projects[0]["id"]
        demo = _wait_for(f"{server.url}/api/projects/{project_id}/analyses",
                         lambda rows: rows and rows[0]["state"] in ("succeeded", "failed"), "the demo analysis")
        assert demo[0]["state"] == "succeeded", demo[0]["message"]
        r = httpx.post(f"{server.url}/api/projects/{project_id}/analyses", json={"model": "opencv5"}, timeout=30)
        assert r.status_code == 202, r.text
        bad = httpx.post(f"{server.url}/api/projects/{project_id}/analyses", json={"model": "nope"}, timeout=30)
        assert bad.status_code == 422 and "unknown camera model" in bad.text   # validated in the web process
        done = _wait_for(f"{server.url}/api/analyses/{r.json()['id']}",
                         lambda a: a["state"] in ("succeeded", "failed"), "the posted analysis")
        assert done["state"] == "succeeded", done["message"]
        session = httpx.get(f"{server.url}/api/projects/{project_id}/sessions", timeout=30).json()[0]
        checked = httpx.get(f"{server.url}/api/analyses/{done['id']}/check", params={"session": session["id"]},
                            timeout=DEADLINE_S)   # "Check a camera" recalibrates: in a worker too
        assert checked.status_code == 200 and checked.json()["session"]["id"] == session["id"], checked.text
        assert not _loads_cv2(server.proc.pid), "the web process mapped OpenCV's library"
        worker_pids = [int(p.name) for p in Path("/proc").iterdir() if p.name.isdigit()
                       and _parent(int(p.name)) == server.proc.pid]
        assert any(_loads_cv2(pid) for pid in worker_pids), "control: the workers load OpenCV, so the check sees it"


def _parent(pid: int) -> int | None:
    try:
        return int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[1])
    except (OSError, IndexError, ValueError):
        return None

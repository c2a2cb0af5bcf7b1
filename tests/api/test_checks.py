"""GET /api/analyses/{id}/check?session=ID: "Check a camera" over HTTP, on real photos.

Oracle: OpenCV's stereo pair (tests/data): the left camera's own photos agree with its model; the
right camera's photos do not (another camera: the verdict is poor, the intrinsics' drift named).
The check runs in a worker: this process' check_camera is made to fail, and the answers hold."""

import time
from pathlib import Path

from api_helpers import WAIT_S, create_project, create_session, upload, wait_for

DATA = Path(__file__).resolve().parents[1] / "data" / "opencv_left_right"
BOARD = {"type": "chessboard", "cols": 9, "rows": 6, "square_mm": 25}


def _photos(prefix):
    return [(p.name, p.read_bytes()) for p in sorted(DATA.glob(f"{prefix}*.jpg"))]


def _check(client, analysis_id, session_id):
    """The check, once the session's photos are detected (409 "still being detected" until then)."""
    deadline = time.monotonic() + WAIT_S
    while True:
        r = client.get(f"/api/analyses/{analysis_id}/check", params={"session": session_id})
        if r.status_code != 409 or "still being detected" not in r.text or time.monotonic() > deadline:
            return r
        time.sleep(0.3)


def test_check_a_camera_over_http(client, monkeypatch):
    import camsensor.core.health_check
    from camsensor.service.jobs.pool import PoolFull

    def not_here(*_args, **_kw):
        raise AssertionError("the check ran in the web process")

    monkeypatch.setattr(camsensor.core.health_check, "check_camera", not_here)
    project = create_project(client, "stereo")
    left = create_session(client, project["id"], "left", None, BOARD)
    upload(client, left["id"], _photos("left"))
    a = client.post(f"/api/projects/{project['id']}/analyses",
                    json={"model": "radtan", "session_ids": [left["id"]]}).json()
    assert wait_for(client, a["id"])["state"] == "succeeded"
    right = create_session(client, project["id"], "right camera", None, BOARD)
    empty = create_session(client, project["id"], "nothing yet", None, BOARD)
    upload(client, right["id"], _photos("right"))
    wrong_grid = create_session(client, project["id"], "wrong grid", None, {**BOARD, "cols": 12, "rows": 9})
    upload(client, wrong_grid["id"], _photos("left")[:2])

    same = _check(client, a["id"], left["id"])
    assert same.status_code == 200, same.text
    body = same.json()
    assert body["verdict"] != "poor" and body["session"]["label"] == "left" and body["next_step"]
    other = _check(client, a["id"], right["id"])
    assert other.status_code == 200, other.text
    body = other.json()
    assert body["verdict"] == "poor" and body["drift"]["p_value"] < 0.001
    assert {f["code"] for f in body["findings"]} >= {"intrinsics_drift"}
    nothing = client.get(f"/api/analyses/{a['id']}/check", params={"session": empty["id"]})
    assert nothing.status_code == 409 and "no photos to check" in nothing.json()["detail"]
    assert client.get(f"/api/analyses/{a['id']}/check", params={"session": 99999}).status_code == 404
    unusable = _check(client, a["id"], wrong_grid["id"])   # the worker's refusal, in its words
    assert unusable.status_code == 409, unusable.text
    assert unusable.json()["detail"].startswith(f"cannot check session wrong grid against analysis {a['id']}: "
                                                "no usable image to check: left")

    def full(*_args, **_kw):
        raise PoolFull("16 tasks are queued")

    monkeypatch.setattr(client.app.state.runner, "interactive", full)
    busy = client.get(f"/api/analyses/{a['id']}/check", params={"session": left["id"]})
    assert busy.status_code == 503 and busy.headers["Retry-After"] == "5"
    assert "no worker is free for the check now" in busy.json()["detail"]

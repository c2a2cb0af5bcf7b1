"""Rig sessions through the API: made and uploaded as one, analysed as a rig, and the rig's views
and files; bad input gets its reason and stores nothing."""

from __future__ import annotations

import io
import zipfile
from pathlib import Path

import yaml
from api_helpers import create_project, create_session, upload, wait_for

DATA = Path(__file__).parents[1] / "data" / "opencv_left_right"
BOARD = {"type": "chessboard", "cols": 9, "rows": 6, "square_mm": 25}


def _zip(entries: dict[str, bytes]) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        for name, data in entries.items():
            z.writestr(name, data)
    return buf.getvalue()


def _rig_session(client, project_id, **extra):
    r = client.post(f"/api/projects/{project_id}/rig-sessions",
                    json={"label": "desk", "board": BOARD, "cameras": ["left", "right"], **extra})
    assert r.status_code == 201, r.text
    return r.json()


def test_a_rig_session_uploaded_as_one_and_analysed_as_a_rig(client):
    project = create_project(client, "Stereo")
    rs = _rig_session(client, project["id"], expected_baseline_mm=83.6)
    assert rs["rig"]["cameras"] == ["left", "right"] and rs["images_per_camera"] == {"left": 0, "right": 0}
    sid = rs["session"]["id"]
    # one zip with a folder per camera, plus a file in no camera's folder
    pairs = {f"stereo/{'left' if p.name.startswith('left') else 'right'}/{p.name}": p.read_bytes()
             for p in sorted(DATA.glob("*.jpg")) if p.name != "right14.jpg"}
    data = _zip({**pairs, "stereo/other/left14.jpg": (DATA / "left14.jpg").read_bytes()})
    r = client.post(f"/api/sessions/{sid}/rig-images", files={"files": ("pairs.zip", data, "application/zip")})
    assert r.status_code == 200, r.text
    body = r.json()
    assert body["stored"] == 25 and body["rejected"] == 1
    rejected = next(x for x in body["results"] if x["status"] == "rejected")
    assert "its folder names no camera of this rig" in rejected["reason"] and "left/left14.jpg" in rejected["reason"]
    # a plain file named by its camera folder
    r = client.post(f"/api/sessions/{sid}/rig-images",
                    files={"files": ("right/right14.jpg", (DATA / "right14.jpg").read_bytes(), "image/jpeg")})
    assert r.json()["stored"] == 1 and r.json()["results"][0]["camera"] == "right"
    # the same photo again for the other camera: refused, the stored one stays
    r = client.post(f"/api/sessions/{sid}/rig-images",
                    files={"files": ("left/copy.jpg", (DATA / "right14.jpg").read_bytes(), "image/jpeg")})
    assert r.json()["rejected"] == 1 and "already this session's image of camera right" in r.json()["results"][0]["reason"]
    assert client.get(f"/api/sessions/{sid}/rig").json()["images_per_camera"] == {"left": 13, "right": 13}

    a = client.post(f"/api/projects/{project['id']}/analyses", json={"session_ids": [sid], "model": "radtan"})
    assert a.status_code == 202, a.text
    status = wait_for(client, a.json()["id"])
    assert status["state"] == "succeeded", status["message"]
    aid = status["id"]

    rig = client.get(f"/api/analyses/{aid}/rig").json()
    assert [c["name"] for c in rig["rig"]["cameras"]] == ["left", "right"]
    assert abs(1e3 * rig["rig"]["baselines"][0]["baseline_m"] - 83.17) < 0.05
    assert rig["files"]["ros"] == ["left", "right"] and rig["files"]["kalibr"] == ["camchain"]
    assert all(v is None for v in rig["export_support"].values())
    assert len(rig["plots"]["frames"]) == 13
    # the result summary is camera 0's, without the other cameras' arrays
    summary = client.get(f"/api/analyses/{aid}/result").json()
    assert "rig" in summary and "rig_cameras" not in summary and "rig_plots" not in summary
    # each camera's views, as a single camera's
    right = client.get(f"/api/analyses/{aid}/rig/cameras/right/result").json()
    assert right["sensor_model"]["camera"] == rig["rig"]["cameras"][1]["camera"]
    assert all(row["image_id"] for row in right["images"])
    res = client.get(f"/api/analyses/{aid}/rig/cameras/right/residuals").json()
    assert len(res["du_px"]) == 13 * 54
    assert client.get(f"/api/analyses/{aid}/rig/cameras/right/range-plot").json()["points"]
    assert client.get(f"/api/analyses/{aid}/rig/cameras/centre/result").status_code == 404

    # the files
    r = client.get(f"/api/analyses/{aid}/rig/model?format=kalibr")
    assert r.status_code == 200 and list(yaml.safe_load(r.text)) == ["cam0", "cam1"]
    assert r.headers["content-disposition"].endswith('-camchain.yaml"')
    r = client.get(f"/api/analyses/{aid}/rig/model?format=ros")
    assert r.status_code == 422 and "one file per camera: ask for one with file= (left, right)" in r.json()["detail"]
    r = client.get(f"/api/analyses/{aid}/rig/model?format=ros&file=right")
    assert r.status_code == 200 and yaml.safe_load(r.text)["projection_matrix"]["data"][3] < 0
    assert client.get(f"/api/analyses/{aid}/rig/model?format=mrcal&file=middle").status_code == 404
    assert client.get(f"/api/analyses/{aid}/rig/model?format=svg").status_code == 422


def test_bad_rig_sessions_and_mixed_analyses_are_refused(client):
    project = create_project(client, "Rigs")
    for cameras, message in ((["cam0"], "a rig has 2 to 8 cameras, got 1"), (["cam0", "cam0"], "camera names must differ"),
                             (["cam0", "cam 1"], "camera name 'cam 1'")):
        r = client.post(f"/api/projects/{project['id']}/rig-sessions", json={"label": "x", "board": BOARD, "cameras": cameras})
        assert r.status_code == 422 and message in r.json()["detail"], r.text
    r = client.post(f"/api/projects/{project['id']}/rig-sessions",
                    json={"label": "x", "board": BOARD, "cameras": ["a", "b"], "pair_by": "colour"})
    assert r.status_code == 422 and "unknown pairing rule 'colour'" in r.json()["detail"]
    assert client.get(f"/api/projects/{project['id']}/sessions").json() == []   # nothing half-made
    rs = _rig_session(client, project["id"])
    r = client.patch(f"/api/sessions/{rs['session']['id']}/rig", json={"expected_baseline_mm": 120, "pair_by": "name"})
    assert r.status_code == 200 and r.json()["rig"]["expected_baseline_mm"] == 120 and r.json()["rig"]["pair_by"] == "name"
    mono = create_session(client, project["id"], "mono", None, BOARD)
    upload(client, mono["id"], [(p.name, p.read_bytes()) for p in sorted(DATA.glob("left0*.jpg"))])
    client.post(f"/api/sessions/{rs['session']['id']}/rig-images",
                files=[("files", (f"{'left' if p.name.startswith('left') else 'right'}/{p.name}", p.read_bytes(), "image/jpeg"))
                       for p in sorted(DATA.glob("*0[1-4].jpg"))])
    r = client.post(f"/api/projects/{project['id']}/analyses", json={})
    assert r.status_code == 409 and "rig sessions or single-camera sessions, not both" in r.json()["detail"]
    assert client.get(f"/api/sessions/{mono['id']}/rig").status_code == 404
    # a single-camera analysis has no rig views
    a = client.post(f"/api/projects/{project['id']}/analyses", json={"session_ids": [mono["id"]]})
    status = wait_for(client, a.json()["id"])
    assert status["state"] == "succeeded", status["message"]
    r = client.get(f"/api/analyses/{status['id']}/rig")
    assert r.status_code == 409 and "single-camera sessions, not a rig" in r.json()["detail"]

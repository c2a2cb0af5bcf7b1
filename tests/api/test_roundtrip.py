"""The whole round trip through the real app: project, three range-tagged sessions of rendered
synthetic images, analysis, every result view, every download (the JSON loaded back)."""

from __future__ import annotations

import json
import re

import numpy as np

import camsensor
from camsensor.core.sensor_model_schema import validate_sensor_model
from api_helpers import project_with_demo_images, wait_for


def test_round_trip(client, demo, tmp_path):
    sessions, truth = demo
    project, made, image_ids = project_with_demo_images(client, demo, name="Lab camera #1")
    assert [s["range_cm"] for s in made] == [list(map(float, s["range_cm"])) for s in sessions]

    r = client.post(f"/api/projects/{project['id']}/analyses", json={"model": "paper"})
    assert r.status_code == 202, r.text
    analysis = r.json()
    assert analysis["state"] in ("queued", "running") and analysis["options"]["model"] == "paper"
    assert analysis["n_images"] == 12

    done = wait_for(client, analysis["id"])
    assert done["state"] == "succeeded", done
    assert done["progress"] == 1.0 and done["stage"] == "done"
    assert done["started_utc"] and done["finished_utc"] >= done["started_utc"] >= done["created_utc"]
    assert done["detections"]["computed"] + done["detections"]["cached"] == 12
    aid = analysis["id"]

    # Summary: intrinsics with std, the images table (with store ids), groups with tests; no corner arrays.
    summary = client.get(f"/api/analyses/{aid}/result").json()
    assert "corners" not in summary and "range_plot" not in summary
    camera = summary["sensor_model"]["camera"]
    # Oracle: the rendering camera (synthetic truth); 2% is loose for 12 images, it catches wiring errors.
    assert abs(camera["fx"] - truth.camera.fx) / truth.camera.fx < 0.02
    assert camera["std"]["fx"] > 0
    assert {row["name"]: row["image_id"] for row in summary["images"]} == image_ids
    assert all("qq" not in g and "hist" not in g for g in summary["groups"])
    assert [g["index"] for g in summary["groups"]] == list(range(len(summary["groups"])))
    assert "geary" in summary["groups"][0]["tests"]["u"]
    # encoded once (result_cache.encoded): the same bytes again, and plain JSON for a client without gzip
    again = client.get(f"/api/analyses/{aid}/result", headers={"Accept-Encoding": "gzip"})
    assert again.headers["content-encoding"] == "gzip" and again.json() == summary
    plain = client.get(f"/api/analyses/{aid}/result", headers={"Accept-Encoding": "identity"})
    assert "content-encoding" not in plain.headers and json.loads(plain.content) == summary

    # Residuals: all (columnar, for the vector field) and per image, by name and by image id.
    everything = client.get(f"/api/analyses/{aid}/residuals", headers={"Accept-Encoding": "gzip"})
    assert everything.headers.get("content-encoding") == "gzip"
    everything = everything.json()
    n = len(everything["du_px"])
    assert n == sum(row["n_corners"] for row in summary["images"] if row["used"]) > 0
    assert all(len(everything[c]) == n for c in ("image", "id", "u_px", "v_px", "dv_px", "range_m", "outlier"))
    name = summary["images"][0]["name"]
    one = client.get(f"/api/analyses/{aid}/residuals", params={"image": name}).json()
    assert one["image"]["name"] == name and len(one["du_px"]) == summary["images"][0]["n_corners"]
    assert client.get(f"/api/analyses/{aid}/residuals", params={"image": str(image_ids[name])}).json() == one

    group = client.get(f"/api/analyses/{aid}/groups/0").json()
    assert group["index"] == 0 and sum(group["hist"]["u"]["counts"]) > 0 and group["qq"]["u"]["sample"]

    plot = client.get(f"/api/analyses/{aid}/range-plot").json()
    assert len([p for p in plot["points"] if p["source"] == "tag"]) == 3
    assert len(plot["line"]["range_m"]) == len(plot["line"]["sigma_px"]) == len(plot["line"]["lo"])
    assert plot["range_model"]["valid_range_m"]

    # Downloads: every format with a sensible file name; the JSON loads back with camsensor.load_model.
    suffixes = {"json": ".json", "ros": "-ros.yaml", "opencv": "-opencv.yaml", "orbslam3": "-orbslam3.yaml",
                "kalibr": "-kalibr.yaml"}
    for fmt, suffix in suffixes.items():
        r = client.get(f"/api/analyses/{aid}/model", params={"format": fmt})
        assert r.status_code == 200, (fmt, r.text)
        assert r.headers["content-disposition"] == f'attachment; filename="camsensor-lab-camera-1-{aid}{suffix}"'
        assert r.text.strip()
    path = tmp_path / "model.json"
    path.write_bytes(client.get(f"/api/analyses/{aid}/model").content)
    validate_sensor_model(json.loads(path.read_text()))   # the downloaded file honours the published schema
    model = camsensor.load_model(str(path))
    assert model.camera.fx == camera["fx"]
    R = np.asarray(model.R(1.0))
    assert R.shape == (2, 2) and R[0, 0] > 0

    report = client.get(f"/api/analyses/{aid}/report")
    assert report.status_code == 200 and report.headers["content-type"].startswith("text/html")
    assert report.headers["content-disposition"] == f'attachment; filename="camsensor-lab-camera-1-{aid}-report.html"'
    assert "<html" in report.text.lower()

    # Listings and the event stream of a finished job (one event, then the stream ends).
    assert [a["id"] for a in client.get(f"/api/projects/{project['id']}/analyses").json()] == [aid]
    assert client.get(f"/api/projects/{project['id']}").json()["latest_analysis"] == {"id": aid, "state": "succeeded"}
    with client.stream("GET", f"/api/analyses/{aid}/events") as events:
        assert events.headers["content-type"].startswith("text/event-stream")
        text = "".join(events.iter_text())
    payloads = [json.loads(m) for m in re.findall(r"^data: (.*)$", text, flags=re.M)]
    assert payloads and payloads[-1]["state"] == "succeeded"

    # The stored image comes back byte for byte with its sniffed content type.
    img = client.get(f"/api/sessions/{made[0]['id']}/images").json()[0]
    assert img["detection"]["status"] == "found" and img["detection"]["n_corners"] == truth.board.n_corners
    served = client.get(img["file_url"])
    assert served.headers["content-type"] == "image/png"
    assert served.content == dict(sessions[0]["images"])[img["name"]]


def test_delete_project_removes_its_files(client, demo):
    project, _made, _ids = project_with_demo_images(client, demo)
    store = client.app.state.store
    assert len([p for p in store.files.root.rglob("*") if p.is_file()]) == 12
    assert client.delete(f"/api/projects/{project['id']}").status_code == 204
    assert [p for p in store.files.root.rglob("*") if p.is_file()] == []
    assert client.get(f"/api/projects/{project['id']}").json() == {"detail": f"project {project['id']} not found"}

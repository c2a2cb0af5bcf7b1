"""The dashboard's second-round endpoints: previews of every stored format, coverage with measured
distances, duplicates across sessions, splitting an untagged session, export support, poses, truth."""

from __future__ import annotations

import time

import cv2
import numpy as np
from api_helpers import board_dict, create_project, create_session, upload, wait_for

from camsensor.core.synthetic import project_corners


def _wait_detected(client, session_id):
    deadline = time.monotonic() + 240
    while time.monotonic() < deadline:
        images = client.get(f"/api/sessions/{session_id}/images").json()
        if images and all(im["detection"]["status"] != "pending" for im in images):
            return images
        time.sleep(0.3)
    raise AssertionError("detection did not finish")


def _decode(data: bytes) -> np.ndarray:
    img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    assert img is not None, data[:20]
    return img


def test_previews_of_every_format_are_jpeg_cached_with_etag(client, demo):
    sessions, truth = demo
    name, png = sessions[0]["images"][0]
    gray = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_GRAYSCALE)
    variants = {
        "a.png": png,
        "b16.tif": cv2.imencode(".tiff", gray.astype(np.uint16) * 257)[1].tobytes(),
        "c.pgm": cv2.imencode(".pgm", gray)[1].tobytes(),
        "d_alpha.png": cv2.imencode(".png", np.dstack([gray, gray, gray, np.full_like(gray, 200)]))[1].tobytes(),
        "e.jpg": cv2.imencode(".jpg", gray)[1].tobytes(),
        "f.bmp": cv2.imencode(".bmp", cv2.cvtColor(gray, cv2.COLOR_GRAY2BGR))[1].tobytes(),
    }
    project = create_project(client, "previews")
    session = create_session(client, project["id"], "near", [60, 90], board_dict(truth))
    answer = upload(client, session["id"], list(variants.items()))
    stored = [r for r in answer["results"] if r["status"] == "stored"]
    # every format is stored and previews
    assert {r["name"] for r in stored} == set(variants), answer
    _wait_detected(client, session["id"])
    for item in stored:
        r = client.get(f"/api/images/{item['image_id']}/preview?size=320&corners=true")
        assert r.status_code == 200, (item["name"], r.text)
        assert r.headers["content-type"] == "image/jpeg" and r.content[:3] == b"\xff\xd8\xff"
        img = _decode(r.content)
        assert img.shape[:2] == (240, 320), (item["name"], img.shape)
        # the corners are drawn in green: many strongly green pixels (a gray photo has none)
        b, g, rr = img[..., 0].astype(int), img[..., 1].astype(int), img[..., 2].astype(int)
        assert np.count_nonzero((g - rr > 80) & (g - b > 80)) > 200, item["name"]
        etag = r.headers["etag"]
        again = client.get(f"/api/images/{item['image_id']}/preview?size=320&corners=true",
                           headers={"If-None-Match": etag})
        assert again.status_code == 304 and again.headers["etag"] == etag
        plain = _decode(client.get(f"/api/images/{item['image_id']}/preview?size=0").content)
        assert plain.shape[:2] == (480, 640)
        assert np.count_nonzero(np.ptp(plain.astype(int), axis=2) > 30) == 0   # gray, nothing drawn
    cached = list((client.app.state.store.data_dir / "previews").rglob("*.jpg"))
    assert len(cached) == 2 * len(stored), cached
    bad = client.get(f"/api/images/{answer['results'][0]['image_id']}/preview?size=333")
    assert bad.status_code == 422 and "size must be one of" in bad.json()["detail"]


def test_coverage_distances_duplicates_and_split(client, demo):
    sessions, truth = demo
    project = create_project(client, "coverage")
    untagged = create_session(client, project["id"], "mixed", None, board_dict(truth))
    near, far = sessions[0]["images"], sessions[2]["images"]
    upload(client, untagged["id"], near + far)
    _wait_detected(client, untagged["id"])
    cov = client.get(f"/api/sessions/{untagged['id']}/coverage").json()
    assert cov["distance_basis"]["source"] == "estimate", cov["distance_basis"]
    by_name = {r["name"]: r for r in cov["images"]}
    for name, _ in near + far:
        true_range = float(np.mean(np.linalg.norm(project_corners(truth.camera, truth.board,
                                                                  truth.images[name].T_cam_board)[2], axis=1)))
        assert abs(by_name[name]["distance_m"] - true_range) < 0.15 * true_range, (name, by_name[name], true_range)
    assert [len(c["image_ids"]) for c in cov["clusters"]] == [4, 4], cov["clusters"]
    assert cov["clusters"][0]["text"].startswith("4 images lie at 0.")
    for key in ("x", "y", "size", "skew"):
        assert 0 < cov["bars"][key]["fill"] <= 1
    assert sum(map(sum, cov["occupancy"]["counts"])) == 8 * truth.board.n_corners

    # the same photo in a second session: named in the upload answer, one copy counts, the user picks
    other = create_session(client, project["id"], "again", [60, 90], board_dict(truth))
    answer = upload(client, other["id"], [near[0]])
    item = answer["results"][0]
    assert item["status"] == "stored" and item["also_in"][0]["session"] == "mixed"
    assert item["also_in"][0]["name"] == near[0][0] and item["also_in"][0]["counts"] is True
    assert "already in session 'mixed'" in item["message"]
    dups = client.get(f"/api/projects/{project['id']}/duplicates").json()
    copies = dups[str(item["image_id"])]
    assert [c["counts"] for c in copies] == [True, False]
    client.patch(f"/api/images/{copies[0]['image_id']}", json={"excluded": True})
    copies = client.get(f"/api/projects/{project['id']}/duplicates").json()[str(item["image_id"])]
    assert [c["counts"] for c in copies] == [False, True]

    # split the untagged session at its distance gap: two tagged sessions, images moved
    r = client.post(f"/api/sessions/{untagged['id']}/split", json={})
    assert r.status_code == 201, r.text
    made = r.json()["sessions"]
    assert [s["n_images"] for s in made] == [4, 4] and r.json()["kept"] == 0
    # the answer says which distances it used: no calibration in this project yet
    assert r.json()["distance_basis"]["source"] == "estimate" and "no calibration yet" in r.json()["distance_basis"]["text"]
    assert made[0]["range_cm"][0] < 90 and made[1]["range_cm"][1] > 120, made
    assert client.get(f"/api/sessions/{untagged['id']}/images").json() == []
    again = client.post(f"/api/sessions/{made[0]['id']}/split", json={})
    assert again.status_code == 409 and "only an untagged session is split" in again.json()["detail"]


def test_export_support_camera_name_fps_poses_and_truth(client, demo):
    from api_helpers import project_with_demo_images

    project, _made, _ids = project_with_demo_images(client, demo, name="exports")
    a = client.post(f"/api/projects/{project['id']}/analyses", json={"model": "paper"}).json()
    assert wait_for(client, a["id"])["state"] == "succeeded"
    support = client.get(f"/api/analyses/{a['id']}/export-support").json()
    assert set(support) == {"json", "ros", "opencv", "orbslam3", "kalibr", "mrcal", "openvins", "basalt", "kimera", "vins"}
    assert support["json"] is None
    ros = client.get(f"/api/analyses/{a['id']}/model?format=ros&camera_name=left_cam").text
    assert "camera_name: left_cam" in ros
    orb = client.get(f"/api/analyses/{a['id']}/model?format=orbslam3&fps=20").text
    assert "Camera.fps: 20" in orb
    res = client.get(f"/api/analyses/{a['id']}/result").json()
    used = [r for r in res["images"] if r["used"]]
    for r in used:   # the pose's mean corner range is the row's measured range
        T = np.array(r["T_cam_board"])
        pts = np.c_[np.array(np.meshgrid(np.arange(9), np.arange(6))).reshape(2, -1).T * 0.02, np.zeros(54)]
        rng = np.linalg.norm(pts @ T[:, :3].T + T[:, 3], axis=1).mean()
        assert abs(rng - r["range_m"]) < 0.01 * r["range_m"], (r["name"], rng, r["range_m"])
    assert client.get(f"/api/analyses/{a['id']}/truth").json() == {"truth": None}
    cov = client.get(f"/api/projects/{project['id']}/coverage").json()
    assert cov["distance_basis"]["source"] == "calibration" and cov["distance_basis"]["analysis_id"] == a["id"]


def test_exclude_many_images_of_a_project_in_one_request_all_or_none(client, demo):
    """PATCH /api/projects/{id}/images: what "Exclude the images above" sends. Oracle: the images and
    sessions read back one by one."""
    from api_helpers import project_with_demo_images

    project, sessions, ids = project_with_demo_images(client, demo, "bulk")
    other, _, other_ids = project_with_demo_images(client, demo, "other")
    chosen = sorted(ids.values())[:5]
    r = client.patch(f"/api/projects/{project['id']}/images", json={"image_ids": chosen + chosen[:1], "excluded": True})
    assert r.status_code == 200, r.text
    assert [im["id"] for im in r.json()] == chosen and all(im["excluded"] for im in r.json())
    assert {i for i in ids.values() if client.get(f"/api/images/{i}").json()["excluded"]} == set(chosen)
    assert sum(client.get(f"/api/sessions/{s['id']}").json()["n_excluded"] for s in sessions) == 5

    stray = next(iter(other_ids.values()))   # an image of another project: nothing at all changes
    r = client.patch(f"/api/projects/{project['id']}/images", json={"image_ids": [chosen[0], stray], "excluded": False})
    assert r.status_code == 422
    assert r.json()["detail"] == (f"image_ids: image {stray} is not an image of project {project['id']}; nothing "
                                  "was changed")
    assert client.get(f"/api/images/{chosen[0]}").json()["excluded"] is True
    for body, code, words in (({"image_ids": [], "excluded": True}, 422, "image_ids"),
                              ({"image_ids": chosen, "excluded": True, "exclude": 1}, 422, "is not a known field"),
                              ({"image_ids": chosen}, 422, "excluded: is required")):
        r = client.patch(f"/api/projects/{project['id']}/images", json=body)
        assert r.status_code == code and words in r.json()["detail"], (body, r.text)
    assert client.patch("/api/projects/999999/images", json={"image_ids": chosen, "excluded": True}).status_code == 404
    r = client.patch(f"/api/projects/{project['id']}/images", json={"image_ids": chosen, "excluded": False})
    assert r.status_code == 200 and not any(im["excluded"] for im in r.json())
    assert other["id"] != project["id"]

"""/api/capture/frame, /api/capture/plan and /api/capture/share on the real app (frames detected in
the worker pool). Oracle: the rendered frames' known poses and corners (core.synthetic)."""

from __future__ import annotations

import numpy as np
import pytest

from camsensor.core import capture_guidance as cg
from camsensor.core.synthetic import (DEMO_BOARD, DEMO_SIGMA, default_camera, encode_png, noisy_corners,
                                      project_corners, random_poses, render_board_image)


@pytest.fixture(scope="module")
def frames():
    """Two rendered VGA frames per demo band, with their true mean corner range and drawn corners."""
    rng = np.random.default_rng(3)
    camera = default_camera("paper")
    out = []
    for band in ((0.6, 0.9), (0.9, 1.2), (1.2, 1.5)):
        for T in random_poses(DEMO_BOARD, camera, band, 2, rng):
            exact, ids, pts = project_corners(camera, DEMO_BOARD, T)
            r = np.linalg.norm(pts, axis=1)
            drawn = noisy_corners(exact, r, DEMO_SIGMA, rng)
            img = render_board_image(camera, DEMO_BOARD, T, rng, corner_noise_px=drawn - exact, blur_px=0.5,
                                     image_noise_gray=1.5)
            out.append({"png": encode_png(img), "range_m": float(r.mean()), "corners_px": drawn, "T": T})
    return out


def test_frame_gives_corners_outline_and_distance(client, frames):
    f = frames[0]
    r = client.post("/api/capture/frame?board=chessboard:9x6:20&client=t1", content=f["png"],
                    headers={"Content-Type": "image/png"})
    assert r.status_code == 200, r.text
    det = r.json()
    assert det["found"] and len(det["corners_px"]) == DEMO_BOARD.n_corners
    # the detector finds the drawn corners: within 0.1 px RMS (its own error is ~0.035 px)
    err = np.asarray(det["corners_px"]) - f["corners_px"]
    assert np.sqrt(np.mean(err ** 2)) < 0.1
    assert len(det["outline_px"]) == 4
    # distance from a 60 deg field-of-view guess: the paper camera's is 29.7 deg, so the guess is ~2.1x off
    # (f 554 vs 1212 px): said so in distance_basis, and the ratio is the focal ratio within 10%
    assert det["distance_basis"].startswith("a 60 deg")
    assert det["distance_m"] / f["range_m"] == pytest.approx(554.3 / 1211.8, rel=0.1)
    assert det["still"] is False   # the first frame of this client: nothing to compare with
    again = client.post("/api/capture/frame?board=chessboard:9x6:20&client=t1", content=f["png"],
                        headers={"Content-Type": "image/png"}).json()
    assert again["still"] is True  # the same frame again: the board did not move
    other = client.post("/api/capture/frame?board=chessboard:9x6:20&client=t1", content=frames[1]["png"],
                        headers={"Content-Type": "image/png"}).json()
    assert other["still"] is False
    assert det["sharpness"] > 20   # a rendered board with 0.5 px blur: sharp
    # where the time went, in the body and as Server-Timing (ms): the parts add up within the wholes
    t = det["worker_ms"]
    assert 0 < t["decode"] and 0 < t["detect"] and t["decode"] + t["detect"] <= t["total"]
    timing = dict(part.strip().split(";dur=") for part in r.headers["server-timing"].split(","))
    assert set(timing) == {"decode", "detect", "worker", "server"}
    assert float(timing["worker"]) <= float(timing["server"])
    assert r.headers["x-content-type-options"] == "nosniff"


def test_frame_bad_input_says_what_to_do(client, frames):
    r = client.post("/api/capture/frame?board=chessboard:9x6:20", content=b"not an image",
                    headers={"Content-Type": "image/jpeg"})
    assert r.status_code in (200, 422)
    assert (r.json().get("found") is False and r.json()["reason"]) or "frame" in r.json()["detail"]
    r = client.post("/api/capture/frame?board=chessboard:0x6:20", content=frames[0]["png"])
    assert r.status_code == 422 and "board" in r.json()["detail"]
    r = client.post("/api/capture/frame?board=chessboard:9x6:20", content=b"")
    assert r.status_code == 422 and "body" in r.json()["detail"]
    wrong = client.post("/api/capture/frame?board=chessboard:7x5:20", content=frames[0]["png"]).json()
    assert wrong["found"] is False and wrong["reason"]


def test_plan_of_detected_frames(client, frames):
    camera = default_camera("paper")
    shots = []
    for f in frames:
        det = client.post("/api/capture/frame?board=chessboard:9x6:20", content=f["png"]).json()
        g = cg.view_geometry(det["corners_px"], det["ids"], DEMO_BOARD, camera.camera_matrix())
        shots.append({"corners_px": det["corners_px"], "ids": det["ids"], "distance_m": g["distance_m"],
                      "tilt_x_deg": g["tilt_x_deg"], "tilt_y_deg": g["tilt_y_deg"]})
        # with the true K the measured distance is the true one within 3% (distortion ignored)
        assert g["distance_m"] == pytest.approx(f["range_m"], rel=0.03)
    body = {"board": "chessboard:9x6:20", "bands_m": [[0.6, 0.9], [0.9, 1.2], [1.2, 1.5]],
            "image_size_px": [640, 480], "shots": shots, "distance_now_m": 0.5}
    plan = client.post("/api/capture/plan", json=body).json()
    assert [b["shots"] for b in plan["bands"]] == [2, 2, 2]
    assert plan["stop"] is False and plan["next"]["words"][0].startswith("move to")
    assert plan["next"]["arrow"] == "back"   # at 0.5 m, nearer than every band
    bad = client.post("/api/capture/plan", json={**body, "bands_m": [[0.9, 0.6]]})
    assert bad.status_code == 422 and "band" in bad.json()["detail"]


def test_share_gives_a_qr_code_of_the_page(client):
    r = client.get("/api/capture/share", params={"url": "http://127.0.0.1/projects/3/capture?board=chessboard:9x6:20"})
    assert r.status_code == 200
    s = r.json()
    assert s["url"].endswith("/projects/3/capture?board=chessboard:9x6:20")
    assert s["qr_svg_data_url"].startswith("data:image/svg+xml")
    assert client.get("/api/capture/share", params={"url": "https://elsewhere.example/"}).status_code == 422

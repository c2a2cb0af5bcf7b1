"""core/coverage.py: focal length and board distance from homographies, ROS bars, occupancy, words."""

from __future__ import annotations

import numpy as np
import pytest

from camsensor.core import coverage as C
from camsensor.core.board import BoardSpec
from camsensor.core.synthetic import default_camera, project_corners, random_poses

BOARD = BoardSpec("chessboard", 9, 6, 20.0)


def _views(camera, band, n, seed):
    rng = np.random.default_rng(seed)
    out = []
    for T in random_poses(BOARD, camera, band, n, rng):
        px, ids, cam_pts = project_corners(camera, BOARD, T)
        out.append((px, ids, T, float(np.linalg.norm(cam_pts, axis=1).mean())))
    return out


def test_focal_and_distance_from_homographies_match_the_truth():
    cam = default_camera("paper")   # fx 1211.8, fy 1255.5: the estimate assumes square pixels
    views = _views(cam, (0.6, 0.9), 10, 3) + _views(cam, (1.2, 1.5), 10, 4)
    hs = [C.homography(BOARD.object_points_m(ids)[:, :2], px) for px, ids, _, _ in views]
    f = C.estimate_focal_px(hs, cam.image_size_px)
    assert f is not None and 0.85 * cam.fx < f < 1.15 * cam.fy, f
    K = C.camera_matrix(cam.fx, cam.fy, cam.cx, cam.cy)
    for H, (_px, ids, _T, truth) in zip(hs, views):
        measured = C.mean_corner_range_m(C.board_pose(H, K), BOARD.object_points_m(ids))
        assert abs(measured - truth) < 0.05 * truth   # k1 = -0.37 is ignored: a few percent
    # with the estimated f the distances are still within 15%
    Kf = C.camera_matrix(f, f, (cam.image_size_px[0] - 1) / 2, (cam.image_size_px[1] - 1) / 2)
    errs = [abs(C.mean_corner_range_m(C.board_pose(H, Kf), BOARD.object_points_m(v[1])) - v[3]) / v[3]
            for H, v in zip(hs, views)]
    assert max(errs) < 0.15, errs


def test_frontal_boards_give_no_focal_length():
    cam = default_camera("paper")
    T = np.eye(4)
    T[:3, 3] = [-0.08, -0.05, 1.0]
    px, ids, _ = project_corners(cam, BOARD, T)
    assert C.estimate_focal_px([C.homography(BOARD.object_points_m(ids)[:, :2], px)], cam.image_size_px) is None


def test_ros_metrics_bars_and_thin_thirds():
    size = (640, 480)
    # a board in the left part of the image, axis-aligned: x near 0, skew 0
    xs, ys = np.meshgrid(np.arange(9) * 20 + 10, np.arange(6) * 20 + 200)
    px = np.c_[xs.ravel(), ys.ravel()].astype(float)
    m = C.board_metrics(px, np.arange(54), 9, size)
    border = np.sqrt(160 * 100)
    assert m["x"] == pytest.approx((90 - border / 2) / (640 - border)) and m["skew"] == pytest.approx(0.0, abs=1e-9)
    assert m["size"] == pytest.approx(np.sqrt(160 * 100 / (640 * 480)), rel=1e-6)
    bars = C.coverage_bars([m, dict(m, x=m["x"] + 0.35)])
    assert bars["x"]["fill"] == pytest.approx(0.5) and bars["skew"]["fill"] == 0.0
    occ = C.occupancy(px, size)
    assert occ["n"] == 54 and sum(map(sum, occ["counts"])) == 54
    thin = C.thin_thirds(occ)
    assert "right third" in thin and "middle third (left to right)" in thin and "left third" not in thin
    words = C.suggestions("at 90-120 cm", bars, occ, 2)
    assert "add shots with the board in the right third of the image at 90-120 cm" in words
    assert any("tilt the board" in w for w in words)
    central = C.occupancy(np.c_[xs.ravel() + 230, ys.ravel() - 60].astype(float), size)
    assert C.edge_share(central) == 0.0
    assert any("near the image edges" in w for w in C.suggestions("at 60-90 cm", bars, central, 12))
    spread = C.occupancy(np.random.default_rng(0).uniform([0, 0], [639, 479], (2000, 2)), size)
    assert not any("near the image edges" in w for w in C.suggestions("", bars, spread, 12))


def test_range_clusters_split_at_gaps_and_edges():
    d = [0.55, 0.6, 0.52, 1.0, 1.02, 0.63, 1.5, 1.52]
    groups = C.range_clusters(d)
    assert [g["indices"] for g in groups] == [[0, 1, 2, 5], [3, 4], [6, 7]]
    assert groups[0]["lo_m"] == 0.52 and groups[0]["hi_m"] == 0.63
    assert len(C.range_clusters(np.linspace(0.6, 1.5, 36))) == 1   # evenly spread: no gap to split at
    assert [g["indices"] for g in C.split_by_edges(d, [0.8, 1.2])] == [[0, 1, 2, 5], [3, 4], [6, 7]]
    assert C.band_cm(0.52, 0.63) == (50.0, 65.0)


def test_calibrated_distances_are_the_analysis_ranges():
    # Oracle: the synthetic generator's true median corner range. With the calibrated camera (its
    # distortion included, k1 = -0.37 on the paper's camera) a split and the tag check after the
    # analysis measure the same distance; the pinhole-only distance is off by a few percent.
    cam = default_camera("paper")
    views = _views(cam, (0.6, 0.9), 6, 5) + _views(cam, (1.2, 1.5), 6, 6)
    session = {"id": 1, "label": "mixed", "range_cm": None, "board": BOARD.to_dict()}
    items = [{"session": session, "image_id": i, "name": f"im{i}", "size_px": list(cam.image_size_px),
              "detection": {"found": True, "ids": ids.tolist(), "corners_px": px.tolist(), "image_size_px": list(cam.image_size_px)}}
             for i, (px, ids, _T, _r) in enumerate(views)]
    truth = [float(np.median(np.linalg.norm(project_corners(cam, BOARD, T)[2], axis=1))) for _px, _ids, T, _r in views]
    calibrated = C.coverage_report(items, {"analysis_id": 7, **cam.to_dict()})
    assert "calibrated camera of analysis #7" in calibrated["distance_basis"]["text"]
    got = [r["distance_m"] for r in calibrated["sessions"][0]["images"]]
    assert max(abs(g - t) / t for g, t in zip(got, truth)) < 1e-3
    pinhole = C.coverage_report(items, {"analysis_id": 7, "fx": cam.fx, "fy": cam.fy, "cx": cam.cx, "cy": cam.cy})
    off = [abs(r["distance_m"] - t) / t for r, t in zip(pinhole["sessions"][0]["images"], truth)]
    assert max(off) > 5e-3   # distortion ignored: measurably worse, so the test above can fail


def test_one_tag_margin_for_the_session_page_and_the_analysis():
    from camsensor.core.analysis import SessionInput
    from camsensor.core.quality_warnings import tag_mismatch_warnings

    # 10% of each edge's distance: a 60-90 cm tag allows 54-99 cm
    assert C.tag_limits_m((0.6, 0.9)) == pytest.approx((0.54, 0.99))
    d = np.array([0.539, 0.541, 0.989, 0.991])
    assert C.outside_tag(d, (0.6, 0.9)).tolist() == [True, False, False, True]
    warned = tag_mismatch_warnings([SessionInput("60-90cm", (0.6, 0.9))], np.zeros(4, int), list("abcd"), d)
    assert len(warned) == 1 and "2 of 4 images have" in warned[0].message and "(which allows 54-99 cm; a, d)" in warned[0].message
    assert C.span_m(0.631, 0.634) == "0.63 m" and C.span_m(0.63, 0.71) == "0.63-0.71 m"
    assert C.count(1, "image") == "1 image" and C.count(2, "image") == "2 images"

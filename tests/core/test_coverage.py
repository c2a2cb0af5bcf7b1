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

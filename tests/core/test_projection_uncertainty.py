"""Projection uncertainty as mrcal defines it: a point fixed in the calibration's reference frame,
the full covariance of intrinsics and board poses propagated.

Oracles:
* mrcal itself (Debian's python3-mrcal, through /usr/bin/python3 in a subprocess,
  bench/mrcal_oracle.py): the same corners of the three real sets solved by mrcal.optimize
  (LENSMODEL_OPENCV4 / OPENCV5 for camsensor's radtan / opencv5), then
  mrcal.projection_uncertainty(what="worstdirection-stdev") over the imager, at two ranges and at
  infinity; within 10% at every grid pixel (measured: equal to ~1e-9).
* a Monte Carlo of re-solves from re-noised corners, as mrcal's test-projection-uncertainty.py
  does: the spread of where the re-solved calibrations put the same reference-frame point.
"""

import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial import Delaunay
from camsensor.core.board import BoardSpec
from camsensor.core.calibration import View, calibrate
from camsensor.core.camera import Camera
from camsensor.core.projection_uncertainty import (
    pixel_grid,
    projection_uncertainty,
    reference_projection_cov,
    unproject,
    worst_axis_sigma_px,
)
from camsensor.core.synthetic import DEMO_BOARD, default_camera, random_poses
from real_sets import REAL_SETS, real_views

ORACLE = Path(__file__).resolve().parents[2] / "bench" / "mrcal_oracle.py"
SYSTEM_PYTHON = "/usr/bin/python3"
MRCAL_LENSMODEL = {"radtan": "LENSMODEL_OPENCV4", "opencv5": "LENSMODEL_OPENCV5"}


def _mrcal_available() -> bool:
    return os.access(SYSTEM_PYTHON, os.X_OK) and subprocess.run(
        [SYSTEM_PYTHON, "-c", "import mrcal"], capture_output=True).returncode == 0


needs_mrcal = pytest.mark.skipif(not _mrcal_available() and os.environ.get("CAMSENSOR_REQUIRE_BROWSER") != "1",
                                 reason="python3-mrcal is not installed (apt-get install python3-mrcal)")


def _grid_rays(camera, grid=(8, 6)):
    u, v = pixel_grid(camera.image_size_px, grid)
    uu, vv = np.meshgrid(u, v)
    px = np.c_[uu.ravel(), vv.ravel()]
    return px, unproject(camera, px)


def _sigma(calibration, rays, range_m):
    if range_m is None:
        return worst_axis_sigma_px(reference_projection_cov(calibration, rays, at_infinity=True))
    return worst_axis_sigma_px(reference_projection_cov(
        calibration, rays / np.linalg.norm(rays, axis=1, keepdims=True) * range_m))


@needs_mrcal
@pytest.mark.parametrize("name", list(REAL_SETS))
def test_equals_mrcal_projection_uncertainty_on_the_real_sets(name):
    _, board, model = REAL_SETS[name]
    views, size = real_views(name)
    cal = calibrate(views, size, model=model)
    px, rays = _grid_rays(cal.camera)
    ranges = sorted({round(float(np.median([np.linalg.norm(T[:3, 3]) for T in cal.T_cam_board])), 2), 0.5})
    # mrcal starts 0.2% off camsensor's optimum, so its solver finds the optimum on its own
    start = cal.camera.params * np.r_[1.002, 0.998, 1.001, 0.999, np.ones(len(cal.camera.params) - 4)]
    job = {"lensmodel": MRCAL_LENSMODEL[model], "imagersize": list(size), "spacing_m": board.square_m,
           "board_wh": [board.cols, board.rows],
           "frames": [{"ids": v.ids.tolist(), "uv": v.image_points_px.tolist()} for v in views],
           "intrinsics": start.tolist(), "T_cam_board": [T.tolist() for T in cal.T_cam_board],
           "pixels": px.tolist(), "ranges_m": ranges, "observed_pixel_uncertainty": cal.sigma0_px}
    run = subprocess.run([SYSTEM_PYTHON, str(ORACLE)], input=json.dumps(job), capture_output=True, text=True,
                         timeout=120)
    assert run.returncode == 0, run.stderr[-2000:]
    out = json.loads(run.stdout)
    # the same optimum: mrcal's intrinsics within a thousandth of a std of camsensor's
    std = np.array([cal.params_std[n] for n in cal.camera.param_names])
    assert np.all(np.abs(np.array(out["intrinsics"]) - cal.camera.params) < 1e-3 * std)
    for key, r in [(str(r), r) for r in ranges] + [("inf", None)]:
        theirs = np.array(out["worstdirection_stdev"][key], dtype=float)
        ours = _sigma(cal, rays, r)
        both = np.isfinite(theirs) & np.isfinite(ours)
        assert both.sum() >= 0.8 * len(ours), (key, both.sum())
        ratio = ours[both] / theirs[both]
        assert np.all(np.abs(ratio - 1) < 0.10), (name, key, ratio.min(), ratio.max())


def _monte_carlo(model: str, n_samples: int, seed: int = 3):
    """-> (baseline calibration, rays, {range: empirical sigma per ray}): re-solves of the same
    poses' true corners plus fresh N(0, 0.3 px) noise, each projecting the baseline's
    reference-frame points as mrcal's reprojection does (mean over the board poses)."""
    rng = np.random.default_rng(seed)
    truth = default_camera(model)
    # a board that fills much of the image, so the calibration is well determined and the
    # linearisation holds (a 20 mm board at 1 m leaves fx uncertain by 2%: the image corners
    # are then extrapolated and the re-solves spread non-linearly there)
    board = BoardSpec.chessboard(10, 7, 40.0)
    poses = [T for band in ((0.5, 0.7), (0.7, 0.9), (0.9, 1.1)) for T in random_poses(board, truth, band, 5, rng)]
    obj = board.object_points_m()
    ids = np.arange(len(obj))
    true_px = [truth.project(obj @ T[:3, :3].T + T[:3, 3]) for T in poses]
    sigma = 0.3

    def solve(initial=None):
        views = [View(f"v{i}", obj, uv + rng.normal(0, sigma, uv.shape), ids) for i, uv in enumerate(true_px)]
        return calibrate(views, truth.image_size_px, model=model, initial=initial, polish=False, leverage=False)

    base = solve()
    px, rays = _grid_rays(base.camera, (6, 5))
    # where the boards were seen (the convex hull of all corners): beyond it the calibration
    # extrapolates (k3 at the image edges) and the re-solves' spread is no longer linear in the noise
    inside = Delaunay(np.concatenate(true_px)).find_simplex(px) >= 0
    rays = rays[inside]
    ranges = {0.9: rays / np.linalg.norm(rays, axis=1, keepdims=True) * 0.9, None: rays}
    T0 = np.asarray(base.T_cam_board)
    board_frame = {r: np.einsum("vji,qvj->qvi", T0[:, :3, :3], p[:, None, :] - T0[None, :, :3, 3])
                   for r, p in ranges.items() if r is not None}
    q = {r: [] for r in ranges}
    for _ in range(n_samples):
        cal = solve((base.camera.params, base.T_cam_board))
        T = np.asarray(cal.T_cam_board)
        for r, p in ranges.items():
            if r is None:   # a direction: only the rotations carry it back
                p_new = np.einsum("vij,vkj,qk->qi", T[:, :3, :3], T0[:, :3, :3], p) / len(T)
            else:
                p_new = (np.einsum("vij,qvj->qvi", T[:, :3, :3], board_frame[r]) + T[None, :, :3, 3]).mean(axis=1)
            q[r].append(cal.camera.project(p_new))
    empirical = {}
    for r, samples in q.items():
        d = np.array(samples) - np.mean(samples, axis=0)
        empirical[r] = worst_axis_sigma_px(np.einsum("sni,snj->nij", d, d) / (n_samples - 1))
    # the propagation is scaled by the baseline's sigma0; the re-solves' noise is the true 0.3 px
    return base, ranges, empirical, (sigma / base.sigma0_px)


@pytest.mark.parametrize("model", ["radtan", "opencv5"])
def test_matches_a_monte_carlo_of_re_solves(model):
    # 400 re-solves: an empirical std is good to 1/sqrt(2 * 400) = 3.5% (1 sd), so 10% on the
    # median over the boards' part of the imager is ~3 sd and 15% at any one pixel ~4 sd
    base, points, empirical, scale = _monte_carlo(model, 400)
    for r, p in points.items():
        assert len(p) >= 12
        predicted = scale * worst_axis_sigma_px(reference_projection_cov(base, p, at_infinity=r is None))
        ratio = empirical[r] / predicted
        assert abs(np.median(ratio) - 1) < 0.10, (model, r, np.median(ratio))
        assert np.all(np.abs(ratio - 1) < 0.15), (model, r, ratio.min(), ratio.max())


def test_summary_maps_per_range_and_at_infinity():
    rng = np.random.default_rng(4)
    truth = default_camera("paper")
    poses = random_poses(DEMO_BOARD, truth, (0.6, 1.2), 15, rng)
    obj = DEMO_BOARD.object_points_m()
    views = [View(f"v{i}", obj, truth.project(obj @ T[:3, :3].T + T[:3, 3]) + rng.normal(0, 0.3, (len(obj), 2)),
                  np.arange(len(obj))) for i, T in enumerate(poses)]
    cal = calibrate(views, truth.image_size_px, model="paper")
    summary, full = projection_uncertainty(cal, [0.75, 1.3, 1.3])
    assert summary["range_m"] == [0.75, 1.3] and summary["grid"] == [16, 12]
    maps = np.array(full["sigma_px"], dtype=float)
    assert maps.shape == (2, 12, 16) and np.array(full["sigma_at_infinity_px"], dtype=float).shape == (12, 16)
    assert [p["range_m"] for p in summary["per_range"]] == [0.75, 1.3]
    # a point fixed in the reference frame is known best near where the boards were (0.6-1.2 m):
    # farther out the pose errors no longer average out, so the map differs between ranges
    assert not np.allclose(maps[0], maps[1], rtol=1e-3)
    assert summary["median_px"] == pytest.approx(float(np.median(maps)))      # over every range's map
    assert summary["max_px"] == max(p["max_px"] for p in summary["per_range"])
    inf = summary["at_infinity"]
    assert inf["median_px"] <= inf["max_px"] and inf["at_center_px"] <= inf["max_px"]
    # identity: the map at a large range tends to the one at infinity (the translations' share ~ 1/r)
    far = _sigma(cal, unproject(cal.camera, np.array([[100.0, 80.0], [320.0, 240.0]])), 1e4)
    at_inf = _sigma(cal, unproject(cal.camera, np.array([[100.0, 80.0], [320.0, 240.0]])), None)
    np.testing.assert_allclose(far, at_inf, rtol=1e-3)


def test_unproject_round_trip():
    cam = Camera.from_params("opencv5", (640, 480), [520, 524, 322, 241, -0.25, 0.08, 1e-3, -5e-4, -0.01])
    uv = np.array([[0.0, 0.0], [639.0, 479.0], [322.0, 241.0], [100.0, 400.0]])
    P = unproject(cam, uv)
    assert np.allclose(P[:, 2], 1.0) and np.allclose(cam.project(P), uv, atol=1e-6)

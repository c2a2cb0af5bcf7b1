"""Projection uncertainty: the propagated J Sigma J^T against a Monte Carlo over the intrinsics.

Oracle: sample theta ~ N(theta_hat, Sigma), project the same camera-frame points with each
sample, and take the empirical 2x2 covariance; tolerance 10% on sqrt(max eigenvalue)
(4000 samples: the std estimate itself is good to ~1.5%).
"""

import numpy as np
import pytest
from camsensor.core.calibration import calibrate
from camsensor.core.camera import Camera, project
from camsensor.core.projection_uncertainty import (
    pixel_grid,
    projection_covariance,
    projection_uncertainty,
    unproject,
    worst_axis_sigma_px,
)
from camsensor.core.synthetic import SigmaModel
from known_truth import bent_board_views   # bench/known_truth.py


def _calibration(model):
    views, _, _ = bent_board_views(4, 0.0, SigmaModel.constant(0.3), n_per_band=6, model=model)
    return calibrate(views, (640, 480), model=model)


@pytest.fixture(scope="module")
def calibration():
    return _calibration("paper")


@pytest.mark.parametrize("model", ["paper", "opencv5"])
def test_propagated_matches_monte_carlo(model):
    calibration = _calibration(model)
    cam, cov = calibration.camera, calibration.params_cov
    u, v = pixel_grid(cam.image_size_px, (8, 6))
    uu, vv = np.meshgrid(u, v)
    points = unproject(cam, np.c_[uu.ravel(), vv.ravel()]) * 1.1
    # opencv5 fitted from a small board: its k2, k3 polynomial can fold over beyond the board's
    # coverage, where no ray projects to the pixel (NaN); those few are left out
    points = points[np.all(np.isfinite(points), axis=1)]
    assert len(points) >= 30
    propagated = worst_axis_sigma_px(projection_covariance(cam, cov, points))
    rng = np.random.default_rng(0)
    samples = rng.multivariate_normal(cam.params, cov, size=4000, method="eigh")
    uv = np.stack([project(cam.model, theta, points)[0] for theta in samples])   # (S, N, 2)
    d = uv - uv.mean(axis=0)
    empirical = worst_axis_sigma_px(np.einsum("sni,snj->nij", d, d) / (len(samples) - 1))
    assert np.all(np.abs(empirical / propagated - 1) < 0.10), np.max(np.abs(empirical / propagated - 1))


def test_summary_and_map(calibration):
    summary, full = projection_uncertainty(calibration.camera, calibration.params_cov, [0.75, 1.3, 1.3])
    assert summary["range_m"] == [0.75, 1.3] and summary["grid"] == [16, 12]
    maps = np.array(full["sigma_px"], dtype=float)
    assert maps.shape == (2, 12, 16) and len(full["u_px"]) == 16 and len(full["v_px"]) == 12
    # identity: a fixed camera-frame point projects through its direction only: same map at every range
    assert np.allclose(maps[0], maps[1], rtol=1e-9)
    assert summary["median_px"] <= summary["max_px"] and summary["at_center_px"] <= summary["max_px"]
    # near the principal point only fx, fy, cx, cy matter, and there d(uv)/d(cx, cy) = I:
    # at least the principal point's own std
    std = calibration.params_std
    assert summary["at_center_px"] >= max(std["cx"], std["cy"]) * 0.99


def test_unproject_round_trip():
    cam = Camera.from_params("opencv5", (640, 480), [520, 524, 322, 241, -0.25, 0.08, 1e-3, -5e-4, -0.01])
    uv = np.array([[0.0, 0.0], [639.0, 479.0], [322.0, 241.0], [100.0, 400.0]])
    P = unproject(cam, uv)
    assert np.allclose(P[:, 2], 1.0) and np.allclose(cam.project(P), uv, atol=1e-6)

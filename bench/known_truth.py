"""Known-truth analysis inputs, shared by the benchmarks and the tests: Gaussian corners of the
demo board at the demo's three range bands, with sigma(range) = 0.76 - 0.45 r px (the demo's
truth), flat or bent.

The tests put bench/ on their path (pyproject.toml, pytest's `pythonpath`); the benchmarks run
from bench/ and import this module as their neighbour. Nothing here imports the tests.
"""

from __future__ import annotations

import numpy as np

from camsensor.core.analysis import ImageInput, SessionInput
from camsensor.core.calibration import View
from camsensor.core.detection import Detection
from camsensor.core.synthetic import (DEMO_BOARD, SigmaModel, default_camera, noisy_corners, project_corners,
                                      random_poses)

BANDS = (("60-90cm", (0.6, 0.9)), ("90-120cm", (0.9, 1.2)), ("120-150cm", (1.2, 1.5)))
TRUTH_SIGMA = SigmaModel.linear(a_px_per_m=-0.45, b_px=0.76)


def given_detection(name: str, corners_px, ids, size=(640, 480)) -> Detection:
    """Corners handed in as found (the CLI's --corners), not detected in an image."""
    return Detection(name=name, found=True, reason=None, image_size_px=size, corners_px=corners_px,
                     ids=ids, detector="given", square_px=None)


def synthetic_inputs(seed=0, n_per_band=15, sigma=TRUTH_SIGMA, model="paper"):
    """Exact corners + N(0, sigma(range)^2) at three range bands, as pre-detected corners.

    -> (the true camera, [SessionInput], [ImageInput]) for run_analysis(DEMO_BOARD, ...)."""
    rng = np.random.default_rng(seed)
    camera = default_camera(model)
    images, sessions = [], []
    for label, band in BANDS:
        sessions.append(SessionInput(label, band))
        for i, T in enumerate(random_poses(DEMO_BOARD, camera, band, n_per_band, rng)):
            exact_px, ids, points_cam_m = project_corners(camera, DEMO_BOARD, T)
            noisy_px = noisy_corners(exact_px, np.linalg.norm(points_cam_m, axis=1), sigma, rng)
            images.append(ImageInput(f"{label}_{i}", label, given_detection(f"{label}_{i}", noisy_px, ids)))
    return camera, sessions, images


def bent_board_views(seed: int, bow_m: float, sigma_of_range, n_per_band: int = 12, model: str = "paper"):
    """Views of DEMO_BOARD whose true corners lie on a cylindrical bow (bow_m out of plane at the
    centre, 0 at the x edges) while the calibration is told the board is flat; noise N(0, sigma(range)^2).

    -> (views, session index per view, the true camera)."""
    rng = np.random.default_rng(seed)
    camera = default_camera(model)
    obj = DEMO_BOARD.object_points_m()
    ids = np.arange(len(obj))
    bent = obj.copy()
    x = obj[:, 0]
    bent[:, 2] = bow_m * (1.0 - (2.0 * x / x.max() - 1.0) ** 2)
    views, sessions = [], []
    for s, (_, band) in enumerate(BANDS):
        for T in random_poses(DEMO_BOARD, camera, band, n_per_band, rng):
            points_cam_m = bent @ T[:3, :3].T + T[:3, 3]
            sigma = np.asarray(sigma_of_range(np.linalg.norm(points_cam_m, axis=1)), dtype=float)
            px = camera.project(points_cam_m) + rng.normal(size=(len(obj), 2)) * sigma[:, None]
            views.append(View(f"b{s}_{len(views)}", obj, px, ids))
            sessions.append(s)
    return views, np.array(sessions), camera

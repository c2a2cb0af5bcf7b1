"""Known-truth rig inputs, shared by the benchmarks and the tests: synthetic_rig's stereo pair
(camera 1 0.12 m right of camera 0, rotated 0.6, -1.2, 0.4 deg) with the board where both see it,
as exact corners plus noise of a known left/right correlation, or as rendered and detected image
pairs. Nothing here imports the tests.
"""

from __future__ import annotations

import numpy as np

from camsensor.core.calibration import View
from camsensor.core.detection import detect_bytes
from camsensor.core.rig_calibration import RigObservation
from camsensor.core.synthetic import DEMO_BOARD, SigmaModel
from camsensor.core.synthetic_rig import correlated_offsets, exact_rig_corners, render_rig_frames, rig_poses, stereo_rig

NAMES, SIZES = ["cam0", "cam1"], [(640, 480), (640, 480)]


def synthetic_rig_observations(seed: int, n_frames: int = 10, sigma_px: float = 0.25, correlation: float = 0.0,
                               model: str = "radtan", range_m=(0.5, 0.9), rig=None):
    """(rig truth, board, observations): exact corners of stereo_rig(model) plus N(0, sigma_px^2)
    per axis, corr(camera 0, camera 1) = correlation for the same corner (sigma_px = 0: exact)."""
    rng = np.random.default_rng(seed)
    rig = rig or stereo_rig(model)
    board = DEMO_BOARD
    poses = rig_poses(board, rig, range_m, n_frames, rng)
    ids = np.arange(board.n_corners)
    sigma = SigmaModel.constant(sigma_px) if sigma_px > 0 else None
    obs = []
    n_cam = len(rig.cameras)
    for f, (_T0, corners) in enumerate(zip(poses, exact_rig_corners(rig, board, poses))):
        offsets = (correlated_offsets([np.ones(len(ids))] * n_cam, sigma, correlation, rng) if sigma
                   else [np.zeros((len(ids), 2))] * n_cam)
        for c in range(n_cam):
            obs.append(RigObservation(c, f, View(f"cam{c}/{f:02d}.png", board.object_points_m(ids),
                                                 corners[c] + offsets[c], ids)))
    return rig, board, obs


def rendered_rig_observations(seed: int, n_frames: int = 8, sigma_px: float = 0.3, correlation: float = 0.5,
                              model: str = "radtan", range_m=(0.5, 0.9)):
    """(rig truth, board, observations): rendered image pairs (each corner drawn at exact + offset,
    the offsets correlated as above), detected by camsensor's detector. A pair with an image the
    detector refuses is left out, as the analysis leaves out a frame one camera missed (with 0.3 px
    drawn into 11 px squares a grid can fail the regularity check); the frames kept are numbered
    0, 1, ... (n_frames minus their count: the pairs left out)."""
    rng = np.random.default_rng(seed)
    rig = stereo_rig(model)
    board = DEMO_BOARD
    poses = rig_poses(board, rig, range_m, n_frames, rng)
    images, _truth = render_rig_frames(rig, board, poses, SigmaModel.constant(sigma_px), correlation, rng)
    obs = []
    for f, pair in enumerate(images):
        dets = [detect_bytes(png, board, name=f"cam{c}/{f:02d}.png") for c, png in enumerate(pair)]
        if not all(det.found for det in dets):
            continue
        kept = len(obs) // len(pair)
        obs += [RigObservation(c, kept, View(det.name, board.object_points_m(det.ids), det.corners_px, det.ids))
                for c, det in enumerate(dets)]
    if not obs:
        raise RuntimeError("the board was not found in any rendered pair")
    return rig, board, obs

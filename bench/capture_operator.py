"""A simulated operator holding a board in front of the demo camera, and three capture policies:

- guided: the operator follows the capture plan's prompt (core/capture_guidance.py: band, imager
  cell, tilt) with pose noise (distance sd 5 cm, board centre sd 8% of the image width, tilt sd 8 deg);
- random: a random pose over the whole span of the bands (synthetic.random_poses, tilt up to 30 deg);
- ros: ROS camera_calibration's X / Y / size / skew bars: of 10 random poses over the span, the one
  that fills the bars most (coverage.coverage_bars), a random one once they are full.

A shot's corners are the exact projection plus N(0, sigma(range)^2) per axis (the demo's known
sigma(range) = 0.76 - 0.45 range_m px): what a detector would return, without rendering. Shared by
bench/bench_capture.py and the capture page's closed-loop browser test.
"""

from __future__ import annotations

import math

import numpy as np

from camsensor.core import capture_guidance as cg
from camsensor.core.coverage import board_metrics, coverage_bars
from camsensor.core.synthetic import (DEMO_BOARD, DEMO_SIGMA, _quiet_zone_outline_m, default_camera, noisy_corners,
                                      project_corners, random_poses)

CAMERA = default_camera("paper")
BOARD = DEMO_BOARD
BANDS_M = [(0.6, 0.9), (0.9, 1.2), (1.2, 1.5)]
DISTANCE_SD_M, CENTRE_SD, TILT_SD_DEG = 0.05, 0.08, 8.0
MARGIN_PX = 8.0
TILT_OF = {"left": (0.0, 1.0), "right": (0.0, -1.0), "up": (-1.0, 0.0), "down": (1.0, 0.0)}   # (tilt_x, tilt_y) signs


def _rot(axis, deg):
    import cv2

    return cv2.Rodrigues(np.asarray(axis, float) * math.radians(deg))[0]


def _fits(T) -> bool:
    outline = _quiet_zone_outline_m(BOARD) @ T[:3, :3].T + T[:3, 3]
    if outline[:, 2].min() <= 0.05:
        return False
    px = CAMERA.project(outline)
    w, h = CAMERA.image_size_px
    return bool((px >= MARGIN_PX).all() and (px[:, 0] <= w - 1 - MARGIN_PX).all() and (px[:, 1] <= h - 1 - MARGIN_PX).all())


def prompted_pose(next_pose: dict, rng: np.random.Generator) -> np.ndarray:
    """The operator's pose for a prompt, with pose noise; moved toward the image centre (and tilted
    less) until the whole board is in view, as a person looking at the preview would."""
    lo, hi = next_pose["range_m"]
    distance = float(np.clip(rng.normal(next_pose["distance_m"], DISTANCE_SD_M), lo - 0.1, hi + 0.1))
    w, h = CAMERA.image_size_px
    target = np.asarray(next_pose["cell_centre_px"], float) + rng.normal(0, CENTRE_SD * w, 2)
    sx, sy = TILT_OF[next_pose["tilt"]]
    tilt = next_pose["tilt_deg"]
    tx, ty = sx * tilt + rng.normal(0, TILT_SD_DEG), sy * tilt + rng.normal(0, TILT_SD_DEG)
    centre_b = np.array([(BOARD.cols - 1) / 2 * BOARD.square_m, (BOARD.rows - 1) / 2 * BOARD.square_m, 0.0])
    centre_px = np.array([w / 2, h / 2])
    for step in range(40):
        R = _rot([0, 1, 0], ty) @ _rot([1, 0, 0], tx) @ _rot([0, 0, 1], rng.normal(0, 5))
        ray = np.append(CAMERA.normalized_rays(target[None])[0], 1.0)
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R, ray / np.linalg.norm(ray) * distance - R @ centre_b
        if _fits(T):
            return T
        target = centre_px + 0.8 * (target - centre_px)
        if step > 10:
            tx, ty = 0.9 * tx, 0.9 * ty
    return random_poses(BOARD, CAMERA, (lo, hi), 1, rng)[0]


def random_pose(rng: np.random.Generator) -> np.ndarray:
    return random_poses(BOARD, CAMERA, (BANDS_M[0][0], BANDS_M[-1][1]), 1, rng)[0]


def ros_pose(metrics: list[dict], rng: np.random.Generator, candidates: int = 10) -> np.ndarray:
    """Of `candidates` random poses, the one whose view fills ROS's bars most."""
    best, best_fill = None, -1.0
    for T in random_poses(BOARD, CAMERA, (BANDS_M[0][0], BANDS_M[-1][1]), candidates, rng):
        px, ids, _ = project_corners(CAMERA, BOARD, T)
        fill = sum(b["fill"] for b in coverage_bars(metrics + [board_metrics(px, ids, BOARD.cols, CAMERA.image_size_px)]).values())
        if fill > best_fill + 1e-9:
            best, best_fill = T, fill
    return best


def shoot(T: np.ndarray, rng: np.random.Generator, name: str = "") -> tuple[cg.Shot, dict]:
    """The shot of pose T (noisy corners, measured geometry with the true K) and its ROS metrics."""
    exact, ids, pts = project_corners(CAMERA, BOARD, T)
    corners = noisy_corners(exact, np.linalg.norm(pts, axis=1), DEMO_SIGMA, rng)
    g = cg.view_geometry(corners, ids, BOARD, CAMERA.camera_matrix())
    shot = cg.Shot(corners, ids, g["distance_m"], g["tilt_x_deg"], g["tilt_y_deg"], name)
    return shot, board_metrics(corners, ids, BOARD.cols, CAMERA.image_size_px)


def sigma_range_error(shots: list[cg.Shot], model: str) -> float:
    """RMS over 0.6-1.5 m of the relative error of the sigma(range) line fitted (least squares) to the
    shots' sigmas against their distances, versus the known sigma(range)."""
    sigmas, _, _ = cg.shot_sigmas(shots, BOARD, CAMERA.image_size_px, model)
    r = np.array([s.distance_m for s in shots])
    a, b = np.polyfit(r, sigmas, 1)
    grid = np.linspace(BANDS_M[0][0], BANDS_M[-1][1], 50)
    truth = DEMO_SIGMA.sigma_px(grid)
    return float(np.sqrt(np.mean(((a * grid + b) - truth) ** 2 / truth ** 2)))


def run_policy(policy: str, seed: int, max_shots: int = 150, model: str = "paper",
               target: float = cg.TARGET_HALF_WIDTH) -> dict:
    """Shots until the stop rule holds (or max_shots), with the sigma(range) error at that point.

    guided: every pose the operator holds is a shot, kept only when the page's keep rule
    (capture_guidance.keep_reason) says it adds information; random and ros keep every shot (the
    photos a user takes with another tool), so their counts hold no refused poses."""
    rng = np.random.default_rng(seed)
    shots, metrics, held = [], [], 0
    plan = cg.plan(shots, BANDS_M, BOARD, CAMERA.image_size_px, target=target, model=model)
    while held < max_shots:
        if policy == "guided":
            T = prompted_pose(plan["next"], rng)
        elif policy == "random":
            T = random_pose(rng)
        else:
            T = ros_pose(metrics, rng)
        shot, m = shoot(T, rng, f"shot{held}")
        held += 1
        if policy == "guided" and cg.keep_reason(shot, shots, BANDS_M, plan["bands"], CAMERA.image_size_px[0]):
            continue
        shots.append(shot)
        metrics.append(m)
        counts = [sum(cg.band_of(s.distance_m, BANDS_M) == b for s in shots) for b in range(len(BANDS_M))]
        if policy == "guided" or min(counts) >= cg.MIN_SHOTS_PER_BAND:   # before that the rule cannot hold
            plan = cg.plan(shots, BANDS_M, BOARD, CAMERA.image_size_px, target=target, model=model)
            if plan["stop"]:
                break
    return {"policy": policy, "seed": seed, "shots": held, "kept": len(shots), "stopped": bool(plan["stop"]),
            "sigma_range_error": sigma_range_error(shots, model),
            "coverage": plan["held_out"]["coverage"]}

"""Known-truth rigs: cameras with a known baseline and rotation, board poses all of them see, and
rendered image pairs whose corners carry noise with a known left/right correlation.

As in synthetic.py (whose cameras, poses and renderer this builds on), the truth is computed
with OpenCV, independently of camsensor's own camera code. A corner's offset is drawn per axis
with sigma(range) of that camera's range, and the two cameras' offsets of the same board corner
in the same frame have the correlation `correlation`:
    e_1 = rho * (sigma_1 / sigma_0) e_0 + sigma_1 sqrt(1 - rho^2) n,   e_0 ~ N(0, sigma_0^2), n ~ N(0, 1),
so corr(e_0, e_1) = rho exactly (per axis). Pure: arrays and PNG bytes, no file system.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from .board import BoardSpec
from .synthetic import (QUIET_ZONE_SQUARES, SigmaModel, SyntheticCamera, default_camera, encode_png,
                        project_corners, random_poses, render_board_image)

__all__ = [
    "RigFrameTruth", "SyntheticRig", "correlated_offsets", "exact_rig_corners", "render_rig_frames",
    "rig_poses", "stereo_rig",
]

DEFAULT_BASELINE_M = 0.12
DEFAULT_ROTATION_DEG = (0.6, -1.2, 0.4)     # about x, y, z: a slight toe-in, as real rigs have


@dataclass(frozen=True)
class SyntheticRig:
    cameras: tuple[SyntheticCamera, ...]
    T_cam_cam0: tuple[np.ndarray, ...]       # per camera 4x4: maps camera-0 points into camera c

    @property
    def baseline_m(self) -> float:
        return float(np.linalg.norm(self.T_cam_cam0[1][:3, 3]))

    @property
    def rotation_deg(self) -> float:
        return float(np.degrees(np.linalg.norm(cv2.Rodrigues(self.T_cam_cam0[1][:3, :3])[0])))

    def to_dict(self) -> dict[str, Any]:
        return {"cameras": [c.to_dict() for c in self.cameras],
                "T_cam_cam0": [np.asarray(T).tolist() for T in self.T_cam_cam0],
                "baseline_m": self.baseline_m, "rotation_deg": self.rotation_deg}


def stereo_rig(model: str = "radtan", baseline_m: float = DEFAULT_BASELINE_M,
               rotation_deg: tuple[float, float, float] = DEFAULT_ROTATION_DEG) -> SyntheticRig:
    """Two cameras of `model`: camera 1 `baseline_m` to the right of camera 0 (its centre at
    (baseline_m, 0, 0) in camera 0's frame), rotated by `rotation_deg` about x, y, z; camera 1's
    intrinsics differ a little from camera 0's, as two units of one product do."""
    cam0 = default_camera(model)
    d1 = {k: v * (0.93 if k.startswith("k") else 1.2) for k, v in cam0.distortion.items()}
    cam1 = SyntheticCamera(model, cam0.image_size_px, cam0.fx * 1.012, cam0.fy * 1.010, cam0.cx - 6.5,
                           cam0.cy + 4.0, d1)
    R = cv2.Rodrigues(np.radians(np.asarray(rotation_deg, dtype=float)))[0]
    centre = np.array([baseline_m, 0.0, 0.0])
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, -R @ centre
    return SyntheticRig((cam0, cam1), (np.eye(4), T))


def _outline_board_m(board: BoardSpec) -> np.ndarray:
    s, q = board.square_m, QUIET_ZONE_SQUARES
    x0, x1, y0, y1 = (-1 - q) * s, (board.cols + q) * s, (-1 - q) * s, (board.rows + q) * s
    return np.array([[x0, y0, 0.0], [x1, y0, 0.0], [x1, y1, 0.0], [x0, y1, 0.0]])


def _inside(camera: SyntheticCamera, points_cam_m: np.ndarray, margin_px: float) -> bool:
    if points_cam_m[:, 2].min() <= 0.05:
        return False
    uv = camera.project(points_cam_m)
    w, h = camera.image_size_px
    return bool(np.all(uv >= margin_px) and np.all(uv[:, 0] <= w - 1 - margin_px)
                and np.all(uv[:, 1] <= h - 1 - margin_px))


def rig_poses(board: BoardSpec, rig: SyntheticRig, range_m: tuple[float, float], n: int,
              rng: np.random.Generator, margin_px: float = 8.0, **pose_options: float) -> list[np.ndarray]:
    """`n` board poses T_cam0_board at ranges in `range_m` (from camera 0) that every camera of
    the rig sees whole, quiet zone included (random_poses' rules, tried until all see it)."""
    outline = _outline_board_m(board)
    poses: list[np.ndarray] = []
    for _attempt in range(400 * n):
        T = random_poses(board, rig.cameras[0], range_m, 1, rng, margin_px=margin_px, **pose_options)[0]
        seen = [outline @ (Tc := rig.T_cam_cam0[c] @ T)[:3, :3].T + Tc[:3, 3] for c in range(1, len(rig.cameras))]
        if all(_inside(rig.cameras[c], pts, margin_px) for c, pts in enumerate(seen, start=1)):
            poses.append(T)
            if len(poses) == n:
                return poses
    raise ValueError(f"could not place {board} where every camera of the rig sees it at "
                     f"{range_m[0] * 100:g}-{range_m[1] * 100:g} cm: widen the range band or shorten the baseline")


@dataclass
class RigFrameTruth:
    frame: int
    T_cam0_board: np.ndarray
    corners_exact_px: list[np.ndarray]   # per camera (N, 2)
    offsets_px: list[np.ndarray]         # per camera (N, 2): drawn corner - exact
    range_m: list[np.ndarray]            # per camera (N,) distance of each corner from that camera


def correlated_offsets(range_m: list[np.ndarray], sigma_model: SigmaModel, correlation: float,
                       rng: np.random.Generator) -> list[np.ndarray]:
    """Per camera (N, 2) corner offsets: N(0, sigma(range)^2) per axis, with `correlation` between
    camera 0's and each other camera's offset of the same corner (see the module docstring)."""
    if not -1.0 <= correlation <= 1.0:
        raise ValueError(f"correlation must be in [-1, 1], got {correlation!r}")
    s0 = sigma_model.sigma_px(range_m[0])[:, None]
    e0 = rng.standard_normal((len(s0), 2)) * s0
    out = [e0]
    for r in range_m[1:]:
        s = sigma_model.sigma_px(r)[:, None]
        out.append(correlation * s / s0 * e0 + s * math.sqrt(1.0 - correlation ** 2) * rng.standard_normal(e0.shape))
    return out


def render_rig_frames(rig: SyntheticRig, board: BoardSpec, poses: list[np.ndarray], sigma_model: SigmaModel,
                      correlation: float, rng: np.random.Generator, blur_px: float = 0.5,
                      image_noise_gray: float = 1.0) -> tuple[list[list[bytes]], list[RigFrameTruth]]:
    """PNG images of each frame by each camera (images[frame][camera]) and the truth of each frame."""
    images, truth = [], []
    for f, T0 in enumerate(poses):
        exact, ranges = [], []
        for c, cam in enumerate(rig.cameras):
            uv, _ids, pts = project_corners(cam, board, rig.T_cam_cam0[c] @ T0)
            exact.append(uv)
            ranges.append(np.linalg.norm(pts, axis=1))
        offsets = correlated_offsets(ranges, sigma_model, correlation, rng)
        frame_images = [encode_png(render_board_image(cam, board, rig.T_cam_cam0[c] @ T0, rng,
                                                      corner_noise_px=offsets[c], blur_px=blur_px,
                                                      image_noise_gray=image_noise_gray))
                        for c, cam in enumerate(rig.cameras)]
        images.append(frame_images)
        truth.append(RigFrameTruth(f, T0, exact, offsets, ranges))
    return images, truth


def exact_rig_corners(rig: SyntheticRig, board: BoardSpec, poses: list[np.ndarray]) -> list[list[np.ndarray]]:
    """Noise-free corners (N, 2) of each frame by each camera, [frame][camera] (for solver tests)."""
    return [[project_corners(cam, board, rig.T_cam_cam0[c] @ T0)[0] for c, cam in enumerate(rig.cameras)]
            for T0 in poses]

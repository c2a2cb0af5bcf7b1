"""Planar range-bearing sensor: observation model, Jacobians, landmark initialisation.

z = [range_m, bearing_rad], bearing relative to the vehicle heading.
All functions broadcast over leading axes (particles, landmarks).
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt

from camsensor.core.slam.angles import wrap_angle

from ..typing_aliases import BoolArray, FloatArray

__all__ = ["landmark_from_observation", "observe", "observe_with_jacobians", "visible_mask"]


def observe(pose: npt.ArrayLike, landmark_m: npt.ArrayLike) -> FloatArray:
    """Noise-free observation: pose (..., 3), landmark (..., 2) -> z (..., 2), bearing wrapped."""
    pose = np.asarray(pose, dtype=float)
    landmark_m = np.asarray(landmark_m, dtype=float)
    dx = landmark_m[..., 0] - pose[..., 0]
    dy = landmark_m[..., 1] - pose[..., 1]
    return np.stack([np.hypot(dx, dy), wrap_angle(np.arctan2(dy, dx) - pose[..., 2])], axis=-1)


def observe_with_jacobians(pose: npt.ArrayLike, landmark_m: npt.ArrayLike
                           ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """z_hat (..., 2), H_pose (..., 2, 3) wrt [x, y, phi], H_landmark (..., 2, 2) wrt [lx, ly]."""
    pose = np.asarray(pose, dtype=float)
    landmark_m = np.asarray(landmark_m, dtype=float)
    dx = landmark_m[..., 0] - pose[..., 0]
    dy = landmark_m[..., 1] - pose[..., 1]
    d2 = dx * dx + dy * dy
    d = np.sqrt(d2)
    z_hat = np.stack([d, wrap_angle(np.arctan2(dy, dx) - pose[..., 2])], axis=-1)
    H_landmark = np.empty(dx.shape + (2, 2))
    H_landmark[..., 0, 0] = dx / d
    H_landmark[..., 0, 1] = dy / d
    H_landmark[..., 1, 0] = -dy / d2
    H_landmark[..., 1, 1] = dx / d2
    H_pose = np.empty(dx.shape + (2, 3))
    H_pose[..., :, :2] = -H_landmark
    H_pose[..., 0, 2] = 0.0
    H_pose[..., 1, 2] = -1.0
    return z_hat, H_pose, H_landmark


def landmark_from_observation(pose: npt.ArrayLike, z: npt.ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Inverse model: landmark (..., 2) and its Jacobians G_pose (..., 2, 3), G_z (..., 2, 2)."""
    pose = np.asarray(pose, dtype=float)
    z = np.asarray(z, dtype=float)
    r, b = z[..., 0], z[..., 1]
    angle = b + pose[..., 2]
    c, s = np.cos(angle), np.sin(angle)
    landmark = np.stack([pose[..., 0] + r * c, pose[..., 1] + r * s], axis=-1)
    G_pose = np.zeros(r.shape + (2, 3))
    G_pose[..., 0, 0] = 1.0
    G_pose[..., 1, 1] = 1.0
    G_pose[..., 0, 2] = -r * s
    G_pose[..., 1, 2] = r * c
    G_z = np.empty(r.shape + (2, 2))
    G_z[..., 0, 0] = c
    G_z[..., 0, 1] = -r * s
    G_z[..., 1, 0] = s
    G_z[..., 1, 1] = r * c
    return landmark, G_pose, G_z


def visible_mask(pose: FloatArray, landmarks_m: FloatArray, max_range_m: float) -> BoolArray:
    """Landmarks in the forward half-plane and within range: (L,) bool (the simulator's rule)."""
    dx = landmarks_m[:, 0] - pose[0]
    dy = landmarks_m[:, 1] - pose[1]
    ahead = dx * np.cos(pose[2]) + dy * np.sin(pose[2]) > 0.0
    visible: BoolArray = ahead & (dx * dx + dy * dy < max_range_m ** 2)
    return visible

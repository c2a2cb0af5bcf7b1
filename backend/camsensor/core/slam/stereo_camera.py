"""A forward-looking stereo camera on the planar vehicle: pixel measurement model.

Camera frame: z forward (along the vehicle heading), x right, y down; the left camera
sits at the vehicle position (height 0), the right one `baseline_m` to its right.
Measurement z = [u_left_px, v_px, u_right_px]: depth is observable through the disparity
u_left - u_right = fx * baseline / depth, and every component carries the same pixel noise,
so the camera's R(range) is the whole measurement noise model.
Landmarks are 3D world points [X_m, Y_m, Z_m] (Z up, relative to the camera height).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from ..typing_aliases import BoolArray, FloatArray

if TYPE_CHECKING:
    from .sensor_adapter import CameraNoiseModel

__all__ = ["camera_point", "in_view", "landmark_from_stereo", "observe_with_jacobians", "project"]


def _rotation_world_from_cam(phi: float | FloatArray) -> FloatArray:
    """A(phi) with world = t + A p_cam; shape (..., 3, 3)."""
    s, c = np.sin(phi), np.cos(phi)
    A = np.zeros(np.shape(phi) + (3, 3))
    A[..., 0, 0], A[..., 0, 2] = s, c
    A[..., 1, 0], A[..., 1, 2] = -c, s
    A[..., 2, 1] = -1.0
    return A


def camera_point(pose: npt.ArrayLike, landmark_m: npt.ArrayLike) -> tuple[FloatArray, FloatArray, FloatArray]:
    """p_cam (..., 3) and its Jacobians wrt the pose (..., 3, 3) and the landmark (..., 3, 3)."""
    pose = np.asarray(pose, dtype=float)
    landmark_m = np.asarray(landmark_m, dtype=float)
    d = landmark_m.copy()
    d[..., 0] -= pose[..., 0]
    d[..., 1] -= pose[..., 1]
    At = np.swapaxes(_rotation_world_from_cam(pose[..., 2]), -1, -2)
    At = np.broadcast_to(At, d.shape + (3,))
    p = np.einsum("...ij,...j->...i", At, d)
    J_pose = np.zeros(p.shape + (3,))
    J_pose[..., :, :2] = -At[..., :, :2]
    J_pose[..., 0, 2] = p[..., 2]
    J_pose[..., 2, 2] = -p[..., 0]
    return p, J_pose, At


def project(p_cam: FloatArray, fx: float, fy: float, cx: float, cy: float,
            baseline_m: float) -> tuple[FloatArray, FloatArray]:
    """z (..., 3) and dz/dp_cam (..., 3, 3)."""
    x, y, z = p_cam[..., 0], p_cam[..., 1], p_cam[..., 2]
    out = np.stack([fx * x / z + cx, fy * y / z + cy, fx * (x - baseline_m) / z + cx], axis=-1)
    J = np.zeros(p_cam.shape + (3,))
    J[..., 0, 0] = fx / z
    J[..., 0, 2] = -fx * x / z ** 2
    J[..., 1, 1] = fy / z
    J[..., 1, 2] = -fy * y / z ** 2
    J[..., 2, 0] = fx / z
    J[..., 2, 2] = -fx * (x - baseline_m) / z ** 2
    return out, J


def observe_with_jacobians(pose: npt.ArrayLike, landmark_m: npt.ArrayLike, cam: CameraNoiseModel, baseline_m: float
                           ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """z_hat (..., 3), H_pose (..., 3, 3), H_landmark (..., 3, 3), range_m (...,) camera-landmark distance."""
    p, J_pose, J_lm = camera_point(pose, landmark_m)
    z, J = project(p, cam.fx, cam.fy, cam.cx, cam.cy, baseline_m)
    return z, J @ J_pose, J @ J_lm, np.linalg.norm(p, axis=-1)


def landmark_from_stereo(pose: npt.ArrayLike, z: FloatArray, cam: CameraNoiseModel, baseline_m: float
                         ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Triangulate one measurement: landmark (3,), G_pose (3, 3), G_z (3, 3)."""
    pose = np.asarray(pose, dtype=float)
    u, v, ur = z
    disp = u - ur
    depth = cam.fx * baseline_m / disp
    dd_du = -cam.fx * baseline_m / disp ** 2
    p = np.array([(u - cam.cx) * depth / cam.fx, (v - cam.cy) * depth / cam.fy, depth])
    J_z = np.array([
        [depth / cam.fx + (u - cam.cx) / cam.fx * dd_du, 0.0, -(u - cam.cx) / cam.fx * dd_du],
        [(v - cam.cy) / cam.fy * dd_du, depth / cam.fy, -(v - cam.cy) / cam.fy * dd_du],
        [dd_du, 0.0, -dd_du],
    ])
    A = _rotation_world_from_cam(pose[2])
    lm = np.array([pose[0], pose[1], 0.0]) + A @ p
    s, c = np.sin(pose[2]), np.cos(pose[2])
    dA = np.array([[c, 0.0, -s], [s, 0.0, c], [0.0, 0.0, 0.0]])
    G_pose = np.zeros((3, 3))
    G_pose[0, 0] = G_pose[1, 1] = 1.0
    G_pose[:, 2] = dA @ p
    return lm, G_pose, A @ J_z


def in_view(z: FloatArray, p_cam: FloatArray, cam: CameraNoiseModel, max_range_m: float) -> BoolArray:
    """Both pixels inside the image, the point in front, and within the sensor range: (...,) bool."""
    def inside(u: FloatArray) -> BoolArray:
        return (u >= 0) & (u <= cam.width_px - 1)

    visible: BoolArray = ((p_cam[..., 2] > 0) & inside(z[..., 0]) & inside(z[..., 2])
                          & (z[..., 1] >= 0) & (z[..., 1] <= cam.height_px - 1)
                          & (np.linalg.norm(p_cam, axis=-1) < max_range_m))
    return visible

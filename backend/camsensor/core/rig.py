"""The rig model: cameras and the transforms between them; a single camera is a rig of one.

Transforms are named with their direction: `T_cam1_cam0` maps points in camera 0's frame into
camera 1's frame (p_cam1 = R p_cam0 + t), the convention of cv2.stereoCalibrate's (R, T) and of
Kalibr's T_cn_cnm1. Camera 0 is the rig's reference frame.

`load_rig(source)` reads the sensor-model file (camsensor.sensor_model/1) of a rig or of one
camera and returns a `Rig`: its cameras (each a SensorModel: h(x) and R(range)), `T(a, b)` between
any two of them, and `project(camera, points_cam0_m)`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from .sensor_model import SensorModel, load_model

__all__ = [
    "Rig", "invert", "left_jacobian", "load_rig", "make_transform", "rotation_matrix", "rotation_vector",
    "skew", "transform_name", "transform_points",
]

REFERENCE = "cam0"


# ---------------------------------------------------------------- rotations and transforms

def skew(w: np.ndarray) -> np.ndarray:
    """[w]x, the 3x3 cross-product matrix of a 3-vector."""
    x, y, z = np.asarray(w, dtype=float)
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def rotation_matrix(w: npt.ArrayLike) -> np.ndarray:
    """Rotation vector (axis * angle, rad) -> 3x3 rotation (Rodrigues' formula, series near 0)."""
    w = np.asarray(w, dtype=float)
    angle = float(np.linalg.norm(w))
    K = skew(w)
    if angle < 1e-8:
        R_series: np.ndarray = np.eye(3) + K + 0.5 * K @ K
        return R_series
    R: np.ndarray = np.eye(3) + math.sin(angle) / angle * K + (1.0 - math.cos(angle)) / angle ** 2 * K @ K
    return R


def rotation_vector(R: npt.ArrayLike) -> np.ndarray:
    """3x3 rotation -> rotation vector (rad), through the unit quaternion (accurate at any angle)."""
    R = np.asarray(R, dtype=float)
    m00, m11, m22 = R[0, 0], R[1, 1], R[2, 2]
    trace = m00 + m11 + m22
    # Shepperd: start from the largest of w, x, y, z for accuracy
    cands = [trace, m00, m11, m22]
    k = int(np.argmax(cands))
    if k == 0:
        s = 2.0 * math.sqrt(max(1.0 + trace, 0.0))
        q = np.array([0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s])
    elif k == 1:
        s = 2.0 * math.sqrt(max(1.0 + m00 - m11 - m22, 0.0))
        q = np.array([(R[2, 1] - R[1, 2]) / s, 0.25 * s, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s])
    elif k == 2:
        s = 2.0 * math.sqrt(max(1.0 + m11 - m00 - m22, 0.0))
        q = np.array([(R[0, 2] - R[2, 0]) / s, (R[0, 1] + R[1, 0]) / s, 0.25 * s, (R[1, 2] + R[2, 1]) / s])
    else:
        s = 2.0 * math.sqrt(max(1.0 + m22 - m00 - m11, 0.0))
        q = np.array([(R[1, 0] - R[0, 1]) / s, (R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, 0.25 * s])
    if q[0] < 0:
        q = -q
    v = q[1:]
    n = float(np.linalg.norm(v))
    if n < 1e-15:
        w_tiny: np.ndarray = 2.0 * v   # angle ~ 2 |v| for tiny rotations
        return w_tiny
    w: np.ndarray = v * (2.0 * math.atan2(n, q[0]) / n)
    return w


def left_jacobian(w: npt.ArrayLike) -> np.ndarray:
    """SO(3)'s left Jacobian J_l(w): exp(w + dw) = exp(J_l(w) dw) exp(w) to first order, so
    d(R(w) p)/dw = -[R(w) p]x J_l(w)."""
    w = np.asarray(w, dtype=float)
    angle = float(np.linalg.norm(w))
    K = skew(w)
    if angle < 1e-6:
        J_series: np.ndarray = np.eye(3) + 0.5 * K + K @ K / 6.0
        return J_series
    J: np.ndarray = (np.eye(3) + (1.0 - math.cos(angle)) / angle ** 2 * K
                     + (angle - math.sin(angle)) / angle ** 3 * K @ K)
    return J


def make_transform(R: npt.ArrayLike, t: npt.ArrayLike) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = np.asarray(R, dtype=float), np.asarray(t, dtype=float).ravel()
    return T


def invert(T: npt.ArrayLike) -> np.ndarray:
    """The inverse of a rigid 4x4 transform (T_b_a from T_a_b)."""
    T = np.asarray(T, dtype=float)
    return make_transform(T[:3, :3].T, -T[:3, :3].T @ T[:3, 3])


def transform_points(T: npt.ArrayLike, points_m: npt.ArrayLike) -> np.ndarray:
    """(N, 3) points through a 4x4 transform."""
    T = np.asarray(T, dtype=float)
    points_out_m: np.ndarray = np.atleast_2d(np.asarray(points_m, dtype=float)) @ T[:3, :3].T + T[:3, 3]
    return points_out_m


def transform_name(to: str, frm: str) -> str:
    """The key of the transform mapping camera `frm`'s points into camera `to`: T_<to>_<frm>."""
    return f"T_{to}_{frm}"


# ---------------------------------------------------------------- the loaded rig

@dataclass
class Rig:
    """A loaded rig: `cameras` by name (each a SensorModel), `T_cam_cam0` by name (4x4, identity
    for the reference camera) and the file's `document`."""

    cameras: dict[str, SensorModel]
    T_cam_cam0: dict[str, np.ndarray]
    document: dict[str, Any]

    @property
    def names(self) -> list[str]:
        return list(self.cameras)

    @property
    def reference(self) -> str:
        return self.names[0]

    def T(self, to: str, frm: str) -> np.ndarray:
        """T_<to>_<frm>: maps points in camera `frm`'s frame into camera `to`'s."""
        for name in (to, frm):
            if name not in self.cameras:
                raise ValueError(f"the rig has no camera {name!r}: it has {', '.join(self.names)}")
        T_to_frm: np.ndarray = self.T_cam_cam0[to] @ invert(self.T_cam_cam0[frm])
        return T_to_frm

    def project(self, camera: str, points_cam0_m: npt.ArrayLike) -> np.ndarray:
        """(N, 3) points in the reference camera's frame -> (N, 2) pixels of `camera`."""
        return self.cameras[camera].project(transform_points(self.T(camera, self.reference), points_cam0_m))


def load_rig(source: str | Path | dict[str, Any]) -> Rig:
    """Load a rig from its sensor-model file (path or parsed document).

    A file with a "rig" section gives every camera of it; a single camera's file gives a rig of one.

    Examples
    --------
    >>> from camsensor.core.camera import Camera
    >>> from camsensor.core.range_model import GroupSigma, fit_range_model
    >>> from camsensor.core.rig import load_rig
    >>> from camsensor.core.sensor_model import SCHEMA
    >>> cam = Camera("paper", (640, 480), 500.0, 500.0, 320.0, 240.0, {"k1": 0.0})
    >>> rm = fit_range_model([GroupSigma("near", 0.75, 0.4, None, 500), GroupSigma("far", 1.35, 0.2, None, 500)])
    >>> block = {"camera": cam.to_dict(), "range_model": rm.to_dict()}
    >>> T = [[1.0, 0, 0, -0.1], [0, 1.0, 0, 0], [0, 0, 1.0, 0], [0, 0, 0, 1.0]]
    >>> doc = {"schema": SCHEMA, **block, "range_definition": "euclidean",
    ...        "rig": {"reference": "cam0", "cameras": [{"name": "cam0", **block},
    ...                                                  {"name": "cam1", **block, "T_cam_cam0": T}]}}
    >>> rig = load_rig(doc)
    >>> rig.names, float(rig.T("cam0", "cam1")[0, 3])    # camera 1 sits 0.1 m right of camera 0
    (['cam0', 'cam1'], 0.1)
    >>> rig.project("cam1", [[0.0, 0.0, 1.0]]).round(1).tolist()   # disparity f B / Z = 50 px
    [[270.0, 240.0]]
    """
    mono = load_model(source)
    doc = mono.document
    section = doc.get("rig")
    if not section:
        return Rig({REFERENCE: mono}, {REFERENCE: np.eye(4)}, doc)
    cameras: dict[str, SensorModel] = {}
    transforms: dict[str, np.ndarray] = {}
    entries = section.get("cameras") or []
    if not entries:
        raise ValueError("the rig section lists no cameras")
    for i, entry in enumerate(entries):
        name = entry.get("name")
        if not isinstance(name, str) or not name:
            raise ValueError(f"rig camera {i} has no name")
        sub = {"schema": doc["schema"], "camera": entry.get("camera"), "range_model": entry.get("range_model"),
               "range_definition": doc.get("range_definition", "euclidean")}
        if sub["camera"] is None or sub["range_model"] is None:
            raise ValueError(f"rig camera {name} lacks its camera or range_model block")
        cameras[name] = load_model(sub)
        T = np.asarray(entry.get("T_cam_cam0", np.eye(4)), dtype=float)
        if T.shape != (4, 4) or not np.all(np.isfinite(T)):
            raise ValueError(f"rig camera {name}: T_cam_cam0 must be a finite 4x4 matrix")
        if i == 0 and not np.allclose(T, np.eye(4)):
            raise ValueError(f"rig camera {name} is the reference: its T_cam_cam0 must be the identity")
        transforms[name] = T
    return Rig(cameras, transforms, doc)

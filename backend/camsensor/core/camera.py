"""Camera models: projection of camera-frame points to pixels, and its analytic Jacobians.

Models (distortion coefficient names in OpenCV's order):

- ``paper``    (k1):                    the paper's eq. 4-5, OpenCV radial with k1 only, no skew.
- ``radtan``   (k1 k2 p1 p2):           OpenCV's 4-coefficient model (k3 = 0): Kalibr's pinhole-radtan,
                                        ORB-SLAM3's PinHole, Bouguet's default, ROS plumb_bob with k3 = 0.
- ``opencv5``  (k1 k2 p1 p2 k3):        OpenCV's default 5-coefficient model.
- ``rational`` (k1 k2 p1 p2 k3 k4 k5 k6): OpenCV's CALIB_RATIONAL_MODEL.
- ``fisheye``  (k1 k2 k3 k4):           equidistant, the cv2.fisheye convention (skew fixed at 0).

Pixels follow OpenCV's convention: (0, 0) is the centre of the top-left pixel.
Points at or behind the camera plane (z <= 0) project to NaN (pixels and Jacobians), so a
caller can flag them; the solver treats a NaN as an infinitely bad step.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Literal, cast, overload

import numpy as np
import numpy.typing as npt

from .camera_models import MODELS, OPENCV_DISTORTION_ORDER, check_model

__all__ = ["Camera", "MODELS", "check_model", "project"]

_PINHOLE_FULL = MODELS["rational"]
_SMALL_R = 1e-8  # below this normalised radius the fisheye scale is 1 (as cv2.fisheye does)


@dataclass
class Camera:
    model: str
    image_size_px: tuple[int, int]  # (w, h)
    fx: float
    fy: float
    cx: float
    cy: float
    distortion: dict[str, float] = field(default_factory=dict)  # keys exactly MODELS[model]

    def __post_init__(self) -> None:
        check_model(self.model)
        names = MODELS[self.model]
        missing = [n for n in names if n not in self.distortion]
        extra = [n for n in self.distortion if n not in names]
        if missing or extra:
            raise ValueError(
                f"model {self.model!r} takes distortion {', '.join(names)}; "
                f"missing {missing or 'none'}, unexpected {extra or 'none'}"
            )
        self.distortion = {n: float(self.distortion[n]) for n in names}
        self.image_size_px = (int(self.image_size_px[0]), int(self.image_size_px[1]))
        self.fx, self.fy, self.cx, self.cy = (float(v) for v in (self.fx, self.fy, self.cx, self.cy))
        if not all(math.isfinite(v) for v in self.params):
            raise ValueError("camera parameters must be finite numbers")

    # ---- parameter vectors -------------------------------------------------------------
    @property
    def param_names(self) -> tuple[str, ...]:
        return ("fx", "fy", "cx", "cy", *MODELS[self.model])

    @property
    def params(self) -> np.ndarray:
        return np.array([self.fx, self.fy, self.cx, self.cy, *self.distortion.values()], dtype=float)

    @classmethod
    def from_params(cls, model: str, image_size_px: Sequence[int], vec: npt.ArrayLike) -> Camera:
        check_model(model)
        vec = np.asarray(vec, dtype=float).ravel()
        names = MODELS[model]
        if vec.size != 4 + len(names):
            raise ValueError(f"model {model!r} has {4 + len(names)} parameters, got {vec.size}")
        # (w, h): __post_init__ reads two ints from it
        return cls(model, cast("tuple[int, int]", tuple(image_size_px)), vec[0], vec[1], vec[2], vec[3],
                   dict(zip(names, vec[4:].tolist())))

    def camera_matrix(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def opencv_distortion(self) -> np.ndarray:
        """Coefficients in OpenCV's order: 5 for paper/opencv5, 4 for radtan (k1 k2 p1 p2, a length
        cv2 accepts), 8 for rational, 4 for fisheye (cv2.fisheye's)."""
        return np.array([self.distortion.get(n, 0.0) for n in OPENCV_DISTORTION_ORDER[self.model]])

    def to_dict(self) -> dict[str, Any]:
        return {"model": self.model, "image_size_px": list(self.image_size_px),
                "fx": self.fx, "fy": self.fy, "cx": self.cx, "cy": self.cy,
                "distortion": dict(self.distortion)}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Camera:
        if not isinstance(data, dict):
            raise ValueError("camera must be an object with model, image_size_px, fx, fy, cx, cy, distortion")
        missing = [k for k in ("model", "image_size_px", "fx", "fy", "cx", "cy") if k not in data]
        if missing:
            raise ValueError(f"camera is missing {', '.join(missing)}")
        return cls(data["model"], tuple(data["image_size_px"]), data["fx"], data["fy"], data["cx"],
                   data["cy"], dict(data.get("distortion", {})))

    # ---- projection --------------------------------------------------------------------
    def project(self, points_cam_m: np.ndarray) -> np.ndarray:
        """(N, 3) camera-frame points -> (N, 2) pixels; NaN rows for z <= 0."""
        return project(self.model, self.params, points_cam_m)[0]

    def project_with_jacobians(self, points_cam_m: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """-> uv (N, 2), J_params (N, 2, P) over `param_names`, J_point (N, 2, 3)."""
        return project(self.model, self.params, points_cam_m, jacobians=True)


@overload
def project(model: str, params: np.ndarray, points_cam_m: np.ndarray,
            jacobians: Literal[False] = False) -> tuple[np.ndarray, None, None]: ...
@overload
def project(model: str, params: np.ndarray, points_cam_m: np.ndarray,
            jacobians: Literal[True]) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...
@overload
def project(model: str, params: np.ndarray, points_cam_m: np.ndarray,
            jacobians: bool) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]: ...


def project(model: str, params: np.ndarray, points_cam_m: np.ndarray,
            jacobians: bool = False) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    """Project (N, 3) camera-frame points with parameter vector `params` (Camera.param_names order).

    Returns (uv, J_params, J_point); the Jacobians are None unless `jacobians`.
    """
    check_model(model)
    params = np.asarray(params, dtype=float)
    pts = np.asarray(points_cam_m, dtype=float)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise ValueError(f"points must be an (N, 3) array, got shape {pts.shape}")
    X, Y, Z = pts[:, 0], pts[:, 1], pts[:, 2]
    in_front = Z > 0
    with np.errstate(divide="ignore", invalid="ignore"):
        Zs = np.where(in_front, Z, np.nan)  # NaN propagates to everything behind the camera
        inv_z = 1.0 / Zs
        x, y = X * inv_z, Y * inv_z
        if model == "fisheye":
            xd, yd, dxy_dk, dxyd_dxy = _fisheye(params[4:], x, y, jacobians)
        else:
            k = np.zeros(8)
            idx = [_PINHOLE_FULL.index(n) for n in MODELS[model]]
            k[idx] = params[4:]
            xd, yd, dxy_dk, dxyd_dxy = _pinhole(k, x, y, jacobians, idx)
    fx, fy, cx, cy = params[:4]
    uv = np.stack([fx * xd + cx, fy * yd + cy], axis=1)
    if not jacobians:
        return uv, None, None
    assert dxy_dk is not None and dxyd_dxy is not None   # computed with jacobians

    n = pts.shape[0]
    J_params = np.zeros((n, 2, params.size))
    J_params[:, 0, 0] = xd
    J_params[:, 1, 1] = yd
    J_params[:, 0, 2] = 1.0
    J_params[:, 1, 3] = 1.0
    J_params[:, 0, 4:] = fx * dxy_dk[:, 0, :]
    J_params[:, 1, 4:] = fy * dxy_dk[:, 1, :]
    J_params[~in_front] = np.nan

    # d(uv)/d(xd,yd) * d(xd,yd)/d(x,y) * d(x,y)/d(X,Y,Z)
    # d(x,y)/d(X,Y,Z) = [[1/Z, 0, -x/Z], [0, 1/Z, -y/Z]], multiplied out (a batched 2x2 @ 2x3
    # matmul costs ~10x these products)
    duv_dxy = dxyd_dxy * np.array([fx, fy])[None, :, None]
    J_point = np.empty((n, 2, 3))
    J_point[:, :, 0] = duv_dxy[:, :, 0] * inv_z[:, None]
    J_point[:, :, 1] = duv_dxy[:, :, 1] * inv_z[:, None]
    J_point[:, :, 2] = duv_dxy[:, :, 0] * (-x * inv_z)[:, None] + duv_dxy[:, :, 1] * (-y * inv_z)[:, None]
    return uv, J_params, J_point


_Distorted = tuple[np.ndarray, np.ndarray, np.ndarray | None, np.ndarray | None]   # xd, yd, dk, dxyd


def _pinhole(k: np.ndarray, x: np.ndarray, y: np.ndarray, jacobians: bool,
             columns: Sequence[int] | None = None) -> _Distorted:
    """OpenCV rational model with all 8 coefficients (paper/radtan/opencv5 are k with zeros).

    Returns xd, yd, d(xd,yd)/dk (N,2,len(columns)) for the coefficients `columns` (indices into
    the 8, all by default; only those are computed), d(xd,yd)/d(x,y) (N,2,2).
    """
    k1, k2, p1, p2, k3, k4, k5, k6 = k
    r2 = x * x + y * y
    r4 = r2 * r2
    r6 = r4 * r2
    num = 1 + k1 * r2 + k2 * r4 + k3 * r6
    den = 1 + k4 * r2 + k5 * r4 + k6 * r6
    radial = num / den
    xy = x * y
    xd = x * radial + 2 * p1 * xy + p2 * (r2 + 2 * x * x)
    yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * xy
    if not jacobians:
        return xd, yd, None, None

    n = x.size
    columns = range(8) if columns is None else columns
    num_den2 = num / (den * den)
    dk = np.empty((n, 2, len(columns)))
    for j, c in enumerate(columns):
        if c == 2:                         # p1
            dk[:, 0, j] = 2 * xy
            dk[:, 1, j] = r2 + 2 * y * y
        elif c == 3:                       # p2
            dk[:, 0, j] = r2 + 2 * x * x
            dk[:, 1, j] = 2 * xy
        else:                              # d radial / d k_c (k1 k2 k3 on num, k4 k5 k6 on den), times (x, y)
            power = {0: r2, 1: r4, 4: r6, 5: r2, 6: r4, 7: r6}[c]
            drad = power / den if c <= 4 else -num_den2 * power
            dk[:, 0, j] = x * drad
            dk[:, 1, j] = y * drad

    dnum = k1 + 2 * k2 * r2 + 3 * k3 * r4
    dden = k4 + 2 * k5 * r2 + 3 * k6 * r4
    drad_dr2 = (dnum * den - num * dden) / (den * den)
    dxyd = np.empty((n, 2, 2))
    dxyd[:, 0, 0] = radial + 2 * x * x * drad_dr2 + 2 * p1 * y + 6 * p2 * x
    dxyd[:, 0, 1] = 2 * xy * drad_dr2 + 2 * p1 * x + 2 * p2 * y
    dxyd[:, 1, 0] = 2 * xy * drad_dr2 + 2 * p1 * x + 2 * p2 * y
    dxyd[:, 1, 1] = radial + 2 * y * y * drad_dr2 + 6 * p1 * y + 2 * p2 * x
    return xd, yd, dk, dxyd


def _fisheye(k: np.ndarray, a: np.ndarray, b: np.ndarray, jacobians: bool) -> _Distorted:
    """cv2.fisheye: theta = atan(r), theta_d = theta (1 + k1 t^2 + k2 t^4 + k3 t^6 + k4 t^8),
    (xd, yd) = theta_d / r * (a, b).  Same outputs as `_pinhole` (dk is (N,2,4))."""
    k1, k2, k3, k4 = k
    r = np.sqrt(a * a + b * b)
    small = r < _SMALL_R
    r_safe = np.where(small, 1.0, r)
    theta = np.arctan(r)
    t2 = theta * theta
    poly = 1 + t2 * (k1 + t2 * (k2 + t2 * (k3 + t2 * k4)))
    theta_d = theta * poly
    scale = np.where(small, 1.0, theta_d / r_safe)
    xd, yd = scale * a, scale * b
    if not jacobians:
        return xd, yd, None, None

    n = a.size
    # d(xd)/dk_i = a * theta^(2i+1) / r; -> 0 as r -> 0.
    powers = np.stack([theta ** 3, theta ** 5, theta ** 7, theta ** 9], axis=1) / r_safe[:, None]
    powers[small] = 0.0
    dk = np.empty((n, 2, 4))
    dk[:, 0, :] = a[:, None] * powers
    dk[:, 1, :] = b[:, None] * powers
    # scale(r) = theta_d(theta(r)) / r; q = (d scale / dr) / r stays finite as r -> 0.
    dtheta_d = 1 + t2 * (3 * k1 + t2 * (5 * k2 + t2 * (7 * k3 + t2 * 9 * k4)))
    dscale_dr = (dtheta_d / (1 + r * r) * r - theta_d) / (r_safe * r_safe)
    q = np.where(small, 2 * (k1 - 1.0 / 3.0), dscale_dr / r_safe)
    dxyd = np.empty((n, 2, 2))
    dxyd[:, 0, 0] = scale + a * a * q
    dxyd[:, 0, 1] = a * b * q
    dxyd[:, 1, 0] = a * b * q
    dxyd[:, 1, 1] = scale + b * b * q
    return xd, yd, dk, dxyd

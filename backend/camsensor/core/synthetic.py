"""Known-truth test data: cameras, board poses at chosen ranges, exact and noisy corners, rendered images.

Everything here is the *truth* the rest of camsensor is tested against, so its geometry is
deliberately independent of the project's own projection code (the cameras share camera.Camera's
fields and checks only): projection is OpenCV's
(`cv2.projectPoints`, `cv2.fisheye.projectPoints`) and its inverse OpenCV's
(`cv2.undistortPoints`, `cv2.fisheye.undistortPoints`, iterated to convergence).

Rendering (chessboards; ChArUco with OpenCV's own board image as the texture): each output pixel's ray is intersected with the board plane
through the lens model, so square edges curve exactly as the distortion says. Pixels
whose four corners see one colour (and that hold no board corner) are uniform; the others
are supersampled with 55 samples (a Fibonacci lattice: area coverage to ~1/55 for an edge
of any direction, where a regular 8 x 8 grid locks axis-aligned edges to 1/8 px). A per-corner
offset moves each imaged inner corner to exact + offset: the board texture is warped by a
bilinear displacement field over the square grid, solved so that the preimage of every
corner lands where the offset says (see `_solve_node_displacements`). Measured with
OpenCV's detector + cornerSubPix (blur 1 px): RMS 0.02-0.03 px from exact + offset, which is
cornerSubPix's own error (unchanged with 4x more samples per pixel).

Pure: functions return arrays and PNG bytes; nothing touches the file system.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
import numpy.typing as npt

from camsensor.core.board import BoardSpec
from camsensor.core.camera import Camera
from camsensor.core.camera_models import MODELS

__all__ = [
    "BLACK_GRAY", "DEMO_BANDS", "DEMO_BLUR_PX", "DEMO_BOARD", "DEMO_IMAGE_NOISE_GRAY", "DEMO_SIGMA",
    "DemoTruth", "ImageTruth", "QUIET_ZONE_SQUARES", "SigmaModel", "SyntheticCamera", "WHITE_GRAY",
    "bent_board_points_m", "default_camera", "demo_sessions", "encode_png", "exact_views", "noisy_corners",
    "one_sided_smear", "pose_at_border", "project_corners", "random_poses", "render_board_image",
]

# Corner offsets move the pattern rigidly within this many squares of each corner (see _plateau).
DISPLACEMENT_PLATEAU = 0.35

# Gray levels of the rendered target: not saturated, so blur and noise stay linear.
BLACK_GRAY = 30.0
WHITE_GRAY = 225.0
DEFAULT_BACKGROUND_GRAY = 110.0
QUIET_ZONE_SQUARES = 1.0       # white margin around the checker pattern, in squares
SUPERSAMPLES = 55              # samples per pixel that straddles an edge (a Fibonacci lattice)
SUPERSAMPLES_JUNCTION = 233    # for the pixels that hold a corner of the pattern
TEXELS_PER_SQUARE = 120        # ChArUco texture resolution (a 2-px marker bit at 150 cm: ~0.02 px per texel)
_CHUNK = 32768                 # samples per vectorised step (temporaries stay in cache)

# Iterate the inverse lens model to convergence (the OpenCV default is 5 fixed iterations,
# visibly wrong at the image corners with k1 = -0.37).
_UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 200, 1e-12)


# --------------------------------------------------------------------------- cameras

@dataclass
class SyntheticCamera(Camera):
    """A camera with known intrinsics: camera.Camera's fields, parameter vector and checks, with
    OpenCV's projection and its inverse, so the truth does not depend on camsensor's own
    projection code (camera.project is what the tests check against it)."""

    def __post_init__(self) -> None:
        super().__post_init__()
        w, h = self.image_size_px
        if w < 16 or h < 16:
            raise ValueError(f"image size {w}x{h} px is too small")

    def _key(self) -> tuple[object, ...]:
        return (self.model, tuple(self.image_size_px), self.fx, self.fy, self.cx, self.cy,
                tuple(sorted(self.distortion.items())))

    def project(self, points_cam_m: np.ndarray) -> np.ndarray:
        """(N, 3) camera-frame points -> (N, 2) px with OpenCV's projection."""
        pts = np.ascontiguousarray(np.asarray(points_cam_m, dtype=np.float64).reshape(-1, 1, 3))
        if pts.shape[0] == 0:
            return np.zeros((0, 2))
        zero = np.zeros(3)
        if self.model == "fisheye":
            uv, _ = cv2.fisheye.projectPoints(pts, zero, zero, self.camera_matrix(), self.opencv_distortion())
        else:
            uv, _ = cv2.projectPoints(pts, zero, zero, self.camera_matrix(), self.opencv_distortion())
        return uv.reshape(-1, 2)

    def normalized_rays(self, uv_px: np.ndarray) -> np.ndarray:
        """(N, 2) px -> (N, 2) undistorted normalised coordinates (x/z, y/z), OpenCV's inverse model."""
        uv = np.ascontiguousarray(np.asarray(uv_px, dtype=np.float64).reshape(-1, 1, 2))
        if uv.shape[0] == 0:
            return np.zeros((0, 2))
        if self.model == "fisheye":
            xy = cv2.fisheye.undistortPoints(uv, self.camera_matrix(), self.opencv_distortion(),
                                             criteria=_UNDISTORT_CRITERIA)
        else:
            xy = cv2.undistortPoints(uv, self.camera_matrix(), self.opencv_distortion(),
                                     criteria=_UNDISTORT_CRITERIA)
        return xy.reshape(-1, 2)


def default_camera(model: str = "paper") -> SyntheticCamera:
    """A known camera per model, all 640 x 480.

    paper: the paper's Table 3 camera (Wu and Zhang), pinhole + k1.
    radtan: the opencv5 camera without k3 (OpenCV's 4-coefficient model, Kalibr's radtan).
    opencv5: close to OpenCV's left-camera sample (moderate barrel distortion).
    rational: a wider lens whose 8-term model is barrel overall (numerator/denominator).
    fisheye: equidistant, ~150 degrees diagonal field of view.
    """
    size = (640, 480)
    if model == "paper":
        return SyntheticCamera("paper", size, 1211.7870, 1255.5207, 341.5307, 259.2321, {"k1": -0.3664})
    if model == "radtan":
        return SyntheticCamera("radtan", size, 535.0, 536.5, 322.4, 241.8,
                               {"k1": -0.27, "k2": 0.06, "p1": 0.0012, "p2": -0.0008})
    if model == "opencv5":
        return SyntheticCamera("opencv5", size, 535.0, 536.5, 322.4, 241.8,
                               {"k1": -0.27, "k2": 0.06, "p1": 0.0012, "p2": -0.0008, "k3": 0.0})
    if model == "rational":
        return SyntheticCamera("rational", size, 500.0, 500.8, 318.7, 239.1,
                               {"k1": -0.05, "k2": 0.01, "p1": 0.0006, "p2": -0.0004, "k3": 0.0,
                                "k4": 0.25, "k5": 0.01, "k6": 0.0})
    if model == "fisheye":
        return SyntheticCamera("fisheye", size, 265.0, 265.5, 321.3, 238.6,
                               {"k1": -0.012, "k2": 0.034, "k3": -0.018, "k4": 0.004})
    raise ValueError(f"unknown camera model {model!r}: use one of {', '.join(MODELS)}")


_RAY_CACHE: dict[tuple[object, ...], tuple[np.ndarray, np.ndarray]] = {}


def _pixel_corner_rays(camera: SyntheticCamera) -> tuple[np.ndarray, np.ndarray]:
    """Normalised rays (x, y), each (h+1, w+1) float32, at the pixel corners (u = i - 0.5, v = j - 0.5).

    Cached per camera (OpenCV's pixel convention: (0, 0) is the centre of the top-left pixel).

    Checked by re-projection: a lens whose model cannot be inverted over the whole image
    (e.g. distortion that folds back) is refused rather than rendered wrongly.
    """
    key = camera._key()
    rays = _RAY_CACHE.get(key)
    if rays is None:
        w, h = camera.image_size_px
        u, v = np.meshgrid(np.arange(w + 1) - 0.5, np.arange(h + 1) - 0.5)
        uv = np.stack([u.ravel(), v.ravel()], axis=1)
        xy = camera.normalized_rays(uv)
        back = camera.project(np.column_stack([xy, np.ones(len(xy))]))
        err = np.abs(back - uv).max()
        if not np.isfinite(err) or err > 1e-4:
            raise ValueError(f"the lens model of this {camera.model} camera cannot be inverted over the whole "
                             f"image (re-projection error {err:.2g} px): reduce the distortion")
        ray_x, ray_y = (np.ascontiguousarray(xy[:, k].reshape(h + 1, w + 1), dtype=np.float32) for k in (0, 1))
        rays = (ray_x, ray_y)
        if len(_RAY_CACHE) >= 4:
            _RAY_CACHE.pop(next(iter(_RAY_CACHE)))
        _RAY_CACHE[key] = rays
    return rays


# --------------------------------------------------------------------------- poses and corners

def _rotation(axis: npt.ArrayLike, angle_rad: float) -> np.ndarray:
    R: np.ndarray = cv2.Rodrigues(np.asarray(axis, dtype=float) * angle_rad)[0]
    return R


def _quiet_zone_outline_m(board: BoardSpec, per_edge: int = 16) -> np.ndarray:
    """(M, 3) board-frame points along the outer edge of the white quiet zone."""
    s, q = board.square_m, QUIET_ZONE_SQUARES
    x0, x1 = (-1 - q) * s, (board.cols + q) * s
    y0, y1 = (-1 - q) * s, (board.rows + q) * s
    t = np.linspace(0.0, 1.0, per_edge, endpoint=False)
    xs = np.concatenate([x0 + (x1 - x0) * t, np.full_like(t, x1), x1 - (x1 - x0) * t, np.full_like(t, x0)])
    ys = np.concatenate([np.full_like(t, y0), y0 + (y1 - y0) * t, np.full_like(t, y1), y1 - (y1 - y0) * t])
    return np.column_stack([xs, ys, np.zeros_like(xs)])


def _transform(T_cam_board: np.ndarray, points_board_m: np.ndarray) -> np.ndarray:
    points_cam_m: np.ndarray = points_board_m @ T_cam_board[:3, :3].T + T_cam_board[:3, 3]
    return points_cam_m


def random_poses(board: BoardSpec, camera: SyntheticCamera, range_m: tuple[float, float], n: int,
                 rng: np.random.Generator, max_tilt_deg: float = 30.0, max_roll_deg: float = 15.0,
                 margin_px: float = 8.0, min_in_band: float = 0.9) -> list[np.ndarray]:
    """`n` board poses (4x4 T_cam_board) seen at ranges inside `range_m` = (lo, hi) metres.

    Every pose keeps the whole board, quiet zone included, at least `margin_px` inside the
    image; at least `min_in_band` of the inner corners have range (Euclidean distance from the
    camera centre) within [lo, hi]. Tilts about the board's x and y axes are uniform in
    +-max_tilt_deg (varied tilt makes the focal length observable), roll in +-max_roll_deg.
    """
    lo, hi = (float(r) for r in range_m)
    if not (0 < lo < hi):
        raise ValueError(f"range band must be 0 < lo < hi metres, got {range_m!r}")
    if n < 1:
        raise ValueError(f"need at least one pose, got n={n}")
    w, h = camera.image_size_px
    corners_b = board.object_points_m()
    outline_b = _quiet_zone_outline_m(board)
    centre_b = np.array([(board.cols - 1) / 2 * board.square_m, (board.rows - 1) / 2 * board.square_m, 0.0])
    max_tilt, max_roll = math.radians(max_tilt_deg), math.radians(max_roll_deg)
    poses: list[np.ndarray] = []
    attempts, max_attempts = 0, 3000 * n
    while len(poses) < n:
        attempts += 1
        if attempts > max_attempts:
            raise ValueError(
                f"could not place {board} fully inside the {w}x{h} image at {lo * 100:g}-{hi * 100:g} cm "
                f"(found {len(poses)} of {n} poses): use a smaller board, a wider range band or less tilt")
        R = (_rotation([1, 0, 0], rng.uniform(-max_tilt, max_tilt))
             @ _rotation([0, 1, 0], rng.uniform(-max_tilt, max_tilt))
             @ _rotation([0, 0, 1], rng.uniform(-max_roll, max_roll)))
        # Board centre along the ray of a pixel in the central part of the image, at a range in the band.
        uv = np.array([[rng.uniform(0.3, 0.7) * w, rng.uniform(0.3, 0.7) * h]])
        ray = np.append(camera.normalized_rays(uv)[0], 1.0)
        centre_c = ray / np.linalg.norm(ray) * rng.uniform(lo, hi)
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R, centre_c - R @ centre_b
        outline_c = _transform(T, outline_b)
        if outline_c[:, 2].min() <= 0.05 or R[2, 2] < math.cos(math.radians(75)):
            continue
        outline_px = camera.project(outline_c)
        if (outline_px.min(axis=0) < margin_px).any() or (outline_px[:, 0] > w - 1 - margin_px).any() \
                or (outline_px[:, 1] > h - 1 - margin_px).any():
            continue
        ranges = np.linalg.norm(_transform(T, corners_b), axis=1)
        if np.mean((ranges >= lo) & (ranges <= hi)) < min_in_band:
            continue
        poses.append(T)
    return poses


def pose_at_border(camera: SyntheticCamera, board: BoardSpec, T_cam_board: np.ndarray, sides: tuple[str, ...],
                   edge_px: float) -> np.ndarray:
    """T_cam_board moved parallel to the image plane so that the checker pattern's outer edge (the
    outer squares' far side) reaches `edge_px` inside each image border in `sides` ("top",
    "bottom", "left", "right"; two of them for a corner): 0 touches the border, negative cuts the
    board (-1.5 squares' worth of pixels puts a row of inner corners out of view)."""
    w, h = camera.image_size_px
    s = board.square_m
    t = np.linspace(-1.0, 1.0, 64)
    x0, x1, y0, y1 = -1.0, board.cols * 1.0, -1.0, board.rows * 1.0
    outline = np.concatenate([np.column_stack([x0 + (x1 - x0) * (t + 1) / 2, np.full_like(t, y0)]),
                              np.column_stack([x0 + (x1 - x0) * (t + 1) / 2, np.full_like(t, y1)]),
                              np.column_stack([np.full_like(t, x0), y0 + (y1 - y0) * (t + 1) / 2]),
                              np.column_stack([np.full_like(t, x1), y0 + (y1 - y0) * (t + 1) / 2])]) * s
    outline_b = np.column_stack([outline, np.zeros(len(outline))])
    T = np.asarray(T_cam_board, dtype=float).copy()
    for side in sides:
        axis, sign = {"left": (0, -1), "right": (0, 1), "top": (1, -1), "bottom": (1, 1)}[side]

        def gap(shift: float, axis: int = axis, sign: int = sign) -> float:   # px from pattern edge to border
            moved = T.copy()
            moved[axis, 3] += shift
            px = camera.project(_transform(moved, outline_b))[:, axis]
            return float(px.min()) if sign < 0 else float((w, h)[axis] - 1 - px.max())

        # step towards the border until the gap is small enough, then bisect (a wide bracket would
        # reach rays beyond the lens model's fold, where the projection turns back)
        step, a = 0.02 * T[2, 3] * sign, 0.0
        while gap(a + step) > edge_px:
            a += step
        lo, hi = a, a + step
        for _ in range(50):
            mid = 0.5 * (lo + hi)
            lo, hi = (mid, hi) if gap(mid) > edge_px else (lo, mid)
        T[axis, 3] += 0.5 * (lo + hi)
    return T


def bent_board_points_m(board: BoardSpec, ids: np.ndarray, bend_mm: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
    """(N, 3) board-frame corners of a board bowed by bend_mm = (bx, by) millimetres.

    dz = bx (1 - u^2) + by (1 - v^2) along the board's +z, u = 2 x / ((cols-1) s) - 1 and
    v = 2 y / ((rows-1) s) - 1 over the inner-corner grid: 0 at the edges of the grid, bx + by
    at its centre. Written out here as the truth; it is the definition of calibration.BoardWarp
    (mrcal's calobject_warp shape). +z is away from the camera in OpenCV's board convention,
    so a positive bend puts the middle of the board farther away than its edges.
    """
    pts = board.object_points_m(ids)
    bx, by = (float(b) / 1000.0 for b in bend_mm)
    if bx or by:
        u = 2.0 * pts[:, 0] / ((board.cols - 1) * board.square_m) - 1.0
        v = 2.0 * pts[:, 1] / ((board.rows - 1) * board.square_m) - 1.0
        pts[:, 2] += bx * (1.0 - u * u) + by * (1.0 - v * v)
    return pts


def project_corners(camera: SyntheticCamera, board: BoardSpec, T_cam_board: np.ndarray,
                    bend_mm: tuple[float, float] = (0.0, 0.0)) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Exact image positions of all inner corners: (corners_px (N,2), ids (N,), points_cam_m (N,3)).

    bend_mm: the board is bowed as `bent_board_points_m` says (default flat)."""
    T = np.asarray(T_cam_board, dtype=float)
    if T.shape != (4, 4):
        raise ValueError(f"T_cam_board must be a 4x4 matrix, got shape {T.shape}")
    ids = np.arange(board.n_corners)
    points_cam_m = _transform(T, bent_board_points_m(board, ids, bend_mm))
    if points_cam_m[:, 2].min() <= 0:
        raise ValueError("some board corners are behind the camera in this pose")
    return camera.project(points_cam_m), ids, points_cam_m


def exact_views(camera: SyntheticCamera, board: BoardSpec, poses: list[np.ndarray],
                bend_mm: tuple[float, float] = (0.0, 0.0)) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """Per pose (object_points_m (N,3), corners_px (N,2), ids (N,)): noise-free views for solver tests.

    object_points_m are the flat board's (what a user gives calibrate); with bend_mm the
    corners are imaged from the bowed board, so only a calibration with board_warp fits them."""
    out = []
    for T in poses:
        corners_px, ids, _ = project_corners(camera, board, T, bend_mm)
        out.append((board.object_points_m(ids), corners_px, ids))
    return out


# --------------------------------------------------------------------------- noise of known sigma(range)

@dataclass(frozen=True)
class SigmaModel:
    """Known per-axis corner noise sigma(range) in px, never below `floor_px`.

    linear:   sigma = a_px_per_m * range_m + b_px     (the paper's form, sec. 4.4)
    inverse:  sigma = b_px + c1_px_m / range_m        (what scale-pyramid detectors imply)
    constant: sigma = b_px
    """

    form: str
    b_px: float
    a_px_per_m: float = 0.0
    c1_px_m: float = 0.0
    floor_px: float = 0.01

    def __post_init__(self) -> None:
        if self.form not in ("linear", "inverse", "constant"):
            raise ValueError(f"unknown sigma form {self.form!r}: use linear, inverse or constant")
        if not self.floor_px > 0:
            raise ValueError("sigma floor must be positive")

    @classmethod
    def linear(cls, a_px_per_m: float, b_px: float, floor_px: float = 0.01) -> SigmaModel:
        return cls("linear", float(b_px), a_px_per_m=float(a_px_per_m), floor_px=floor_px)

    @classmethod
    def inverse(cls, c0_px: float, c1_px_m: float, floor_px: float = 0.01) -> SigmaModel:
        return cls("inverse", float(c0_px), c1_px_m=float(c1_px_m), floor_px=floor_px)

    @classmethod
    def constant(cls, sigma_px: float) -> SigmaModel:
        return cls("constant", float(sigma_px), floor_px=min(0.01, float(sigma_px)))

    def sigma_px(self, range_m: npt.ArrayLike) -> np.ndarray:
        r = np.asarray(range_m, dtype=float)
        if self.form == "linear":
            s = self.a_px_per_m * r + self.b_px
        elif self.form == "inverse":
            s = self.b_px + self.c1_px_m / r
        else:
            s = np.full_like(r, self.b_px)
        sigma: np.ndarray = np.maximum(s, self.floor_px)
        return sigma

    __call__ = sigma_px

    @property
    def formula(self) -> str:
        if self.form == "linear":
            return f"sigma_px = max({self.a_px_per_m:g} * range_m + {self.b_px:g}, {self.floor_px:g})"
        if self.form == "inverse":
            return f"sigma_px = max({self.b_px:g} + {self.c1_px_m:g} / range_m, {self.floor_px:g})"
        return f"sigma_px = {self.b_px:g}"

    def to_dict(self) -> dict[str, Any]:
        return {"form": self.form, "a_px_per_m": self.a_px_per_m, "b_px": self.b_px,
                "c1_px_m": self.c1_px_m, "floor_px": self.floor_px, "formula": self.formula}


def noisy_corners(corners_px: np.ndarray, range_m: np.ndarray,
                  sigma_of_range: SigmaModel | Callable[[np.ndarray], np.ndarray],
                  rng: np.random.Generator) -> np.ndarray:
    """corners_px (N,2) + N(0, sigma(range_i)^2) drawn independently for u and v of each corner."""
    corners_px = np.asarray(corners_px, dtype=float)
    range_m = np.asarray(range_m, dtype=float).reshape(-1)
    if corners_px.ndim != 2 or corners_px.shape[1] != 2 or len(range_m) != len(corners_px):
        raise ValueError(f"need corners (N, 2) and ranges (N,), got {corners_px.shape} and {range_m.shape}")
    sigma_px = np.broadcast_to(np.asarray(sigma_of_range(range_m), dtype=float), range_m.shape)
    if not np.all(np.isfinite(sigma_px)) or (sigma_px < 0).any():
        raise ValueError("sigma(range) must be finite and >= 0 for every corner")
    noisy_px: np.ndarray = corners_px + rng.standard_normal(corners_px.shape) * sigma_px[:, None]
    return noisy_px


# --------------------------------------------------------------------------- rendering

def _board_homography_inv(board: BoardSpec, T_cam_board: np.ndarray) -> np.ndarray:
    """3x3 map from a normalised ray (x, y, 1) to board coordinates in *square units* (X/s, Y/s, 1).

    (x, y, 1) * z = [s r1, s r2, t] (X/s, Y/s, 1), so the third component of the result is
    1/z: positive exactly where the ray meets the board plane in front of the camera.
    """
    R, t = T_cam_board[:3, :3], T_cam_board[:3, 3]
    M = np.column_stack([R[:, 0] * board.square_m, R[:, 1] * board.square_m, t])
    return np.linalg.inv(M)


def _rays_to_board(Hinv: np.ndarray, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rays (x, y) of any shape -> board square coordinates (X, Y) and a mask 'board plane in front'.

    Works in the rays' dtype (float32 for the renderer: ~1e-5 px, and several times faster).
    """
    h = [float(v) for v in Hinv.ravel()]     # Python floats keep float32 arrays float32
    W = h[6] * x + h[7] * y + h[8]
    front = W > 0
    W = np.where(front, W, 1.0).astype(x.dtype)
    return (h[0] * x + h[1] * y + h[2]) / W, (h[3] * x + h[4] * y + h[5]) / W, front


def _plateau(t: np.ndarray) -> np.ndarray:
    """0 within DISPLACEMENT_PLATEAU of a node, 1 within it of the next, smoothstep between.

    With plain bilinear weights a corner's neighbourhood would move partly with its
    neighbours' offsets, and a detector (which looks at a window around the corner) would
    see a shrunken offset; with the plateau the pattern near each corner moves rigidly.
    """
    u = np.clip((t - DISPLACEMENT_PLATEAU) / (1 - 2 * DISPLACEMENT_PLATEAU), 0, 1)
    weight: np.ndarray = u * u * (3 - 2 * u)
    return weight


def _displacement(nodes: np.ndarray, X: np.ndarray, Y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Displacement field (dX, dY) at board points (X, Y) in square units.

    nodes (rows+2, cols+2, 2): displacement of the square-grid node at (i-1, j-1) is
    nodes[j, i]; the outermost nodes (the pattern's edge) stay 0, and the field is 0
    outside the pattern, so only the checker pattern warps. Weights are bilinear in the
    plateau-shaped cell fractions (`_plateau`), so the field is a pure translation by
    the node's value within DISPLACEMENT_PLATEAU squares of each node.
    """
    ny, nx = nodes.shape[:2]
    gx, gy = X + 1.0, Y + 1.0
    inside = (gx >= 0) & (gx <= nx - 1) & (gy >= 0) & (gy <= ny - 1)
    # Cell indices and in-cell fractions, kept in the input dtype (an int array would promote to float64).
    i0 = np.floor(np.clip(gx, 0, nx - 2))
    j0 = np.floor(np.clip(gy, 0, ny - 2))
    fx = _plateau(np.minimum(gx - i0, 1.0)) * inside          # zero weights outside the pattern
    fy = _plateau(np.minimum(gy - j0, 1.0))
    k = (j0 * nx + i0).astype(np.intp)
    out = []
    for axis in (0, 1):
        n = nodes[..., axis].ravel().astype(X.dtype)
        n00, n01, n10, n11 = n[k], n[k + 1], n[k + nx], n[k + nx + 1]
        out.append((1 - fy) * ((inside - fx) * n00 + fx * n01) + fy * ((inside - fx) * n10 + fx * n11))
    return out[0], out[1]


def _solve_node_displacements(board: BoardSpec, target_board_sq: np.ndarray) -> np.ndarray:
    """Node displacements so that the warped texture puts inner corner k at target_board_sq[k].

    The texture at board point p shows the checker at p - D(p); the imaged corner k is the
    point p* with p* - D(p*) = c_k. We need p* = c_k + t_k, i.e. D(c_k + t_k) = t_k, which is
    linear in the node values; D(c_k + t_k) is dominated by node k, so the fixed-point update
    d_k += t_k - D(c_k + t_k) converges in a few steps for offsets well below a square.
    """
    cols, rows = board.cols, board.rows
    c = np.column_stack([np.arange(board.n_corners) % cols, np.arange(board.n_corners) // cols]).astype(float)
    t = target_board_sq - c
    nodes = np.zeros((rows + 2, cols + 2, 2))
    d = t.copy()
    for _ in range(100):
        nodes[1:-1, 1:-1] = d.reshape(rows, cols, 2)
        resid = t - np.column_stack(_displacement(nodes, c[:, 0] + t[:, 0], c[:, 1] + t[:, 1]))
        d += resid
        if np.abs(resid).max() < 1e-12:
            break
    nodes[1:-1, 1:-1] = d.reshape(rows, cols, 2)
    return nodes


def _labels(board: BoardSpec, X: np.ndarray, Y: np.ndarray, front: np.ndarray,
            texture: np.ndarray | None = None) -> np.ndarray:
    """Labels at texture points (square units): 0 black, 1 white (square, marker bit or quiet zone), 2 off the board.

    Chessboard: analytic squares. ChArUco: `texture` is OpenCV's board image (0/1 per texel,
    TEXELS_PER_SQUARE per square) covering the squares, i.e. [-1, cols] x [-1, rows].
    """
    q = QUIET_ZONE_SQUARES
    on_board = front & (X >= -1 - q) & (X < board.cols + q) & (Y >= -1 - q) & (Y < board.rows + q)
    in_pattern = (X >= -1) & (X < board.cols) & (Y >= -1) & (Y < board.rows)
    labels = np.where(on_board, 1, 2).astype(np.uint8)
    if texture is None:
        parity = (np.floor(X).astype(np.int32) + np.floor(Y).astype(np.int32)) & 1
        labels[in_pattern & (parity == 0)] = 0          # the outer corner squares are black
    else:
        ty, tx = texture.shape
        col = np.clip(((X[in_pattern] + 1) * TEXELS_PER_SQUARE).astype(np.int32), 0, tx - 1)
        row = np.clip(((Y[in_pattern] + 1) * TEXELS_PER_SQUARE).astype(np.int32), 0, ty - 1)
        labels[in_pattern] = texture[row, col]
    return labels


_TEXTURE_CACHE: dict[BoardSpec, np.ndarray] = {}


def _charuco_texture(board: BoardSpec) -> np.ndarray:
    """OpenCV's own ChArUco image (so cv2.aruco detects it as it expects), as 0/1 texels."""
    texture = _TEXTURE_CACHE.get(board)
    if texture is None:
        assert board.dictionary is not None and board.marker_mm is not None   # a ChArUco board names both
        dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, board.dictionary))
        cb = cv2.aruco.CharucoBoard((board.squares_x, board.squares_y), board.square_m,
                                    board.marker_mm / 1000.0, dictionary)
        img = cb.generateImage((board.squares_x * TEXELS_PER_SQUARE, board.squares_y * TEXELS_PER_SQUARE),
                               marginSize=0, borderBits=1)
        texture = (img > 127).astype(np.uint8)
        _TEXTURE_CACHE[board] = texture
    return texture


def _subpixel_samples(n: int) -> tuple[np.ndarray, np.ndarray]:
    """(fx, fy) in [0, 1)^2: a Fibonacci lattice when n is a Fibonacci number.

    Unlike a regular k x k grid (whose coverage of an axis-aligned edge moves in 1/k steps,
    a position error up to 1/(2k) px), its projections on every direction are nearly
    uniform, so the coverage, and with it the edge position, is resolved to ~1/n.
    """
    a, b = 1, 1
    while b < n:
        a, b = b, a + b
    k = np.arange(n)
    alpha = a / b if b == n else (math.sqrt(5) - 1) / 2
    return (k + 0.5) / n, np.mod(0.5 / n + k * alpha, 1.0)


def render_board_image(camera: SyntheticCamera, board: BoardSpec, T_cam_board: np.ndarray,
                       rng: np.random.Generator | None = None, corner_noise_px: np.ndarray | None = None,
                       blur_px: float = 0.0, image_noise_gray: float = 0.0,
                       background: float = DEFAULT_BACKGROUND_GRAY,
                       bend_mm: tuple[float, float] = (0.0, 0.0), gamma: float = 1.0,
                       psf: np.ndarray | None = None) -> np.ndarray:
    """8-bit gray image (h, w) of a chessboard (or ChArUco board) seen by `camera` in pose T_cam_board.

    corner_noise_px (N, 2), ordered by corner id: the imaged inner corners sit at
    exact + offset (offsets must stay below a quarter of the apparent square).
    blur_px: Gaussian sigma in px (symmetric blur leaves the corner saddle points in place).
    image_noise_gray: sigma of additive Gaussian gray noise (needs `rng`).
    bend_mm: a bowed board (`bent_board_points_m`): the inner corners are imaged where the bent
    board puts them (exact, through the same texture warp as corner_noise_px; between corners
    the pattern follows that warp, not the exact bent surface). The bow's image shift must stay
    below a quarter square, like the offsets.
    gamma: the camera's encoding, stored = 255 (linear / 255)^(1 / gamma) (2.2: a typical
    camera): pixel area and blur average linear light, and BLACK_GRAY, WHITE_GRAY and
    `background` are the stored gray levels; 1 (default) renders in the stored levels directly.
    psf: a further point spread function on linear light after the Gaussian blur (a 2D kernel
    summing to 1, applied by cv2.filter2D: out(p) = sum k(q) in(p + q - anchor)), e.g. a
    one-sided smear that no symmetric blur is.
    The board has a white quiet zone of QUIET_ZONE_SQUARES squares around the checker
    pattern; outside it the image shows `background` gray.
    """
    if image_noise_gray > 0 and rng is None:
        raise ValueError("image noise needs an rng")
    if not (math.isfinite(gamma) and 0.2 <= gamma <= 5.0):
        raise ValueError(f"gamma must be a number from 0.2 to 5, got {gamma!r}")
    if psf is not None:
        psf = np.asarray(psf, dtype=np.float64)
        if psf.ndim != 2 or not np.isfinite(psf).all() or abs(psf.sum() - 1.0) > 1e-6:
            raise ValueError("psf must be a finite 2D kernel that sums to 1")
    T = np.asarray(T_cam_board, dtype=float)
    w, h = camera.image_size_px
    rays = _pixel_corner_rays(camera)                # first: refuses a lens that cannot be inverted
    labels = _TextureLabels(board, T, _corner_warp(camera, board, T, corner_noise_px, bend_mm))
    # the stored gray levels in linear light, where pixel area and blur average
    linear_of_label = _to_linear(np.array([BLACK_GRAY, WHITE_GRAY, float(background)]), gamma)
    img = np.full((h, w), linear_of_label[2])
    box = _board_box_px(camera, board, T)
    if box is not None:
        u0, v0, u1, v1 = box
        ray_x, ray_y = rays[0][v0:v1 + 1, u0:u1 + 1], rays[1][v0:v1 + 1, u0:u1 + 1]
        # Pass 1: labels at the pixel corners; a pixel is uniform when its 4 corners agree.
        corner_lab = labels(ray_x, ray_y)
        mixed, junction = _edge_pixels(camera, board, T, labels.offsets_px, corner_lab, (u0, v0))
        sub = linear_of_label[corner_lab[:-1, :-1]]
        _supersample(sub, ray_x, ray_y, labels, linear_of_label, mixed, junction)
        img[v0:v1, u0:u1] = sub
    return _expose(img, blur_px, gamma, image_noise_gray, rng, psf)


def _corner_warp(camera: SyntheticCamera, board: BoardSpec, T: np.ndarray, corner_noise_px: npt.ArrayLike | None,
                 bend_mm: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
    """(node displacements (rows + 2, cols + 2, 2) in square units, offsets (N, 2) px) of the
    texture warp that puts each imaged inner corner at exact + offset (+ the bow's shift)."""
    n = board.n_corners
    nodes = np.zeros((board.rows + 2, board.cols + 2, 2))
    offsets = np.zeros((n, 2)) if corner_noise_px is None else np.asarray(corner_noise_px, dtype=float)
    if offsets.shape != (n, 2):
        raise ValueError(f"corner_noise_px must be ({n}, 2) for {board}, got {offsets.shape}")
    exact_px, _, _ = project_corners(camera, board, T)
    if any(bend_mm):
        offsets = offsets + (project_corners(camera, board, T, bend_mm)[0] - exact_px)
    if np.any(offsets != 0):
        xy = camera.normalized_rays(exact_px + offsets)
        tx, ty, front_t = _rays_to_board(_board_homography_inv(board, T), xy[:, 0], xy[:, 1])
        target_sq = np.column_stack([tx, ty])
        ids = np.arange(n)
        grid = np.column_stack([ids % board.cols, ids // board.cols])
        if not front_t.all() or np.abs(target_sq - grid).max() > 0.25:
            raise ValueError("corner offsets must stay below a quarter of the apparent square size")
        nodes = _solve_node_displacements(board, target_sq)
    return nodes, offsets


class _TextureLabels:
    """labels(ray_x, ray_y): the board's label (see `_labels`) seen along each ray, through the
    texture warp; `offsets_px` (N, 2): the warp's corner offsets."""

    def __init__(self, board: BoardSpec, T: np.ndarray, warp: tuple[np.ndarray, np.ndarray]) -> None:
        self.board, (self.nodes, self.offsets_px) = board, warp
        self.Hinv = _board_homography_inv(board, T)
        self.warped = bool(np.any(self.nodes != 0))
        self.texture = _charuco_texture(board) if board.type == "charuco" else None

    def __call__(self, ray_x: np.ndarray, ray_y: np.ndarray) -> np.ndarray:
        # In chunks that stay in cache: ~3x faster than whole-image temporaries.
        rx, ry = ray_x.ravel(), ray_y.ravel()
        labels = np.empty(rx.shape, np.uint8)
        for a in range(0, rx.size, _CHUNK):
            X, Y, front = _rays_to_board(self.Hinv, rx[a:a + _CHUNK], ry[a:a + _CHUNK])
            if self.warped:
                dX, dY = _displacement(self.nodes, X, Y)
                X, Y = X - dX, Y - dY
            labels[a:a + _CHUNK] = _labels(self.board, X, Y, front, self.texture)
        return labels.reshape(ray_x.shape)


def _board_box_px(camera: SyntheticCamera, board: BoardSpec, T: np.ndarray) -> tuple[int, int, int, int] | None:
    """(u0, v0, u1, v1): the pixels that show the board, the bounding box of its outline (sampled
    densely enough that curved edges cannot bulge past the padding); None when it is out of view."""
    w, h = camera.image_size_px
    outline_px = camera.project(_transform(T, _quiet_zone_outline_m(board, per_edge=64)))
    u0, v0 = np.maximum(np.floor(outline_px.min(axis=0)).astype(int) - 3, 0)
    u1, v1 = np.minimum(np.ceil(outline_px.max(axis=0)).astype(int) + 4, (w, h))
    return None if u0 >= u1 or v0 >= v1 else (int(u0), int(v0), int(u1), int(v1))


def _edge_pixels(camera: SyntheticCamera, board: BoardSpec, T: np.ndarray, offsets_px: np.ndarray,
                 corner_lab: np.ndarray, origin: tuple[int, int]) -> tuple[np.ndarray, np.ndarray]:
    """(mixed, junction) masks of the box's pixels to supersample: `mixed` where the labels at a
    pixel's 4 corners differ or a grid node or board corner lies within 2 px, `junction` (a
    denser lattice) within 1 px of a node. A junction (or a sharp board corner) can hide inside
    a pixel whose 4 corners agree, and where two edges cross a box's coverage is resolved more
    coarsely than a single edge's."""
    tl, tr, bl, br = corner_lab[:-1, :-1], corner_lab[:-1, 1:], corner_lab[1:, :-1], corner_lab[1:, 1:]
    mixed = (tl != tr) | (tl != bl) | (tl != br)
    if board.type == "charuco":
        # Marker bits are small (~2 px far away): their corners too can hide inside a pixel.
        mixed = cv2.dilate(mixed.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    s_, q = board.square_m, QUIET_ZONE_SQUARES
    gx, gy = np.meshgrid(np.arange(-1, board.cols + 1), np.arange(-1, board.rows + 1))
    node_b = np.column_stack([gx.ravel() * s_, gy.ravel() * s_, np.zeros(gx.size)])
    qz = np.array([[-1 - q, -1 - q], [board.cols + q, -1 - q], [-1 - q, board.rows + q],
                   [board.cols + q, board.rows + q]]) * s_
    node_px = camera.project(_transform(T, np.vstack([node_b, np.column_stack([qz, np.zeros(4)])])))
    inner = ((gy >= 0) & (gy < board.rows) & (gx >= 0) & (gx < board.cols)).ravel()
    node_px[:inner.size][inner] += offsets_px          # row-major, like the corner ids
    node_px -= origin
    junction = np.zeros_like(mixed)
    for radius, mask in ((2, mixed), (1, junction)):
        for du in range(-radius, radius + 1):
            for dv in range(-radius, radius + 1):
                iu, iv = np.rint(node_px[:, 0]).astype(int) + du, np.rint(node_px[:, 1]).astype(int) + dv
                ok = (iu >= 0) & (iu < mask.shape[1]) & (iv >= 0) & (iv < mask.shape[0])
                mask[iv[ok], iu[ok]] = True
    return mixed, junction


def _supersample(sub: np.ndarray, ray_x: np.ndarray, ray_y: np.ndarray, labels: _TextureLabels,
                 value_of_label: np.ndarray, mixed: np.ndarray, junction: np.ndarray) -> None:
    """Pass 2: each mixed pixel of `sub` (in place) becomes the mean value over its subpixel
    samples; rays inside a pixel by bilinear interpolation of its 4 corner rays (the lens map is
    smooth: the error is ~1e-4 px for these cameras)."""
    for pixels, n_samples in ((mixed & ~junction, SUPERSAMPLES), (junction, SUPERSAMPLES_JUNCTION)):
        jv_all, iu_all = np.nonzero(pixels)
        fx, fy = (a.astype(np.float32)[None, :] for a in _subpixel_samples(n_samples))
        per_chunk = max(1, _CHUNK // n_samples)
        for a in range(0, jv_all.size, per_chunk):
            jv, iu = jv_all[a:a + per_chunk], iu_all[a:a + per_chunk]

            x, y = _bilinear(ray_x, jv, iu, fx, fy), _bilinear(ray_y, jv, iu, fx, fy)
            sub[jv, iu] = value_of_label[labels(x, y)].mean(axis=1)


def _bilinear(r: np.ndarray, jv: np.ndarray, iu: np.ndarray, fx: np.ndarray, fy: np.ndarray) -> np.ndarray:
    """(n, samples) values of `r` at fractions (fx, fy) inside the pixels (jv, iu), from their 4 corners."""
    r00, r01 = r[jv, iu][:, None], r[jv, iu + 1][:, None]
    r10, r11 = r[jv + 1, iu][:, None], r[jv + 1, iu + 1][:, None]
    values: np.ndarray = (1 - fy) * (r00 + fx * (r01 - r00)) + fy * (r10 + fx * (r11 - r10))
    return values


def _to_linear(gray: np.ndarray, gamma: float) -> np.ndarray:
    return gray if gamma == 1.0 else 255.0 * (np.asarray(gray, float) / 255.0) ** gamma


def _expose(linear: np.ndarray, blur_px: float, gamma: float, image_noise_gray: float,
            rng: np.random.Generator | None, psf: np.ndarray | None = None) -> np.ndarray:
    """The camera's side: blur and psf (on linear light), the gamma encoding, gray noise, 8-bit rounding."""
    img = linear
    if blur_px > 0:
        img = cv2.GaussianBlur(img, (0, 0), sigmaX=float(blur_px), borderType=cv2.BORDER_REPLICATE)
    if psf is not None:
        img = cv2.filter2D(img, -1, psf, borderType=cv2.BORDER_REPLICATE)
    if gamma != 1.0:
        img = 255.0 * (np.maximum(img, 0.0) / 255.0) ** (1.0 / gamma)
    if image_noise_gray > 0:
        assert rng is not None, "gray noise needs a generator"
        img = img + rng.normal(0.0, float(image_noise_gray), img.shape)
    gray: np.ndarray = np.clip(np.rint(img), 0, 255).astype(np.uint8)
    return gray


def one_sided_smear(tail_px: float, axis: int = 1) -> np.ndarray:
    """A point spread function that is not point-symmetric: an exponential tail of `tail_px`
    along image axis `axis` (0 = u, 1 = v), on one side only (as an analogue camera's line filter
    or a lens's coma smears). For render_board_image(psf=...)."""
    x = np.arange(int(math.ceil(8 * tail_px)) + 1)
    k = np.exp(-x / tail_px)
    kernel = np.zeros((1, 2 * len(x) - 1))
    kernel[0, len(x) - 1:] = k / k.sum()
    return kernel if axis == 0 else kernel.T


def encode_png(img: np.ndarray) -> bytes:
    """PNG bytes of an 8-bit image (deterministic: same pixels, same bytes)."""
    ok, buf = cv2.imencode(".png", np.asarray(img))
    if not ok:
        raise ValueError("could not encode the image as PNG")
    return buf.tobytes()


# --------------------------------------------------------------------------- the built-in demo

DEMO_BOARD = BoardSpec.chessboard(9, 6, 20.0)    # 200 x 140 mm pattern, 240 x 180 mm with the quiet zone
DEMO_SIGMA = SigmaModel.linear(a_px_per_m=-0.45, b_px=0.76, floor_px=0.02)
DEMO_BANDS: tuple[tuple[str, tuple[float, float]], ...] = (
    ("60-90cm", (0.60, 0.90)), ("90-120cm", (0.90, 1.20)), ("120-150cm", (1.20, 1.50)))
DEMO_BLUR_PX = 0.5
DEMO_IMAGE_NOISE_GRAY = 1.5


@dataclass
class ImageTruth:
    """What one demo image really shows."""

    name: str
    session: str
    T_cam_board: np.ndarray        # 4x4
    ids: np.ndarray                # (N,)
    corners_exact_px: np.ndarray   # (N, 2) projection of the board corners
    corners_px: np.ndarray         # (N, 2) where the corners are drawn: exact + offset
    range_m: np.ndarray            # (N,) Euclidean distance of each corner from the camera centre
    sigma_px: np.ndarray           # (N,) per-axis sigma the offset was drawn with


@dataclass
class DemoTruth:
    camera: SyntheticCamera
    board: BoardSpec
    sigma_model: SigmaModel
    blur_px: float
    image_noise_gray: float
    images: dict[str, ImageTruth]  # by image name

    def to_dict(self) -> dict[str, Any]:
        """JSON-safe summary (no per-corner arrays)."""
        return {"camera": self.camera.to_dict(), "board": self.board.to_dict(),
                "sigma_model": self.sigma_model.to_dict(), "blur_px": self.blur_px,
                "image_noise_gray": self.image_noise_gray, "n_images": len(self.images)}


def demo_sessions(rng: np.random.Generator, n_per_session: int = 12, camera: SyntheticCamera | None = None,
                  board: BoardSpec = DEMO_BOARD, sigma_model: SigmaModel = DEMO_SIGMA,
                  bands: tuple[tuple[str, tuple[float, float]], ...] = DEMO_BANDS,
                  blur_px: float = DEMO_BLUR_PX, image_noise_gray: float = DEMO_IMAGE_NOISE_GRAY,
                  ) -> tuple[list[dict[str, Any]], DemoTruth]:
    """The built-in demo: three range-tagged sessions of rendered VGA images with a known sigma(range).

    Camera: the paper's Table 3 camera (model "paper"). Board: chessboard 9x6 inner corners,
    20 mm squares (fits at 60 cm with tilt; squares ~16 px at 150 cm). Each imaged corner is
    displaced by N(0, sigma(range)^2) per axis with sigma from `sigma_model` (default
    0.76 - 0.45 * range_m px: ~0.42 px at 75 cm, ~0.29 at 105 cm, ~0.15 at 135 cm, like the
    paper's data). The images carry blur (0.5 px) and gray noise (1.5 levels), so a detector
    adds its own small error on top: OpenCV's cornerSubPix, ~0.035 px per axis (measured).

    Returns (sessions, truth); sessions = [{"label", "range_cm": (lo, hi), "board": "chessboard:9x6:20",
    "images": [(name, png_bytes)],
    "truth": {"names", "mean_range_m", "rms_sigma_px", "sigma_model"}}], truth = DemoTruth with per-image details.
    """
    camera = camera or default_camera("paper")
    sessions, images = [], {}
    for label, (lo, hi) in bands:
        poses = random_poses(board, camera, (lo, hi), n_per_session, rng)
        entries, ranges, sigmas = [], [], []
        for i, T in enumerate(poses):
            name = f"{label}_{i:02d}.png"
            exact_px, ids, points_cam_m = project_corners(camera, board, T)
            range_m = np.linalg.norm(points_cam_m, axis=1)
            sigma_px = sigma_model.sigma_px(range_m)
            drawn_px = noisy_corners(exact_px, range_m, sigma_model, rng)
            img = render_board_image(camera, board, T, rng, corner_noise_px=drawn_px - exact_px,
                                     blur_px=blur_px, image_noise_gray=image_noise_gray)
            entries.append((name, encode_png(img)))
            images[name] = ImageTruth(name, label, T, ids, exact_px, drawn_px, range_m, sigma_px)
            ranges.append(range_m)
            sigmas.append(sigma_px)
        sessions.append({"label": label, "range_cm": (round(lo * 100), round(hi * 100)), "board": str(board),
                         "images": entries,
                         "truth": {"names": [e[0] for e in entries],
                                   "mean_range_m": float(np.mean(ranges)),
                                   # the per-axis sigma a pooled group of this session should show
                                   "rms_sigma_px": float(np.sqrt(np.mean(np.square(sigmas)))),
                                   "sigma_model": sigma_model.to_dict()}})
    truth = DemoTruth(camera, board, sigma_model, blur_px, image_noise_gray, images)
    return sessions, truth

"""Calibration: intrinsics + one board pose per view, by a block-sparse Levenberg-Marquardt.

The unknowns are the free intrinsics theta (<= 12) and one pose per view (6 each). Given
theta the poses are independent, so J^T J is an "arrow" matrix: a small intrinsics block
U, one 6x6 block V_v per view and the couplings W_v. Each LM step eliminates the poses
with the Schur complement S = U - sum_v W_v V_v^-1 W_v^T, solves the small system for
theta and back-substitutes the poses: the cost of a step is linear in the number of views
(OpenCV 4's dense solver is cubic). The covariance of the intrinsics is the inverse of
the same S, Sigma = sigma0^2 S^-1 with sigma0^2 = sum |r|^2 / (2N - n_free) (the formula
of OpenCV's calibrateCameraExtended), computed without forming S: the intrinsics columns
of J are projected per view onto the complement of the pose columns (a batched QR), and
that (2N x n) matrix is inverted by SVD, so its accuracy goes with cond(J), not cond(J)^2.

Pose update: T_cam_board <- (exp(dw) R, t + dt), a left (camera-frame) rotation increment.

Stopping: converged when the Gauss-Newton step left to take is below STEP_STD_TOL standard
deviations in the intrinsics (its Mahalanobis length under their covariance above) and below
POSE_STEP_STD_TOL in every pose, each pose judged on its own (its step's length under its own
6x6 block V_v, which bounds each of its parameters' step in that parameter's std); or the
gradient is orthogonal to every Jacobian column, or the residuals are exact. A pose is never
judged by a total over all poses: that total grows with the square root of the number of views,
so a fixed limit on it would ask more of each pose the more images there are. Otherwise the
result says converged=False with the reason, and a warning.

A pose whose own least-squares problem is far from linear (a small, distant board: nearly flat
directions of V_v, along which Gauss-Newton, which leaves out the residuals' curvature,
converges only linearly, ~0.7 per step) would hold the whole solve back for tens of iterations
once everything else has converged. A pose whose step left shrank by less than half in the last
step (where Gauss-Newton converges quadratically) is stepped with its full Hessian block instead
(Newton's step for that pose; the Hessian from its own corners, 12 projections of a few dozen
points). The stopping rule is unchanged by it: it always judges the Gauss-Newton step left of
the whole state, which is 0 at the same optimum.

Fixed parameters (`fix`, OpenCV's CALIB_FIX_* meaning) and the board warp (mrcal's
calobject_warp) are columns removed from / added to the same block-sparse problem.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal, cast, overload

import numpy as np
import numpy.typing as npt

from .camera import MODELS, Camera, check_model, project
from .pose_fit import cross_rows, orthonormal_columns, pose_jacobians
from .projection_uncertainty import unproject

__all__ = [
    "BoardWarp", "CalibrationResult", "Initial", "LAMBDA0", "View", "calibrate", "check_fix", "fixable_names",
    "initial_poses", "warp_shape",
]

MAX_ITERATIONS = 300       # the rational model can need ~100 in its curved valley; past 300 the result says so
STEP_STD_TOL = 1e-4        # converged when the Gauss-Newton step left is < 1e-4 std in the intrinsics
POSE_STEP_STD_TOL = 1e-3   # ... and < 1e-3 std in every pose (each in its own std); in float64 the cost
                           # often cannot resolve steps much below ~1e-5 std, so tighter limits only crawl
_GRAD_COS_TOL = 1e-11     # converged when every column of J is orthogonal to r to this cosine
_STALL_COS_TOL = 1e-7      # when no step helps any more, still call it converged below this
_STALL_STEP_STD = 1e-3     # ... or when the step left is below a thousandth of a std
_COST_RESOLUTION = 1e-12   # relative cost changes below this are rounding noise
_EXACT_RMS_PX = 1e-10      # exact (noise-free) corners: the residuals cannot get smaller
_SAME_POSE_FRACTION = 0.005  # homographies agreeing within 0.5% of the image diagonal = one pose
_MAX_FOCAL_REL_STD = 0.25  # a focal length known only to +-25% (1 sigma) is not a calibration
_NEARLY_GN_LAM = 1e-6     # damping below which an LM step is as good as Gauss-Newton's
_GRAM_VIEWS = 512          # views per run of the normal equations' batched Gram matrices
_MAX_CURVED_POSES = 20     # lagging poses stepped with their full Hessian per iteration (12 projections each)
# The first damping from the closed-form start: Marquardt-scaled, 1e-4 takes 7 iterations at 39
# and 405 images where 1e-3 took 8 (Nielsen's update raises it at once should a step fail).
LAMBDA0 = 1e-4
_COND_LIMIT = 1e10         # condition number of the scaled pinhole block of S: beyond it, unobservable


@dataclass
class View:
    """One used image: board-frame corners and their detections."""
    name: str
    object_points_m: np.ndarray  # (N, 3) board frame
    image_points_px: np.ndarray  # (N, 2)
    ids: np.ndarray              # (N,)


@dataclass(frozen=True)
class BoardWarp:
    """A bow of the board (mrcal's calobject_warp), estimated with the intrinsics.

    The board points move along the board frame's +z by
        dz = x_m * (1 - u^2) + y_m * (1 - v^2),   u = 2 (x - x0) / (x1 - x0) - 1,  v likewise in y,
    where [x0, x1] x [y0, y1] is the extent of all board points given to calibrate (the corner
    grid): 0 at the edges of the grid, x_m + y_m at its centre. The board frame's z is x cross y;
    for corners numbered left to right and top to bottom as seen by the camera (OpenCV's
    chessboard and ChArUco conventions) it points away from the camera, so a positive warp
    means the middle of the board is farther from the camera than its edges (concave as seen
    from the camera).
    """
    x_m: float
    y_m: float
    x_std_m: float
    y_std_m: float
    x_range_m: tuple[float, float]
    y_range_m: tuple[float, float]

    def offset_z_m(self, points_board_m: np.ndarray) -> np.ndarray:
        """(N,) z offset of board points (N, 2 or 3), metres."""
        shape = warp_shape(points_board_m, self.x_range_m, self.y_range_m)
        dz: np.ndarray = shape @ np.array([self.x_m, self.y_m])
        return dz

    def apply(self, points_board_m: np.ndarray) -> np.ndarray:
        """(N, 3) flat board points -> the bent board's points, to project with the calibrated camera."""
        out = np.array(points_board_m, dtype=float)
        out[:, 2] += self.offset_z_m(out)
        return out

    def to_mm_dict(self) -> dict[str, Any]:
        return {"x": 1e3 * self.x_m, "y": 1e3 * self.y_m, "x_std": 1e3 * self.x_std_m, "y_std": 1e3 * self.y_std_m}


def warp_shape(points_board_m: npt.ArrayLike, x_range_m: tuple[float, float],
               y_range_m: tuple[float, float]) -> np.ndarray:
    """(N, 2) columns (1 - u^2, 1 - v^2) of BoardWarp's formula at board points (N, >= 2)."""
    p = np.asarray(points_board_m, dtype=float)
    u = 2.0 * (p[:, 0] - x_range_m[0]) / (x_range_m[1] - x_range_m[0]) - 1.0
    v = 2.0 * (p[:, 1] - y_range_m[0]) / (y_range_m[1] - y_range_m[0]) - 1.0
    return np.column_stack([1.0 - u * u, 1.0 - v * v])


@dataclass
class CalibrationResult:
    camera: Camera
    params_std: dict[str, float]   # 1-sigma of each intrinsic (Table 3), keyed like Camera.param_names
    params_cov: np.ndarray         # (P, P) over Camera.param_names; fixed params have 0 rows/cols
    T_cam_board: list[np.ndarray]  # one 4x4 per view, same order as the input views
    rms_px: float                  # sqrt(mean over all corners of |r|^2)  (OpenCV's definition)
    per_view_rms_px: np.ndarray    # (V,)
    sigma0_px: float               # sqrt(sum |r|^2 / (2N - n_free)): the noise the covariance is scaled by
    iterations: int
    converged: bool
    message: str
    cost: float = field(default=0.0)  # 0.5 * sum |r|^2 over all corners, px^2 (for comparisons)
    leverage: np.ndarray | None = None  # (N, 2) hat-matrix diagonal per corner and axis, views in order
    fixed: tuple[str, ...] = ()         # camera parameters held at their initial value (std 0)
    board_warp: BoardWarp | None = None  # when calibrate(..., board_warp=True)
    warnings: list[str] = field(default_factory=list)  # e.g. the solve did not converge
    # (residuals (N, 2), d r / d free intrinsics (N, 2, n), d r / d pose (N, 2, 6)) at the returned
    # optimum: a warm start of a subset of the views (calibrate(initial=...)) reuses their rows;
    # the free intrinsics are followed by the board warp's 2 columns when it is estimated
    jacobians: tuple[np.ndarray, np.ndarray, np.ndarray] | None = field(default=None, repr=False, compare=False)
    # camera params = intrinsics_basis @ free intrinsics + fixed values: (P, n_intrinsics)
    intrinsics_basis: np.ndarray | None = field(default=None, repr=False, compare=False)
    corners_per_view: np.ndarray | None = field(default=None, repr=False, compare=False)   # (V,)

    @property
    def board_warp_mm(self) -> dict[str, Any] | None:
        """{"x", "y", "x_std", "y_std"} in mm (BoardWarp's formula and sign), None without board_warp."""
        return None if self.board_warp is None else self.board_warp.to_mm_dict()

    def board_points_m(self, object_points_m: np.ndarray) -> np.ndarray:
        """The board points as calibrated: bent by the estimated warp, unchanged without one."""
        pts = np.asarray(object_points_m, dtype=float)
        return pts if self.board_warp is None else self.board_warp.apply(pts)


def fixable_names(model: str) -> tuple[str, ...]:
    """Names `calibrate(fix=...)` takes for `model` (OpenCV's CALIB_FIX_* flags)."""
    check_model(model)
    names = MODELS[model]
    return (*(n for n in names if n.startswith("k")), *(("tangential",) if "p1" in names else ()),
            "principal_point", "aspect_ratio")


def check_fix(model: str, fix: str | Iterable[str]) -> tuple[str, ...]:
    """Validated, de-duplicated `fix` names; ValueError naming the valid ones for `model`."""
    if isinstance(fix, str):
        fix = (fix,)
    try:
        fix = tuple(fix)
    except TypeError:
        raise ValueError(f"fix must be a list of parameter names, got {fix!r}") from None
    valid = fixable_names(model)
    bad = [n for n in fix if n not in valid]
    if bad:
        raise ValueError(
            f"cannot fix {', '.join(repr(n) for n in bad)} with model {model!r}: "
            f"it takes {', '.join(valid)} (OpenCV's CALIB_FIX_* meaning: k1..k6 held at 0, "
            "tangential = p1 and p2 at 0, principal_point at the image centre, aspect_ratio fx = fy)")
    return tuple(dict.fromkeys(fix))


# calibrate(initial=...): camera parameters and one 4x4 T_cam_board per view[, these views' rows
# of a calibration's `jacobians`]
Initial = (tuple[npt.ArrayLike, Sequence[np.ndarray]]
           | tuple[npt.ArrayLike, Sequence[np.ndarray], tuple[np.ndarray, ...] | None])


def calibrate(views: list[View], image_size_px: Sequence[int], model: str = "opencv5", fix_aspect_ratio: bool = False,
              fix_principal_point: bool = False, fix: tuple[str, ...] = (), board_warp: bool = False,
              progress: Callable[[float], None] | None = None, initial: Initial | None = None,
              polish: bool = True, step_tol_std: float | tuple[float, float] | None = None,
              leverage: bool = True) -> CalibrationResult:
    """Calibrate `model` from planar-board views (paper sec. 4.1, Table 3).

    Zhang's closed-form start, then Levenberg-Marquardt over the intrinsics and every
    board pose; the intrinsics' covariance is scaled by the residual variance.

    Parameters
    ----------
    views : list of View
        One per image: board-frame corners `object_points_m` (N, 3), detected
        `image_points_px` (N, 2) and their `ids` (N,). At least 3 distinct poses.
    image_size_px : (int, int)
        (width, height) of the images.
    model : str, optional
        A camera model of `camera.MODELS`: "paper" (pinhole + k1, the paper's eq. 4-5),
        "opencv5" (default), "rational", "fisheye", ...
    fix_aspect_ratio : bool, optional
        fx == fy exactly (one focal parameter; OpenCV's CALIB_FIX_ASPECT_RATIO with a unit
        initial ratio); `params_std` then gives the shared focal std for both.
    fix_principal_point : bool, optional
        cx, cy held at ((w-1)/2, (h-1)/2), OpenCV's initial guess; their std is 0.
    fix : tuple of str, optional
        Parameters held at their initial value, OpenCV's CALIB_FIX_* flags by name (see
        `fixable_names`): "k1".."k6" (held at 0: CALIB_FIX_K1..K6), "tangential" (p1 = p2 = 0:
        CALIB_ZERO_TANGENT_DIST), "principal_point", "aspect_ratio" (as the two flags above).
        A fixed parameter has std 0 and zero rows and columns in `params_cov`; the degrees of
        freedom of sigma0 count only the free ones.
    board_warp : bool, optional
        Also estimate a bow of the board (2 parameters shared by all views, see `BoardWarp`);
        the result's `board_warp` / `board_warp_mm` give it with its std.
    progress : callable, optional
        Called with the fraction done, 0..1.
    initial : (params, poses[, jacobians]), optional
        A warm start instead of Zhang's closed form: camera parameters (Camera.param_names
        order; fixed ones keep these values) and one 4x4 T_cam_board per view, e.g. a
        calibration of a superset of these views (the cross-validation folds start from the
        all-images solution: 2-4 iterations instead of 8-11). The closed form's distinct-pose
        check is then skipped; degenerate views are still caught by the observability checks.
        jacobians: these views' rows of that calibration's `jacobians` (same model and fixed
        parameters), the residuals and Jacobians at this very start, so they are not recomputed.
    polish : bool, optional
        After converging (the step left < 1e-4 std in the intrinsics, 1e-3 in every pose), take up to
        two more Gauss-Newton steps (to ~1e-9 std). False stops at the criterion: within 1e-4 std
        of the polished answer, at two fewer Jacobians (the cross-validation folds, whose
        estimates only feed a spread over folds, do so).
    step_tol_std : float or (float, float), optional
        Converged when the Gauss-Newton step left is below this many std, in the intrinsics and
        in every pose (one value: both); default STEP_STD_TOL / POSE_STEP_STD_TOL (1e-4 /
        1e-3). The cross-validation folds stop far earlier (analysis.FOLD_STEP_TOL_STD): their
        estimates feed a spread over folds of about one std, and it saves Jacobians per fold.
    leverage : bool, optional
        False skips the hat-matrix diagonal (`leverage` is then None) and takes the covariance
        from the inverse of the Schur complement instead of the batched QR and SVD of the
        projected Jacobian (the same matrix; its accuracy goes with cond(J)^2 instead of
        cond(J)): what the cross-validation folds, which use neither, save per fold.

    Returns
    -------
    CalibrationResult
        `camera`, `params_std` (1-sigma per intrinsic), `params_cov`, one `T_cam_board`
        (4x4) per view, `rms_px`, `per_view_rms_px`, `sigma0_px`, `converged`, `iterations`
        and `message`. A solve that stops before converging is returned with converged=False,
        the reason in `message` and a line in `warnings`.

    Raises
    ------
    ValueError
        For unusable input (too few views or corners, mismatched shapes), degenerate
        geometry (e.g. all views parallel), a diverged solve, or a `fix` name the model lacks.

    References
    ----------
    .. [1] Zhang, Z., "A flexible new technique for camera calibration", IEEE Transactions on
       Pattern Analysis and Machine Intelligence 22(11), 1330-1334, 2000 (the start from
       homographies, and the model).
    .. [2] Triggs, B., McLauchlan, P., Hartley, R. and Fitzgibbon, A., "Bundle adjustment - a modern
       synthesis", Vision Algorithms: Theory and Practice, 2000 (the poses eliminated by their Schur
       complement in each Levenberg-Marquardt step).
    .. [3] Wu, J. and Zhang, H., "Camera Sensor Model for Visual SLAM", Canadian Conference on Computer and
       Robot Vision (CRV), 2007, eq. 4-6: the residuals.

    Examples
    --------
    Six noisy views of a 9 x 6 board by the paper's camera (fx = 1211.8 px, k1 = -0.366):

    >>> import numpy as np
    >>> from camsensor.core.board import BoardSpec
    >>> from camsensor.core.calibration import View, calibrate
    >>> from camsensor.core.synthetic import default_camera, exact_views, random_poses
    >>> board, cam = BoardSpec.chessboard(9, 6, 20.0), default_camera("paper")
    >>> rng = np.random.default_rng(0)
    >>> poses = random_poses(board, cam, (0.6, 1.0), 6, rng)
    >>> views = [View(f"img{i}", obj, uv + rng.normal(0.0, 0.2, uv.shape), ids)
    ...          for i, (obj, uv, ids) in enumerate(exact_views(cam, board, poses))]
    >>> res = calibrate(views, (640, 480), model="paper")
    >>> res.converged, abs(res.camera.fx - 1211.787) < 3 * res.params_std["fx"]
    (True, True)
    >>> round(res.rms_px, 2)                       # sqrt(2) * 0.2 px, less the fitted dof
    0.27
    """
    check_model(model)
    fixed = set(check_fix(model, fix))
    if fix_aspect_ratio:
        fixed.add("aspect_ratio")
    if fix_principal_point:
        fixed.add("principal_point")
    image_size_px = _check_image_size(image_size_px)
    obj_list, img_list = _check_views(views)
    M, free_names = _parametrisation(model, fixed)
    if initial is None:
        H_all = _homographies(obj_list, img_list)
        _check_distinct_poses(obj_list, H_all, image_size_px)
        intrinsics0, R0, t0 = _initial_guess(obj_list, img_list, H_all, image_size_px, model,
                                             "aspect_ratio" in fixed)
    else:
        intrinsics0, R0, t0 = _warm_start(initial[:2], M.shape[0], len(views))
    offset = np.where(M.any(axis=1), 0.0, intrinsics0)   # fixed parameters: their initial value
    theta0 = np.linalg.lstsq(M, intrinsics0 - offset, rcond=None)[0]
    warp_ranges: tuple[tuple[float, float], ...] | None = None
    if board_warp:
        allpts = np.concatenate(obj_list)
        warp_ranges = tuple((float(allpts[:, k].min()), float(allpts[:, k].max())) for k in (0, 1))
        if min(hi - lo for lo, hi in warp_ranges) <= 0:
            raise ValueError("board_warp needs board points spread in both x and y")
        theta0 = np.r_[theta0, 0.0, 0.0]

    problem = _Problem(model, obj_list, img_list, M, offset, warp_ranges)
    blocks0 = None
    if initial is not None and len(initial) > 2 and initial[2] is not None:
        r0, A0, B0 = (np.asarray(a, dtype=float) for a in initial[2])
        if r0.shape == problem.observed_px.shape and A0.shape == (len(r0), 2, len(theta0)) and B0.shape == (
                len(r0), 2, 6):
            blocks0 = problem.blocks_from(r0, A0, B0)   # the same numbers normal_equations would give
    tol = ((STEP_STD_TOL, POSE_STEP_STD_TOL) if step_tol_std is None
           else cast("tuple[float, float]", tuple(float(v) for v in np.broadcast_to(step_tol_std, 2))))
    theta, R, t, iterations, converged, message, blocks = _levenberg_marquardt(
        problem, theta0, R0, t0, progress, lam0=LAMBDA0 if initial is None else 1e-8, polish=polish, blocks=blocks0,
        tol=tol)

    r = blocks.residuals  # the normal equations at the returned optimum (no recomputation)
    n_corners = r.shape[0]
    sum_sq = float(np.sum(r * r))
    rms_px = math.sqrt(sum_sq / n_corners)
    diagonal_px = math.hypot(*image_size_px)
    if not np.all(np.isfinite(theta)) or not math.isfinite(rms_px) or rms_px > 0.05 * diagonal_px:
        raise ValueError(
            f"calibration diverged (rms {rms_px:.3g} px): check the board size (inner corners cols x rows, "
            "square size) and that the corners of every image are ordered consistently"
        )

    S = _schur(blocks, lam=0.0)
    _check_observable(S, free_names)
    dof = problem.dof
    sigma0_sq = sum_sq / dof if dof > 0 else float("nan")
    if leverage:
        projected = problem.projected_intrinsics(theta, R, t, blocks)  # one QR and SVD for both uses
        cov_free = sigma0_sq * problem.intrinsics_covariance(theta, R, t, projected)
    else:
        d = 1.0 / np.sqrt(np.diag(S))
        cov_free = sigma0_sq * d[:, None] * np.linalg.inv(S * np.outer(d, d)) * d[None, :]
    n_intr = M.shape[1]
    cov_full = M @ cov_free[:n_intr, :n_intr] @ M.T
    camera = Camera.from_params(model, image_size_px, problem.camera_params(theta))
    warp = None
    if warp_ranges is not None:
        warp_std = np.sqrt(np.clip(np.diag(cov_free)[n_intr:], 0.0, None))
        warp = BoardWarp(float(theta[n_intr]), float(theta[n_intr + 1]), float(warp_std[0]), float(warp_std[1]),
                         *warp_ranges)
    std = np.sqrt(np.clip(np.diag(cov_full), 0.0, None))
    focal_rel_std = max(std[0] / abs(camera.fx), std[1] / abs(camera.fy))
    if not focal_rel_std <= _MAX_FOCAL_REL_STD:
        raise ValueError(
            f"the board poses do not determine the focal length (fx = {camera.fx:.1f} +- {std[0]:.1f} px); "
            "tilt the board in different directions between shots (not only parallel to the image)"
        )

    per_view_sq = np.add.reduceat(np.sum(r * r, axis=1), problem.starts)
    T_cam_board = []
    for Rv, tv in zip(R, t):
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = Rv, tv
        T_cam_board.append(T)
    if progress is not None:
        progress(1.0)
    warnings = [] if converged else [
        f"calibration did not converge ({message}, {iterations} iterations): the intrinsics and their std "
        "may be off; check the detections (outliers, wrong corner order) or use a simpler model"]
    return CalibrationResult(
        camera=camera,
        params_std=dict(zip(camera.param_names, std.tolist())),
        params_cov=cov_full,
        T_cam_board=T_cam_board,
        rms_px=rms_px,
        per_view_rms_px=np.sqrt(per_view_sq / problem.sizes),
        sigma0_px=math.sqrt(sigma0_sq),
        iterations=iterations,
        converged=converged,
        message=message,
        cost=0.5 * sum_sq,
        leverage=problem.leverage(theta, R, t, projected) if leverage else None,
        fixed=tuple(n for n, row in zip(camera.param_names, M) if not row.any()),
        board_warp=warp,
        warnings=warnings,
        jacobians=(blocks.residuals, blocks.A, blocks.B),
        intrinsics_basis=M,
        corners_per_view=problem.sizes.copy(),
    )


def initial_poses(camera: Camera, views: list[View]) -> list[np.ndarray]:
    """A 4x4 T_cam_board per view from its homography with `camera` held (the start of a pose fit
    on images the camera was not calibrated from): the corners unprojected to the z = 1 plane,
    then Zhang's decomposition with K = I. ValueError names a view whose corners cannot give one."""
    obj_list = [np.asarray(v.object_points_m, dtype=float) for v in views]
    img_list = [np.asarray(v.image_points_px, dtype=float) for v in views]
    normalized = []
    for view, img in zip(views, img_list):
        rays = unproject(camera, img)
        if not np.all(np.isfinite(rays)):
            raise ValueError(f"image {view.name!r}: some corners lie where this camera model does not unproject")
        normalized.append(rays[:, :2])
    R, t = _poses_from_homographies(_homographies(obj_list, normalized), np.eye(3))
    out = []
    for Rv, tv in zip(R, t):
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = Rv, tv
        out.append(T)
    return out


# ---- input checks ----------------------------------------------------------------------------

def _check_image_size(image_size_px: Sequence[int]) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in image_size_px)
    except (TypeError, ValueError):
        raise ValueError(f"image size must be (width, height) in pixels, got {image_size_px!r}") from None
    if w <= 0 or h <= 0:
        raise ValueError(f"image size must be positive, got {w} x {h}")
    return w, h


def _check_views(views: Sequence[View]) -> tuple[list[np.ndarray], list[np.ndarray]]:
    if len(views) < 3:
        raise ValueError(
            f"calibration needs at least 3 images with a detected board, got {len(views)}; "
            "take more photos of the board at different tilts"
        )
    obj_list: list[np.ndarray] = []
    img_list: list[np.ndarray] = []
    for view in views:
        obj = np.asarray(view.object_points_m, dtype=float)
        img = np.asarray(view.image_points_px, dtype=float)
        if obj.ndim != 2 or obj.shape[1] != 3 or img.ndim != 2 or img.shape[1] != 2 or len(obj) != len(img):
            raise ValueError(
                f"image {view.name!r}: need (N, 3) board points and (N, 2) pixels of the same N, "
                f"got {obj.shape} and {img.shape}"
            )
        if len(obj) < 4:
            raise ValueError(f"image {view.name!r} has {len(obj)} corners; at least 4 are needed per image")
        obj_list.append(obj)
        img_list.append(img)
    # finite and planar, checked on all views at once (one reduction per quantity, not per view)
    obj_all, img_all = np.concatenate(obj_list), np.concatenate(img_list)
    starts = np.concatenate([[0], np.cumsum([len(o) for o in obj_list])[:-1]])
    finite = np.logical_and.reduceat(np.isfinite(obj_all).all(axis=1) & np.isfinite(img_all).all(axis=1), starts)
    if not finite.all():
        name = views[int(np.flatnonzero(~finite)[0])].name
        raise ValueError(f"image {name!r} has non-finite (NaN or infinite) corner coordinates")
    ptp = np.maximum.reduceat(obj_all, starts) - np.minimum.reduceat(obj_all, starts)   # (V, 3)
    bent = ptp[:, 2] > 1e-9 * np.maximum(1.0, ptp[:, :2].max(axis=1))
    if bent.any():
        name = views[int(np.flatnonzero(bent)[0])].name
        raise ValueError(f"image {name!r}: board points must be planar (z = 0 in the board frame)")
    return obj_list, img_list


def _homographies(obj_list: list[np.ndarray], img_list: list[np.ndarray]) -> np.ndarray:
    """(V, 3, 3) board-plane (x, y in metres) -> pixel homographies, H[2, 2] = 1.

    Normalised DLT (Hartley), batched over views with the same corner count: one small SVD
    per view, no Python loop over the views.
    """
    H_all = np.empty((len(obj_list), 3, 3))
    sizes = np.array([len(o) for o in obj_list])
    for n in np.unique(sizes):
        idx = np.flatnonzero(sizes == n)
        src = np.stack([obj_list[i][:, :2] for i in idx])       # (G, n, 2)
        dst = np.stack([img_list[i] for i in idx])
        T_src, T_dst = _hartley(src), _hartley(dst)
        s = np.einsum("gij,gnj->gni", T_src[:, :2, :2], src) + T_src[:, None, :2, 2]
        d = np.einsum("gij,gnj->gni", T_dst[:, :2, :2], dst) + T_dst[:, None, :2, 2]
        one, zero = np.ones(s.shape[:2]), np.zeros(s.shape[:2])
        x, y, u, v = s[..., 0], s[..., 1], d[..., 0], d[..., 1]
        rows_u = np.stack([x, y, one, zero, zero, zero, -u * x, -u * y, -u], axis=2)
        rows_v = np.stack([zero, zero, zero, x, y, one, -v * x, -v * y, -v], axis=2)
        A = np.concatenate([rows_u, rows_v], axis=1)              # (G, 2n, 9)
        # null vector of A: the smallest eigenvector of A'A (9x9; Hartley-normalised, so squaring
        # the condition number costs nothing that matters for an initial guess), ~3x faster than SVD
        h = np.linalg.eigh(np.transpose(A, (0, 2, 1)) @ A)[1][:, :, 0].reshape(-1, 3, 3)
        H_all[idx] = np.linalg.solve(T_dst, h @ T_src)
    if not np.all(np.isfinite(H_all)) or np.any(np.abs(H_all[:, 2, 2]) < 1e-12 * np.abs(H_all).max()):
        raise ValueError("the corners of an image are collinear or repeated; check the detections")
    H_unit: np.ndarray = H_all / H_all[:, 2:, 2:]
    return H_unit


def _hartley(points: np.ndarray) -> np.ndarray:
    """(G, n, 2) -> (G, 3, 3) similarity moving each set to zero mean, mean distance sqrt(2)."""
    mean = points.mean(axis=1)
    dist = np.linalg.norm(points - mean[:, None, :], axis=2).mean(axis=1)
    scale = np.sqrt(2.0) / np.maximum(dist, 1e-300)
    T = np.zeros((len(points), 3, 3))
    T[:, 0, 0] = T[:, 1, 1] = scale
    T[:, :2, 2] = -scale[:, None] * mean
    T[:, 2, 2] = 1.0
    return T


def _check_distinct_poses(obj_list: list[np.ndarray], H_all: np.ndarray, image_size_px: Sequence[int]) -> None:
    """Zhang's method needs the board at different orientations: identical homographies
    (up to noise) leave the focal length unobservable."""
    extent = np.concatenate(obj_list)[:, :2]
    lo, hi = extent.min(axis=0), extent.max(axis=0)
    probe = np.array([[lo[0], lo[1], 1], [hi[0], lo[1], 1], [hi[0], hi[1], 1], [lo[0], hi[1], 1]])
    p = np.einsum("vij,kj->vki", H_all, probe)
    mapped = p[:, :, :2] / p[:, :, 2:]
    spread_px = np.max(np.linalg.norm(mapped - mapped[0], axis=2))
    if spread_px < _SAME_POSE_FRACTION * math.hypot(*image_size_px):
        raise ValueError("all images show the board at the same pose; move or tilt the board between shots")


def _check_observable(S: np.ndarray, free_names: list[str]) -> None:
    """Raise when the pinhole part (focal, principal point) is unobservable.

    Checked on the pinhole block of S (distortion held), scaled to unit diagonal: that is
    what degenerate geometry (one pose, parallel boards) destroys. A weakly determined
    distortion model (e.g. rational on a narrow lens) is not an error: its std shows it.
    """
    k = sum(name in ("f", "fx", "fy", "cx", "cy") for name in free_names)
    block = S[:k, :k]
    d = np.sqrt(np.diag(block))
    if np.any(~np.isfinite(d)) or np.any(d <= 0):
        raise ValueError("the images do not constrain the intrinsics; move and tilt the board between shots")
    eig = np.linalg.eigvalsh(block / np.outer(d, d))
    if eig[0] <= eig[-1] / _COND_LIMIT:
        raise ValueError(
            "the board poses do not determine the focal length and principal point; tilt the board "
            "in different directions between shots (not only parallel to itself) and cover the image corners"
        )


# ---- parametrisation and initial guess ---------------------------------------------------------

def _warm_start(initial: tuple[npt.ArrayLike, Sequence[np.ndarray]], n_params: int,
                n_views: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """calibrate(initial=(params, poses)) -> (intrinsics0, R0 (V, 3, 3), t0 (V, 3))."""
    params, poses = initial
    params = np.array(params, dtype=float).ravel()
    T = np.asarray(poses, dtype=float)
    if params.shape != (n_params,) or T.shape != (n_views, 4, 4) or not (
            np.all(np.isfinite(params)) and np.all(np.isfinite(T))):
        raise ValueError(f"initial must be ({n_params} camera parameters, {n_views} finite 4x4 poses), "
                         f"got {params.shape} and {T.shape}")
    return params, T[:, :3, :3].copy(), T[:, :3, 3].copy()


def _parametrisation(model: str, fixed: set[str]) -> tuple[np.ndarray, list[str]]:
    """-> (M (P, n), free names): full_params = M @ theta + offset, with one column per free
    parameter; "aspect_ratio" ties fx and fy to one focal f, a fixed parameter has a zero row."""
    names = ("fx", "fy", "cx", "cy", *MODELS[model])
    columns: list[tuple[str, tuple[int, ...]]] = (
        [("f", (0, 1))] if "aspect_ratio" in fixed else [("fx", (0,)), ("fy", (1,))])
    if "principal_point" not in fixed:
        columns += [("cx", (2,)), ("cy", (3,))]
    for j, name in enumerate(names[4:], start=4):
        if name not in fixed and not (name in ("p1", "p2") and "tangential" in fixed):
            columns.append((name, (j,)))
    M = np.zeros((len(names), len(columns)))
    for col, (_, rows) in enumerate(columns):
        M[list(rows), col] = 1.0
    return M, [name for name, _ in columns]


def _initial_guess(obj_list: list[np.ndarray], img_list: list[np.ndarray], H_all: np.ndarray,
                   image_size_px: Sequence[int], model: str,
                   fix_aspect_ratio: bool) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Zhang's closed form: principal point at the image centre ((w-1)/2, (h-1)/2, as
    cv2.initCameraMatrix2D), focal lengths from the homographies, zero distortion, and
    each pose from its homography.

    For fisheye, the pixels are first unwarped with an undistorted equidistant model
    (r = tan(theta_d)), so the homographies see a pinhole-like image.
    """
    w, h = image_size_px
    cx, cy = (w - 1) / 2.0, (h - 1) / 2.0
    fx, fy = _focal_from_homographies(H_all, cx, cy, fix_aspect_ratio, image_size_px)
    if model == "fisheye":
        unwarped = [_equidistant_unwarp(img, fx, fy, cx, cy) for img in img_list]
        H_all = _homographies(obj_list, unwarped)
        fx, fy = _focal_from_homographies(H_all, cx, cy, fix_aspect_ratio, image_size_px)
    intrinsics = np.zeros(4 + len(MODELS[model]))
    intrinsics[:4] = fx, fy, cx, cy
    R, t = _poses_from_homographies(H_all, np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1.0]]))
    return intrinsics, R, t


def _focal_from_homographies(H_all: np.ndarray, cx: float, cy: float, fix_aspect_ratio: bool,
                             image_size_px: Sequence[int]) -> tuple[float, float]:
    """Least squares on h1' w h2 = 0 and h1' w h1 = h2' w h2 with w = diag(1/fx^2, 1/fy^2, 1)."""
    T_inv = np.array([[1, 0, -cx], [0, 1, -cy], [0, 0, 1.0]])
    Hc = T_inv @ H_all
    Hc = Hc / np.linalg.norm(Hc[:, :, :2], axis=(1, 2))[:, None, None]  # equal weight per view
    h1, h2 = Hc[:, :, 0], Hc[:, :, 1]
    rows = np.concatenate([h1[:, :2] * h2[:, :2], h1[:, :2] ** 2 - h2[:, :2] ** 2])
    rhs = -np.concatenate([h1[:, 2] * h2[:, 2], h1[:, 2] ** 2 - h2[:, 2] ** 2])
    if fix_aspect_ratio:
        a = np.linalg.lstsq(rows.sum(axis=1, keepdims=True), rhs, rcond=None)[0]
        a = np.array([a[0], a[0]])
    else:
        a = np.linalg.lstsq(rows, rhs, rcond=None)[0]
    if np.all(a > 0):
        fx, fy = 1.0 / np.sqrt(a)
        if 0.2 < fx / fy < 5.0:
            return (fx, fx) if fix_aspect_ratio else (fx, fy)
    f = float(max(image_size_px))  # no usable perspective: a ~53-degree lens; LM takes it from here
    return f, f


def _poses_from_homographies(H_all: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """H ~ K [r1 r2 t]: scale, orthonormalise (SVD) and put the board in front of the camera."""
    M = np.linalg.solve(K, H_all)                                 # (V, 3, 3) ~ [r1 r2 t]
    scale = 2.0 / (np.linalg.norm(M[:, :, 0], axis=1) + np.linalg.norm(M[:, :, 1], axis=1))
    scale = np.where(M[:, 2, 2] < 0, -scale, scale)               # t_z > 0
    M = M * scale[:, None, None]
    r1, r2 = M[:, :, 0], M[:, :, 1]
    Q = np.stack([r1, r2, np.cross(r1, r2)], axis=2)
    U, _, Vt = np.linalg.svd(Q)
    D = np.ones((len(Q), 3))
    D[:, 2] = np.sign(np.linalg.det(U @ Vt))
    R = (U * D[:, None, :]) @ Vt
    return R, M[:, :, 2].copy()


def _equidistant_unwarp(img_px: np.ndarray, fx: float, fy: float, cx: float, cy: float) -> np.ndarray:
    """Pixels of an ideal equidistant lens (k = 0) -> pixels of the pinhole with the same K."""
    xd = np.c_[(img_px[:, 0] - cx) / fx, (img_px[:, 1] - cy) / fy]
    theta = np.minimum(np.linalg.norm(xd, axis=1), 1.4)  # keep tan() finite near 90 degrees
    gain = np.where(theta > 1e-9, np.tan(theta) / np.maximum(theta, 1e-12), 1.0)
    x = xd * gain[:, None]
    unwarped: np.ndarray = np.c_[x[:, 0] * fx + cx, x[:, 1] * fy + cy]
    return unwarped


# ---- the block-structured least-squares problem -------------------------------------------------

@dataclass
class _Blocks:
    residuals: np.ndarray  # (N, 2) projected - observed, px
    U: np.ndarray          # (n, n)   intrinsics block of J^T J
    W: np.ndarray          # (V, n, 6) intrinsics-pose couplings
    V: np.ndarray          # (V, 6, 6) pose blocks
    g_theta: np.ndarray    # (n,)  J^T r, intrinsics part
    g_pose: np.ndarray     # (V, 6)
    A: np.ndarray          # (N, 2, n) d r / d theta, kept for the covariance and leverage
    B: np.ndarray          # (N, 2, 6) d r / d pose


# projected_intrinsics' (Q, U, sv, Vt, scale)
_Projected = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]


class _Problem:
    """All views' corners stacked (N rows), plus a padded (V, L) layout so the per-view
    blocks are batched matrix products instead of N small outer products."""

    # a lagging pose's Newton step (_with_pose_curvature) projects with one camera: the problems
    # whose views see through several (rig_calibration) take the Gauss-Newton step for it
    pose_curvature = True

    def __init__(self, model: str, obj_list: list[np.ndarray], img_list: list[np.ndarray], M: np.ndarray,
                 offset: np.ndarray, warp_ranges: tuple[tuple[float, float], ...] | None = None) -> None:
        self.model = model
        self.M, self.offset = M, offset
        self.n_intr = M.shape[1]
        self.identity_M = M.shape[0] == M.shape[1] and bool(np.all(M == np.eye(M.shape[0])))
        self.points_board_m = np.concatenate(obj_list)
        self.observed_px = np.concatenate(img_list)
        self.sizes = sizes = np.array([len(o) for o in obj_list])   # corners per view
        self.starts = np.concatenate([[0], np.cumsum(sizes)[:-1]])
        self.view_of_point = np.repeat(np.arange(len(obj_list)), sizes)
        self.slot_of_point = np.arange(sizes.sum()) - self.starts[self.view_of_point]
        self.n_views, self.max_points = len(obj_list), int(sizes.max())
        self.uniform = bool(np.all(sizes == self.max_points))  # padded layout = a reshape, no copies
        # board warp: dz = shape @ (warp_x_m, warp_y_m), see BoardWarp
        self.warp_shape = None if warp_ranges is None else warp_shape(self.points_board_m, *warp_ranges)
        self.dof = 2 * int(sizes.sum()) - (self.n_intr + (0 if warp_ranges is None else 2) + 6 * self.n_views)

    def camera_params(self, theta: np.ndarray) -> np.ndarray:
        params: np.ndarray = self.M @ theta[:self.n_intr] + self.offset
        return params

    def _board(self, theta: np.ndarray) -> np.ndarray:
        if self.warp_shape is None:
            return self.points_board_m
        pts = self.points_board_m.copy()
        pts[:, 2] += self.warp_shape @ theta[self.n_intr:]
        return pts

    def points_cam(self, theta: np.ndarray, R: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(N, 3) camera-frame corners; -> also R X_board (N, 3)."""
        X = self._board(theta)
        if self.uniform:
            rotated = (X.reshape(self.n_views, self.max_points, 3) @ np.transpose(R, (0, 2, 1))).reshape(-1, 3)
            return rotated + np.repeat(t, self.max_points, axis=0), rotated
        rotated = np.einsum("nij,nj->ni", R[self.view_of_point], X)
        return rotated + t[self.view_of_point], rotated

    def residuals(self, theta: np.ndarray, R: np.ndarray, t: np.ndarray) -> np.ndarray:
        uv, _, _ = project(self.model, self.camera_params(theta), self.points_cam(theta, R, t)[0])
        r: np.ndarray = uv - self.observed_px
        return r

    def intrinsics_covariance(self, theta: np.ndarray, R: np.ndarray, t: np.ndarray,
                              projected: _Projected | None = None) -> np.ndarray:
        """(J^T J)^-1 of the intrinsics with the poses eliminated, without forming J^T J.

        Per view, the intrinsics columns are projected onto the complement of the pose
        columns (batched QR); the stacked result A' has A'^T A' = Schur complement, and
        its SVD inverts that with the condition number of A', not its square. Linear in
        the number of views, and accurate even for the rational model.
        """
        _, _, sv, Vt, scale = projected or self.projected_intrinsics(theta, R, t)
        cov: np.ndarray = (Vt.T / sv ** 2) @ Vt / np.outer(scale, scale)
        return cov

    def leverage(self, theta: np.ndarray, R: np.ndarray, t: np.ndarray,
                 projected: _Projected | None = None) -> np.ndarray:
        """(N, 2) diagonal of the hat matrix J (J^T J)^-1 J^T: the share of each residual the fit absorbs.

        col(J) splits orthogonally into the pose columns of each view (projector Q Q^T) and the
        projected intrinsics columns A' (projector U U^T from A''s SVD), so the diagonal is the
        sum of two row norms. E[r_i^2] = sigma_i^2 (1 - h_i): residuals understate the noise.
        """
        Q, U, sv, _, _ = projected or self.projected_intrinsics(theta, R, t)
        keep = sv > sv[0] * 1e-12
        Uk = U if keep.all() else U[:, keep]
        h = np.einsum("vri,vri->vr", Q, Q) + np.einsum("ri,ri->r", Uk, Uk).reshape(self.n_views, -1)
        if self.uniform:
            h_flat: np.ndarray = h.reshape(-1, 2)
            return h_flat
        h_rows: np.ndarray = h.reshape(self.n_views, self.max_points, 2)[self.view_of_point, self.slot_of_point]
        return h_rows

    def projected_intrinsics(self, theta: np.ndarray, R: np.ndarray, t: np.ndarray,
                             blocks: _Blocks | None = None) -> _Projected:
        """-> (Q, U, sv, Vt, scale): per-view pose bases Q and the SVD of the projected,
        column-scaled intrinsics Jacobian; shared by the covariance and the leverage."""
        if blocks is not None:   # the Jacobians at this same point
            A, B = blocks.A, blocks.B
        else:
            _, A, B = self.jacobians(theta, R, t)
        Ap, Bp = self._padded(A), self._padded(B)
        n = A.shape[2]
        Q = orthonormal_columns(Bp)                               # (V, 2L, 6)
        # A' = A - Q Q^T A and its column scaling in place: the (V, 2L, n) temporaries are the size
        # of the Jacobian itself (65 MB at 5000 images), and this runs while the solver's are held
        A_proj = Q @ (np.transpose(Q, (0, 2, 1)) @ Ap)
        np.subtract(Ap, A_proj, out=A_proj)                       # (V, 2L, n)
        scale = np.sqrt(np.einsum("vri,vri->i", A_proj, A_proj))
        A_s = A_proj
        A_s /= scale
        # the SVD of the stacked (2N x n) A' by a two-level QR (TSQR): one small QR per view,
        # one QR of the stacked (V n x n) R factors, then the SVD of the final n x n R (the same
        # singular values and V). LAPACK's SVD of the tall matrix itself takes ~0.25 s at 70k
        # corners; this ~10 ms. U = A' V / sv (its columns for sv below 1e-12 sv_0 are not used).
        # (numpy's stubs: qr(mode="r") gives R alone, no QRResult)
        R1 = cast(np.ndarray, np.linalg.qr(A_s, mode="r"))                      # (V, k, n)
        R2 = cast(np.ndarray, np.linalg.qr(R1.reshape(-1, n), mode="r"))        # (n, n)
        _, sv, Vt = np.linalg.svd(R2)
        U = A_s.reshape(-1, n) @ Vt.T
        with np.errstate(divide="ignore", invalid="ignore"):
            U /= sv
        return Q, U, sv, Vt, scale

    def _padded(self, X: np.ndarray, v0: int = 0, v1: int | None = None) -> np.ndarray:
        """(N, 2, k) -> (V, 2L, k) with zero rows for absent corners; with v0, v1 X holds the
        corners of views v0..v1-1 only, and so does the result."""
        v1 = self.n_views if v1 is None else v1
        if self.uniform:
            padded: np.ndarray = X.reshape(v1 - v0, 2 * self.max_points, X.shape[2])
            return padded
        a = self.starts[v0]
        out = np.zeros((v1 - v0, self.max_points, 2, X.shape[2]))
        out[self.view_of_point[a:a + len(X)] - v0, self.slot_of_point[a:a + len(X)]] = X
        return out.reshape(v1 - v0, 2 * self.max_points, X.shape[2])

    def jacobians(self, theta: np.ndarray, R: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """-> residuals (N, 2), d r / d theta (N, 2, n), d r / d pose (N, 2, 6)."""
        points_cam_m, rotated = self.points_cam(theta, R, t)   # and R X_board
        uv, J_full, J_point = project(self.model, self.camera_params(theta), points_cam_m, jacobians=True)
        r = uv - self.observed_px
        A = J_full if self.identity_M else (J_full.reshape(-1, J_full.shape[2]) @ self.M).reshape(
            len(r), 2, self.n_intr)                           # (N, 2, n)
        if self.warp_shape is not None:
            # d p_cam / d warp_k = R e_z * shape_k (the point moves along the board normal)
            normal_cam = R[self.view_of_point][:, :, 2]       # (N, 3)
            along = np.einsum("nij,nj->ni", J_point, normal_cam)  # (N, 2)
            A = np.concatenate([A, along[:, :, None] * self.warp_shape[:, None, :]], axis=2)
        # d(R X)/d(dw) = -[R X]x, and row @ (-[w]x) = w x row.
        B = np.concatenate([cross_rows(rotated, J_point), J_point], axis=2)  # (N, 2, 6)
        return r, A, B

    def normal_equations(self, theta: np.ndarray, R: np.ndarray, t: np.ndarray) -> _Blocks:
        return self.blocks_from(*self.jacobians(theta, R, t))

    def blocks_from(self, r: np.ndarray, A: np.ndarray, B: np.ndarray) -> _Blocks:
        """The normal-equation blocks of residuals r (N, 2) and Jacobians A (N, 2, n), B (N, 2, 6)."""
        n = A.shape[2]
        # every block from one batched Gram matrix per view of [A | B | r] (V, 2L, n + 7):
        # ~2x faster than five separate products (one pass over the Jacobians, contiguous operands),
        # taken over runs of _GRAM_VIEWS views so that the side-by-side copy stays small
        G = np.empty((self.n_views, n + 7, n + 7))
        for v0 in range(0, self.n_views, _GRAM_VIEWS):
            v1 = min(self.n_views, v0 + _GRAM_VIEWS)
            a, b = self.starts[v0], (self.starts[v1] if v1 < self.n_views else len(r))
            C = self._padded(np.concatenate([A[a:b], B[a:b], r[a:b, :, None]], axis=2), v0, v1)
            G[v0:v1] = np.transpose(C, (0, 2, 1)) @ C          # (views, n + 7, n + 7)
        return _Blocks(
            residuals=r,
            U=G[:, :n, :n].sum(axis=0),
            W=G[:, :n, n:n + 6].copy(),
            V=G[:, n:n + 6, n:n + 6].copy(),
            g_theta=G[:, :n, -1].sum(axis=0),
            g_pose=G[:, n:n + 6, -1].copy(),
            A=A, B=B,
        )


def _damped(U: np.ndarray, V: np.ndarray, lam: float) -> tuple[np.ndarray, np.ndarray]:
    """Marquardt damping: scale the diagonal by (1 + lam), so each parameter is damped in its own units."""
    Ud = U + lam * np.diag(np.diag(U))
    Vd = V + lam * np.einsum("vii->vi", V)[:, :, None] * np.eye(6)
    return Ud, Vd


def _eliminate_poses(b: _Blocks, lam: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Damp and eliminate the poses -> (Vd^-1 W^T (V, 6, n), Vd^-1 g_pose (V, 6), Schur complement S (n, n)).

    One batched solve for both right-hand sides."""
    Ud, Vd = _damped(b.U, b.V, lam)
    sol = np.linalg.solve(Vd, np.concatenate([np.transpose(b.W, (0, 2, 1)), b.g_pose[:, :, None]], axis=2))
    Vinv_Wt, Vinv_g = sol[:, :, :-1], sol[:, :, -1]
    return Vinv_Wt, Vinv_g, Ud - np.einsum("vij,vjk->ik", b.W, Vinv_Wt)


def _schur(b: _Blocks, lam: float) -> np.ndarray:
    return _eliminate_poses(b, lam)[2]


@overload
def _solve_step(b: _Blocks, lam: float, with_schur: Literal[False] = False) -> tuple[np.ndarray, np.ndarray]: ...
@overload
def _solve_step(b: _Blocks, lam: float, with_schur: Literal[True]) -> tuple[np.ndarray, np.ndarray, np.ndarray]: ...


def _solve_step(b: _Blocks, lam: float,
                with_schur: bool = False) -> tuple[np.ndarray, np.ndarray] | tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(J^T J + lam diag) delta = -J^T r with the poses eliminated. -> (d_theta, d_pose (V,6)[, S])."""
    Vinv_Wt, Vinv_g, S = _eliminate_poses(b, lam)
    rhs = b.g_theta - np.einsum("vij,vj->i", b.W, Vinv_g)
    d = 1.0 / np.sqrt(np.diag(S))  # Jacobi scaling: focal (~1e2 px) and k6 (~1e-2) in one system
    d_theta = -d * np.linalg.solve(S * np.outer(d, d), d * rhs)
    d_pose = -(Vinv_g + np.einsum("vij,j->vi", Vinv_Wt, d_theta))
    return (d_theta, d_pose, S) if with_schur else (d_theta, d_pose)


def _exp_so3(w: np.ndarray) -> np.ndarray:
    """(V, 3) rotation vectors -> (V, 3, 3) rotations (Rodrigues' formula, series near 0)."""
    angle = np.linalg.norm(w, axis=1)
    small = angle < 1e-8
    a = np.where(small, 1.0, angle)
    s = np.where(small, 1.0 - angle ** 2 / 6.0, np.sin(a) / a)
    c = np.where(small, 0.5 - angle ** 2 / 24.0, (1.0 - np.cos(a)) / (a * a))
    K = np.zeros((len(w), 3, 3))
    K[:, 0, 1], K[:, 0, 2], K[:, 1, 2] = -w[:, 2], w[:, 1], -w[:, 0]
    K[:, 1, 0], K[:, 2, 0], K[:, 2, 1] = w[:, 2], -w[:, 1], w[:, 0]
    rotations: np.ndarray = np.eye(3) + s[:, None, None] * K + c[:, None, None] * (K @ K)
    return rotations


def _levenberg_marquardt(problem: _Problem, theta: np.ndarray, R: np.ndarray, t: np.ndarray,
                         progress: Callable[[float], None] | None, lam0: float = LAMBDA0, polish: bool = True,
                         blocks: _Blocks | None = None, tol: tuple[float, float] = (STEP_STD_TOL, POSE_STEP_STD_TOL)
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray, int, bool, str, _Blocks]:
    """LM with Marquardt (diagonal) damping and Nielsen's lambda update.

    Each trial point gets its residuals and Jacobians in one projection (a rejected step,
    rare, wastes the Jacobians; an accepted one, the rule, needs them next).
    Stops converged when the undamped (Gauss-Newton) step still to take is shorter than
    STEP_STD_TOL standard deviations: sqrt(d' J'J d / sigma0^2) with sigma0^2 = 2 cost / dof
    bounds |d_i| / std_i for every parameter, so going on could not change the result by a
    meaningful amount (OpenCV instead stops after 30 iterations or a relative change of 1e-16).
    Near the optimum the cost stops resolving steps: pixels ~500 carry ~1e-13 px of rounding,
    so cost differences below ~1e-12 relative are noise. There a step is judged by the
    gradient instead (accepted when |J^T r| shrinks).
    polish: finish with _polish's Gauss-Newton steps (False: stop at the STEP_STD_TOL criterion).
    tol: (intrinsics, all) step-left limits in std (calibrate's step_tol_std).
    lam0: the initial damping; a warm start near the optimum takes nearly Gauss-Newton steps
    (1e-8): Marquardt damping of 1e-3 would slow the weakly determined directions (k2, k3)
    down to a few percent per step.
    """
    if blocks is None:   # else: given for this very point (a warm start's rows of a calibration)
        blocks = problem.normal_equations(theta, R, t)
    cost = 0.5 * float(np.sum(blocks.residuals ** 2))
    if not math.isfinite(cost):
        raise ValueError(
            "the initial board poses put corners behind the camera; check the board size and corner order"
        )
    n_corners = blocks.residuals.shape[0]
    grad_cos = _gradient_cosine(blocks)
    lam, nu = lam0, 2.0
    gn_std: _StepStd = _gauss_newton_std(problem, blocks, cost)
    lagging = np.zeros(0, dtype=int)
    for iteration in range(1, MAX_ITERATIONS + 1):
        if progress is not None:
            progress(min(0.95, iteration / 30.0))
        if grad_cos < _GRAD_COS_TOL or cost <= 0.5 * n_corners * _EXACT_RMS_PX ** 2:
            return theta, R, t, iteration - 1, True, "converged", blocks
        if gn_std[0] < tol[0] and gn_std[1] < tol[1]:
            if polish:
                theta, R, t, blocks, gn_std = _polish(problem, theta, R, t, blocks, cost, gn_std)
            return theta, R, t, iteration - 1, True, (
                f"converged (remaining step {gn_std[0]:.1g} std in the intrinsics, {gn_std[1]:.1g} in the "
                "farthest pose)"), blocks
        # poses Gauss-Newton moves only linearly: their step from their full Hessian block (the
        # Gauss-Newton step where that leaves the intrinsics' Schur complement indefinite)
        d_theta = None
        if lagging.size and problem.pose_curvature:
            try:
                with np.errstate(invalid="ignore", divide="ignore"):
                    d_theta, d_pose = _solve_step(_with_pose_curvature(problem, theta, R, t, blocks, lagging), lam)
            except np.linalg.LinAlgError:
                d_theta = None
        if d_theta is None or not (np.all(np.isfinite(d_theta)) and np.all(np.isfinite(d_pose))):
            d_theta, d_pose = _solve_step(blocks, lam)
        theta_new = theta + d_theta
        R_new = _exp_so3(d_pose[:, :3]) @ R
        t_new = t + d_pose[:, 3:]
        with np.errstate(invalid="ignore", over="ignore"):
            blocks_new = problem.normal_equations(theta_new, R_new, t_new)
        cost_new = 0.5 * float(np.sum(blocks_new.residuals ** 2))
        # Predicted decrease of the damped quadratic model (Madsen, Nielsen & Tingleff, eq. 3.9).
        step_g = d_theta @ blocks.g_theta + np.sum(d_pose * blocks.g_pose)
        damp = lam * (d_theta @ (np.diag(blocks.U) * d_theta)
                      + np.sum(np.einsum("vii->vi", blocks.V) * d_pose ** 2))
        predicted = 0.5 * (damp - step_g)
        rho = (cost - cost_new) / predicted if predicted > 0 else -1.0
        accepted = False
        if math.isfinite(cost_new) and cost_new < cost - _COST_RESOLUTION * cost:
            accepted, grad_cos_new = True, _gradient_cosine(blocks_new)
        elif math.isfinite(cost_new) and cost_new <= cost + _COST_RESOLUTION * cost:
            grad_cos_new = _gradient_cosine(blocks_new)
            accepted, rho = grad_cos_new < grad_cos, 1.0
        if accepted:
            # the GN step at the new point is computed once the steps are short (the damped
            # step's J'J-length is at most the GN step's at the same point), or after a nearly
            # undamped step: from a warm start, one Gauss-Newton step of ~1 std leaves ~0.03
            step_std = math.sqrt(max(-step_g - damp, 0.0) * problem.dof / (2.0 * cost)) if cost > 0 else math.inf
            theta, R, t, cost, blocks, grad_cos = theta_new, R_new, t_new, cost_new, blocks_new, grad_cos_new
            before = gn_std[2]
            gn_std = (_gauss_newton_std(problem, blocks, cost) if step_std < 1.0 or lam <= _NEARLY_GN_LAM
                      else (math.inf, math.inf, None))
            lagging = _lagging_poses(before, gn_std[2], tol[1])
            lam *= max(0.1, 1.0 - (2.0 * rho - 1.0) ** 3)
            nu = 2.0
        else:
            del blocks_new   # the rejected point's Jacobians: not held through the next evaluation
            lam *= nu
            nu *= 2.0
            if lam > 1e16:
                ok = grad_cos < _STALL_COS_TOL or gn_std[1] < _STALL_STEP_STD
                return theta, R, t, iteration, ok, (
                    "converged (to the precision of the cost)" if ok else "stopped: no step lowers the cost"), blocks
    return theta, R, t, MAX_ITERATIONS, False, (
        f"stopped after {MAX_ITERATIONS} iterations, {gn_std[1]:.2g} std from the optimum"), blocks


def _polish(problem: _Problem, theta: np.ndarray, R: np.ndarray, t: np.ndarray, blocks: _Blocks, cost: float,
            gn_std: _StepStd, steps: int = 2) -> tuple[np.ndarray, np.ndarray, np.ndarray, _Blocks, _StepStd]:
    """A few undamped Gauss-Newton steps from a converged point. This close to the optimum the
    cost cannot tell better from worse in float64 (LM would crawl), but Newton's quadratic
    convergence takes the step left from ~1e-5 std to ~1e-9: kept while it shrinks."""
    for _ in range(steps):
        try:
            d_theta, d_pose = _solve_step(blocks, 0.0)
        except np.linalg.LinAlgError:
            break
        theta_new, R_new, t_new = theta + d_theta, _exp_so3(d_pose[:, :3]) @ R, t + d_pose[:, 3:]
        with np.errstate(invalid="ignore", over="ignore"):
            blocks_new = problem.normal_equations(theta_new, R_new, t_new)
        cost_new = 0.5 * float(np.sum(blocks_new.residuals ** 2))
        if not (math.isfinite(cost_new) and cost_new <= cost * (1.0 + _COST_RESOLUTION)):
            break
        std_new = _gauss_newton_std(problem, blocks_new, cost_new)
        if not std_new[1] < gn_std[1]:
            break
        theta, R, t, blocks, cost, gn_std = theta_new, R_new, t_new, blocks_new, cost_new, std_new
    return theta, R, t, blocks, gn_std


# the Gauss-Newton step left in std: (intrinsics, the farthest pose, each pose (V,) or None when not computed)
_StepStd = tuple[float, float, np.ndarray | None]


def _gauss_newton_std(problem: _Problem, b: _Blocks, cost: float) -> tuple[float, float, np.ndarray]:
    """Length of the undamped step in standard deviations -> (intrinsics part, the farthest pose's,
    each pose's (V,)).

    Intrinsics part: sqrt(d_theta' S d_theta / sigma0^2), the Mahalanobis length under their
    marginal covariance sigma0^2 S^-1. Pose v: sqrt(d_v' V_v d_v / sigma0^2), under its own block
    V_v: its conditional covariance is sigma0^2 V_v^-1, no larger than its marginal one, so the
    length bounds each of its six parameters' step in that parameter's (marginal) std.
    """
    none = (math.inf, math.inf, np.full(problem.n_views, math.inf))
    if problem.dof <= 0 or cost <= 0:
        return none
    try:
        d_theta, d_pose, S = _solve_step(b, 0.0, with_schur=True)
    except np.linalg.LinAlgError:
        return none
    quad_pose = np.einsum("vi,vi->v", d_pose, (b.V @ d_pose[:, :, None])[:, :, 0])
    quad_theta = d_theta @ S @ d_theta
    sigma0_sq = 2.0 * cost / problem.dof
    if not (np.all(np.isfinite(quad_pose)) and math.isfinite(quad_theta)):
        return none
    per_pose = np.sqrt(np.clip(quad_pose, 0.0, None) / sigma0_sq)
    return math.sqrt(max(quad_theta, 0.0) / sigma0_sq), float(per_pose.max(initial=0.0)), per_pose


def _lagging_poses(before: np.ndarray | None, after: np.ndarray | None, tol: float) -> np.ndarray:
    """The poses whose step left is above tol and shrank by less than half in the last step, where
    Gauss-Newton converges quadratically."""
    if before is None or after is None or not (np.all(np.isfinite(before)) and np.all(np.isfinite(after))):
        return np.zeros(0, dtype=int)
    return np.flatnonzero((after >= tol) & (after > 0.5 * before))


class _HeldCamera:
    """The camera at fixed intrinsics, as pose_fit projects with it."""

    def __init__(self, model: str, params: np.ndarray) -> None:
        self.model, self.params = model, params

    def project_with_jacobians(self, points_cam_m: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return project(self.model, self.params, points_cam_m, jacobians=True)


def _with_pose_curvature(problem: _Problem, theta: np.ndarray, R: np.ndarray, t: np.ndarray, b: _Blocks,
                         views: np.ndarray) -> _Blocks:
    """b with the pose blocks V_v of `views` (the farthest _MAX_CURVED_POSES of them) replaced by
    their full Hessian, J_v^T J_v + sum_i r_i d^2 r_i / d pose^2, where that is positive definite.

    Gauss-Newton leaves the second term out; along a nearly flat direction of V_v (a small, distant
    board) it is not negligible, and Gauss-Newton then converges only linearly (~0.7 per step)
    where Newton's step converges quadratically. The Hessian is the central difference of the
    view's gradient J_v^T r_v over its six pose parameters (12 projections of its corners)."""
    if views.size == 0:
        return b
    views = views[:_MAX_CURVED_POSES]
    board = problem._board(theta)
    camera = _HeldCamera(problem.model, problem.camera_params(theta))
    V = b.V.copy()
    for v in views:
        rows = slice(problem.starts[v], problem.starts[v] + problem.sizes[v])
        h = 1e-4 / np.sqrt(np.diag(b.V[v]))        # a move of ~1e-4 px rms per parameter
        steps = np.concatenate([np.diag(h), -np.diag(h)])                 # (12, 6)
        Rk = _exp_so3(steps[:, :3]) @ R[v]
        tk = t[v] + steps[:, 3:]
        pts = np.broadcast_to(board[rows], (12,) + board[rows].shape)
        # (pose_jacobians calls only project_with_jacobians, which _HeldCamera has)
        uv, B, _ = pose_jacobians(cast(Camera, camera), Rk, tk, np.ascontiguousarray(pts))
        r = uv - problem.observed_px[rows]
        g = np.einsum("klij,kli->kj", B, r)                               # (12, 6) J^T r
        H = (g[:6] - g[6:]).T / (2.0 * h)                                 # columns: d g / d p_k
        H = 0.5 * (H + H.T)
        if np.all(np.isfinite(H)) and np.linalg.eigvalsh(H)[0] > 0:
            V[v] = H
    return _Blocks(b.residuals, b.U, b.W, V, b.g_theta, b.g_pose, b.A, b.B)


def _gradient_cosine(b: _Blocks) -> float:
    """max over parameters of |J_j . r| / (|J_j| |r|): 0 at a stationary point, scale-free."""
    r_norm = math.sqrt(float(np.sum(b.residuals ** 2)))
    if r_norm == 0.0:
        return 0.0
    col_theta = np.sqrt(np.diag(b.U))
    col_pose = np.sqrt(np.einsum("vii->vi", b.V))
    with np.errstate(divide="ignore", invalid="ignore"):
        c_theta = np.abs(b.g_theta) / (col_theta * r_norm)
        c_pose = np.abs(b.g_pose) / (col_pose * r_norm)
    return float(np.nanmax(np.concatenate([c_theta, c_pose.ravel()])))

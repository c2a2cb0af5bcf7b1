"""A rig's joint calibration: every camera's intrinsics, the extrinsics and the board poses at once.

The unknowns: the free intrinsics of each camera, the extrinsics T_camc_cam0 of every camera
but the reference (a rotation vector w_c and a translation t_c: p_camc = exp(w_c) p_cam0 + t_c)
and one board pose T_cam0_board per frame (the board at one instant, seen by one or more cameras).
Given the intrinsics and extrinsics the frame poses are independent, so this is the same "arrow"
problem as a single camera's (calibration.py), with the rig's cameras and extrinsics in the small
global block and a frame in place of a view: calibration.py's block-sparse Levenberg-Marquardt,
its stopping rule, its covariance sigma0^2 S^-1 (S the Schur complement with the frame poses
eliminated) and its hat-matrix diagonal all run on it unchanged. The start: each camera
calibrated alone, the extrinsics averaged over the frames two cameras share.

Observations are ordered frame by frame (within a frame, camera by camera), the layout the
solver's per-frame blocks need.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from .calibration import (LAMBDA0, CalibrationResult, View, _check_image_size, _levenberg_marquardt,
                          _parametrisation, _Problem, calibrate, check_fix)
from .camera import Camera, project
from .camera_models import check_model
from .pose_fit import cross_rows
from .rig import invert, left_jacobian, make_transform, rotation_matrix, rotation_vector, transform_name

__all__ = ["HatMatrix", "RigCalibration", "RigObservation", "calibrate_rig"]

MIN_SHARED_FRAMES = 1     # frames two cameras must share to place one relative to the other
_UV = np.array([0, 1])    # the u and v rows of a corner in the Jacobians


@dataclass
class RigObservation:
    """One camera's image of one frame."""
    camera: int        # index into the rig's cameras
    frame: int         # index into the frames
    view: View


@dataclass
class HatMatrix:
    """The joint fit's hat matrix H = J (J^T J)^-1 J^T, kept factored: per frame the pose columns'
    orthonormal basis Q (F, 2L, 6) and the global columns' U (F * 2L, k) (projected onto the
    complement of the poses), in the solver's padded layout (row 2 * slot + axis of each frame).
    H between two residual components = Q part (same frame only) + U part."""
    Q: np.ndarray
    U: np.ndarray
    frame_of_row: np.ndarray     # (N,) the frame's position in Q
    slot_of_row: np.ndarray      # (N,) the row's slot within its frame
    sv: np.ndarray               # (k,) singular values of the column-scaled projected global Jacobian
    V: np.ndarray                # (n, k) its right singular vectors
    scale: np.ndarray            # (n,) its column scales

    @property
    def two_l(self) -> int:
        return int(self.Q.shape[1])

    def components(self, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Padded indices (frame, component) of rows' u and v components: (2n,) frames and (2n,)
        positions, u then v interleaved per row."""
        rows = np.asarray(rows)
        f = np.repeat(self.frame_of_row[rows], 2)
        pos = (2 * self.slot_of_row[rows][:, None] + np.array([0, 1])).ravel()
        return f, pos

    def rows_u(self, rows: np.ndarray) -> np.ndarray:
        """(n, 2, k): U of rows' u and v components."""
        f, pos = self.components(rows)
        U_rows: np.ndarray = self.U[f * self.two_l + pos].reshape(len(rows), 2, -1)
        return U_rows

    def global_covariance(self, noise_cov_u: np.ndarray) -> np.ndarray:
        """Covariance of the global parameters (intrinsics, extrinsics) under residual noise whose
        projection U^T Sigma U is `noise_cov_u` (k, k): the first-order error of the fit is
        G e with G = S^-1 A'^T = diag(1/scale) V diag(1/sv) U^T, so Cov = G Sigma G^T."""
        left = self.V / self.sv / self.scale[:, None]
        cov: np.ndarray = left @ noise_cov_u @ left.T
        return cov

    def block(self, rows: np.ndarray) -> np.ndarray:
        """Dense H among the u, v components of `rows` (all in one frame): (2n, 2n)."""
        f, pos = self.components(rows)
        Qr = self.Q[f, pos]
        Ur = self.U[f * self.two_l + pos]
        H: np.ndarray = Qr @ Qr.T + Ur @ Ur.T
        return H


@dataclass
class RigCalibration:
    camera_names: list[str]
    cameras: list[Camera]
    params_std: list[dict[str, float]]        # per camera, keyed like Camera.param_names
    params_cov: list[np.ndarray]              # per camera (P, P); fixed parameters have zero rows
    T_cam_cam0: list[np.ndarray]              # per camera 4x4 (identity for the reference)
    extrinsics_cov: list[np.ndarray | None]   # per camera (6, 6) over (w rad, t m) of T_cam_cam0; None for cam 0
    covariance: np.ndarray                    # over covariance_names: every free intrinsic and extrinsic
    covariance_names: list[str]
    T_cam0_board: list[np.ndarray | None]     # per frame 4x4; None for a frame no camera saw
    observations: list[RigObservation]        # in row order (frame by frame)
    residuals_px: np.ndarray                  # (N, 2) observed - projected, rows in observation order
    leverage: np.ndarray                      # (N, 2) hat-matrix diagonal of the joint fit
    rows: list[slice]                         # rows of each observation
    observation_of_row: np.ndarray            # (N,) index into observations
    rms_px: float                             # over every corner of every camera
    per_camera_rms_px: list[float]
    sigma0_px: float
    iterations: int
    converged: bool
    message: str
    fixed_intrinsics: bool = False
    fixed: tuple[str, ...] = ()
    own_fix: tuple[str, ...] = ()             # the parameters a camera's own calibration holds (calibrate's fix)
    warnings: list[str] = field(default_factory=list)
    # (camera a, camera b), a < b -> (rows of a, rows of b): the same board corner in the same frame
    corner_pairs: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = field(default_factory=dict, repr=False)
    hat: HatMatrix | None = field(default=None, repr=False)

    # ---- what the rig is -------------------------------------------------------------
    def T(self, to: int, frm: int) -> np.ndarray:
        """T_<to>_<frm> (camera indices): maps camera `frm`'s points into camera `to`'s frame."""
        T_to_frm: np.ndarray = self.T_cam_cam0[to] @ invert(self.T_cam_cam0[frm])
        return T_to_frm

    def frame_pose(self, frame: int) -> np.ndarray:
        """T_cam0_board of a frame some camera saw (every observation's frame)."""
        T = self.T_cam0_board[frame]
        assert T is not None, f"no camera saw frame {frame}"
        return T

    def baseline(self, camera: int, reference: int = 0, extrinsics_cov: np.ndarray | None = None) -> dict[str, Any]:
        """The distance and rotation between two cameras with their 1-sigma std (delta method on the
        joint covariance, or on `extrinsics_cov` (6, 6) of (w, t); the reference is camera 0)."""
        if reference != 0:
            raise ValueError("baselines are given from the reference camera (camera 0)")
        T = self.T_cam_cam0[camera]
        t, w = T[:3, 3], rotation_vector(T[:3, :3])
        cov = self.extrinsics_cov[camera] if extrinsics_cov is None else extrinsics_cov
        assert cov is not None, "camera 0 is the reference: it has no extrinsics covariance"
        b = float(np.linalg.norm(t))
        angle = float(np.linalg.norm(w))
        b_std = float(math.sqrt(max(t @ cov[3:, 3:] @ t, 0.0))) / b if b > 0 else float("nan")
        a_std = float(math.sqrt(max(w @ cov[:3, :3] @ w, 0.0))) / angle if angle > 0 else float(
            math.sqrt(max(np.trace(cov[:3, :3]) / 3.0, 0.0)))
        centre = -T[:3, :3].T @ t          # camera `camera`'s centre in camera 0's frame
        J = -T[:3, :3].T                   # d centre / d t (the rotation's share is second order here)
        centre_std = np.sqrt(np.clip(np.diag(J @ cov[3:, 3:] @ J.T), 0.0, None))
        return {"pair": [self.camera_names[reference], self.camera_names[camera]],
                "transform": transform_name(self.camera_names[camera], self.camera_names[reference]),
                "baseline_m": b, "baseline_std_m": b_std,
                "rotation_deg": math.degrees(angle), "rotation_std_deg": math.degrees(a_std),
                "rotation_vector_rad": w.tolist(), "translation_m": t.tolist(),
                "translation_std_m": np.sqrt(np.clip(np.diag(cov[3:, 3:]), 0.0, None)).tolist(),
                "centre_in_reference_m": centre.tolist(), "centre_std_m": centre_std.tolist()}

    def extrinsics_covariance_with(self, sigma_rows: np.ndarray, pair_correlation: dict[tuple[int, int], npt.ArrayLike]
                                   ) -> list[np.ndarray | None]:
        """Per camera the (6, 6) covariance of T_cam_cam0's (w, t) under residual noise with the
        per-row sigma `sigma_rows` (N, 2) and, for each camera pair (a, b), the correlation
        `pair_correlation[(a, b)]` = (rho_u, rho_v) of the same corner's noise in both views (the
        solve's own covariance assumes rho = 0 and one sigma0 for all)."""
        hat = self.hat
        assert hat is not None, "calibrate_rig always keeps the hat matrix"
        Ur = hat.rows_u(np.arange(len(sigma_rows)))                       # (N, 2, k)
        noise = np.einsum("nai,na,naj->ij", Ur, sigma_rows ** 2, Ur)
        for (a, b), rho in pair_correlation.items():
            rows_a, rows_b = self.corner_pairs[(a, b)]
            s = sigma_rows[rows_a] * sigma_rows[rows_b] * np.asarray(rho, dtype=float)[None, :]
            cross = np.einsum("nai,na,naj->ij", Ur[rows_a], s, Ur[rows_b])
            noise += cross + cross.T
        cov = hat.global_covariance(noise)
        idx = {name: i for i, name in enumerate(self.covariance_names)}
        out: list[np.ndarray | None] = [None]
        for c in range(1, len(self.cameras)):
            key = transform_name(self.camera_names[c], self.camera_names[0])
            cols = [idx[f"{key}.{n}"] for n in ("wx", "wy", "wz", "tx", "ty", "tz")]
            out.append(cov[np.ix_(cols, cols)])
        return out

    def camera_rows(self, camera: int) -> np.ndarray:
        """Row indices of camera `camera`'s corners, in its observations' order."""
        return np.concatenate([np.arange(self.rows[k].start, self.rows[k].stop)
                               for k, o in enumerate(self.observations) if o.camera == camera])

    def camera_observations(self, camera: int) -> list[RigObservation]:
        return [o for o in self.observations if o.camera == camera]

    def camera_calibration(self, camera: int) -> CalibrationResult:
        """Camera `camera`'s share of the joint solve as a single-camera calibration of its images
        (in its observations' order): what run_analysis takes to analyse that camera's residuals."""
        obs = self.camera_observations(camera)
        rows = self.camera_rows(camera)
        r = self.residuals_px[rows]
        sizes = np.array([len(o.view.ids) for o in obs])
        per_view = np.sqrt(np.add.reduceat(np.sum(r * r, axis=1), np.r_[0, np.cumsum(sizes)[:-1]]) / sizes)
        cam = self.cameras[camera]
        # the Jacobians of this camera's own problem (its intrinsics, one pose per image) at the
        # joint optimum, for what propagates the calibration's uncertainty (calibration_state.py);
        # with the intrinsics held, as the camera's own calibration that held them
        M, _names = _parametrisation(cam.model, set(self.own_fix))
        offset = np.where(M.any(axis=1), 0.0, cam.params)
        poses = [self.T_cam_cam0[camera] @ self.frame_pose(o.frame) for o in obs]
        own = _Problem(cam.model, [o.view.object_points_m for o in obs], [o.view.image_points_px for o in obs],
                       M, offset, None)
        theta = np.linalg.lstsq(M, cam.params - offset, rcond=None)[0]
        jacobians = own.jacobians(theta, np.stack([T[:3, :3] for T in poses]), np.stack([T[:3, 3] for T in poses]))
        return CalibrationResult(
            camera=cam, params_std=dict(self.params_std[camera]), params_cov=self.params_cov[camera],
            T_cam_board=poses,
            rms_px=float(np.sqrt(np.mean(np.sum(r * r, axis=1)))), per_view_rms_px=per_view,
            sigma0_px=self.sigma0_px, iterations=self.iterations, converged=self.converged,
            message=self.message, cost=0.5 * float(np.sum(r * r)), leverage=self.leverage[rows],
            fixed=self.fixed if not self.fixed_intrinsics else tuple(cam.param_names),
            warnings=list(self.warnings), jacobians=jacobians, intrinsics_basis=M, corners_per_view=sizes)


class _RigProblem(_Problem):
    """calibration._Problem with the rig's global block: theta = [intrinsics of camera 0 | ... |
    camera C-1 | (w, t) of camera 1 | ... | camera C-1]. The stacked rows, the per-frame padded
    layout, the normal equations, the covariance and the leverage are the base class's."""

    pose_curvature = False   # a frame's views see through different cameras

    def __init__(self, model: str, obs: list[RigObservation], n_cameras: int, Ms: list[np.ndarray],
                 offsets: list[np.ndarray]) -> None:
        n_intr = [M.shape[1] for M in Ms]
        self.n_theta = sum(n_intr) + 6 * (n_cameras - 1)
        frames = sorted({o.frame for o in obs})
        self.frame_ids = frames
        by_frame = {f: [o for o in obs if o.frame == f] for f in frames}
        obj_list = [np.concatenate([o.view.object_points_m for o in by_frame[f]]) for f in frames]
        img_list = [np.concatenate([o.view.image_points_px for o in by_frame[f]]) for f in frames]
        super().__init__(model, obj_list, img_list, np.eye(self.n_theta), np.zeros(self.n_theta))
        self.camera_of_row = np.concatenate([np.full(len(o.view.ids), o.camera) for f in frames for o in by_frame[f]])
        self.rows_of_camera = [np.flatnonzero(self.camera_of_row == c) for c in range(n_cameras)]
        self.Ms, self.offsets = Ms, offsets
        starts = np.r_[0, np.cumsum(n_intr)]
        self.intr_cols = [np.arange(starts[c], starts[c + 1]) for c in range(n_cameras)]
        self.extr_cols: list[np.ndarray | None] = [None] + [np.arange(starts[-1] + 6 * (c - 1), starts[-1] + 6 * c)
                                                             for c in range(1, n_cameras)]
        self.n_cameras = n_cameras

    def camera_params_of(self, theta: np.ndarray, c: int) -> np.ndarray:
        params: np.ndarray = self.Ms[c] @ theta[self.intr_cols[c]] + self.offsets[c]
        return params

    def _extr_cols(self, c: int) -> np.ndarray:
        cols = self.extr_cols[c]
        assert cols is not None, "camera 0 is the reference: it has no extrinsics"
        return cols

    def extrinsics_of(self, theta: np.ndarray, c: int) -> tuple[np.ndarray, np.ndarray]:
        if c == 0:
            return np.zeros(3), np.zeros(3)
        cols = self._extr_cols(c)
        return theta[cols[:3]], theta[cols[3:]]

    def jacobians(self, theta: np.ndarray, R: np.ndarray, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """-> residuals (N, 2), d r / d theta (N, 2, n_theta), d r / d frame pose (N, 2, 6)."""
        points_rig_m, rotated = self.points_cam(theta, R, t)    # camera 0's frame, and R_f X
        n = len(points_rig_m)
        r = np.empty((n, 2))
        A = np.zeros((n, 2, self.n_theta))
        B = np.empty((n, 2, 6))
        for c in range(self.n_cameras):
            rows = self.rows_of_camera[c]
            if rows.size == 0:
                continue
            w, tc = self.extrinsics_of(theta, c)
            Rc = rotation_matrix(w)
            rotated_rig = points_rig_m[rows] @ Rc.T                # R_c p_cam0
            uv, J_full, J_point = project(self.model, self.camera_params_of(theta, c), rotated_rig + tc,
                                          jacobians=True)
            r[rows] = uv - self.observed_px[rows]
            if self.intr_cols[c].size:
                A[np.ix_(rows, _UV, self.intr_cols[c])] = J_full @ self.Ms[c]
            if c > 0:
                # d p_c / d w = -[R_c p]x J_l(w): row @ (-[a]x) = a x row, then @ J_l
                dw = cross_rows(rotated_rig, J_point) @ left_jacobian(w)
                A[np.ix_(rows, _UV, self._extr_cols(c))] = np.concatenate([dw, J_point], axis=2)
            JR = J_point @ Rc                                      # d uv / d p_cam0
            B[rows] = np.concatenate([cross_rows(rotated[rows], JR), JR], axis=2)
        return r, A, B


def calibrate_rig(observations: list[RigObservation], camera_names: list[str], image_sizes_px: Sequence[Sequence[int]],
                  model: str = "opencv5", fix_aspect_ratio: bool = False, fix: tuple[str, ...] = (),
                  fixed_cameras: list[Camera] | None = None, progress: Callable[[float], None] | None = None,
                  ) -> RigCalibration:
    """Calibrate a rig jointly: every camera's intrinsics, the extrinsics and a board pose per frame.

    Parameters
    ----------
    observations : list of RigObservation
        Every camera's images, each tagged with its frame (the same frame index = the board at the
        same instant). Each camera needs at least 3 images with the board, and every camera must
        share a frame with the reference (camera 0) or with a camera placed before it.
    camera_names : list of str
        Camera 0 first: the reference frame of the extrinsics.
    image_sizes_px : list of (w, h)
        Per camera.
    model, fix_aspect_ratio, fix
        As `calibrate` (the same model for every camera).
    fixed_cameras : list of Camera, optional
        Hold these intrinsics fixed and solve only the extrinsics and poses (cv2.stereoCalibrate's
        CALIB_FIX_INTRINSIC).
    progress : callable, optional
        Called with the fraction done, 0..1.

    Returns
    -------
    RigCalibration
    """
    check_model(model)
    n_cameras = len(camera_names)
    if n_cameras < 2:
        raise ValueError(f"a rig needs at least two cameras, got {n_cameras}")
    sizes = [_check_image_size(s) for s in image_sizes_px]
    report = progress or (lambda f: None)
    fixed = set(check_fix(model, fix)) | ({"aspect_ratio"} if fix_aspect_ratio else set())
    obs_of = [[o for o in observations if o.camera == c] for c in range(n_cameras)]
    for c, obs in enumerate(obs_of):
        if len(obs) < 3:
            raise ValueError(f"camera {camera_names[c]} has {len(obs)} image(s) with the board; each camera of "
                             "a rig needs at least 3 (take more shots that it sees)")

    # start: each camera alone, then the extrinsics from the frames the cameras share
    mono = []
    for c in range(n_cameras):
        views = [o.view for o in obs_of[c]]

        def camera_progress(f: float, c: int = c) -> None:
            report(0.3 * (c + f) / n_cameras)

        mono.append(calibrate(views, sizes[c], model=model, fix_aspect_ratio=fix_aspect_ratio, fix=tuple(fix),
                              leverage=False, progress=camera_progress))
    pose_of = {(o.camera, o.frame): mono[o.camera].T_cam_board[obs_of[o.camera].index(o)] for o in observations}
    T_cam_cam0 = _initial_extrinsics(pose_of, n_cameras, camera_names)
    frames = sorted({o.frame for o in observations})
    T_cam0_board: dict[int, np.ndarray] = {}
    for f in frames:
        cams = sorted(c for (c, ff) in pose_of if ff == f)
        T_cam0_board[f] = invert(T_cam_cam0[cams[0]]) @ pose_of[(cams[0], f)]

    cams0 = fixed_cameras if fixed_cameras is not None else [m.camera for m in mono]
    if fixed_cameras is not None:
        if len(fixed_cameras) != n_cameras or any(cam.model != model for cam in fixed_cameras):
            raise ValueError(f"fixed_cameras must be {n_cameras} cameras of model {model}")
        Ms = [np.zeros((len(cam.params), 0)) for cam in cams0]
        offsets = [cam.params for cam in cams0]
        free_names: list[list[str]] = [[] for _ in cams0]
    else:
        parts = [_parametrisation(model, fixed) for _ in range(n_cameras)]
        Ms = [M for M, _ in parts]
        free_names = [names for _, names in parts]
        offsets = [np.where(M.any(axis=1), 0.0, cam.params) for M, cam in zip(Ms, cams0)]
    order = sorted(range(len(observations)), key=lambda k: (observations[k].frame, observations[k].camera))
    ordered = [observations[k] for k in order]
    problem = _RigProblem(model, ordered, n_cameras, Ms, offsets)
    theta0 = np.concatenate(
        [np.linalg.lstsq(M, cam.params - off, rcond=None)[0] if M.shape[1] else np.zeros(0)
         for M, cam, off in zip(Ms, cams0, offsets)]
        + [np.r_[rotation_vector(T_cam_cam0[c][:3, :3]), T_cam_cam0[c][:3, 3]] for c in range(1, n_cameras)])
    R0 = np.stack([T_cam0_board[f][:3, :3] for f in problem.frame_ids])
    t0 = np.stack([T_cam0_board[f][:3, 3] for f in problem.frame_ids])

    report(0.3)
    theta, R, t, iterations, converged, message, blocks = _levenberg_marquardt(
        problem, theta0, R0, t0, lambda f: report(0.3 + 0.6 * f), lam0=LAMBDA0)
    r = blocks.residuals                  # projected - observed (the solver's sign)
    sum_sq = float(np.sum(r * r))
    rms_px = math.sqrt(sum_sq / len(r))
    if not np.all(np.isfinite(theta)) or not math.isfinite(rms_px) or rms_px > 0.05 * math.hypot(*sizes[0]):
        raise ValueError(f"the rig calibration diverged (rms {rms_px:.3g} px): check that the images of a frame "
                         "show the board at the same instant (the pairing) and the board's size")
    dof = problem.dof
    sigma0_sq = sum_sq / dof if dof > 0 else float("nan")
    projected = problem.projected_intrinsics(theta, R, t, blocks)
    cov = sigma0_sq * problem.intrinsics_covariance(theta, R, t, projected)
    leverage = problem.leverage(theta, R, t, projected)

    cameras, stds, covs, T_out, ext_cov, names = [], [], [], [], [], []
    for c in range(n_cameras):
        cam = Camera.from_params(model, sizes[c], problem.camera_params_of(theta, c))
        cc = problem.intr_cols[c]
        cov_c = Ms[c] @ cov[np.ix_(cc, cc)] @ Ms[c].T if cc.size else np.zeros((len(cam.params),) * 2)
        cameras.append(cam)
        covs.append(cov_c)
        stds.append(dict(zip(cam.param_names, np.sqrt(np.clip(np.diag(cov_c), 0.0, None)).tolist())))
        names += [f"{camera_names[c]}.{n}" for n in free_names[c]]
        w, tc = problem.extrinsics_of(theta, c)
        T_out.append(make_transform(rotation_matrix(w), tc))
        ext_cov.append(None if c == 0 else cov[np.ix_(problem._extr_cols(c), problem._extr_cols(c))])
    for c in range(1, n_cameras):
        key = transform_name(camera_names[c], camera_names[0])
        names += [f"{key}.{n}" for n in ("wx", "wy", "wz", "tx", "ty", "tz")]

    # rows of each observation, in the solver's (frame-by-frame) order
    sizes_obs = [len(o.view.ids) for o in ordered]
    starts = np.r_[0, np.cumsum(sizes_obs)]
    rows = [slice(int(starts[k]), int(starts[k + 1])) for k in range(len(ordered))]
    frame_pos = {f: i for i, f in enumerate(problem.frame_ids)}
    poses = [make_transform(R[frame_pos[f]], t[frame_pos[f]]) if f in frame_pos else None
             for f in range(max(problem.frame_ids) + 1)]
    per_cam_rms = [float(np.sqrt(np.mean(np.sum(r[problem.rows_of_camera[c]] ** 2, axis=1))))
                   for c in range(n_cameras)]
    warnings = [] if converged else [
        f"the rig calibration did not converge ({message}, {iterations} iterations): the extrinsics and their "
        "std may be off; check the pairing of the images"]
    report(1.0)
    return RigCalibration(
        camera_names=list(camera_names), cameras=cameras, params_std=stds, params_cov=covs, T_cam_cam0=T_out,
        extrinsics_cov=ext_cov, covariance=cov, covariance_names=names, T_cam0_board=poses, observations=ordered,
        residuals_px=-r, leverage=leverage, rows=rows, observation_of_row=np.repeat(np.arange(len(rows)), sizes_obs), rms_px=rms_px, per_camera_rms_px=per_cam_rms,
        sigma0_px=math.sqrt(sigma0_sq), iterations=iterations, converged=converged, message=message,
        fixed_intrinsics=fixed_cameras is not None,
        fixed=tuple(n for n, row in zip(cameras[0].param_names, Ms[0]) if not row.any()), own_fix=tuple(sorted(fixed)),
        warnings=warnings, corner_pairs=_corner_pairs(ordered, rows, n_cameras),
        hat=_hat(problem, projected))


def _hat(problem: _RigProblem, projected: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]
         ) -> HatMatrix:
    Q, U, sv, Vt, scale = projected
    keep = sv > sv[0] * 1e-12
    return HatMatrix(Q, U[:, keep], problem.view_of_point, problem.slot_of_point, sv[keep], Vt[keep].T, scale)


def _initial_extrinsics(pose_of: dict[tuple[int, int], np.ndarray], n_cameras: int, names: list[str]
                        ) -> list[np.ndarray]:
    """T_cam_cam0 of every camera from the single-camera board poses of shared frames: the chordal
    mean of the rotations and the mean translation, chaining through cameras already placed."""
    placed = {0: np.eye(4)}
    frames_of = [{f for (c, f) in pose_of if c == cam} for cam in range(n_cameras)]
    while len(placed) < n_cameras:
        progress = False
        for c in range(n_cameras):
            if c in placed:
                continue
            for k in list(placed):
                shared = sorted(frames_of[c] & frames_of[k])
                if len(shared) < MIN_SHARED_FRAMES:
                    continue
                # T_c_k = T_c_board T_board_k for each shared frame
                Ts = [pose_of[(c, f)] @ invert(pose_of[(k, f)]) for f in shared]
                U, _, Vt = np.linalg.svd(sum(T[:3, :3] for T in Ts))
                D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
                T_ck = make_transform(U @ D @ Vt, np.mean([T[:3, 3] for T in Ts], axis=0))
                placed[c] = T_ck @ placed[k]
                progress = True
                break
        if not progress:
            lonely = [names[c] for c in range(n_cameras) if c not in placed]
            raise ValueError(f"camera(s) {', '.join(lonely)} share no frame with the other cameras: a rig's "
                             "cameras must see the board at the same time in some shots (check the pairing)")
    return [placed[c] for c in range(n_cameras)]


def _corner_pairs(ordered: list[RigObservation], rows: list[slice], n_cameras: int
                  ) -> dict[tuple[int, int], tuple[np.ndarray, np.ndarray]]:
    """(a, b) -> (rows of camera a, rows of camera b) of the same board corner in the same frame."""
    by_frame: dict[int, list[int]] = {}
    for k, o in enumerate(ordered):
        by_frame.setdefault(o.frame, []).append(k)
    out: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}
    for a in range(n_cameras):
        for b in range(a + 1, n_cameras):
            ra: list[int] = []
            rb: list[int] = []
            for ks in by_frame.values():
                ka = [k for k in ks if ordered[k].camera == a]
                kb = [k for k in ks if ordered[k].camera == b]
                if not ka or not kb:
                    continue
                ida = {int(i): rows[ka[0]].start + j for j, i in enumerate(ordered[ka[0]].view.ids)}
                for j, i in enumerate(ordered[kb[0]].view.ids):
                    if int(i) in ida:
                        ra.append(ida[int(i)])
                        rb.append(rows[kb[0]].start + j)
            if ra:
                out[(a, b)] = (np.array(ra), np.array(rb))
    return out

"""The localisation noise of the features a SLAM front end tracks: FAST, ORB (per pyramid level),
Shi-Tomasi corners tracked by KLT, and SIFT (all OpenCV's), measured on the calibration images.

What "the board's exactly known points" are for a detector that fires wherever it likes:
every point of the board plane has an exactly known image position in every calibration image
(the calibrated camera and that image's pose, fitted to its checkerboard corners, never to the
keypoints measured here). Which board point a feature stands for is defined by the feature, as
the SLAM back end that uses it would define it:

- A re-detected feature (FAST, ORB, SIFT: detected anew in every frame and matched): its
  landmark is the one board point its detections agree on, the least-squares point of the
  board plane whose projections fit its keypoints in all images (what bundle adjustment would
  put there). The error of one keypoint is keypoint - projection of that landmark. Keypoints
  are grouped into landmarks by the board's designed features they fire on (X-junctions,
  the boundary L-corners, square centres): a keypoint back-projected onto the board within
  GATE_SQUARES of a designed point belongs to it, one keypoint per point, image and level
  (the strongest response). A detector that fires off the designed point in a fixed place
  (a consistent offset) is not penalised, as a landmark absorbs it; one whose offset changes
  from view to view (FAST's ring around an X-junction, a pyramid level's coordinate shift)
  is, as a filter would feel it.
- A tracked feature (Shi-Tomasi + KLT): its landmark is the board point under the detection
  the track started from, known exactly by intersecting that pixel's ray with the board plane.
  The error is the KLT position in the next image - the projection of that point. The next
  image is another calibration image warped to look like it was seen from this one's pose
  (through the board plane), so KLT tracks as at a high frame rate, with two real exposures
  and their real noise; tracks are kept by a forward-backward check (0.5 px) and a RANSAC
  homography at 1 px (VINS-Fusion's F_THRESHOLD), as a front end keeps them.

sigma_px is per axis, the RMS of the errors (each landmark's scaled by sqrt(n / (n - 1)) for
the two coordinates its own fit takes) after dropping those beyond OUTLIER_K robust sigmas
(as a front end's chi-square gate does; outlier_fraction says how many); robust_sigma_px is
1.4826 MAD. Per level, per range band (the range of the landmark in that image), per (level,
band) cell, and per kind of designed point. The section format is detector_noise_model.py's.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np

from .board import BoardSpec
from .camera import Camera
from .detector_noise_model import DETECTORS, EVALUATION, MIN_CELL_KEYPOINTS, ORB_LEVELS, ORB_SCALE_FACTOR
from .unproject import unproject_px

__all__ = [
    "Errors", "ImageView", "KINDS", "associate", "band_edges", "board_mask", "board_outline_m", "designed_points",
    "detect", "fit_landmarks", "klt_errors", "measure_detector_noise", "rays_to_board", "redetected_errors",
    "summarize", "to_camera",
]

GATE_SQUARES = 0.25            # chessboard: a keypoint within 0.25 square (board plane) of a designed point
GATE_SQUARES_CHARUCO = 0.09    # ChArUco: marker corners sit 0.18 square from each junction
OUTLIER_K = 3.0                # robust sigmas beyond which an error is an outlier (as --outlier-k)
MIN_VIEWS = 3                  # a landmark needs keypoints in this many images
MIN_TRACKS = 12                # an image pair's tracks fit its plane motion (8 parameters)
CROP_MARGIN_PX = 48            # around the board when detecting: ORB's border (19 px) and patch at level 1
KLT_WINDOW = (21, 21)          # VINS-Fusion's and OpenVINS' window
KLT_LEVELS = 3
KLT_INIT_OFFSET_PX = 2.0       # KLT starts this far (uniform, per axis) from where the feature is
KLT_FB_PX = 0.5                # forward-backward check (VINS-Fusion FLOW_BACK)
KLT_RANSAC_PX = 1.0            # VINS-Fusion F_THRESHOLD
SHI_TOMASI = dict(maxCorners=400, qualityLevel=0.01, minDistance=10, blockSize=3)   # OpenVINS min_px_dist 10
FAST_THRESHOLD = 20            # ORB-SLAM3 iniThFAST, OpenVINS fast_threshold
ORB_MAX_KEYPOINTS = 10000      # enough that ORB keeps every keypoint the board gives (it keeps the strongest)
KINDS = ("x_junction", "l_corner", "square_centre")

DESCRIPTIONS = {
    "orb": (f"OpenCV ORB: FAST-9 (threshold {FAST_THRESHOLD}) ranked by Harris, scaleFactor {ORB_SCALE_FACTOR}, "
            f"{ORB_LEVELS} levels, keypoints in level-0 pixels (pt *= scale, as ORB-SLAM3's ORBextractor)"),
    "fast": f"OpenCV FAST-9, threshold {FAST_THRESHOLD}, non-maximum suppression, full resolution",
    "klt": (f"Shi-Tomasi corners (goodFeaturesToTrack, quality 0.01, min distance 10 px) tracked by pyramidal "
            f"KLT ({KLT_WINDOW[0]}x{KLT_WINDOW[1]}, {KLT_LEVELS} levels) into the next image; forward-backward "
            f"{KLT_FB_PX} px, RANSAC homography {KLT_RANSAC_PX} px"),
    "sift": "OpenCV SIFT (defaults); level = octave (-1: the doubled first octave)",
}
DEFINITION = (
    "error = keypoint - projection of the board point it stands for, through the calibrated camera and the "
    "image's pose (fitted to its checkerboard corners, never to these keypoints). Re-detected features (orb, "
    "fast, sift): that point is the landmark its keypoints agree on over all images (least squares on the "
    "board plane; keypoints grouped by the designed X-junction, L-corner or square centre they fire within "
    "the gate of). Tracked features (klt): the board point under the detection the track started from; the "
    "error is KLT's in the next image. sigma_px: per-axis RMS after dropping errors beyond outlier_k robust "
    "sigmas; robust_sigma_px: 1.4826 MAD")

Progress = Callable[[float], None]


@dataclass
class ImageView:
    """One calibration image: its pixels and its pose (board -> camera) from the calibration."""

    name: str
    session: str
    gray: np.ndarray               # (h, w) uint8
    T_cam_board: np.ndarray        # 4x4


# ------------------------------------------------------------------ the board plane

def designed_points(board: BoardSpec) -> tuple[np.ndarray, np.ndarray]:
    """((M, 2) board-plane points in metres, (M,) kind index into KINDS) of the features the
    pattern is made of: X-junctions (the inner corners), the L-corners along the pattern's
    outer edge (a black square's corner against the white margin) and the square centres
    (blobs). ChArUco boards: the X-junctions only (their markers are covered with L-corners)."""
    s, cols, rows = board.square_m, board.cols, board.rows
    gx, gy = np.meshgrid(np.arange(cols), np.arange(rows))
    x = np.column_stack([gx.ravel(), gy.ravel()]) * s
    if board.type == "charuco":
        return x, np.zeros(len(x), dtype=int)
    edge = [(i, j) for i in (-1, cols) for j in range(rows)] + [(i, j) for j in (-1, rows) for i in range(cols)]
    cx, cy = np.meshgrid(np.arange(-1, cols) + 0.5, np.arange(-1, rows) + 0.5)
    pts = np.vstack([x, np.array(edge, float) * s, np.column_stack([cx.ravel(), cy.ravel()]) * s])
    kind = np.repeat([0, 1, 2], [len(x), len(edge), cx.size])
    return pts, kind


def board_outline_m(board: BoardSpec, margin_squares: float = 0.5) -> np.ndarray:
    """(4, 2) corners of the checker pattern plus a margin, board plane (metres)."""
    s = board.square_m
    lo, hx, hy = -1 - margin_squares, board.cols + margin_squares, board.rows + margin_squares
    outline: np.ndarray = np.array([[lo, lo], [hx, lo], [hx, hy], [lo, hy]]) * s
    return outline


def to_camera(T: np.ndarray, xy_m: np.ndarray) -> np.ndarray:
    points_cam: np.ndarray = xy_m @ T[:3, :2].T + T[:3, 3]
    return points_cam


def rays_to_board(T: np.ndarray, rays_xy: np.ndarray) -> np.ndarray:
    """(N, 2) normalised rays -> (N, 2) board-plane points (metres) where they meet the board;
    NaN for rays parallel to it or meeting it behind the camera."""
    d = np.column_stack([rays_xy, np.ones(len(rays_xy))])
    n = T[:3, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        lam = (n @ T[:3, 3]) / (d @ n)
    lam = np.where(lam > 0, lam, np.nan)
    board_xy: np.ndarray = ((d * lam[:, None] - T[:3, 3]) @ T[:3, :3])[:, :2]
    return board_xy


def board_mask(camera: Camera, board: BoardSpec, T: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    """uint8 mask (255 inside) of the pattern and half a square around it, as imaged."""
    outline = board_outline_m(board)
    t = np.linspace(0, 1, 33)[:-1, None]
    pts = np.vstack([outline[i] + t * (outline[(i + 1) % 4] - outline[i]) for i in range(4)])
    px = camera.project(to_camera(T, pts))
    mask = np.zeros(shape, np.uint8)
    if np.isfinite(px).all():
        cv2.fillPoly(mask, [np.round(px).astype(np.int32)], 255)
    return mask


# ------------------------------------------------------------------ keypoints

def detect(detector: str, gray: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(uv (K, 2) px, level (K,), response (K,)) of one detector's keypoints inside `mask`, found in
    the bounding box of the mask plus CROP_MARGIN_PX (a detector's cost is per pixel it scans)."""
    ys, xs = np.nonzero(mask)
    if not len(xs):
        return np.zeros((0, 2)), np.zeros(0, int), np.zeros(0)
    h, w = gray.shape
    x0, y0 = max(int(xs.min()) - CROP_MARGIN_PX, 0), max(int(ys.min()) - CROP_MARGIN_PX, 0)
    x1, y1 = min(int(xs.max()) + CROP_MARGIN_PX + 1, w), min(int(ys.max()) + CROP_MARGIN_PX + 1, h)
    uv, level, response = _detect(detector, np.ascontiguousarray(gray[y0:y1, x0:x1]),
                                  np.ascontiguousarray(mask[y0:y1, x0:x1]))
    return uv + (x0, y0), level, response


def _detect(detector: str, gray: np.ndarray, mask: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    if detector == "fast":
        # cv2's stubs lack the *_create factories
        kps = cv2.FastFeatureDetector_create(FAST_THRESHOLD, True).detect(gray, mask)   # type: ignore[attr-defined]
        level = np.zeros(len(kps), int)
    elif detector == "orb":
        orb = cv2.ORB_create(  # type: ignore[attr-defined]
            nfeatures=ORB_MAX_KEYPOINTS, scaleFactor=ORB_SCALE_FACTOR, nlevels=ORB_LEVELS, edgeThreshold=19,
            fastThreshold=FAST_THRESHOLD)
        kps = orb.detect(gray, mask)
        level = np.array([k.octave for k in kps], int)
    elif detector == "sift":
        kps = cv2.SIFT_create().detect(gray, mask)   # type: ignore[attr-defined]
        level = np.array([((k.octave & 255) ^ 128) - 128 for k in kps], int)   # octave: a signed byte
    else:
        raise ValueError(f"unknown detector {detector!r}")
    uv = np.array([k.pt for k in kps], float).reshape(-1, 2)
    return uv, level, np.array([k.response for k in kps], float)


def associate(board_xy: np.ndarray, level: np.ndarray, response: np.ndarray, designed_xy: np.ndarray,
              gate_m: float) -> tuple[np.ndarray, np.ndarray]:
    """(keypoint index, designed point index) pairs: each keypoint to its nearest designed point
    within gate_m on the board plane; of several on one point and level, the strongest."""
    ok = np.isfinite(board_xy).all(axis=1)
    if not ok.any():
        return np.zeros(0, int), np.zeros(0, int)
    d = np.linalg.norm(board_xy[ok, None, :] - designed_xy[None, :, :], axis=2)
    nearest = d.argmin(axis=1)
    near = d[np.arange(len(nearest)), nearest] < gate_m
    kp = np.flatnonzero(ok)[near]
    pt = nearest[near]
    order = np.lexsort((-response[kp], level[kp], pt))      # by point, level, strongest first
    kp, pt = kp[order], pt[order]
    first = np.ones(len(kp), bool)
    first[1:] = (pt[1:] != pt[:-1]) | (level[kp[1:]] != level[kp[:-1]])
    return kp[first], pt[first]


# ------------------------------------------------------------------ landmarks and errors

def fit_landmarks(camera: Camera, poses: np.ndarray, image: np.ndarray, landmark: np.ndarray, start_xy: np.ndarray,
                  uv: np.ndarray, iterations: int = 4) -> np.ndarray:
    """(M, 2) board-plane points minimising each landmark's sum |uv - projection|^2 over its
    observations (Gauss-Newton from start_xy); observations: image index, landmark index, uv."""
    xy = start_xy.astype(float).copy()
    R, t = poses[image, :3, :3], poses[image, :3, 3]
    for _ in range(iterations):
        p = np.einsum("nij,nj->ni", R[:, :, :2], xy[landmark]) + t
        proj, _, J = camera.project_with_jacobians(p)
        Jb = np.einsum("nij,njk->nik", J, R[:, :, :2])              # d(uv) / d(board xy)
        r = uv - proj
        A = np.zeros((len(xy), 2, 2))
        g = np.zeros((len(xy), 2))
        np.add.at(A, landmark, np.einsum("nji,njk->nik", Jb, Jb))
        np.add.at(g, landmark, np.einsum("nji,nj->ni", Jb, r))
        seen = np.bincount(landmark, minlength=len(xy)) > 0
        step = np.zeros_like(xy)
        step[seen] = np.linalg.solve(A[seen] + 1e-12 * np.eye(2), g[seen][..., None])[..., 0]
        xy += step
    return xy


def _range(points_cam: np.ndarray, range_kind: str) -> np.ndarray:
    return points_cam[:, 2] if range_kind == "depth" else np.linalg.norm(points_cam, axis=1)


@dataclass
class Errors:
    """Per keypoint: error (N, 2) px (dof-corrected), level, range (m), kind (index into KINDS;
    -1: not a designed point, KLT's tracks), image index."""

    error_px: np.ndarray
    level: np.ndarray
    range_m: np.ndarray
    kind: np.ndarray
    image: np.ndarray
    n_landmarks: int
    n_candidates: int
    gate_px: np.ndarray | None = None    # (N,) the association gate in pixels at each keypoint


def redetected_errors(detector: str, camera: Camera, board: BoardSpec, views: list[ImageView],
                      range_kind: str = "euclidean", progress: Progress | None = None) -> Errors:
    """The errors of a re-detected feature's keypoints about their landmarks (module docstring)."""
    designed, kind = designed_points(board)
    gate = (GATE_SQUARES_CHARUCO if board.type == "charuco" else GATE_SQUARES) * board.square_m
    obs_image, obs_point, obs_level, obs_uv = [], [], [], []
    n_candidates = 0
    for i, view in enumerate(views):
        uv, level, response = detect(detector, view.gray, board_mask(camera, board, view.T_cam_board, view.gray.shape))
        n_candidates += len(uv)
        if len(uv):
            kp, pt = associate(rays_to_board(view.T_cam_board, unproject_px(camera, uv)), level, response, designed, gate)
            obs_image.append(np.full(len(kp), i))
            obs_point.append(pt)
            obs_level.append(level[kp])
            obs_uv.append(uv[kp])
        if progress:
            progress((i + 1) / len(views))

    def cat(parts: list[np.ndarray], dtype: type) -> np.ndarray:
        return np.concatenate(parts).astype(dtype) if parts else np.zeros(0, dtype)

    image, point, level, uv = cat(obs_image, int), cat(obs_point, int), cat(obs_level, int), \
        (np.vstack(obs_uv) if obs_uv else np.zeros((0, 2)))
    # a landmark needs keypoints in MIN_VIEWS images (its own fit takes 2 of their coordinates)
    views_of = np.array([len(np.unique(image[point == m])) for m in range(len(designed))])
    keep = views_of[point] >= MIN_VIEWS
    image, point, level, uv = image[keep], point[keep], level[keep], uv[keep]
    poses = np.array([v.T_cam_board for v in views])
    landmarks = fit_landmarks(camera, poses, image, point, designed, uv) if len(uv) else designed
    p = np.einsum("nij,nj->ni", poses[image, :3, :2], landmarks[point]) + poses[image, :3, 3]
    n_obs = np.bincount(point, minlength=len(designed))[point]
    proj, _, J = camera.project_with_jacobians(p)
    error = (uv - proj) * np.sqrt(n_obs / np.maximum(n_obs - 1, 1))[:, None]
    # the gate in pixels there: gate_m times the image's scale of the board plane (px per metre)
    Jb = np.einsum("nij,njk->nik", J, poses[image, :3, :2])
    gate_px = gate * np.sqrt(np.abs(np.linalg.det(Jb)))
    return Errors(error, level, _range(p, range_kind), kind[point], image, int(np.unique(point).size), n_candidates,
                  gate_px)


def _pair_partner(views: list[ImageView], b: int) -> int | None:
    """The image whose pose is closest to image b's (rotation angle + relative distance), same session first."""
    best, best_score = None, math.inf
    Tb = views[b].T_cam_board
    for a, view in enumerate(views):
        if a == b:
            continue
        R = view.T_cam_board[:3, :3].T @ Tb[:3, :3]
        angle = math.degrees(math.acos(max(-1.0, min(1.0, (np.trace(R) - 1) / 2))))
        dist = np.linalg.norm(view.T_cam_board[:3, 3] - Tb[:3, 3]) / max(float(np.linalg.norm(Tb[:3, 3])), 1e-9)
        score = angle + 100.0 * dist + (0.0 if view.session == views[b].session else 1000.0)
        if score < best_score:
            best, best_score = a, score
    return best


def klt_errors(camera: Camera, board: BoardSpec, views: list[ImageView], rng: np.random.Generator,
               range_kind: str = "euclidean", progress: Progress | None = None) -> Errors:
    """The errors of Shi-Tomasi corners tracked by KLT (module docstring), one image pair per image."""
    h, w = views[0].gray.shape
    u, v = np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float))
    rays = unproject_px(camera, np.column_stack([u.ravel(), v.ravel()]))     # once: the same camera
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 30, 0.01)
    errors, ranges, images = [], [], []
    n_candidates = 0
    for b, view_b in enumerate(views):
        a = _pair_partner(views, b)
        if a is None or views[a].gray.shape != view_b.gray.shape:
            continue
        Ta, Tb = views[a].T_cam_board, view_b.T_cam_board
        mask_b = board_mask(camera, board, Tb, (h, w)) > 0
        # image a as seen from b's pose through the board plane, the whole image: the white margin
        # around the pattern lies in the plane too, and KLT's coarse pyramid levels see it
        src = camera.project(to_camera(Ta, rays_to_board(Tb, rays))).astype(np.float32)
        src[~np.isfinite(src).all(axis=1)] = -1.0
        warped = cv2.remap(views[a].gray, src[:, 0].reshape(h, w), src[:, 1].reshape(h, w), cv2.INTER_CUBIC,
                           borderMode=cv2.BORDER_CONSTANT, borderValue=0)
        # (the stubs' overloads cannot match keywords passed as a dict)
        mask_a = board_mask(camera, board, Ta, (h, w))
        found = cv2.goodFeaturesToTrack(views[a].gray, mask=mask_a, **SHI_TOMASI)   # type: ignore[call-overload]
        if found is None:
            continue
        det_a = found.reshape(-1, 2).astype(float)
        n_candidates += len(det_a)
        board_xy = rays_to_board(Ta, unproject_px(camera, det_a))
        ok = np.isfinite(board_xy).all(axis=1)
        p_b = to_camera(Tb, board_xy[ok])
        truth = camera.project(p_b)                       # where the tracked board point is in b
        ok2 = np.isfinite(truth).all(axis=1) & mask_b[np.clip(np.round(truth[:, 1]).astype(int), 0, h - 1),
                                                      np.clip(np.round(truth[:, 0]).astype(int), 0, w - 1)]
        truth, p_b = truth[ok2], p_b[ok2]
        if not len(truth):
            continue
        start = truth.astype(np.float32)                  # the feature in the warped image
        init = (truth + rng.uniform(-KLT_INIT_OFFSET_PX, KLT_INIT_OFFSET_PX, truth.shape)).astype(np.float32)
        flow = dict(winSize=KLT_WINDOW, maxLevel=KLT_LEVELS, criteria=criteria, flags=cv2.OPTFLOW_USE_INITIAL_FLOW)
        nxt, st, _ = cv2.calcOpticalFlowPyrLK(warped, view_b.gray, start, init, **flow)   # type: ignore[call-overload]
        back, st2, _ = cv2.calcOpticalFlowPyrLK(view_b.gray, warped, nxt, start.copy(),  # type: ignore[call-overload]
                                                **flow)
        good = (st.ravel() == 1) & (st2.ravel() == 1) & (np.linalg.norm(back - start, axis=1) < KLT_FB_PX)
        if good.sum() >= 4:
            _, inl = cv2.findHomography(start[good], nxt[good], cv2.RANSAC, KLT_RANSAC_PX)
            keep = np.flatnonzero(good)[inl.ravel() > 0] if inl is not None else np.zeros(0, int)
        else:
            keep = np.zeros(0, int)
        if len(keep) >= MIN_TRACKS:
            errors.append(_plane_motion_residuals(camera, start[keep], nxt[keep]))
            ranges.append(_range(p_b[keep], range_kind))
            images.append(np.full(len(keep), b))
        if progress:
            progress((b + 1) / len(views))
    error = np.vstack(errors) if errors else np.zeros((0, 2))
    n = len(error)
    return Errors(error, np.zeros(n, int), np.concatenate(ranges) if ranges else np.zeros(0),
                  np.full(n, -1), np.concatenate(images) if images else np.zeros(0, int), n, n_candidates)


def _plane_motion_residuals(camera: Camera, start_px: np.ndarray, tracked_px: np.ndarray) -> np.ndarray:
    """Tracked - where the board's own motion puts each point: the board is a plane, so its motion
    between the two views is a homography of the undistorted rays, fitted (least squares) to
    all the tracks of this pair. It absorbs what the poses got wrong, as a landmark absorbs a
    re-detected feature's fixed offset; its 8 parameters are taken out of the errors' degrees
    of freedom (x sqrt(2N / (2N - 8)))."""
    xs, xt = unproject_px(camera, start_px), unproject_px(camera, tracked_px)
    H, _ = cv2.findHomography(xs, xt, 0)
    mapped = np.column_stack([xs, np.ones(len(xs))]) @ H.T
    predicted = camera.project(np.column_stack([mapped[:, :2] / mapped[:, 2:], np.ones(len(xs))]))
    n = len(start_px)
    residual_px: np.ndarray = (tracked_px - predicted) * math.sqrt(2 * n / (2 * n - 8))
    return residual_px


# ------------------------------------------------------------------ statistics

def _stats(error_px: np.ndarray, gate_px: np.ndarray | None = None) -> dict[str, Any]:
    """sigma (spread about the mean after the outlier gate), robust sigma, mean, RMS and the
    outlier fraction of (N, 2) errors; with the association gate, its median in pixels and
    whether it limits the errors (3 robust sigmas beyond it: the errors are cut, sigma reads low)."""
    n = len(error_px)
    if n < 2:
        return {"n": int(n), "sigma_px": None, "robust_sigma_px": None, "mean_px": None, "outlier_fraction": None}
    centred = error_px - np.median(error_px, axis=0)
    robust = 1.4826 * float(np.median(np.abs(centred)))
    inlier = (np.abs(centred) <= OUTLIER_K * robust).all(axis=1) if robust > 0 else np.ones(n, bool)
    e = error_px[inlier]
    out: dict[str, Any] = {
        "n": int(n), "sigma_px": float(np.sqrt(np.mean((e - e.mean(axis=0)) ** 2))), "robust_sigma_px": robust,
        "mean_px": [float(m) for m in e.mean(axis=0)], "rms_px": float(np.sqrt(np.mean(e ** 2))),
        "outlier_fraction": float(1 - inlier.mean())}
    if gate_px is not None:
        out["gate_px"] = float(np.median(gate_px))
        out["gate_limited"] = bool(OUTLIER_K * robust > out["gate_px"])
    return out


def summarize(errors: Errors, band_edges_m: list[float]) -> dict[str, Any]:
    """The detector's entry of the detector_noise section: overall, per level, per band, per
    (level, band) and per kind of designed point."""
    e = errors.error_px
    which = np.clip(np.digitize(errors.range_m, band_edges_m) - 1, 0, len(band_edges_m) - 2)

    def stats(sel: np.ndarray) -> dict[str, Any]:
        return _stats(e[sel], None if errors.gate_px is None else errors.gate_px[sel])

    n_bands = len(band_edges_m) - 1
    bands = [{"range_m": [float(band_edges_m[b]), float(band_edges_m[b + 1])], **stats(which == b)}
             for b in range(n_bands)]
    levels = sorted(set(errors.level.tolist()))
    return {**stats(np.ones(len(e), bool)), "n_images": int(np.unique(errors.image).size),
            "n_landmarks": errors.n_landmarks, "n_keypoints_detected": errors.n_candidates, "bands": bands,
            "levels": [{"level": int(lv), **({"scale": ORB_SCALE_FACTOR ** lv} if lv >= 0 else {}),
                        **stats(errors.level == lv)} for lv in levels],
            "level_bands": {str(int(lv)): [stats((errors.level == lv) & (which == b)) for b in range(n_bands)]
                            for lv in levels},
            "kinds": {KINDS[k]: stats(errors.kind == k) for k in sorted(set(errors.kind.tolist())) if k >= 0}}


def band_edges(range_m: np.ndarray, edges: list[float] | None = None, n_bands: int = 3) -> list[float]:
    """The bands' edges: the given ones, else n_bands equal-count bands over the observed ranges."""
    if edges is not None and len(edges) >= 2:
        return [float(x) for x in edges]
    if not len(range_m):
        return [0.0, math.inf]
    q = np.quantile(range_m, np.linspace(0, 1, n_bands + 1))
    return [float(x) for x in q]


def measure_detector_noise(camera: Camera, board: BoardSpec, views: list[ImageView], detectors: Iterable[str],
                           band_edges_m: list[float] | None = None, range_kind: str = "euclidean",
                           corner_sigma_px: list[float | None] | None = None, seed: int = 0,
                           progress: Progress | None = None) -> dict[str, Any]:
    """The detector_noise section (detector_noise_model.py) for `detectors` (orb, fast, klt, sift)
    measured on `views` (the calibration's images and poses). band_edges_m: the range bands
    (metres; default: three equal-count bands of the measured landmark ranges); corner_sigma_px:
    the checkerboard corners' sigma in those bands, shown beside; seed: KLT's start offsets."""
    detectors = [d for d in DETECTORS if d in detectors]
    if not views:
        raise ValueError("detector noise needs the calibration images: none were given")
    results: dict[str, Errors] = {}
    for k, det in enumerate(detectors):
        step = (lambda f, k=k: progress((k + f) / len(detectors))) if progress else None
        if det == "klt":
            results[det] = klt_errors(camera, board, views, np.random.default_rng(seed), range_kind, step)
        else:
            results[det] = redetected_errors(det, camera, board, views, range_kind, step)
    all_ranges = np.concatenate([r.range_m for r in results.values()]) if results else np.zeros(0)
    edges = band_edges(all_ranges, band_edges_m)
    return {
        "definition": DEFINITION,
        "evaluation": EVALUATION,
        "range_definition": range_kind,
        "band_edges_m": edges,
        "min_cell_keypoints": MIN_CELL_KEYPOINTS,
        "outlier_k": OUTLIER_K,
        "gate_squares": GATE_SQUARES_CHARUCO if board.type == "charuco" else GATE_SQUARES,
        "n_images": len(views),
        "corner_sigma_px": corner_sigma_px,
        "detectors": {d: {"description": DESCRIPTIONS[d], **summarize(results[d], edges)} for d in detectors},
    }

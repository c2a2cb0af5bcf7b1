"""Coverage of the imager and of the ranges, from detected corners alone (pure numpy, no OpenCV).

- `board_metrics`: ROS camera_calibration's X / Y / size / skew of one detected board, each 0..1;
- `coverage_bars`: how much of each of those ranges a set of images spans (ROS's progress bars);
- `occupancy`: a 2-D histogram of corner positions over the imager;
- `estimate_focal_px`: a focal length from the boards' homographies (Zhang's two constraints per
  view, principal point at the image centre, square pixels), used before any calibration exists;
- `board_pose`: the board's pose from its homography and a pinhole K, and from it the measured
  board distance of each image (with a calibration: from the undistorted corners, so the distances
  are the ones the analysis measures);
- `outside_tag`: the one rule for "this image's distance does not fit its session's range tag";
- `range_clusters`: images grouped by measured distance (gaps), for tag suggestions and splits;
- `suggestions`: plain sentences about what to shoot next.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt

if TYPE_CHECKING:
    from .camera import Camera

__all__ = [
    "band_cm", "board_metrics", "board_pose", "camera_matrix", "count", "coverage_bars", "coverage_report",
    "edge_share", "estimate_focal_px", "homography", "mean_corner_range_m", "median_corner_range_m", "occupancy",
    "outer_quad", "outside_tag", "range_clusters", "span_m", "split_by_edges", "suggestions", "tag_limits_m",
    "thin_thirds",
]

# ROS camera_calibration's ranges: a bar is full when the images span this much of each parameter.
BAR_SPAN = {"x": 0.7, "y": 0.7, "size": 0.4, "skew": 0.5}
BAR_GOOD = 0.6          # below this fraction of a full bar, a suggestion says what to add
THIN_CELL = 0.25        # a third of the imager is thin when it holds < THIN_CELL x its fair share
THIRDS_U = ("left third", "middle third (left to right)", "right third")
THIRDS_V = ("top third", "middle third (top to bottom)", "bottom third")
# A board distance fits its session's tag when it lies within the band widened by TAG_MARGIN of
# each edge's own distance (60-90 cm: 54-99 cm): distances measured before any calibration are
# good to about 10%, and a wrong tag is off by a whole band.
TAG_MARGIN = 0.1


def outer_quad(corners: np.ndarray, ids: np.ndarray, cols: int) -> np.ndarray:
    """The detected grid's outer corners, up-left, up-right, down-right, down-left (4, 2)."""
    r, c = ids // cols, ids % cols
    return np.array([corners[np.argmin(r + c)], corners[np.argmin(r - c)],
                     corners[np.argmax(r + c)], corners[np.argmax(r - c)]])


def board_metrics(corners_px: npt.ArrayLike, ids: npt.ArrayLike, cols: int,
                  image_size_px: Sequence[int]) -> dict[str, Any]:
    """ROS camera_calibration's parameters of one view, each in 0..1: x and y (board centre across
    and down the image, allowing for its size), size (sqrt of its area over the image's) and skew
    (how far the top-left corner's angle is from 90 degrees, doubled, capped at 1)."""
    corners = np.asarray(corners_px, float).reshape(-1, 2)
    ids = np.asarray(ids, int).reshape(-1)
    w, h = image_size_px
    ul, ur, dr, dl = outer_quad(corners, ids, cols)
    a, b = ur - ul, dl - ul
    c, d = dr - ur, dr - dl
    area = abs(a[0] * b[1] - a[1] * b[0]) / 2 + abs(c[0] * d[1] - c[1] * d[0]) / 2
    border = math.sqrt(area)
    mx, my = corners.mean(axis=0)
    px = min(1.0, max(0.0, (mx - border / 2) / max(w - border, 1.0)))
    py = min(1.0, max(0.0, (my - border / 2) / max(h - border, 1.0)))
    size = math.sqrt(area / (w * h))
    u, v = ul - ur, dr - ur   # the angle at the up-right corner, as ROS measures it
    cosang = float(np.dot(u, v) / max(np.linalg.norm(u) * np.linalg.norm(v), 1e-12))
    skew = min(1.0, 2.0 * abs(math.pi / 2 - math.acos(max(-1.0, min(1.0, cosang)))))
    return {"x": px, "y": py, "size": size, "skew": skew}


def coverage_bars(metrics: list[dict[str, Any]]) -> dict[str, Any]:
    """{param: {"lo", "hi", "fill"}}: the span of each parameter over the views and how full its bar
    is (span / BAR_SPAN, capped at 1; like ROS, size counts from 0 so only big boards fill it)."""
    out = {}
    for key, span in BAR_SPAN.items():
        values = [m[key] for m in metrics]
        if not values:
            out[key] = {"lo": None, "hi": None, "fill": 0.0}
            continue
        lo, hi = min(values), max(values)
        fill = (hi - (0.0 if key == "size" else lo)) / span
        out[key] = {"lo": lo, "hi": hi, "fill": min(1.0, fill)}
    return out


def occupancy(points_px: np.ndarray, image_size_px: Sequence[int], nx: int = 12, ny: int = 9) -> dict[str, Any]:
    """Corner counts in an nx x ny grid over the imager: {"nx", "ny", "counts": [row][col], "n"}."""
    w, h = image_size_px
    pts = np.asarray(points_px, float).reshape(-1, 2)
    counts = np.zeros((ny, nx), int)
    if len(pts):
        cx = np.clip(((pts[:, 0] + 0.5) / w * nx).astype(int), 0, nx - 1)
        cy = np.clip(((pts[:, 1] + 0.5) / h * ny).astype(int), 0, ny - 1)
        np.add.at(counts, (cy, cx), 1)
    return {"nx": nx, "ny": ny, "counts": counts.tolist(), "n": int(len(pts)), "image_size_px": [int(w), int(h)]}


# --- homographies and poses ---------------------------------------------------------------

def homography(board_xy: np.ndarray, image_xy: np.ndarray) -> np.ndarray | None:
    """The 3x3 H with image ~ H [X, Y, 1] (normalised DLT), or None with fewer than 4 points."""
    if len(board_xy) < 4:
        return None

    def norm(p: np.ndarray) -> np.ndarray:
        m = p.mean(axis=0)
        s = math.sqrt(2) / max(np.sqrt(((p - m) ** 2).sum(axis=1)).mean(), 1e-12)
        return np.array([[s, 0, -s * m[0]], [0, s, -s * m[1]], [0, 0, 1]])

    ta, tb = norm(board_xy), norm(image_xy)
    a = (ta @ np.c_[board_xy, np.ones(len(board_xy))].T).T
    b = (tb @ np.c_[image_xy, np.ones(len(image_xy))].T).T
    zero = np.zeros_like(a)
    rows = np.empty((2 * len(a), 9))   # per point: [-p, 0, u p] and [0, -p, v p], p = (x, y, 1)
    rows[0::2] = np.c_[-a, zero, b[:, :1] * a]
    rows[1::2] = np.c_[zero, -a, b[:, 1:2] * a]
    # thin SVD: only vt is needed, and the full U (2N x 2N) costs 100x more (0.6 ms vs 0.08 ms
    # single-threaded at 54 corners; 150 ms with OpenBLAS threads contending on a busy 2-core machine)
    _, s, vt = np.linalg.svd(rows, full_matrices=False)
    if s[-2] < 1e-12:
        return None
    hn = vt[-1].reshape(3, 3)
    H = np.linalg.inv(tb) @ hn @ ta
    H_unit: np.ndarray = H / np.linalg.norm(H)
    return H_unit


def _focal_one(H: np.ndarray, shift: np.ndarray, scale: float, w: int) -> float | None:
    g = shift @ H
    g = g / np.linalg.norm(g)
    h1, h2 = g[:, 0], g[:, 1]
    a = np.array([h1[0] * h2[0] + h1[1] * h2[1], h1[0] ** 2 + h1[1] ** 2 - h2[0] ** 2 - h2[1] ** 2])
    b = -np.array([h1[2] * h2[2], h1[2] ** 2 - h2[2] ** 2])
    if float(a @ a) < 1e-12 or np.sqrt(np.mean(b ** 2)) < 1e-4:   # too little perspective
        return None
    inv_f2 = float(a @ b / (a @ a))
    if inv_f2 <= 0:
        return None
    f = scale / math.sqrt(inv_f2)
    return f if 0.2 * w < f < 20 * w else None


def estimate_focal_px(homographies: list[np.ndarray], image_size_px: Sequence[int]) -> float | None:
    """f (px) from Zhang's constraints h1' w h2 = 0 and h1' w h1 = h2' w h2 with w = diag(1/f², 1/f², 1)
    (principal point at the centre, square pixels): the median of the views' own estimates (one view
    with a distant or nearly frontal board is unreliable; the median is not pulled by it). None when
    no view has enough perspective (a frontal board does not constrain f)."""
    w, h = image_size_px
    scale = math.hypot(w, h)
    shift = np.array([[1 / scale, 0, -(w - 1) / 2 / scale], [0, 1 / scale, -(h - 1) / 2 / scale], [0, 0, 1]])
    fs = [f for f in (_focal_one(H, shift, scale, w) for H in homographies) if f is not None]
    return float(np.median(fs)) if fs else None


def board_pose(H: np.ndarray, K: np.ndarray) -> np.ndarray:
    """T_cam_board (4x4) from a board homography and a pinhole K (distortion ignored)."""
    m = np.linalg.inv(K) @ H
    lam = 2.0 / (np.linalg.norm(m[:, 0]) + np.linalg.norm(m[:, 1]))
    if m[2, 2] * lam < 0:   # the board is in front of the camera
        lam = -lam
    r1, r2, t = m[:, 0] * lam, m[:, 1] * lam, m[:, 2] * lam
    u, _, vt = np.linalg.svd(np.c_[r1, r2, np.cross(r1, r2)])
    R = u @ vt
    if np.linalg.det(R) < 0:
        R = u @ np.diag([1, 1, -1]) @ vt
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = R, t
    return T


def mean_corner_range_m(T: np.ndarray, board_pts_m: np.ndarray) -> float:
    """The mean distance camera centre - corner (the analysis' euclidean range)."""
    cam = (T[:3, :3] @ board_pts_m.T).T + T[:3, 3]
    return float(np.linalg.norm(cam, axis=1).mean())


def median_corner_range_m(T: np.ndarray, board_pts_m: np.ndarray) -> float:
    """The median distance camera centre - corner: an image's board distance, as the tag check
    after an analysis takes it (quality_warnings.tag_mismatch_warnings)."""
    cam = (T[:3, :3] @ board_pts_m.T).T + T[:3, 3]
    return float(np.median(np.linalg.norm(cam, axis=1)))


def tag_limits_m(band_m: Sequence[float]) -> tuple[float, float]:
    """The distances (m) an image of a session tagged band_m = (lo, hi) may lie at (TAG_MARGIN)."""
    lo, hi = band_m
    return lo * (1 - TAG_MARGIN), hi * (1 + TAG_MARGIN)


def outside_tag(distance_m: npt.ArrayLike, band_m: Sequence[float]) -> np.ndarray:
    """Which of the board distances (m) do not fit the range tag band_m = (lo, hi) in m."""
    lo, hi = tag_limits_m(band_m)
    d = np.asarray(distance_m, dtype=float)
    return (d < lo) | (d > hi)


def _calibrated_pose(camera: Camera, board_pts_m: np.ndarray, px: np.ndarray) -> np.ndarray | None:
    """The board pose from corners undistorted with the calibrated camera (a Camera)."""
    from .projection_uncertainty import unproject

    xy = unproject(camera, px)[:, :2]
    ok = np.all(np.isfinite(xy), axis=1)
    if ok.sum() < 4:
        return None
    H = homography(board_pts_m[ok, :2], xy[ok])
    return None if H is None else board_pose(H, np.eye(3))


def camera_matrix(fx: float, fy: float, cx: float, cy: float) -> np.ndarray:
    return np.array([[fx, 0, cx], [0, fy, cy], [0, 0, 1.0]])


# --- ranges ------------------------------------------------------------------------------

def range_clusters(distances_m: list[float], min_gap_m: float = 0.1,
                   spacing_factor: float = 2.5) -> list[dict[str, Any]]:
    """Images grouped where the sorted distances jump by more than max(min_gap_m, spacing_factor x the
    mean spacing (max - min) / (n - 1)): [{"lo_m", "hi_m", "indices": [...]}] in increasing distance.
    Evenly spread distances give one group (then split at chosen edges, `split_by_edges`)."""
    d = np.asarray(distances_m, float)
    if not d.size:
        return []
    order = np.argsort(d)
    spacing = (d.max() - d.min()) / max(d.size - 1, 1)
    gap = max(min_gap_m, spacing_factor * spacing)
    groups, current = [], [int(order[0])]
    for prev, nxt in zip(order[:-1], order[1:]):
        if d[nxt] - d[prev] > gap:
            groups.append(current)
            current = []
        current.append(int(nxt))
    groups.append(current)
    return [{"lo_m": float(d[g].min()), "hi_m": float(d[g].max()), "indices": sorted(g)} for g in groups]


def split_by_edges(distances_m: list[float], edges_m: list[float]) -> list[dict[str, Any]]:
    """Images binned by the given edges (metres, increasing); images outside go to the end bins."""
    d = np.asarray(distances_m, float)
    edges = sorted(float(e) for e in edges_m)
    out = []
    bounds = [-math.inf, *edges, math.inf]
    for lo, hi in zip(bounds[:-1], bounds[1:]):
        idx = [int(i) for i in np.nonzero((d >= lo) & (d < hi))[0]]
        if idx:
            out.append({"lo_m": float(d[idx].min()), "hi_m": float(d[idx].max()), "indices": idx})
    return out


def band_cm(lo_m: float, hi_m: float, step_cm: float = 5.0) -> tuple[float, float]:
    """A tag band in whole steps of step_cm that holds [lo_m, hi_m]."""
    lo = math.floor(lo_m * 100 / step_cm) * step_cm
    hi = math.ceil(hi_m * 100 / step_cm) * step_cm
    if hi <= lo:
        hi = lo + step_cm
    return float(max(lo, step_cm if lo <= 0 else lo)), float(hi)


# --- words -------------------------------------------------------------------------------

def count(n: int, noun: str) -> str:
    """1 image, 2 images."""
    return f"{n} {noun}" if n == 1 else f"{n} {noun}s"


def span_m(lo_m: float, hi_m: float) -> str:
    """0.63-0.71 m, or 0.63 m when both ends print the same."""
    lo, hi = f"{lo_m:.2f}", f"{hi_m:.2f}"
    return f"{lo} m" if lo == hi else f"{lo}-{hi} m"


def thin_thirds(occ: dict[str, Any]) -> list[str]:
    """The thirds of the imager (left/middle/right, top/middle/bottom) holding fewer than THIN_CELL
    x their fair share of the corners."""
    counts = np.asarray(occ["counts"], float)
    total = counts.sum()
    if total <= 0:
        return []
    ny, nx = counts.shape
    out = []
    for name, part in zip(THIRDS_U, np.array_split(np.arange(nx), 3)):
        if counts[:, part].sum() < THIN_CELL * total * len(part) / nx:
            out.append(name)
    for name, part in zip(THIRDS_V, np.array_split(np.arange(ny), 3)):
        if counts[part, :].sum() < THIN_CELL * total * len(part) / ny:
            out.append(name)
    return out


def edge_share(occ: dict[str, Any]) -> float:
    """The fraction of the corners in the outer ring of occupancy cells (where distortion is largest)."""
    counts = np.asarray(occ["counts"], float)
    total = counts.sum()
    if total <= 0:
        return 0.0
    inner = counts[1:-1, 1:-1].sum()
    return float((total - inner) / total)


EDGE_SHARE_MIN = 0.5   # x the ring's share of the cells: below it the image edges are thin


def suggestions(where: str, bars: dict[str, Any], occ: dict[str, Any], n_images: int) -> list[str]:
    """Plain sentences for one session (`where`, e.g. "at 90-120 cm"): what to shoot next."""
    out = []
    ny, nx = np.asarray(occ["counts"]).shape
    ring = 1 - (nx - 2) * (ny - 2) / (nx * ny)
    if n_images and edge_share(occ) < EDGE_SHARE_MIN * ring:
        out.append(f"add shots with the board near the image edges and corners {where} "
                   f"(only {edge_share(occ):.0%} of the corners fall in the outer cells, where distortion is largest)")
    for third in thin_thirds(occ):
        out.append(f"add shots with the board in the {third} of the image {where}")
    if n_images and bars["x"]["fill"] < BAR_GOOD:
        out.append(f"move the board further left and right across the image {where}")
    if n_images and bars["y"]["fill"] < BAR_GOOD:
        out.append(f"move the board further up and down in the image {where}")
    if n_images and bars["skew"]["fill"] < BAR_GOOD:
        out.append(f"tilt the board more (up to about 45 degrees, both ways) {where}")
    if n_images and n_images < 10:
        out.append(f"take at least {10 - n_images} more photos {where} (10 or more per range band)")
    return out


# --- one call for the API ------------------------------------------------------------------

def _where(range_cm: Sequence[float] | None) -> str:
    return f"at {range_cm[0]:g}-{range_cm[1]:g} cm" if range_cm else "in this session"


def coverage_report(items: list[dict[str, Any]], camera: dict[str, Any] | None) -> dict[str, Any]:
    """Coverage of a project's detected images, per session.

    items: [{"session": {id, label, range_cm, board}, "image_id", "name", "size_px", "detection"}]
    (detection: Detection.to_dict() or None while pending); camera: {fx, fy, cx, cy, analysis_id} of a
    calibration, or None (the focal length is then estimated from the boards' homographies, principal
    point at the centre). Distances are each image's mean camera-corner range, from its homography
    and that pinhole camera (distortion ignored: a few percent)."""
    from .board import BoardSpec

    sessions: dict[int, dict[str, Any]] = {}
    views = []
    for it in items:
        s = it["session"]
        entry = sessions.setdefault(s["id"], {"session_id": s["id"], "label": s["label"], "range_cm": s["range_cm"],
                                              "images": [], "points": [], "size_px": it["size_px"]})
        det = it["detection"]
        row = {"image_id": it["image_id"], "name": it["name"], "status": "pending" if det is None else
               ("found" if det["found"] else "not_found"), "distance_m": None, "metrics": None}
        entry["images"].append(row)
        if det and det["found"] and len(det["ids"]) >= 4:
            board = BoardSpec.from_dict(s["board"])
            px, ids = np.asarray(det["corners_px"], float), np.asarray(det["ids"], int)
            size = det.get("image_size_px") or it["size_px"]
            row["metrics"] = board_metrics(px, ids, board.cols, size)
            entry["points"].append(px)
            pts = board.object_points_m(ids)
            H = homography(pts[:, :2], px)
            if H is not None:
                views.append((row, H, pts, tuple(size), px))
    sizes = {v[3] for v in views}
    basis = None
    calibrated = None
    if camera:
        from .camera import Camera

        K = camera_matrix(camera["fx"], camera["fy"], camera["cx"], camera["cy"])
        if camera.get("model") and camera.get("image_size_px"):
            calibrated = Camera.from_dict(camera)
        basis = {"source": "calibration", "analysis_id": camera.get("analysis_id"), "f_px": camera["fx"],
                 "text": f"distances use the calibrated camera of analysis #{camera.get('analysis_id')} "
                         f"(its distortion included{'' if calibrated else ': not stored, so ignored'})"}
    elif len(sizes) == 1 and views:
        size = next(iter(sizes))
        f = estimate_focal_px([v[1] for v in views], size)
        if f is not None:
            K = camera_matrix(f, f, (size[0] - 1) / 2, (size[1] - 1) / 2)
            basis = {"source": "estimate", "f_px": f,
                     "text": f"no calibration yet: distances use a focal length of {f:.0f} px estimated from "
                             f"{len(views)} board views (principal point at the centre, no distortion); "
                             "expect about 10% error until the first analysis"}
    if basis is None:
        basis = {"source": None, "f_px": None,
                 "text": "no distances yet: they need a calibration or tilted board views to estimate the focal length"}
    else:
        for row, H, pts, size, px in views:
            same_camera = calibrated is not None and tuple(calibrated.image_size_px) == size
            T = _calibrated_pose(calibrated, pts, px) if same_camera and calibrated is not None else None
            row["distance_m"] = median_corner_range_m(T if T is not None else board_pose(H, K), pts)
    out = []
    for entry in sessions.values():
        metrics = [r["metrics"] for r in entry["images"] if r["metrics"]]
        pts = np.concatenate(entry["points"]) if entry["points"] else np.zeros((0, 2))
        occ = occupancy(pts, entry["size_px"])
        bars = coverage_bars(metrics)
        dist = [(i, r["distance_m"]) for i, r in enumerate(entry["images"]) if r["distance_m"] is not None]
        clusters = []
        for c in range_clusters([d for _, d in dist]):
            idx = [dist[k][0] for k in c["indices"]]
            clusters.append({"lo_m": c["lo_m"], "hi_m": c["hi_m"], "band_cm": list(band_cm(c["lo_m"], c["hi_m"])),
                             "image_ids": [entry["images"][i]["image_id"] for i in idx],
                             "text": f"{count(len(idx), 'image')} {'lies' if len(idx) == 1 else 'lie'} at "
                                     f"{span_m(c['lo_m'], c['hi_m'])}"})
        tag_note = None
        if entry["range_cm"] and dist:
            band_m = (entry["range_cm"][0] / 100, entry["range_cm"][1] / 100)
            outside = [d for (_, d), off in zip(dist, outside_tag([d for _, d in dist], band_m)) if off]
            if outside:
                lo, hi = tag_limits_m(band_m)
                tag_note = (f"{count(len(outside), 'image')} of {len(dist)} measured outside the tag "
                            f"{entry['range_cm'][0]:g}-{entry['range_cm'][1]:g} cm (which allows "
                            f"{lo * 100:.0f}-{hi * 100:.0f} cm), at {span_m(min(outside), max(outside))}: "
                            "check the tag or the board size")
        out.append({"session_id": entry["session_id"], "label": entry["label"], "range_cm": entry["range_cm"],
                    "n_images": len(entry["images"]), "n_found": len(metrics), "bars": bars, "occupancy": occ,
                    "suggestions": suggestions(_where(entry["range_cm"]), bars, occ, len(metrics)) if metrics else [],
                    "clusters": clusters, "tag_note": tag_note,
                    "images": [dict(r) for r in entry["images"]]})
    return {"distance_basis": basis, "sessions": out}

"""The worker tasks of a live capture: one preview frame's detection, and the capture's plan.

Both are short and a user waits for them, so they run on the executor's interactive pool (as
previews do), never in the web process: a frame is decoded and searched with OpenCV, and the
plan calibrates the camera from the kept shots (core/capture_guidance.py).
"""

from __future__ import annotations

import time

from . import outcome
from .channel import Channel

MAX_FRAME_BYTES = 8 * 1024 * 1024   # a preview frame (JPEG) from the browser; a 4K JPEG is ~2 MB


def detect_frame(_channel: Channel, data: bytes, board_dict: dict, camera: dict | None, prev_corners: list | None,
                 hfov_deg: float = 60.0) -> bytes:
    """JSON bytes: the frame's corners, board outline, sharpness and, from `camera` ({fx, fy, cx, cy}
    of a calibration; None: a pinhole of horizontal field of view hfov_deg), the board's distance and
    tilts, and whether it is still (agrees with `prev_corners`, the previous frame's corners)."""
    import cv2
    import numpy as np

    from ...core import capture_guidance as cg
    from ...core.board import BoardSpec
    from ...core.coverage import outer_quad, board_metrics, camera_matrix
    from ...core.detection import decode_image, detect
    from ...core.order_stats import percentile

    started = time.perf_counter()
    board = BoardSpec.from_dict(board_dict)
    try:
        gray = decode_image(data)   # once: the detector and the sharpness read the same pixels
    except ValueError as exc:
        return outcome.encode({"found": False, "reason": str(exc), "image_size_px": None})
    decoded = time.perf_counter()
    det = detect(gray, board, name="frame", method="classic")
    detected = time.perf_counter()
    out = {"found": bool(det.found), "reason": det.reason, "image_size_px": det.image_size_px}

    def answer() -> bytes:   # with where the worker's time went (the page and bench/bench_capture.py show it)
        out["worker_ms"] = {"decode": (decoded - started) * 1e3, "detect": (detected - decoded) * 1e3,
                            "total": (time.perf_counter() - started) * 1e3}
        return outcome.encode(out)

    if not det.found or det.n_corners < 4:
        return answer()
    w, h = det.image_size_px
    K = (camera_matrix(camera["fx"], camera["fy"], camera["cx"], camera["cy"]) if camera
         else cg.guess_camera_matrix((w, h), hfov_deg))
    geometry = cg.view_geometry(det.corners_px, det.ids, board, K) or {}
    x0, y0 = np.floor(det.corners_px.min(axis=0)).astype(int)
    x1, y1 = np.ceil(det.corners_px.max(axis=0)).astype(int) + 1
    patch = gray[max(0, y0):y1, max(0, x0):x1]
    # sharpness: the 90th percentile of the gradient magnitude over the board, in gray levels per px
    # (a sharp black-white edge gives ~100; motion blur of a few px halves it)
    gx = cv2.Sobel(patch, cv2.CV_32F, 1, 0, ksize=3, scale=1 / 8)
    gy = cv2.Sobel(patch, cv2.CV_32F, 0, 1, ksize=3, scale=1 / 8)
    sharpness = percentile(cv2.magnitude(gx, gy), 90) if patch.size else 0.0
    out.update({"corners_px": det.corners_px.tolist(), "ids": det.ids.tolist(),
                "outline_px": outer_quad(det.corners_px, det.ids, board.cols).tolist(),
                "square_px": det.square_px, "sharpness": sharpness,
                "metrics": board_metrics(det.corners_px, det.ids, board.cols, (w, h)),
                "distance_m": geometry.get("distance_m"), "tilt_x_deg": geometry.get("tilt_x_deg"),
                "tilt_y_deg": geometry.get("tilt_y_deg"),
                "distance_basis": (f"the camera of analysis #{camera.get('analysis_id')}" if camera else
                                   f"a {hfov_deg:g} deg field-of-view guess"),
                "still": cg.still(prev_corners, det.corners_px)})
    return answer()


def plan_capture(_channel: Channel, shots: list[dict], bands: list, board_dict: dict, image_size_px: list,
                 target: float, distance_now_m: float | None) -> bytes:
    """JSON bytes of capture_guidance.plan over the kept shots ([{corners_px, ids, distance_m, tilt_x_deg,
    tilt_y_deg}])."""
    import numpy as np

    from ...core import capture_guidance as cg
    from ...core.board import BoardSpec

    board = BoardSpec.from_dict(board_dict)
    kept = [cg.Shot(np.asarray(s["corners_px"], float).reshape(-1, 2), np.asarray(s["ids"], int), float(s["distance_m"]),
                    float(s["tilt_x_deg"]), float(s["tilt_y_deg"]), str(s.get("name", ""))) for s in shots]
    return outcome.encode(cg.plan(kept, bands, board, tuple(image_size_px), target=target,
                                  distance_now_m=distance_now_m))

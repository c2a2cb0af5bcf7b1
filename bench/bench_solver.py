"""Calibration solver benchmark: camsensor's block-sparse LM vs cv2.calibrateCamera (and mrcal).

    python bench/bench_solver.py [--sizes 40,160,640] [--model opencv5] [--seed 0]

Exact synthetic corners of a 7x5 chessboard (35 corners, 30 mm squares) seen by a known
640x480 opencv5 camera from random tilted poses at 0.4-1.2 m. Both solvers start from
their own initial guess and run with their default settings; the final cost
(0.5 * sum |r|^2, px^2) of each is printed to show they reach the same optimum (~0 here).
cv2 at 640 images takes about 2 minutes on a 2-core machine.
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import cv2
import numpy as np

from camsensor.core.calibration import View, calibrate
from camsensor.core.camera import Camera

COLS, ROWS, SQUARE_M = 7, 5, 0.030
TRUE_CAMERA = Camera("opencv5", (640, 480), 520.0, 522.0, 322.0, 241.0,
                     {"k1": -0.25, "k2": 0.08, "p1": 1e-3, "p2": -5e-4, "k3": -0.01})


def cpu_model() -> str:
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def synthetic_views(n_images: int, rng: np.random.Generator) -> list[View]:
    ids = np.arange(COLS * ROWS)
    points_board_m = np.c_[(ids % COLS) * SQUARE_M, (ids // COLS) * SQUARE_M, np.zeros(ids.size)]
    centre_m = points_board_m.mean(axis=0)
    views = []
    while len(views) < n_images:
        range_m = rng.uniform(0.4, 1.2)
        R_cam_board = cv2.Rodrigues(rng.normal(0.0, 0.4, 3))[0]
        offset_m = np.r_[rng.uniform(-0.25, 0.25, 2) * range_m, range_m]
        t_cam_board = offset_m - R_cam_board @ centre_m
        points_cam_m = points_board_m @ R_cam_board.T + t_cam_board
        if np.any(points_cam_m[:, 2] < 0.1):
            continue
        uv = TRUE_CAMERA.project(points_cam_m)
        if np.any(uv < 0) or np.any(uv > np.array(TRUE_CAMERA.image_size_px) - 1):
            continue  # keep only fully visible boards
        views.append(View(f"img{len(views):04d}", points_board_m, uv, ids))
    return views


def opencv_cost(views, K, dist, rvecs, tvecs) -> float:
    total = 0.0
    for view, rvec, tvec in zip(views, rvecs, tvecs):
        uv = cv2.projectPoints(view.object_points_m, rvec, tvec, K, dist)[0][:, 0]
        total += float(np.sum((uv - view.image_points_px) ** 2))
    return 0.5 * total


def run_mrcal(views):  # pragma: no cover - optional dependency
    try:
        import mrcal  # noqa: F401
    except ImportError:
        return None
    return "installed, but no in-process driver here: run mrcal-calibrate-cameras on exported corners"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sizes", default="40,160,640", help="comma-separated image counts")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    sizes = [int(s) for s in args.sizes.split(",") if s.strip()]

    print(f"machine: {os.cpu_count()} CPUs (nproc), {cpu_model()}, {platform.system()} {platform.release()}")
    print(f"numpy {np.__version__}, OpenCV {cv2.__version__}, model opencv5, board {COLS}x{ROWS} "
          f"({COLS * ROWS} corners), exact corners")
    mrcal_note = run_mrcal(None)
    print("mrcal:", mrcal_note or "not installed (python3-mrcal); skipped")
    header = f"{'images':>7} {'ours s':>9} {'cv2 s':>9} {'cv2/ours':>9} {'ours iters':>10} " \
             f"{'ours cost px^2':>15} {'cv2 cost px^2':>15} {'max |dK| px':>11}"
    print(header)
    for n_images in sizes:
        rng = np.random.default_rng(args.seed + n_images)
        views = synthetic_views(n_images, rng)
        size = TRUE_CAMERA.image_size_px

        t0 = time.perf_counter()
        ours = calibrate(views, size, "opencv5")
        t_ours = time.perf_counter() - t0

        # float64, so both solvers see exactly the same corners
        obj = [v.object_points_m.reshape(-1, 1, 3) for v in views]
        img = [v.image_points_px.reshape(-1, 1, 2) for v in views]
        t0 = time.perf_counter()
        _, K, dist, rvecs, tvecs = cv2.calibrateCamera(obj, img, size, None, None)
        t_cv = time.perf_counter() - t0
        cost_cv = opencv_cost(views, K, dist, rvecs, tvecs)
        dK = np.abs(ours.camera.params[:4] - np.array([K[0, 0], K[1, 1], K[0, 2], K[1, 2]])).max()
        print(f"{n_images:>7} {t_ours:>9.3f} {t_cv:>9.3f} {t_cv / t_ours:>9.1f} {ours.iterations:>10} "
              f"{ours.cost:>15.3e} {cost_cv:>15.3e} {dK:>11.2e}", flush=True)


if __name__ == "__main__":
    main()

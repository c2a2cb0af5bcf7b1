"""Detection speed: camsensor's detect() vs the bare OpenCV calls, in one run.

    python bench/bench_detection.py [--repeat N]

Baseline ("bare OpenCV", what the tutorials do): findChessboardCorners (default flags
ADAPTIVE_THRESH | NORMALIZE_IMAGE) + cornerSubPix with winSize (11, 11): a 23x23 window.
Both sides get the same decoded 8-bit gray images; decoding is not timed.
The 12 MP case: native 4000x3000 renders from core/synthetic (render_board_image: the
opencv5 camera's lens at 4000x3000, a 10x7 board of 60 mm squares at 1.0-2.0 m, 1.5 px blur,
2 gray levels of noise; not upscaled photos), our reduced-image path vs
findChessboardCornersSB on the full image, each image once per side, the medians.
"""

import argparse
import os
import time
from pathlib import Path

import cv2
import numpy as np

from camsensor.core.board import BoardSpec
from camsensor.core import charuco, chessboard_search, corner_grid, corner_refinement, grid_checks
from camsensor.core.detection import detect
from camsensor.core.synthetic import SyntheticCamera, default_camera, random_poses, render_board_image
from machine import cpu_model  # noqa: E402  (bench/ is the script folder)

DATA = Path(__file__).resolve().parents[1] / "tests" / "data"
CRITERIA = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 30, 1e-4)


def bare_opencv(image, board):
    ok, corners = cv2.findChessboardCorners(image, (board.cols, board.rows),
                                            flags=cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE)
    if ok:
        corners = cv2.cornerSubPix(image, corners, (11, 11), (-1, -1), CRITERIA)
    return ok, corners


def images_per_s(fns, images, board, repeat):
    """Images per second of each fn, best of `repeat` passes. The passes alternate between the
    functions (a, b, a, b, ...), so a burst of load from other processes hits both alike."""
    best = [float("inf")] * len(fns)
    for _ in range(repeat):                      # best of N: least disturbed by other load
        for k, fn in enumerate(fns):
            t0 = time.perf_counter()
            for im in images:
                fn(im, board)
            best[k] = min(best[k], time.perf_counter() - t0)
    return [len(images) / t for t in best]


# ---------------------------------------------------------------- corner accuracy per refinement

SUBPIX_HALVES = tuple(range(1, 16))     # cv2.cornerSubPix winSize (h, h): a (2h + 1) x (2h + 1) window, 3x3 .. 31x31
SADDLE_FRACTIONS = (0.1, 0.15, 0.2, 0.25, 0.3, 0.35, 0.4)
RATIONAL = cv2.CALIB_FIX_ASPECT_RATIO | cv2.CALIB_RATIONAL_MODEL


def real_sets():
    """(label, image paths, board, calibrateCamera flags): every real set in tests/data. The flags
    follow the sets' reference calibrations (tests/data/README.md)."""
    lr = DATA / "opencv_left_right"
    return [
        ("left 9x6 VGA", sorted(lr.glob("left*.jpg")), BoardSpec.chessboard(9, 6, 25), cv2.CALIB_FIX_ASPECT_RATIO),
        ("right 9x6 VGA", sorted(lr.glob("right*.jpg")), BoardSpec.chessboard(9, 6, 25), cv2.CALIB_FIX_ASPECT_RATIO),
        ("studio 10x7 1080p", sorted((DATA / "pycalib_chessboard_1080p").glob("*.jpg")),
         BoardSpec.chessboard(10, 7, 160), cv2.CALIB_FIX_ASPECT_RATIO),
        ("GoPro ChArUco 720p", sorted((DATA / "pycalib_charuco_gopro_720p").glob("*.jpg")),
         BoardSpec.parse("charuco:18x9:20:15:DICT_4X4_250"), RATIONAL),
    ]


def start_corners(image, board):
    """The unrefined corners every refinement starts from, with their ids: camsensor's located
    grid (classic, else SB; canonical order) for chessboards, OpenCV's ChArUco corners for
    ChArUco. None when not found."""
    if board.type == "charuco":
        best = None
        for legacy in (False, True):
            c, ids, _, _ = charuco.charuco_detector(board, legacy).detectBoard(image)
            if ids is not None and (best is None or len(ids) > len(best[1])):
                best = (c.reshape(-1, 2).astype(np.float64), ids.ravel().astype(int))
        if best is None:
            return None
        order = np.argsort(best[1])
        return best[0][order], best[1][order]
    for grid, _ in chessboard_search.find_chessboards(image, 1.0, board, "auto", []):
        return grid.reshape(-1, 2), np.arange(board.n_corners)
    return None


def refinements(images, board, halves=SUBPIX_HALVES, fractions=SADDLE_FRACTIONS, with_sb=True):
    """{refinement label: [(corners (N, 2), ids (N,)) per image]} on the same images and starts.

    "saddle f": the bare saddle fit (no restart) in one window per image of half-size
    f x the smallest spacing; "SB own": findChessboardCornersSB(EXHAUSTIVE | ACCURACY)'s corners."""
    starts = [start_corners(im, board) for im in images]
    out = {"camsensor": [], "unrefined": starts}
    for im in images:
        det = detect(im, board)
        out["camsensor"].append((det.corners_px, det.ids))
    for h in halves:
        out[f"cornerSubPix {2 * h + 1}x{2 * h + 1}"] = [
            (corner_refinement.subpix_windows(im, c, np.full(len(c), h)), i) for im, (c, i) in zip(images, starts)]
    for f in fractions:
        rows = []
        for im, (c, i) in zip(images, starts):
            spacing = corner_grid.spacing_linf(corner_grid.id_grid(c, i, board)).ravel()[i]
            rows.append((corner_refinement.saddle_refine(im, c, max(2, int(f * spacing[np.isfinite(spacing)].min())))[0], i))
        out[f"saddle {f:g}"] = rows
    if with_sb and board.type == "chessboard":
        rows = []
        for im in images:
            ok, c = cv2.findChessboardCornersSB(im, (board.cols, board.rows), flags=chessboard_search.sb_flags())
            if not ok:
                rows = None
                break
            g = c.reshape(board.rows, board.cols, 2).astype(np.float64)
            rows.append((grid_checks.canonical_grid(im, g, corner_grid.grid_square_px(g)).reshape(-1, 2), np.arange(board.n_corners)))
        if rows:
            out["SB own"] = rows
    return out


def calibration_residuals(views, board, size, flags):
    """cv2.calibrateCamera (an oracle independent of camsensor) on [(corners, ids)]:
    (sigma (2,) px per axis u/v, per-image largest residual norm (n,) px, fx px)."""
    obj = [board.object_points_m(i).astype(np.float32) for _, i in views]
    img = [np.asarray(c, np.float32).reshape(-1, 1, 2) for c, _ in views]
    _, K, dist, rvecs, tvecs = cv2.calibrateCamera(obj, img, size, None, None, flags=flags)
    res = [i.reshape(-1, 2) - cv2.projectPoints(o, r, t, K, dist)[0].reshape(-1, 2)
           for o, i, r, t in zip(obj, img, rvecs, tvecs)]
    return np.concatenate(res).std(axis=0), np.array([np.linalg.norm(r, axis=1).max() for r in res]), K[0, 0]


def accuracy_table(sets=None, **kw):
    """[(set label, refinement label, sigma_u px, sigma_v px, worst image max residual px, worst image name)]."""
    table = []
    for label, paths, board, flags in sets or real_sets():
        images = [cv2.imread(str(p), cv2.IMREAD_GRAYSCALE) for p in paths]
        keep = [k for k, im in enumerate(images) if start_corners(im, board) is not None]
        images, paths = [images[k] for k in keep], [paths[k] for k in keep]
        for name, views in refinements(images, board, **kw).items():
            sigma, worst, _ = calibration_residuals(views, board, images[0].shape[::-1], flags)
            j = int(np.argmax(worst))
            table.append((label, name, float(sigma[0]), float(sigma[1]), float(worst[j]), paths[j].name))
    return table


def print_accuracy_table():
    print("corner accuracy: residual sigma of cv2.calibrateCamera (FIX_ASPECT_RATIO; GoPro + RATIONAL_MODEL) "
          "on the same images and start corners;\ncornerSubPix NxN = winSize ((N-1)/2, (N-1)/2), a full NxN window; "
          "worst = largest residual in any image")
    print(f"{'set':20s} {'refinement':18s} {'sigma_u':>8s} {'sigma_v':>8s} {'worst px':>9s}  image")
    for label, name, su, sv, worst, image in accuracy_table():
        print(f"{label:20s} {name:18s} {su:8.4f} {sv:8.4f} {worst:9.2f}  {image}")


def refinement_ms(images, board, repeat):
    """Per image, on the same findChessboardCorners output: cornerSubPix, winSize (11, 11) (the baseline's
    refinement) vs camsensor's saddle-point refinement, and camsensor's grid checks
    (irregularity, a larger board around the grid, canonical order): best of `repeat` passes."""
    found = []
    for im in images:
        ok, c = cv2.findChessboardCorners(im, (board.cols, board.rows), flags=chessboard_search.classic_flags())
        if ok:
            found.append((im, c, c.reshape(board.rows, board.cols, 2).astype(np.float64)))
    half = {id(im): max(2, int(corner_refinement.SADDLE_WINDOW_FRACTION * corner_grid.spacing_linf(g).min())) for im, _, g in found}

    def subpix():
        for im, c, _ in found:
            cv2.cornerSubPix(im, c.copy(), (11, 11), (-1, -1), CRITERIA)

    def saddle():
        for im, _, g in found:
            corner_refinement.saddle_refine(im, g.reshape(-1, 2), half[id(im)])

    def checks():
        for im, _, g in found:
            sq = corner_grid.grid_square_px(g)
            grid_checks.irregularity(g), grid_checks.grid_extension(im, g, sq), grid_checks.canonical_grid(im, g, sq)

    best = {}
    for _ in range(repeat):
        for name, fn in (("subpix", subpix), ("saddle", saddle), ("checks", checks)):
            t0 = time.perf_counter()
            fn()
            best[name] = min(best.get(name, float("inf")), (time.perf_counter() - t0) / len(found) * 1000)
    return best


def camera_12mp() -> SyntheticCamera:
    """core/synthetic's opencv5 camera (640x480) with the same lens and field of view at 4000x3000."""
    cam, k = default_camera("opencv5"), 4000 / 640
    return SyntheticCamera("opencv5", (4000, 3000), cam.fx * k, cam.fy * k, (cam.cx + 0.5) * k - 0.5,
                           (cam.cy + 0.5) * k - 0.5, dict(cam.distortion))


def native_12mp_images(n: int, seed: int = 0):
    """n native 4000x3000 renders of a 10x7 board (60 mm squares) at 1.0-2.0 m, blurred and noisy."""
    rng = np.random.default_rng(seed)
    board, cam = BoardSpec.chessboard(10, 7, 60), camera_12mp()
    return board, [render_board_image(cam, board, T, rng, blur_px=1.5, image_noise_gray=2.0)
                   for T in random_poses(board, cam, (1.0, 2.0), n, rng)]


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=10)
    parser.add_argument("--no-accuracy", action="store_true", help="timing only")
    args = parser.parse_args()
    cv2.setNumThreads(1)                         # one core per side: comparable, and how a process pool runs it
    print(f"load average {os.getloadavg()[0]:.1f} (other processes share the cores); machine: nproc={os.cpu_count()}, "
          f"cpu={cpu_model()}, OpenCV {cv2.__version__}, cv2 threads=1")
    sets = [
        ("VGA 640x480 (OpenCV left, 9x6)", sorted((DATA / "opencv_left_right").glob("left*.jpg")),
         BoardSpec.chessboard(9, 6, 25)),
        ("1080p (pycalib, 10x7)", sorted((DATA / "pycalib_chessboard_1080p").glob("*.jpg"))[:10],
         BoardSpec.chessboard(10, 7, 160)),
    ]
    print(f"{'images':34s} {'n':>3s} {'bare OpenCV img/s':>18s} {'camsensor img/s':>16s} {'overhead':>9s}")
    for label, paths, board in sets:
        images = [cv2.imread(str(p), cv2.IMREAD_GRAYSCALE) for p in paths]
        bare, ours = images_per_s([lambda im, b: bare_opencv(im, b)[0], lambda im, b: detect(im, b)], images, board,
                                  args.repeat)
        print(f"{label:34s} {len(images):3d} {bare:18.1f} {ours:16.1f} {bare / ours - 1:+9.1%}")
    vga = [cv2.imread(str(p), cv2.IMREAD_GRAYSCALE) for p in sets[0][1]]
    ms = refinement_ms(vga, sets[0][2], args.repeat)
    print(f"per VGA image: cornerSubPix winSize (11, 11) {ms['subpix']:.2f} ms; camsensor saddle-point refinement "
          f"{ms['saddle']:.2f} ms + grid checks {ms['checks']:.2f} ms")

    board, big_images = native_12mp_images(3)
    t_ours, t_sb, found_ours, found_sb = [], [], 0, 0
    for big in big_images:                         # interleaved, once per image and side
        t0 = time.perf_counter()
        det = detect(big, board)
        t_ours.append(time.perf_counter() - t0)
        found_ours += det.found
        t0 = time.perf_counter()
        ok, _ = cv2.findChessboardCornersSB(big, (board.cols, board.rows),
                                            flags=cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY)
        t_sb.append(time.perf_counter() - t0)
        found_sb += bool(ok)
    med_ours, med_sb = float(np.median(t_ours)), float(np.median(t_sb))
    h, w = big_images[0].shape
    print(f"12 MP native renders ({w}x{h}, {len(big_images)} images, medians): full-res SB {med_sb:.2f} s "
          f"(found {found_sb}/{len(big_images)}), camsensor reduced-image path {med_ours:.3f} s "
          f"(found {found_ours}/{len(big_images)}); speedup {med_sb / med_ours:.1f}x; load {os.getloadavg()[0]:.1f}")


    if not args.no_accuracy:
        print_accuracy_table()


if __name__ == "__main__":
    main()

"""Detection speed: camsensor's detect() vs the bare OpenCV calls, in one run.

    python bench/bench_detection.py [--repeat N]

Baseline ("bare OpenCV", what the tutorials do): findChessboardCorners (default flags
ADAPTIVE_THRESH | NORMALIZE_IMAGE) + cornerSubPix with winSize (11, 11): a 23x23 window.
Both sides get the same decoded 8-bit gray images; decoding is not timed.
The 12 MP case: a 1080p photo upscaled (INTER_CUBIC) to 4608x2592, our reduced-image
path vs findChessboardCornersSB on the full image.
"""

import argparse
import os
import time
from pathlib import Path

import cv2
import numpy as np

from camsensor.core.board import BoardSpec
from camsensor.core.detection import detect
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


def residual_sigma_px(corner_sets, board, size):
    """Per-axis residual sigma of cv2.calibrateCamera (FIX_ASPECT_RATIO), an oracle independent of ours."""
    obj = [board.object_points_m().astype(np.float32)] * len(corner_sets)
    img = [np.asarray(c, np.float32).reshape(-1, 1, 2) for c in corner_sets]
    _, K, dist, rvecs, tvecs = cv2.calibrateCamera(obj, img, size, None, None, flags=cv2.CALIB_FIX_ASPECT_RATIO)
    res = np.concatenate([i.reshape(-1, 2) - cv2.projectPoints(o, r, t, K, dist)[0].reshape(-1, 2)
                          for o, i, r, t in zip(obj, img, rvecs, tvecs)])
    return res.std(axis=0), K[0, 0]


def accuracy(paths, board):
    """The same images through both detectors, calibrated by OpenCV: lower residual sigma = better corners."""
    images = [cv2.imread(str(p), cv2.IMREAD_GRAYSCALE) for p in paths]
    ours = [detect(im, board) for im in images]
    bare = [bare_opencv(im, board) for im in images]
    both = [i for i in range(len(images)) if ours[i].found and bare[i][0]]
    size = images[0].shape[::-1]
    (su_b, sv_b), fx_b = residual_sigma_px([bare[i][1] for i in both], board, size)
    (su_o, sv_o), fx_o = residual_sigma_px([ours[i].corners_px for i in both], board, size)
    print(f"accuracy on {len(both)} VGA images (cv2.calibrateCamera, FIX_ASPECT_RATIO): residual sigma u/v "
          f"bare OpenCV {su_b:.3f}/{sv_b:.3f} px (fx {fx_b:.2f}), camsensor {su_o:.3f}/{sv_o:.3f} px (fx {fx_o:.2f})")


def refinement_ms(images, board, repeat):
    """Per image, on the same findChessboardCorners output: cornerSubPix, winSize (11, 11) (the baseline's
    refinement) vs camsensor's saddle-point refinement, and camsensor's grid checks
    (irregularity, a larger board around the grid, canonical order): best of `repeat` passes."""
    from camsensor.core import detection as D

    found = []
    for im in images:
        ok, c = cv2.findChessboardCorners(im, (board.cols, board.rows), flags=D._CLASSIC_FLAGS)
        if ok:
            found.append((im, c, c.reshape(board.rows, board.cols, 2).astype(np.float64)))
    half = {id(im): max(2, int(D.SADDLE_WINDOW_FRACTION * D._spacing_linf(g).min())) for im, _, g in found}

    def subpix():
        for im, c, _ in found:
            cv2.cornerSubPix(im, c.copy(), (11, 11), (-1, -1), CRITERIA)

    def saddle():
        for im, _, g in found:
            D._saddle_refine(im, g.reshape(-1, 2), half[id(im)])

    def checks():
        for im, _, g in found:
            sq = D._square_px(g)
            D._irregularity(g), D._grid_extension(im, g, sq), D._canonical_grid(im, g, sq)

    best = {}
    for _ in range(repeat):
        for name, fn in (("subpix", subpix), ("saddle", saddle), ("checks", checks)):
            t0 = time.perf_counter()
            fn()
            best[name] = min(best.get(name, float("inf")), (time.perf_counter() - t0) / len(found) * 1000)
    return best


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=10)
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
    accuracy(sets[0][1], sets[0][2])

    board = BoardSpec.chessboard(10, 7, 160)
    small = cv2.imread(str(sorted((DATA / "pycalib_chessboard_1080p").glob("*.jpg"))[0]), cv2.IMREAD_GRAYSCALE)
    big = cv2.resize(small, None, fx=2.4, fy=2.4, interpolation=cv2.INTER_CUBIC)
    t0 = time.perf_counter()
    det = detect(big, board)
    t_ours = time.perf_counter() - t0
    t0 = time.perf_counter()
    ok, _ = cv2.findChessboardCornersSB(big, (10, 7), flags=cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY)
    t_sb = time.perf_counter() - t0
    mp = big.size / 1e6
    print(f"12 MP ({big.shape[1]}x{big.shape[0]}, {mp:.1f} MP): full-res SB {t_sb:.2f} s (found={ok}), "
          f"camsensor reduced-image path {t_ours:.3f} s (found={det.found}, {det.detector}); "
          f"speedup {t_sb / t_ours:.1f}x")


if __name__ == "__main__":
    main()

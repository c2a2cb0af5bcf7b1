"""Detection speed: camsensor's detect() against the bare OpenCV calls, whole process against
whole process, interleaved.

    python bench/bench_detection.py [--rounds N] [--no-large]

VGA sets: OpenCV's 13 left and 13 right images (9x6) and 25 rendered toolbox-like images
(core/synthetic: a 12x13 board of 30 mm squares, 640x480, Bouguet's example camera, blur
1.2-2 px, gamma 2.2, noise 2-3 gray levels, five with the board's top row of squares touching
the image edge). Each side is its own process that imports what it needs, reads the images
and finds the board in each: "classic + cornerSubPix" = findChessboardCorners (ADAPTIVE_THRESH |
NORMALIZE_IMAGE) + cornerSubPix winSize (11, 11), what the tutorials do; "SB" =
findChessboardCornersSB (EXHAUSTIVE | ACCURACY). The figure is each process's CPU time (user +
system, from the OS), the median over --rounds rounds in which the sides take turns in a
rotating order; the ratio is camsensor / classic + cornerSubPix. One OpenCV thread per side.
camsensor's modules are byte-compiled first, as an install compiles them: from a source checkout
run with PYTHONDONTWRITEBYTECODE=1 every process would otherwise compile them again (about 60 ms
of CPU per process, which OpenCV and numpy, installed with their byte code, never pay).

12-16 MP: native renders (the opencv5 camera's lens at 4000x3000 and 4608x3456, a 10x7 board
of 60 mm squares at 1.0-2.0 m, 1.5 px blur, 2 gray levels of noise), in one process, each image
once per side in turn: camsensor (reduced-image search, full-resolution refinement), classic +
cornerSubPix and SB on the full image; CPU seconds per image, medians.
"""

from __future__ import annotations

import argparse
import compileall
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from machine import cpu_model, reference_loop_s  # noqa: E402  (bench/ is the script folder)

DATA = Path(__file__).resolve().parents[1] / "tests" / "data"
CRITERIA = (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 30, 1e-4)
SIDES = ("camsensor", "classic + cornerSubPix", "SB")
# Bouguet's Camera Calibration Toolbox example calibration (640x480): fc, cc, kc
TOOLBOX_CAMERA = dict(model="opencv5", image_size_px=(640, 480), fx=657.3, fy=657.7, cx=302.7, cy=242.3,
                      distortion={"k1": -0.256, "k2": 0.128, "p1": -0.0002, "p2": 0.00003, "k3": 0.0})


def run_side(side: str, paths: list[str], cols: int, rows: int) -> dict:
    """One side over the images, in this process (what the child process runs)."""
    cv2.setNumThreads(1)
    if side == "camsensor":
        from camsensor.core.board import BoardSpec
        from camsensor.core.detection import detect

        board = BoardSpec.chessboard(cols, rows, 25)
        find = lambda im: detect(im, board).found  # noqa: E731
    elif side == "SB":
        find = lambda im: cv2.findChessboardCornersSB(  # noqa: E731
            im, (cols, rows), flags=cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY)[0]
    else:
        def find(im):
            ok, corners = cv2.findChessboardCorners(im, (cols, rows),
                                                    flags=cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE)
            if ok:
                cv2.cornerSubPix(im, corners, (11, 11), (-1, -1), CRITERIA)
            return ok
    t0 = time.process_time()
    found = [bool(find(cv2.imread(p, cv2.IMREAD_GRAYSCALE))) for p in paths]
    return {"found": found, "loop_cpu_s": time.process_time() - t0}


def whole_process(side: str, paths: list[Path], cols: int, rows: int) -> tuple[float, dict]:
    """(CPU seconds of a child process running `side`, its report)."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    out = subprocess.run([sys.executable, __file__, "--side", side, "--size", f"{cols}x{rows}", *map(str, paths)],
                         capture_output=True, text=True, check=True, env={**os.environ, "OMP_NUM_THREADS": "1"})
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return cpu, json.loads(out.stdout.strip().splitlines()[-1])


def toolbox_like_images(folder: Path, n: int = 25, seed: int = 0) -> list[Path]:
    """n rendered 640x480 PNGs of a 12x13 board (30 mm squares) like the toolbox's example set."""
    from camsensor.core import synthetic as syn
    from camsensor.core.board import BoardSpec

    board, cam = BoardSpec.chessboard(12, 13, 30), syn.SyntheticCamera(**TOOLBOX_CAMERA)
    rng = np.random.default_rng(seed)
    paths = []
    for k, T in enumerate(syn.random_poses(board, cam, (0.45, 0.95), n, rng, max_tilt_deg=40, margin_px=2)):
        if k % 5 == 4:                       # the board's top row of squares touching the image edge
            T = syn.pose_at_border(cam, board, T, ("top",), 0.0)
        img = syn.render_board_image(cam, board, T, rng, blur_px=rng.uniform(1.2, 2.0),
                                     image_noise_gray=rng.uniform(2.0, 3.0), gamma=2.2)
        paths.append(folder / f"toolbox_{k:02d}.png")
        cv2.imwrite(str(paths[-1]), img)
    return paths


def byte_compile_camsensor() -> None:
    """Write the byte code of camsensor's modules (what `pip install` does), so that each side's
    process imports compiled modules as an installed package would."""
    import camsensor

    compileall.compile_dir(Path(camsensor.__file__).parent, quiet=1)


def vga_table(rounds: int):
    with tempfile.TemporaryDirectory() as tmp:
        sets = [("OpenCV left 9x6", sorted((DATA / "opencv_left_right").glob("left*.jpg")), 9, 6),
                ("OpenCV right 9x6", sorted((DATA / "opencv_left_right").glob("right*.jpg")), 9, 6),
                ("toolbox-like 12x13 (rendered)", toolbox_like_images(Path(tmp)), 12, 13)]
        print(f"\nVGA sets, whole process CPU s (median of {rounds} rounds, sides in rotating order), boards found")
        print(f"{'set':30s} {'n':>3s} " + " ".join(f"{s:>24s}" for s in SIDES) + f" {'camsensor / classic':>20s}")
        for label, paths, cols, rows in sets:
            cpu = {s: [] for s in SIDES}
            found = {}
            for r in range(rounds):
                order = SIDES[r % 3:] + SIDES[:r % 3]
                for side in order:
                    t, report = whole_process(side, paths, cols, rows)
                    cpu[side].append(t)
                    found[side] = report["found"]
            med = {s: float(np.median(v)) for s, v in cpu.items()}
            missed = sum(1 for a, b in zip(found["camsensor"], found["SB"]) if b and not a)
            cells = " ".join(f"{med[s]:7.2f} s ({sum(found[s]):2d}/{len(paths)} found)" for s in SIDES)
            print(f"{label:30s} {len(paths):3d} {cells} {med['camsensor'] / med['classic + cornerSubPix']:19.2f}x"
                  f"  (boards SB finds that camsensor misses: {missed})")


def camera_for(size):
    """core/synthetic's opencv5 camera (640x480) with the same lens and field of view at `size` (4:3)."""
    from camsensor.core.synthetic import SyntheticCamera, default_camera

    cam, k = default_camera("opencv5"), size[0] / 640
    return SyntheticCamera("opencv5", size, cam.fx * k, cam.fy * k, (cam.cx + 0.5) * k - 0.5, (cam.cy + 0.5) * k - 0.5,
                           dict(cam.distortion))


def native_12mp_images(n: int, seed: int = 0, size=(4000, 3000)):
    """n native renders (default 4000x3000) of a 10x7 board (60 mm squares) at 1.0-2.0 m, blurred and noisy."""
    from camsensor.core.board import BoardSpec
    from camsensor.core.synthetic import random_poses, render_board_image

    rng = np.random.default_rng(seed)
    board, cam = BoardSpec.chessboard(10, 7, 60), camera_for(size)
    return board, [render_board_image(cam, board, T, rng, blur_px=1.5, image_noise_gray=2.0)
                   for T in random_poses(board, cam, (1.0, 2.0), n, rng)]


def large_table(n_per_size: int = 2):
    from camsensor.core.detection import detect

    cv2.setNumThreads(1)
    print(f"\n12-16 MP native renders ({n_per_size} per size), CPU s per image (medians), each image once per side in turn")
    for size in ((4000, 3000), (4608, 3456)):
        board, images = native_12mp_images(n_per_size, size=size)
        t = {s: [] for s in SIDES}
        found = dict.fromkeys(SIDES, 0)
        for im in images:
            for side in SIDES:
                t0 = time.process_time()
                if side == "camsensor":
                    ok = detect(im, board).found
                elif side == "SB":
                    ok = cv2.findChessboardCornersSB(im, (board.cols, board.rows),
                                                     flags=cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY)[0]
                else:
                    ok, c = cv2.findChessboardCorners(im, (board.cols, board.rows),
                                                      flags=cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE)
                    if ok:
                        cv2.cornerSubPix(im, c, (11, 11), (-1, -1), CRITERIA)
                t[side].append(time.process_time() - t0)
                found[side] += bool(ok)
        med = {s: float(np.median(v)) for s, v in t.items()}
        print(f"  {size[0]}x{size[1]} ({size[0] * size[1] / 1e6:.1f} MP): "
              + ", ".join(f"{s} {med[s]:.2f} s ({found[s]}/{len(images)})" for s in SIDES)
              + f"; time of classic + cornerSubPix / camsensor {med['classic + cornerSubPix'] / med['camsensor']:.2f}, "
                f"of SB / camsensor {med['SB'] / med['camsensor']:.0f}")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--no-large", action="store_true", help="skip the 12-16 MP renders")
    parser.add_argument("--side", help=argparse.SUPPRESS)
    parser.add_argument("--size", help=argparse.SUPPRESS)
    parser.add_argument("paths", nargs="*", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.side:                                 # a child process: one side over the images
        cols, rows = map(int, args.size.split("x"))
        print(json.dumps(run_side(args.side, args.paths, cols, rows)))
        return
    print(f"load average {os.getloadavg()[0]:.1f} (other processes share the cores); machine: nproc={os.cpu_count()}, "
          f"cpu={cpu_model()}, OpenCV {cv2.__version__}, one OpenCV thread per side; reference loop "
          f"{reference_loop_s():.2f} s")
    byte_compile_camsensor()
    vga_table(args.rounds)
    if not args.no_large:
        large_table()
    print(f"\nload average at the end {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()

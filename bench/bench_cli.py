"""Whole process against whole process: `camsensor analyze --corners` (full statistics) vs a plain
OpenCV script, cv2.calibrateCameraExtended and mrcal-calibrate-cameras on the same corners.

    python bench/bench_cli.py [--sizes 39,405,1281] [--rounds 3] [--big-rounds N] [--board 9x6|10x7]
                              [--image vga|12mp] [--noise-px 0.2] [--ext-timeout 60]
                              [--ext-sizes 39,159,405] [--mrcal-sizes 39,159,405,1281]
                              [--no-folds0] [--no-mrcal]

Corners: core/synthetic's known opencv5 camera (640x480, or the same lens at 4000x3000 with
--image 12mp), a chessboard (9x6 or 10x7 inner corners, 25 mm squares) at realistic poses
(random_poses: tilts up to 30 degrees, roll 15, the whole board inside the image) in three
tagged sessions 50-80, 80-110 and 110-140 cm, plus N(0, 0.2 px) per axis. One corners JSON
(the CLI's schema) and one mrcal corners.vnl per size.

Sides, each a fresh process timed from start to exit (wall clock; its CPU time, user + system
of it and its children, and the peak RSS of the largest of them, from wait4, are printed
beside), run interleaved: every round
runs every side once in turn, so a burst of load on the shared machine hits all alike; the
median per side over --rounds rounds is printed (--big-rounds at 1281 images and more: the big
sizes once each, say), and the load average before every size.
- camsensor: `python -m camsensor.cli analyze --corners F --out m.json --quiet`: the default
  analysis (calibration with std, residuals, every group's tests, the image bootstrap with 999
  resamples, 5-fold cross-validation by image, the sensor model). It runs the cross-validation
  in a forked copy of itself beside the statistics (both cores); OpenCV's calibrateCamera also
  runs on both (its CPU time exceeds its wall time).
- folds0: the same with --folds 0 (no cross-validation): what the cross-validation costs.
- opencv: `python -c`: import cv2, numpy and json, read the same corners JSON, cv2.calibrateCamera,
  print the RMS.
- opencv-ext: the same with cv2.calibrateCameraExtended (the intrinsics' std, as camsensor gives);
  cubic in the images: run at --ext-sizes only, and when its first run exceeds --ext-timeout
  seconds that size is skipped.
- mrcal: `mrcal-calibrate-cameras --corners-cache corners.vnl --lensmodel LENSMODEL_OPENCV5` (the
  same 5-coefficient model as camsensor's default opencv5; mrcal also fits the board warp and
  rejects outliers), the Debian python3; at --mrcal-sizes only.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "backend"))

from camsensor.core.board import BoardSpec  # noqa: E402
from camsensor.core.synthetic import SyntheticCamera, default_camera, project_corners, random_poses  # noqa: E402
from machine import cpu_model, reference_loop_s  # noqa: E402  (bench/ is the script folder)

BANDS_M = ((0.5, 0.8), (0.8, 1.1), (1.1, 1.4))
SQUARE_MM = 25.0

OPENCV_SCRIPT = r"""
import json, sys
import cv2, numpy as np
doc = json.load(open(sys.argv[1]))
b = doc["board"]; cols, s = b["cols"], b["square_mm"] / 1000.0
obj, img = [], []
for im in doc["images"]:
    ids = np.asarray(im["ids"])
    obj.append(np.c_[(ids % cols) * s, (ids // cols) * s, np.zeros(ids.size)].reshape(-1, 1, 3))
    img.append(np.asarray(im["corners_px"], dtype=np.float64).reshape(-1, 1, 2))
size = tuple(doc["image_size_px"])
if sys.argv[2] == "extended":
    out = cv2.calibrateCameraExtended(obj, img, size, None, None)
else:
    out = cv2.calibrateCamera(obj, img, size, None, None)
print("rms", out[0], "K", out[1].ravel().tolist())
"""


def camera_for(image: str) -> SyntheticCamera:
    cam = default_camera("opencv5")
    if image == "vga":
        return cam
    k = 4000 / 640                      # the same lens and field of view at 4000 x 3000
    return SyntheticCamera("opencv5", (4000, 3000), cam.fx * k, cam.fy * k, (cam.cx + 0.5) * k - 0.5,
                           (cam.cy + 0.5) * k - 0.5, dict(cam.distortion))


def noisy_images(n: int, board: BoardSpec, cam: SyntheticCamera, noise_px: float, rng) -> list[dict]:
    """n images in 3 tagged sessions (BANDS_M): {"name", "session", "uv" (N, 2) noisy px, "ids"}."""
    images = []
    for b, band in enumerate(BANDS_M):
        k = n // 3 + (1 if b < n % 3 else 0)
        label = f"{round(band[0] * 100)}-{round(band[1] * 100)}cm"
        for T in random_poses(board, cam, band, k, rng):
            uv, ids, _ = project_corners(cam, board, T)
            images.append({"name": f"img{len(images):05d}.png", "session": label,
                           "uv": uv + rng.normal(0.0, noise_px, uv.shape), "ids": ids})
    return images


def write_corners(n: int, board: BoardSpec, cam: SyntheticCamera, noise_px: float, rng, folder: Path):
    """The corners JSON (3 tagged sessions) and mrcal's corners.vnl for the same noisy corners."""
    images, vnl = [], ["# filename x y level"]
    for im in noisy_images(n, board, cam, noise_px, rng):
        name, uv, ids = im["name"], im["uv"], im["ids"]
        images.append({"name": name, "session": im["session"], "corners_px": uv.tolist(), "ids": ids.tolist()})
        vnl += [f"{name} {u:.17g} {v:.17g} 0" for u, v in uv[np.argsort(ids)]]   # row by row, x fastest
    corners = folder / f"corners_{n}.json"
    corners.write_text(json.dumps({"image_size_px": list(cam.image_size_px), "board": board.to_dict(),
                                   "images": images}))
    (folder / f"mrcal_{n}").mkdir()
    (folder / f"mrcal_{n}" / "corners.vnl").write_text("\n".join(vnl) + "\n")
    return corners


def timed(cmd, env, cwd, timeout_s) -> tuple[float, float, float]:
    """(wall seconds, CPU seconds: user + system of the process and every child it waited for,
    peak RSS in MiB of the largest of them)."""
    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
        t0 = time.perf_counter()
        proc = subprocess.Popen(cmd, env=env, cwd=cwd, stdout=out, stderr=err)
        deadline = t0 + timeout_s
        while True:
            pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
            if pid:
                break
            if time.perf_counter() > deadline:
                proc.kill()
                os.wait4(proc.pid, 0)
                raise subprocess.TimeoutExpired(cmd, timeout_s)
            time.sleep(0.002)
        seconds = time.perf_counter() - t0
        proc.returncode = os.waitstatus_to_exitcode(status)
        if proc.returncode != 0:
            out.seek(0)
            err.seek(0)
            text = (err.read() or out.read()).decode(errors="replace")
            raise RuntimeError(f"{cmd[0]} {' '.join(cmd[1:4])} ... failed: {text[-500:]}")
    return seconds, usage.ru_utime + usage.ru_stime, usage.ru_maxrss / 1024.0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sizes", default="39,405,1281")
    parser.add_argument("--rounds", type=int, default=3, help="interleaved rounds; medians are printed")
    parser.add_argument("--big-rounds", type=int, default=0,
                        help="rounds at 1281 images and more (default: --rounds); every side still runs as often")
    parser.add_argument("--board", default="9x6", choices=("9x6", "10x7"))
    parser.add_argument("--image", default="vga", choices=("vga", "12mp"))
    parser.add_argument("--noise-px", type=float, default=0.2)
    parser.add_argument("--ext-timeout", type=float, default=60.0,
                        help="calibrateCameraExtended: skip a size whose first run takes longer (s)")
    parser.add_argument("--ext-sizes", default="39,159,405",
                        help="image counts to run calibrateCameraExtended at (cubic: over 15 min at 1281)")
    parser.add_argument("--mrcal-sizes", default="39,159,405,1281", help="image counts to run mrcal at")
    parser.add_argument("--no-folds0", action="store_true", help="leave the --folds 0 side out")
    parser.add_argument("--no-mrcal", action="store_true")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    sizes = [int(s) for s in args.sizes.split(",") if s.strip()]
    ext_sizes = {int(s) for s in args.ext_sizes.split(",") if s.strip()}
    mrcal_sizes = {int(s) for s in args.mrcal_sizes.split(",") if s.strip()}
    cols, rows = (int(v) for v in args.board.split("x"))
    board = BoardSpec.chessboard(cols, rows, SQUARE_MM)
    cam = camera_for(args.image)
    mrcal = None if args.no_mrcal else shutil.which("mrcal-calibrate-cameras")
    import cv2

    print(f"machine: {os.cpu_count()} CPUs (nproc), {cpu_model()}, {platform.system()} {platform.release()}; "
          f"Python {platform.python_version()}, numpy {np.__version__}, OpenCV {cv2.__version__}; "
          f"mrcal: {mrcal or 'not run'}; reference loop {reference_loop_s():.2f} s (machine.py: about 0.4 s on a quiet host)")
    print(f"corners: board {cols}x{rows} ({cols * rows} corners), {cam.image_size_px[0]}x{cam.image_size_px[1]} "
          f"opencv5 camera, noise {args.noise_px:g} px per axis, 3 tagged sessions; whole processes, "
          f"{args.rounds} interleaved rounds (at 1281 images and more {args.big_rounds or args.rounds}), medians")
    py_env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH",)}
    ours_env = dict(py_env, PYTHONPATH=str(ROOT / "backend"))
    mrcal_env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    mrcal_env["PATH"] = "/usr/bin:/bin:" + mrcal_env.get("PATH", "")   # Debian's python3, where mrcal lives
    # camsensor's bytecode compiled once, as an installed package has it (pip compiles on install):
    # with PYTHONDONTWRITEBYTECODE set and no __pycache__, every run would compile its ~40 modules
    # again (~0.09 s), which no user pays
    subprocess.run([sys.executable, "-m", "compileall", "-q", str(ROOT / "backend" / "camsensor")], check=True)
    results = []
    with tempfile.TemporaryDirectory(prefix="camsensor-bench-cli-") as tmp:
        folder = Path(tmp)
        for n in sizes:
            corners = write_corners(n, board, cam, args.noise_px, np.random.default_rng(args.seed + n), folder)
            mdir = folder / f"mrcal_{n}"
            focal = 0.5 * (cam.fx + cam.fy) * 1.05   # a rough guess, as a user would give
            ours = [sys.executable, "-m", "camsensor.cli", "analyze", "--corners", str(corners),
                    "--out", str(folder / "m.json"), "--quiet"]
            sides = {"camsensor": ours, "opencv": [sys.executable, "-c", OPENCV_SCRIPT, str(corners), "plain"]}
            if not args.no_folds0:
                sides["folds0"] = ours + ["--folds", "0"]
            if n in ext_sizes:
                sides["opencv-ext"] = [sys.executable, "-c", OPENCV_SCRIPT, str(corners), "extended"]
            if mrcal and n in mrcal_sizes:
                sides["mrcal"] = [mrcal, "--corners-cache", str(mdir / "corners.vnl"), "--lensmodel",
                                  "LENSMODEL_OPENCV5", "--focal", f"{focal:.0f}", "--imagersize",
                                  str(cam.image_size_px[0]), str(cam.image_size_px[1]),
                                  "--object-spacing", str(SQUARE_MM / 1000), "--object-width-n", str(cols),
                                  "--object-height-n", str(rows), "--outdir", str(mdir), "img*.png"]
            env = {"camsensor": ours_env, "folds0": ours_env, "opencv": py_env, "opencv-ext": py_env,
                   "mrcal": mrcal_env}
            times: dict[str, list[float]] = {k: [] for k in sides}
            cpu: dict[str, list[float]] = {k: [] for k in sides}
            rss: dict[str, list[float]] = {k: [] for k in sides}
            skipped: dict[str, str] = {}
            rounds = args.big_rounds if n >= 1281 and args.big_rounds > 0 else args.rounds
            print(f"\n{n} images ({n * cols * rows} corners), {rounds} rounds; load average {os.getloadavg()[0]:.2f}",
                  flush=True)
            for r in range(rounds):
                for side, cmd in sides.items():
                    if side in skipped:
                        continue
                    timeout = args.ext_timeout if side == "opencv-ext" else 3600
                    try:
                        wall_s, cpu_s, rss_mib = timed(cmd, env[side], folder if side != "mrcal" else mdir, timeout)
                        times[side].append(wall_s)
                        cpu[side].append(cpu_s)
                        rss[side].append(rss_mib)
                    except subprocess.TimeoutExpired:
                        skipped[side] = f"over {timeout:.0f} s"
                print(f"  round {r + 1}: " + ", ".join(f"{k} {v[-1]:.2f} s" for k, v in times.items() if v
                                                       and k not in skipped) + f"; load {os.getloadavg()[0]:.2f}",
                      flush=True)
            live = [k for k in sides if times[k] and k not in skipped]
            med = {k: statistics.median(times[k]) for k in live}
            med_cpu = {k: statistics.median(cpu[k]) for k in live}
            med_rss = {k: statistics.median(rss[k]) for k in live}
            results.append((n, med, med_cpu, med_rss, skipped))
            print("  CPU (user + system, median): " + ", ".join(f"{k} {v:.2f} s" for k, v in med_cpu.items()))
            print("  peak RSS (largest process, median): " + ", ".join(f"{k} {v:.0f} MiB" for k, v in med_rss.items()))
            for side, why in skipped.items():
                print(f"  {side}: skipped at {n} images ({why} on its first run)")

    print(f"\nmedians and ratios, load average at the end {os.getloadavg()[0]:.2f}, reference loop {reference_loop_s():.2f} s")
    print(f"{'images':>7} {'camsensor':>10} {'opencv':>8} {'wall ours/cv':>13} {'CPU ours/cv':>12} {'RSS ours/cv':>12}"
          f" {'CV share':>9} {'cv-ext':>9} {'ext/ours':>9} {'mrcal':>8} {'mrcal/ours':>10}")
    for n, med, med_cpu, med_rss, skipped in results:
        ours = med["camsensor"]

        def cell(key, width, ratio, med=med, skipped=skipped, ours=ours):
            if key not in med:
                return f" {'skip' if key in skipped else '-':>{width}} {'-':>{len(ratio)}}"
            return f" {med[key]:>{width}.2f} {med[key] / ours:>{len(ratio) - 1}.1f}x"
        share = f"{1.0 - med['folds0'] / ours:>8.0%}" if "folds0" in med else f"{'-':>8}"
        print(f"{n:>7} {ours:>10.2f} {med['opencv']:>8.2f} {ours / med['opencv']:>12.2f}x"
              f" {med_cpu['camsensor'] / med_cpu['opencv']:>11.2f}x {med_rss['camsensor'] / med_rss['opencv']:>11.2f}x"
              f" {share}" + cell("opencv-ext", 9, "ext/ours!") + cell("mrcal", 8, "mrcal/ours!"))
    by_n = {n: med_cpu for n, _, med_cpu, _, _ in results}
    if all(k in by_n for k in (39, 405, 1281, 5000)):
        small = (by_n[405]["camsensor"] - by_n[39]["camsensor"]) / (405 - 39)
        large = (by_n[5000]["camsensor"] - by_n[1281]["camsensor"]) / (5000 - 1281)
        print(f"marginal CPU per image: {1e3 * small:.2f} ms from 39 to 405 images, {1e3 * large:.2f} ms from 1281 "
              f"to 5000: {large / small:.2f}x (goal <= 1.2x)")
    print("ours/cv: camsensor's whole process / the plain OpenCV script's, wall and CPU (user + system of the\n"
          "process tree), peak RSS of the largest process (lower is better; goals: <= 1.3 at 39 images, <= 0.8 at\n"
          "405 and above; RSS <= 1.5 at 1281 and 5000). CV share: 1 - (camsensor --folds 0) / camsensor, wall: what\n"
          "the cross-validation costs (goal <= 15% at 405 and 1281). ext/ours, mrcal/ours: the baseline's /\n"
          "camsensor's wall time. skip: over --ext-timeout.")


if __name__ == "__main__":
    main()

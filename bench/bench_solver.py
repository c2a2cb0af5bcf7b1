"""Calibration solver benchmark: camsensor's block-sparse LM vs cv2.calibrateCamera (OpenCV 5
in-process, OpenCV 4.x in a side venv) and mrcal-calibrate-cameras, on the same noisy corners.

    python bench/bench_solver.py [--sizes 39,160,640] [--noise-px 0.2] [--repeats 5] [--seed 0]
                                 [--cv4 auto|off|PYTHON] [--mrcal-sizes 640] [--timeout 900]

Synthetic corners of a 7x5 chessboard (35 corners, 30 mm squares) seen by a known 640x480
opencv5 camera from random tilted poses at 0.4-1.2 m, plus N(0, noise_px^2) per axis (0.2 px
by default, as real detections; exact corners, --noise-px 0, flatter the solvers' stopping
rules). Every solver starts from its own initial guess with its default settings.
In-process timings (ours, cv2.calibrateCamera, cv2.calibrateCameraExtended) use one policy:
--repeats rounds, each round running every side once in turn (interleaved, so a burst of
load on the shared machine hits all sides alike), and the median per side; the load average
is printed before and after. The slow baselines (OpenCV 4, mrcal) run once. The final cost
(0.5 * sum |r|^2, px^2) of ours and OpenCV's is printed to show they reach the same optimum.

Baselines, all from the same run and the same corners (saved to a .npz / corners.vnl):
- OpenCV 5 (the installed cv2): calibrateCamera, timed in this process. OpenCV 5's solver
  is no longer cubic in the number of images.
- OpenCV 4.x: the same call (float32 corners: OpenCV 4 takes no others) in a subprocess of a throwaway venv with
  'opencv-python-headless<5' (created on first use under ~/.cache/camsensor-bench/cv4venv
  with `python -m venv` + pip; --cv4 PYTHON uses an existing interpreter instead, --cv4 off
  skips it). Timed inside the subprocess (the call only). Cubic: minutes at 640 images.
- mrcal (Debian `mrcal`/`python3-mrcal`, when mrcal-calibrate-cameras is on PATH): its whole
  run on a corners.vnl cache (filename x y level) with LENSMODEL_OPENCV5, default options
  (it also solves for board warp and rejects outliers), wall time of the whole process,
  compared with our calibrate() on the same views.
"""

from __future__ import annotations

import argparse
import ast
import json
import os
import platform
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

import statistics

from camsensor.core.calibration import View, calibrate
from camsensor.core.camera import Camera
from machine import cpu_model  # noqa: E402  (bench/ is the script folder)

COLS, ROWS, SQUARE_M = 7, 5, 0.030
TRUE_CAMERA = Camera("opencv5", (640, 480), 520.0, 522.0, 322.0, 241.0,
                     {"k1": -0.25, "k2": 0.08, "p1": 1e-3, "p2": -5e-4, "k3": -0.01})




def synthetic_views(n_images: int, rng: np.random.Generator, noise_px: float = 0.0) -> list[View]:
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
        views.append(View(f"img{len(views):04d}", points_board_m, uv + rng.normal(0.0, noise_px, uv.shape), ids))
    return views


def opencv_cost(views, K, dist, rvecs, tvecs) -> float:
    total = 0.0
    for view, rvec, tvec in zip(views, rvecs, tvecs):
        uv = cv2.projectPoints(view.object_points_m, rvec, tvec, K, dist)[0][:, 0]
        total += float(np.sum((uv - view.image_points_px) ** 2))
    return 0.5 * total


CACHE_DIR = Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "camsensor-bench"

# Runs inside the OpenCV 4 venv: load the corners, time calibrateCamera only, print JSON.
CV4_SCRIPT = r"""
import json, sys, time
import cv2, numpy as np
data = np.load(sys.argv[1])
# OpenCV 4 accepts only float32 points (rounding: ~3e-5 px at 640 px, 1e-9 m)
obj = [o.reshape(-1, 1, 3).astype(np.float32) for o in data["object_points_m"]]
img = [i.reshape(-1, 1, 2).astype(np.float32) for i in data["image_points_px"]]
size = tuple(int(v) for v in data["image_size_px"])
cv2.calibrateCamera(obj[:10], img[:10], size, None, None)  # warm-up: first-call costs are not the solver's
t0 = time.perf_counter()
rms, K, dist, rvecs, tvecs = cv2.calibrateCamera(obj, img, size, None, None)
seconds = time.perf_counter() - t0
extended = None
if len(sys.argv) > 2 and sys.argv[2] == "extended":  # + std deviations, as our calibrate() gives
    t0 = time.perf_counter()
    cv2.calibrateCameraExtended(obj, img, size, None, None)
    extended = time.perf_counter() - t0
cost = 0.0
for o, i, rv, tv in zip(obj, img, rvecs, tvecs):
    uv = cv2.projectPoints(o.astype(np.float64), rv, tv, K, dist)[0]
    cost += float(np.sum((uv - i.astype(np.float64)) ** 2))
print(json.dumps({"version": cv2.__version__, "seconds": seconds, "extended_seconds": extended,
                  "cost": 0.5 * cost,
                  "K": K.tolist(), "dist": dist.ravel().tolist()}))
"""


def cv4_python(option: str) -> str | None:
    """The interpreter of an OpenCV 4.x venv: given, cached, or created now (None if impossible)."""
    if option == "off":
        return None
    if option != "auto":
        return option
    venv = CACHE_DIR / "cv4venv"
    python = venv / "bin" / "python"
    check = [str(python), "-c", "import cv2, sys; sys.exit(0 if cv2.__version__.startswith('4.') else 1)"]
    if python.exists() and subprocess.run(check, capture_output=True).returncode == 0:
        return str(python)
    print(f"creating an OpenCV 4 venv in {venv} (once) ...", flush=True)
    try:
        subprocess.run([sys.executable, "-m", "venv", "--clear", str(venv)], check=True, timeout=300)
        subprocess.run([str(python), "-m", "pip", "install", "-q", "opencv-python-headless<5", "numpy"],
                       check=True, timeout=900)
        subprocess.run(check, check=True, capture_output=True)
    except (subprocess.SubprocessError, OSError) as exc:
        print(f"  could not set up OpenCV 4 ({exc}); skipped")
        return None
    return str(python)


def run_cv4(python: str, views, size, workdir: Path, timeout_s: float) -> dict | None:
    npz = workdir / f"corners_{len(views)}.npz"
    np.savez(npz, object_points_m=np.stack([v.object_points_m for v in views]),
             image_points_px=np.stack([v.image_points_px for v in views]), image_size_px=np.array(size))
    script = workdir / "cv4_calibrate.py"
    script.write_text(CV4_SCRIPT)
    env = dict(os.environ, OPENBLAS_NUM_THREADS=os.environ.get("OPENBLAS_NUM_THREADS", ""))
    env.pop("PYTHONPATH", None)
    try:
        out = subprocess.run([python, str(script), str(npz), "extended"], capture_output=True, text=True,
                             timeout=timeout_s, check=True, env=env).stdout
    except subprocess.TimeoutExpired:
        return {"timeout": timeout_s}
    except subprocess.CalledProcessError as exc:
        print(f"  OpenCV 4 run failed: {exc.stderr.strip()[-300:]}")
        return None
    return json.loads(out.strip().splitlines()[-1])


def write_mrcal_corners(views, path: Path) -> None:
    """mrgingham's vnlog: '# filename x y level', one row per corner, the board's points
    row by row (x fastest), which is our id order (id = col + COLS * row)."""
    with open(path, "w") as f:
        f.write("# filename x y level\n")
        for view in views:
            order = np.argsort(view.ids)
            for u, v in view.image_points_px[order]:
                f.write(f"{view.name}.png {u:.17g} {v:.17g} 0\n")


def read_intrinsics(path: Path) -> list[float]:
    """The 'intrinsics' list of a .cameramodel file (a Python dict literal; the rest holds
    binary blobs, so only this entry is parsed)."""
    match = re.search(r"'intrinsics'\s*:\s*(\[[^\]]*\])", path.read_text())
    return [float(v) for v in ast.literal_eval(match.group(1))] if match else []


def run_mrcal(views, size, workdir: Path, timeout_s: float) -> dict | None:
    exe = shutil.which("mrcal-calibrate-cameras")
    if exe is None:
        return None
    out = workdir / f"mrcal_{len(views)}"
    out.mkdir(exist_ok=True)
    corners = out / "corners.vnl"
    write_mrcal_corners(views, corners)
    focal = 0.5 * (TRUE_CAMERA.fx + TRUE_CAMERA.fy) * 1.05  # a rough guess, as a user would give
    cmd = [exe, "--corners-cache", str(corners), "--lensmodel", "LENSMODEL_OPENCV5",
           "--focal", f"{focal:.0f}", "--imagersize", str(size[0]), str(size[1]),
           "--object-spacing", str(SQUARE_M), "--object-width-n", str(COLS), "--object-height-n", str(ROWS),
           "--outdir", str(out), "img*.png"]
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    env["PATH"] = "/usr/bin:/bin:" + env.get("PATH", "")  # Debian's python3, where python3-mrcal lives
    t0 = time.perf_counter()
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout_s, env=env, cwd=out)
    except subprocess.TimeoutExpired:
        return {"timeout": timeout_s}
    seconds = time.perf_counter() - t0
    if proc.returncode != 0:
        print(f"  mrcal failed: {(proc.stderr or proc.stdout).strip()[-400:]}")
        return None
    models = sorted(out.glob("*.cameramodel"))
    result = {"seconds": seconds}
    if models:
        result["intrinsics"] = read_intrinsics(models[0])
    for line in proc.stdout.splitlines() + proc.stderr.splitlines():
        if line.startswith("RMS reprojection error"):
            result["rms"] = line.split(":", 1)[1].strip()
    return result


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sizes", default="39,160,640", help="comma-separated image counts")
    parser.add_argument("--noise-px", type=float, default=0.2, help="corner noise sigma per axis, px")
    parser.add_argument("--repeats", type=int, default=5, help="interleaved rounds; the median is reported")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--cv4", default="auto", help="auto (cached venv, created once) | off | path to a python")
    parser.add_argument("--ext-sizes", default="39,160",
                        help="image counts to time cv2.calibrateCameraExtended at (~70 s per run at 640 images)")
    parser.add_argument("--mrcal-sizes", default="640", help="image counts to run mrcal at ('' = none)")
    parser.add_argument("--timeout", type=float, default=900.0, help="seconds per baseline run")
    args = parser.parse_args()
    sizes = [int(s) for s in args.sizes.split(",") if s.strip()]
    mrcal_sizes = {int(s) for s in args.mrcal_sizes.split(",") if s.strip()}
    ext_sizes = {int(s) for s in args.ext_sizes.split(",") if s.strip()}

    print(f"load average {os.getloadavg()[0]:.1f} (other processes share the cores); machine: {os.cpu_count()} CPUs (nproc), {cpu_model()}, {platform.system()} {platform.release()}")
    print(f"numpy {np.__version__}, OpenCV {cv2.__version__} (in-process), model opencv5, board {COLS}x{ROWS} "
          f"({COLS * ROWS} corners), corner noise {args.noise_px:g} px per axis, "
          f"median of {args.repeats} interleaved rounds")
    python4 = cv4_python(args.cv4)
    mrcal_exe = shutil.which("mrcal-calibrate-cameras")
    print("mrcal:", mrcal_exe or "not installed (apt-get install mrcal python3-mrcal); skipped")
    warm = synthetic_views(10, np.random.default_rng(12345))  # first-call costs (imports, BLAS threads) are
    calibrate(warm, TRUE_CAMERA.image_size_px, "opencv5")  # not the solver's: warm both sides up
    cv2.calibrateCamera([v.object_points_m.reshape(-1, 1, 3) for v in warm],
                        [v.image_points_px.reshape(-1, 1, 2) for v in warm], TRUE_CAMERA.image_size_px, None, None)
    rows = []
    with tempfile.TemporaryDirectory(prefix="camsensor-bench-solver-") as tmp:
        workdir = Path(tmp)
        for n_images in sizes:
            rng = np.random.default_rng(args.seed + n_images)
            views = synthetic_views(n_images, rng, args.noise_px)
            size = TRUE_CAMERA.image_size_px

            # float64, so both solvers see exactly the same corners
            obj = [v.object_points_m.reshape(-1, 1, 3) for v in views]
            img = [v.image_points_px.reshape(-1, 1, 2) for v in views]
            times = {"ours": [], "cv5": [], "cv5x": [float("nan")]}
            for _ in range(args.repeats):   # interleaved: one run of every side per round
                t0 = time.perf_counter()
                ours = calibrate(views, size, "opencv5")
                times["ours"].append(time.perf_counter() - t0)
                t0 = time.perf_counter()
                _, K, dist, rvecs, tvecs = cv2.calibrateCamera(obj, img, size, None, None)
                times["cv5"].append(time.perf_counter() - t0)
                if n_images in ext_sizes:
                    t0 = time.perf_counter()
                    cv2.calibrateCameraExtended(obj, img, size, None, None)  # + std deviations, like ours
                    times["cv5x"].append(time.perf_counter() - t0)
            if len(times["cv5x"]) > 1:
                times["cv5x"].pop(0)
            t_ours, t_cv5, t_cv5x = (statistics.median(times[k]) for k in ("ours", "cv5", "cv5x"))
            cost_cv5 = opencv_cost(views, K, dist, rvecs, tvecs)
            dK = np.abs(ours.camera.params[:4] - np.array([K[0, 0], K[1, 1], K[0, 2], K[1, 2]])).max()
            std = np.array([ours.params_std[n] for n in ("fx", "fy", "cx", "cy")])
            row = {"n": n_images, "ours": t_ours, "iters": ours.iterations, "cost": ours.cost,
                   "cv5": t_cv5, "cost_cv5": cost_cv5, "dK5": dK}
            if n_images in ext_sizes:
                row["cv5x"] = t_cv5x
            print(f"{n_images} images: ours {t_ours:.3f} s ({ours.iterations} iterations, "
                  f"{'converged' if ours.converged else 'NOT converged'}: {ours.message}; cost {ours.cost:.6e} px^2); "
                  f"OpenCV {cv2.__version__} {t_cv5:.3f} s (cost {cost_cv5:.6e}, max |dK| {dK:.1e} px = "
                  f"{np.max(np.abs(ours.camera.params[:4] - np.array([K[0, 0], K[1, 1], K[0, 2], K[1, 2]])) / std):.1e} std), "
                  + (f"Extended {t_cv5x:.3f} s" if n_images in ext_sizes else "Extended not timed (--ext-sizes)")
                  + f"; load {os.getloadavg()[0]:.1f}", flush=True)
            if python4:
                cv4 = run_cv4(python4, views, size, workdir, args.timeout)
                if cv4 and "timeout" in cv4:
                    print(f"  OpenCV 4: over the {args.timeout:.0f} s timeout")
                    row["cv4"] = row["cv4x"] = float("inf")
                elif cv4:
                    K4 = np.array(cv4["K"])
                    dK4 = np.abs(ours.camera.params[:4] - K4[[0, 1, 0, 1], [0, 1, 2, 2]]).max()
                    row.update(cv4=cv4["seconds"], cv4x=cv4["extended_seconds"], cv4_version=cv4["version"], dK4=dK4)
                    print(f"  OpenCV {cv4['version']} (venv subprocess): {cv4['seconds']:.3f} s "
                          f"(cost {cv4['cost']:.2e}, max |dK| vs ours {dK4:.1e} px), "
                          f"Extended {cv4['extended_seconds']:.3f} s", flush=True)
            if mrcal_exe and n_images in mrcal_sizes:
                mr = run_mrcal(views, size, workdir, args.timeout)
                if mr and "timeout" in mr:
                    print(f"  mrcal: over the {args.timeout:.0f} s timeout")
                    row["mrcal"] = float("inf")
                elif mr:
                    row["mrcal"] = mr["seconds"]
                    dKm = (np.abs(np.array(mr["intrinsics"][:4]) - TRUE_CAMERA.params[:4]).max()
                           if mr.get("intrinsics") else float("nan"))
                    dKo = np.abs(ours.camera.params[:4] - TRUE_CAMERA.params[:4]).max()
                    print(f"  mrcal-calibrate-cameras (whole process): {mr['seconds']:.3f} s, "
                          f"RMS {mr.get('rms', '?')}, max |dK| vs truth: mrcal {dKm:.1e} px, ours {dKo:.1e} px",
                          flush=True)
            rows.append(row)

    print()
    v4 = next((r["cv4_version"] for r in rows if "cv4_version" in r), "4.x")
    columns = [("cv5", f"cv2 {cv2.__version__}"), ("cv5x", f"{cv2.__version__} Ext"),
               ("cv4", f"cv2 {v4}"), ("cv4x", f"{v4} Ext"), ("mrcal", "mrcal")]
    print(f"{'images':>7} {'ours s':>8} {'iters':>5}" + "".join(f" {name + ' s':>14} {'ratio':>7}" for _, name in columns))

    def cell(row, key):
        if key not in row:
            return f" {'-':>14} {'-':>7}"
        return f" {row[key]:>14.3f} {row[key] / row['ours']:>6.1f}x"
    for r in rows:
        print(f"{r['n']:>7} {r['ours']:>8.3f} {r['iters']:>5}" + "".join(cell(r, key) for key, _ in columns))
    print("ratio = baseline seconds / ours (higher: ours faster). Ext = cv2.calibrateCameraExtended, which like "
          "our calibrate() also gives the intrinsics' std;\nmrcal = the whole "
          "mrcal-calibrate-cameras process. Goals: >= 2x vs cv2.calibrateCamera at 640 noisy images, not "
          "much slower at 39;\n>= 50x vs OpenCV 4 and >= 5x vs mrcal at 640.")
    print(f"load average at the end {os.getloadavg()[0]:.1f}")


if __name__ == "__main__":
    main()

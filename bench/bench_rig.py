"""Rigs: rendered stereo rigs of known baseline, rotation and left/right noise correlation over many
seeds, and the joint solve's and the rig command's time against their baselines.

    python bench/bench_rig.py [--seeds 20] [--frames 8] [--rounds 5]

Known truth (bench/rig_truth.py): synthetic_rig's pair (camera 1 0.12 m right of camera 0, rotated
0.6, -1.2, 0.4 deg about x, y, z; radtan cameras whose intrinsics differ by ~1%), --frames board
poses at 50-90 cm that both cameras see, rendered at 640x480 with every corner drawn 0.3 px (per
axis) off its exact place, the two cameras' offsets of a corner correlated 0.5, detected by
camsensor's detector, solved jointly. Per seed: the baseline's and the rotation angle's error in
their own std (the std under the measured noise: each camera's sigma, the pair's correlation; and
the solve's own, independent-noise std beside it), whether the correlation's 95% intervals (u, v)
hold 0.5, and the depth noise sigma_Z = Z^2 sigma_d / (f B) against the measured triangulation
scatter. Within 2 sigma should hold for ~95% of the seeds.

Time, side by side, interleaved, the same repeats each (median of --rounds):
- solver: camsensor's calibrate_rig against cv2.stereoCalibrate (CALIB_USE_INTRINSIC_GUESS from
  the same single-camera calibrations, everything free) on camsensor's corners of the 13 OpenCV
  sample pairs (in process: the same corners, the same optimum, tests/core/test_rig_calibration.py);
- command: `camsensor analyze --rig cam0=left*.jpg --rig cam1=right*.jpg` (detection, the joint
  solve, each camera's full analysis, pair noise, the Kalibr camchain) against two
  `camsensor analyze --session` runs, one per camera (each its own detection, calibration and
  analysis), each a whole process from start to exit.
"""

from __future__ import annotations

import argparse
import math
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from camsensor.core.rig import rotation_vector
from camsensor.core.rig_calibration import calibrate_rig
from camsensor.core.rig_noise import PairGroup, camera_sigma_rows, pair_noise
from camsensor.core.rig_rectify import rectify_pair
from machine import cpu_model, reference_loop_s
from rig_truth import NAMES, SIZES, rendered_rig_observations

ROOT = Path(__file__).resolve().parents[1]
PAIRS = ROOT / "tests" / "data" / "opencv_left_right"
RHO = 0.5
CHI2_6_95 = 12.5916   # the 95% quantile of chi2 with 6 degrees of freedom


def one_seed(seed: int, frames: int) -> dict:
    rig, _board, obs = rendered_rig_observations(seed=1000 + seed, n_frames=frames, correlation=RHO)
    dropped = frames - len({o.frame for o in obs})
    rc = calibrate_rig(obs, NAMES, SIZES, model="radtan")
    rows_a, _ = rc.corner_pairs[(0, 1)]
    rect = rectify_pair(rc.cameras[0], rc.cameras[1], rc.T(1, 0))
    g = pair_noise(rc, 0, 1, [PairGroup("all", "all", None, np.arange(len(rows_a)))], {}, rect,
                   rng=np.random.default_rng(seed))["groups"][0]
    cov = rc.extrinsics_covariance_with(camera_sigma_rows(rc), {(0, 1): tuple(g["correlation_uv"])})[1]
    b, plain = rc.baseline(1, extrinsics_cov=cov), rc.baseline(1)
    R_err = rotation_vector(rc.T_cam_cam0[1][:3, :3] @ rig.T_cam_cam0[1][:3, :3].T)
    # the whole extrinsics error (w, t) in its 6x6 covariance: Mahalanobis^2 ~ chi2(6) if the std are right
    w_est, w_true = rotation_vector(rc.T_cam_cam0[1][:3, :3]), rotation_vector(rig.T_cam_cam0[1][:3, :3])
    err6 = np.r_[w_est - w_true, rc.T_cam_cam0[1][:3, 3] - rig.T_cam_cam0[1][:3, 3]]
    maha = {name: float(err6 @ np.linalg.solve(c, err6)) for name, c in (("measured", cov), ("plain", rc.extrinsics_cov[1]))}
    return {"maha": maha,"z_baseline": (b["baseline_m"] - rig.baseline_m) / b["baseline_std_m"],
            "z_baseline_plain": (b["baseline_m"] - rig.baseline_m) / plain["baseline_std_m"],
            "z_rotation": (b["rotation_deg"] - rig.rotation_deg) / b["rotation_std_deg"],
            "z_rotation_plain": (b["rotation_deg"] - rig.rotation_deg) / plain["rotation_std_deg"],
            "rotation_error_deg": math.degrees(float(np.linalg.norm(R_err))),
            "rho_hit": [lo <= RHO <= hi for lo, hi in g["correlation_ci95_uv"]], "rho": g["correlation_uv"],
            "depth_ratio": g["depth_sigma_m"] / g["triangulation_sigma_m"], "dropped": dropped}


def accuracy(seeds: int, frames: int) -> None:
    rows = []
    for s in range(seeds):
        rows.append(one_seed(s, frames))
        print(f"seed {s + 1}/{seeds}", file=sys.stderr, flush=True)
    z = {k: np.array([r[k] for r in rows]) for k in ("z_baseline", "z_baseline_plain", "z_rotation", "z_rotation_plain")}
    hits = np.array([r["rho_hit"] for r in rows])
    rho = np.array([r["rho"] for r in rows])
    ratio = np.array([r["depth_ratio"] for r in rows])
    print(f"rendered rigs: {seeds} seeds, {frames} frames each, baseline 0.12 m, rotation "
          f"{math.degrees(np.linalg.norm(np.radians([0.6, -1.2, 0.4]))):.3f} deg, corner noise 0.3 px, correlation {RHO}; "
          f"{sum(r['dropped'] for r in rows)} of {seeds * frames} pairs left out (an image the detector refused)")
    print(f"{'quantity':<34}{'within 2 sigma':>15}{'mean z':>9}{'sd of z':>9}   (std with the measured correlation | solve's own)")
    for key, label in (("z_baseline", "baseline"), ("z_rotation", "rotation angle")):
        for k, name in ((key, "measured noise"), (f"{key}_plain", "solve's own std")):
            v = z[k]
            print(f"{label + ', ' + name:<34}{np.mean(np.abs(v) < 2):>15.0%}{v.mean():>9.2f}{v.std(ddof=1):>9.2f}")
    maha = {k: np.array([r["maha"][k] for r in rows]) for k in ("measured", "plain")}
    print(f"extrinsics (w, t) inside their 95% ellipsoid (chi2, 6 dof, 12.59): {np.mean(maha['measured'] < CHI2_6_95):.0%} "
          f"with the measured noise, {np.mean(maha['plain'] < CHI2_6_95):.0%} with the solve's own covariance; "
          f"mean Mahalanobis^2 {maha['measured'].mean():.2f} | {maha['plain'].mean():.2f} (6 if right)")
    print(f"correlation 0.5 inside its 95% interval: u {hits[:, 0].mean():.0%}, v {hits[:, 1].mean():.0%}; "
          f"mean estimate u {rho[:, 0].mean():.3f}, v {rho[:, 1].mean():.3f}")
    print(f"depth noise predicted / triangulation scatter: mean {ratio.mean():.3f}, range {ratio.min():.3f}-{ratio.max():.3f}")


def solver_time(rounds: int) -> None:
    import cv2

    from camsensor.core.board import BoardSpec
    from camsensor.core.calibration import View, calibrate
    from camsensor.core.detection import detect_bytes
    from camsensor.core.rig_calibration import RigObservation

    board = BoardSpec.parse("chessboard:9x6:25")
    obs = []
    for f, left in enumerate(sorted(PAIRS.glob("left*.jpg"))):
        for c, path in enumerate((left, PAIRS / left.name.replace("left", "right"))):
            det = detect_bytes(path.read_bytes(), board, name=path.name)
            obs.append(RigObservation(c, f, View(det.name, board.object_points_m(det.ids), det.corners_px, det.ids)))
    mono = [calibrate([o.view for o in obs if o.camera == c], SIZES[0]).camera for c in (0, 1)]
    obj_m = [o.view.object_points_m.astype(np.float32) for o in obs if o.camera == 0]
    L = [o.view.image_points_px.astype(np.float32) for o in obs if o.camera == 0]
    R = [o.view.image_points_px.astype(np.float32) for o in obs if o.camera == 1]

    def ours():
        return calibrate_rig(obs, NAMES, SIZES, model="opencv5").rms_px

    def opencv():
        return cv2.stereoCalibrate(obj_m, L, R, mono[0].camera_matrix(), mono[0].opencv_distortion(),
                                   mono[1].camera_matrix(), mono[1].opencv_distortion(), SIZES[0],
                                   flags=cv2.CALIB_USE_INTRINSIC_GUESS,
                                   criteria=(cv2.TERM_CRITERIA_COUNT + cv2.TERM_CRITERIA_EPS, 200, 1e-12))[0]

    times = {"camsensor calibrate_rig": [], "cv2.stereoCalibrate": []}
    rms = {}
    for _ in range(rounds):
        for name, fn in (("camsensor calibrate_rig", ours), ("cv2.stereoCalibrate", opencv)):
            t0 = time.perf_counter()
            rms[name] = fn()
            times[name].append(time.perf_counter() - t0)
    base = statistics.median(times["cv2.stereoCalibrate"])
    print(f"\njoint solve of the 13 OpenCV pairs (camsensor's corners), median of {rounds} interleaved rounds; the "
          "camsensor side includes each camera's own calibration (its start) and the covariance")
    for name, t in times.items():
        print(f"  {name:<26}{statistics.median(t):>8.3f} s  {statistics.median(t) / base:>6.2f}x  RMS {rms[name]:.6f} px")


def command_time(rounds: int) -> None:
    exe = [sys.executable, "-m", "camsensor.cli"]
    board = ["--board", "chessboard:9x6:25", "--model", "radtan", "--quiet"]
    with tempfile.TemporaryDirectory() as tmp:
        rig_cmd = [*exe, "analyze", *board, "--rig", f"cam0={PAIRS}/left*.jpg", "--rig", f"cam1={PAIRS}/right*.jpg",
                   "--format", "kalibr", "--out", f"{tmp}/rig.yaml"]
        mono_cmds = [[*exe, "analyze", *board, "--session", f"{side}={PAIRS}/{side}*.jpg", "--out", f"{tmp}/{side}.json"]
                     for side in ("left", "right")]
        times = {"analyze --rig (both cameras)": [], "analyze --session, twice": []}
        for _ in range(rounds):
            t0 = time.perf_counter()
            subprocess.run(rig_cmd, check=True, capture_output=True)
            times["analyze --rig (both cameras)"].append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            for cmd in mono_cmds:
                subprocess.run(cmd, check=True, capture_output=True)
            times["analyze --session, twice"].append(time.perf_counter() - t0)
    base = statistics.median(times["analyze --session, twice"])
    print(f"\nthe command on the 13 OpenCV pairs, whole processes, median of {rounds} interleaved rounds")
    for name, t in times.items():
        print(f"  {name:<30}{statistics.median(t):>8.2f} s  {statistics.median(t) / base:>6.2f}x")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--frames", type=int, default=8)
    parser.add_argument("--rounds", type=int, default=5)
    args = parser.parse_args()
    print(f"machine: {cpu_model()}; reference loop {reference_loop_s():.2f} s")
    accuracy(args.seeds, args.frames)
    solver_time(args.rounds)
    command_time(args.rounds)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

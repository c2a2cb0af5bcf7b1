"""The gain of a measured R in a SLAM filter: each system's default pixel noise against the noise
measured for the feature it tracks, in the visual-SLAM simulation (docs/slam.md, "front-ends").

    python bench/bench_front_ends.py [--model model.json] [--seeds 10] [--steps 2000]

Without --model, the model comes from the real photographs: `camsensor analyze` on OpenCV's left
images (tests/data, 9x6 chessboard, 25 mm) with --detector-noise orb,klt. Then the experiment runs
over paired seeds (the same world, odometry and pixel noise for every filter of a seed): per
front end, the EKF with the measured R (per range band; ORB per pyramid level) and with the
system's default (ORB-SLAM3 1.2^level px, VINS-Fusion 1.5 f / 460 px, OpenVINS 1 px, Basalt
0.5 px, Kimera-VIO 3 px). It prints accumulated and RMS path error, pose NEES (3 if consistent),
the share of steps inside the 95% NEES bound, and the measurement NIS (3 if R is right), mean
[95% CI] over seeds, with each default's paired difference from the measured R.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "backend"))

from camsensor.cli.simulate import summary_table  # noqa: E402
from camsensor.core.slam.experiments import run_experiment  # noqa: E402
from machine import cpu_model, reference_loop_s  # noqa: E402  (bench/ is the script folder)


def measured_model(out: Path) -> dict:
    subprocess.run([sys.executable, "-m", "camsensor.cli", "analyze", "--board", "chessboard:9x6:25", "--session",
                    f"left={ROOT / 'tests/data/opencv_left_right/left*.jpg'}", "--fix-aspect-ratio", "--folds", "0",
                    "--detector-noise", "orb,klt", "--out", str(out), "--quiet"], check=True, capture_output=True)
    return json.loads(out.read_text())


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--model", help="a sensor-model JSON with detector noise (default: measured on OpenCV's left images)")
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--steps", type=int, default=2000)
    args = ap.parse_args()
    print(f"machine: {cpu_model()}; reference loop {reference_loop_s():.2f} s")
    with tempfile.TemporaryDirectory() as tmp:
        doc = json.loads(Path(args.model).read_text()) if args.model else measured_model(Path(tmp) / "left.json")
    noise = doc["detector_noise"]
    print("measured noise (per-axis sigma, px) by range band " + ", ".join(
        f"{a:.2f}-{b:.2f} m" for a, b in zip(noise["band_edges_m"], noise["band_edges_m"][1:])))
    for det, entry in noise["detectors"].items():
        print(f"  {det}: " + ", ".join(f"{b['sigma_px']:.3f}" for b in entry["bands"])
              + ("; per level " + ", ".join(f"{r['level']}: {r['sigma_px']:.2f}" for r in entry["levels"])
                 if det == "orb" else ""))
    t0 = time.perf_counter()
    result = run_experiment("front-ends", {"sensor_model": doc, "n_steps": args.steps},
                            seeds=list(range(args.seeds)))
    print(f"\n{time.perf_counter() - t0:.0f} s\n" + summary_table(result))


if __name__ == "__main__":
    main()

"""The noise of the features SLAM front ends track, on the real photographs in tests/data:
ORB (per pyramid level), FAST, Shi-Tomasi + KLT and SIFT, beside the checkerboard corners' sigma.

    python bench/bench_detector_noise.py [--sets left,1080p,charuco] [--rounds 1]

Per set, two whole `camsensor analyze` processes, interleaved round by round: the baseline (the
analysis alone) and the same with --detector-noise orb,fast,klt,sift; the wall-clock median of
each and their ratio (what measuring the features costs). Then the table the model file holds:
per-axis sigma (px) per measured-range band, per detector, ORB per level (ORB-SLAM3's assumed
sigma = 1.2^level px beside it), and per kind of designed point the keypoints fired on.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "backend"))

from camsensor.core.detector_noise_model import GATE_NOTE, sigma_text, summary_table  # noqa: E402
from machine import cpu_model, reference_loop_s  # noqa: E402  (bench/ is the script folder)

DATA = ROOT / "tests" / "data"
SETS = {   # name -> (glob of the images, board, camera model, extra options)
    "left": ("opencv_left_right/left*.jpg", "chessboard:9x6:25", "opencv5", ["--fix-aspect-ratio"]),
    "1080p": ("pycalib_chessboard_1080p/*.jpg", "chessboard:10x7:160", "opencv5", ["--fix-aspect-ratio"]),
    "charuco": ("pycalib_charuco_gopro_720p/*.jpg", "charuco:18x9:20:15:DICT_4X4_250", "rational",
                ["--fix-aspect-ratio"]),
}
DETECTORS = "orb,fast,klt,sift"


def analyze(name: str, out: Path, detectors: str | None) -> float:
    pattern, board, model, extra = SETS[name]
    cmd = [sys.executable, "-m", "camsensor.cli", "analyze", "--board", board, "--session",
           f"{name}={DATA / pattern}", "--model", model, *extra, "--folds", "0", "--out", str(out), "--quiet"]
    if detectors:
        cmd += ["--detector-noise", detectors]
    t0 = time.perf_counter()
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    return time.perf_counter() - t0


def print_section(section: dict) -> None:
    header, rows = summary_table(section)
    print("   " + "".join(f"{h:<22}" if i == 0 else f"{h:>13}" for i, h in enumerate(header)))
    for row in rows:
        print("   " + "".join(f"{c:<22}" if i == 0 else f"{c:>13}" for i, c in enumerate(row)))
    for name, entry in section["detectors"].items():
        print(f"   {name}: {entry['n']} keypoints, {entry['n_landmarks']} landmarks, robust sigma "
              f"{entry['robust_sigma_px']:.3f} px, outliers {100 * entry['outlier_fraction']:.1f}%; by kind: "
              + ", ".join(f"{k} {v['sigma_px']:.3f} px ({v['n']})" for k, v in entry["kinds"].items()
                          if v.get("sigma_px") is not None))
    orb = section["detectors"].get("orb")
    if orb:
        print("   ORB per level:  level  scale  ORB-SLAM3 sigma  measured sigma  measured/assumed  keypoints")
        for row in orb["levels"]:
            if row["sigma_px"] is not None:
                print(f"                  {row['level']:5d}  {row['scale']:5.3f}  {row['scale']:15.3f}  "
                      f"{sigma_text(row):>14}  {row['sigma_px'] / row['scale']:16.2f}  {row['n']:9d}")
    if ">=" in repr(summary_table(section)) or any(r.get("gate_limited") for r in (orb or {}).get("levels", [])):
        print("   " + GATE_NOTE)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sets", default=",".join(SETS), help=f"comma-separated, of {', '.join(SETS)}")
    ap.add_argument("--rounds", type=int, default=1, help="interleaved rounds per set (median printed)")
    args = ap.parse_args()
    print(f"machine: {cpu_model()}; reference loop {reference_loop_s():.2f} s")
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.sets.split(","):
            base_t, dn_t = [], []
            out = Path(tmp) / f"{name}.json"
            for _ in range(args.rounds):
                base_t.append(analyze(name, Path(tmp) / f"{name}-base.json", None))
                dn_t.append(analyze(name, out, DETECTORS))
            doc = json.loads(out.read_text())
            b, d = statistics.median(base_t), statistics.median(dn_t)
            n_img = doc["calibration"]["n_images_used"]
            print(f"\n{name}: {n_img} images, {doc['camera']['image_size_px'][0]}x{doc['camera']['image_size_px'][1]} "
                  f"px; analyze {b:.1f} s, with --detector-noise {DETECTORS} {d:.1f} s: {d / b:.2f}x "
                  f"(median of {args.rounds})")
            print_section(doc["detector_noise"])


if __name__ == "__main__":
    main()

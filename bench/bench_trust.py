"""Can the noise model be trusted? Cross-validated coverage, systematic share, real photographs.

1. Gaussian synthetic truth (sigma(r) = 0.76 - 0.45 r px, the demo's) over several seeds: the
   5-fold by-image coverage of the predicted 95% ellipses (0.95 if R is right) and the mean NIS (2).
2. The systematic share of the residual variance for pure noise vs a board bent by a 3 mm bow
   (0.3 px noise), and the random-only sigma next to the truth.
3. The real sets in tests/data: systematic share per set, the cross-validation and the
   projection uncertainty.

    python bench/bench_trust.py [--seeds 5] [--no-real]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from camsensor.core.analysis import (
    AnalysisOptions,
    ImageInput,
    SessionInput,
    run_analysis,
)
from camsensor.core.board import BoardSpec
from camsensor.core.calibration import calibrate
from camsensor.core.detection import detect_bytes
from camsensor.core.residuals import compute_residuals
from camsensor.core.synthetic import DEMO_BOARD, SigmaModel
from camsensor.core.systematic import systematic_split
from known_truth import bent_board_views, synthetic_inputs

ROOT = Path(__file__).resolve().parents[1]


def coverage(seeds: int) -> None:
    print("1. cross-validated coverage, Gaussian truth, 3 bands x 15 images, k = 5")
    print("   seed  coverage95  mean_nis  groups (tag) coverage95")
    for seed in range(seeds):
        _, sessions, images = synthetic_inputs(seed=seed, n_per_band=15)
        v = run_analysis(DEMO_BOARD, sessions, images, AnalysisOptions(model="paper", range_bins=3))["validation"]
        tags = "  ".join(f"{g['coverage95']:.3f}" for g in v["groups"] if g["source"] == "tag")
        print(f"   {seed:4d}  {v['coverage95']:10.4f}  {v['mean_nis']:8.3f}  {tags}")


def systematic(seeds: int) -> None:
    print("\n2. systematic share: 3 bands x 12 images, degree-3 field per image")
    print("   seed  noise(lin. sigma)  bent 3mm @0.3px  random_sigma_px (truth 0.3)")
    for seed in range(seeds):
        row = []
        for bow, sigma in ((0.0, SigmaModel.linear(-0.45, 0.76)), (0.003, SigmaModel.constant(0.3))):
            views, _, _ = bent_board_views(seed, bow, sigma)
            cal = calibrate(views, (640, 480), model="paper")
            c = compute_residuals(cal.camera, views, cal.T_cam_board, leverage=cal.leverage)
            split = systematic_split(cal.camera, views, cal.T_cam_board, c.residual_px, cal.leverage)
            row.append((split.fraction(), split.random_sigma_px()))
        print(f"   {seed:4d}  {row[0][0]:17.4f}  {row[1][0]:15.3f}  "
              f"{row[1][1][0]:.3f}, {row[1][1][1]:.3f}")


def real() -> None:
    print("\n3. real photographs (tests/data), one untagged session each")
    sets = [("opencv_left_right (left images)", "opencv_left_right", "*.jpg", BoardSpec.chessboard(9, 6, 25),
             "opencv5", True),
            ("pycalib_chessboard_1080p", "pycalib_chessboard_1080p", "*.jpg", BoardSpec.chessboard(10, 7, 160),
             "opencv5", True)]
    for title, folder, pattern, board, model, fix in sets:
        paths = sorted((ROOT / "tests" / "data" / folder).glob(pattern))
        images = []
        for p in paths:
            det = detect_bytes(p.read_bytes(), board, name=p.name)
            images.append(ImageInput(p.name, "all", det))
        # left and right are two cameras: analyse the left images only for one camera
        if folder == "opencv_left_right":
            images = [i for i in images if i.name.startswith("left")]
        t = time.perf_counter()
        r = run_analysis(board, [SessionInput("all", None)], images,
                         AnalysisOptions(model=model, fix_aspect_ratio=fix))
        dt = time.perf_counter() - t
        cal, v, pu = r["sensor_model"]["calibration"], r["validation"], r["projection_uncertainty"]
        per_image = [row["systematic_fraction"] for row in r["images"] if row.get("systematic_fraction") is not None]
        print(f"   {title}: {cal['n_images_used']} images, rms {cal['rms_px']:.3f} px, analysis {dt:.1f} s")
        print(f"     systematic_fraction {cal['systematic_fraction']:.3f} (per image median "
              f"{np.median(per_image):.3f}, max {np.max(per_image):.3f}); random_sigma_px "
              f"{r['systematic']['random_sigma_px'][0]:.3f}, {r['systematic']['random_sigma_px'][1]:.3f}")
        for g in r["groups"]:
            print(f"     group {g['label']:>12s} ({g['source']}): noise_sigma_px {g['noise_sigma_px'][0]:.3f}, "
                  f"{g['noise_sigma_px'][1]:.3f}  random_sigma_px {g['random_sigma_px'][0]:.3f}, "
                  f"{g['random_sigma_px'][1]:.3f}  systematic {g['systematic_fraction']:.3f}")
        if "skipped" not in v:
            print(f"     validation k={v['k']}: coverage95 {v['coverage95']:.3f}, mean_nis {v['mean_nis']:.2f}")
            print("     intrinsics, spread over the folds vs reported std: "
                  + ", ".join(f"{k} {s['fold_spread']:.3g} vs {s['reported_std']:.3g} "
                              f"({s['fold_spread'] / s['reported_std']:.1f}x)"
                              for k, s in v["intrinsics"].items() if s["reported_std"] > 0))
        print(f"     projection uncertainty: median {pu['median_px']:.3f} px, max {pu['max_px']:.3f} px, "
              f"centre {pu['at_center_px']:.3f} px")
        for w in r["warnings"]:
            print(f"     warning: {w}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--no-real", action="store_true")
    args = parser.parse_args()
    coverage(args.seeds)
    systematic(args.seeds)
    if not args.no_real:
        real()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""How well the pipeline recovers a known sigma(range): raw residuals vs leverage-corrected ones.

Exact synthetic corners at 60-90 / 90-120 / 120-150 cm get N(0, sigma(r)^2) noise with
sigma(r) = b + a r (the demo's truth, a = -0.45 px/m, b = 0.76 px); each seed runs the whole
analysis. Printed side by side: the mean fitted a and b and how often the 95% intervals hold
the truth, for the fit to raw residuals (the paper's eq. 9) and to residuals divided by
sqrt(1 - leverage) (what camsensor fits).

    python bench/bench_noise_recovery.py [--seeds 20] [--images 15]
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from camsensor.core.analysis import AnalysisOptions, run_analysis
from camsensor.core.range_model import GroupSigma, fit_range_model
from camsensor.core.synthetic import DEMO_BOARD
from known_truth import BANDS, TRUTH_SIGMA, synthetic_inputs   # the same generator as the tests


def raw_fit(result: dict):
    corners = result["corners"]
    residual = np.column_stack([corners["du_px"], corners["dv_px"]])
    range_m = np.asarray(corners["range_m"])
    session = np.array([result["images"][i]["session"] for i in corners["image"]])
    groups = [GroupSigma.from_residuals(label, residual[session == label], range_m[session == label])
              for label, _ in BANDS]
    return fit_range_model(groups).to_dict()


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--images", type=int, default=15, help="images per range band")
    args = parser.parse_args()
    a_true, b_true = TRUTH_SIGMA.a_px_per_m, TRUTH_SIGMA.b_px
    rows = {"raw residuals (eq. 9)": [], "leverage-corrected": []}
    for seed in range(args.seeds):
        _, sessions, images = synthetic_inputs(seed=seed, n_per_band=args.images)
        result = run_analysis(DEMO_BOARD, sessions, images, AnalysisOptions(model="paper"))
        for name, rm in (("raw residuals (eq. 9)", raw_fit(result)),
                         ("leverage-corrected", result["sensor_model"]["range_model"])):
            rows[name].append((rm["a_px_per_m"], rm["b_px"],
                               rm["ci95"]["a"][0] < a_true < rm["ci95"]["a"][1],
                               rm["ci95"]["b"][0] < b_true < rm["ci95"]["b"][1]))
        print(f"seed {seed + 1}/{args.seeds}", file=sys.stderr, flush=True)
    print(f"truth: a = {a_true} px/m, b = {b_true} px; {args.seeds} seeds, {args.images} images per band, "
          f"{DEMO_BOARD.n_corners} corners per image")
    print(f"{'fit to':<24}{'mean a':>9}{'mean b':>9}{'a in CI95':>11}{'b in CI95':>11}")
    for name, values in rows.items():
        v = np.array(values, dtype=float)
        print(f"{name:<24}{v[:, 0].mean():>9.4f}{v[:, 1].mean():>9.4f}{v[:, 2].mean():>11.0%}{v[:, 3].mean():>11.0%}")
    return 0


if __name__ == "__main__":
    sys.exit(main())

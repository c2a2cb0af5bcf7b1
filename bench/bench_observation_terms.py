"""R per observation on the real photographs in tests/data: the tilt and image-radius terms of
sigma, whether QAIC keeps each over range alone, and what they mean for sigma.

    python bench/bench_observation_terms.py [--sets left,1080p,charuco]

Per set, one whole `camsensor analyze` process (as bench_detector_noise.py runs it); from the
model file it writes: per term, kept or not, m(x) = a x + b with a's 95% interval (image
bootstrap), the x it was fitted over, the QAIC gain and c-hat; then sigma at the middle of the
valid range, face-on at the principal point and at the largest tilt and radius measured, with
the marginal sigma(range) beside it. Numbers only, no timing.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "backend"))

from bench_detector_noise import SETS  # noqa: E402  (bench/ is the script folder)
from camsensor import load_model  # noqa: E402

DATA = ROOT / "tests" / "data"


def analyze(name: str, out: Path) -> dict:
    pattern, board, model, extra = SETS[name]
    cmd = [sys.executable, "-m", "camsensor.cli", "analyze", "--board", board, "--session",
           f"{name}={DATA / pattern}", "--model", model, *extra, "--folds", "0", "--out", str(out), "--quiet"]
    subprocess.run(cmd, check=True, capture_output=True, text=True)
    return json.loads(out.read_text())


def print_set(name: str, doc: dict) -> None:
    rm = doc["range_model"]
    terms = rm.get("terms") or {}
    cam = doc["camera"]
    print(f"\n{name}: {doc['calibration']['n_images_used']} images, {cam['image_size_px'][0]}x{cam['image_size_px'][1]} "
          f"px, {cam['model']}; sigma(range) {rm['form']} over {rm['valid_range_m'][0]:.2f}-{rm['valid_range_m'][1]:.2f} m")
    print(f"   {'term':<8}{'kept':>6}{'a':>9}{'a 95% CI':>20}{'b':>9}{'x range':>16}{'QAIC gain':>11}{'c-hat':>7}")
    for term in ("tilt", "radius"):
        t = terms.get(term) or {}
        if "params" not in t:
            print(f"   {term:<8}{'no':>6}   {t.get('reason', 'not fitted')}")
            continue
        ci = (t.get("ci95") or {}).get("a") or [math.nan, math.nan]
        lo, hi = t["valid_x"]
        print(f"   {term:<8}{'yes' if t['kept'] else 'no':>6}{t['params']['a']:>9.3f}"
              f"{f'[{ci[0]:.3f}, {ci[1]:.3f}]':>20}{t['params']['b']:>9.3f}"
              f"{f'{lo:.3f}-{hi:.3f}':>16}{t['qaic_gain']:>11.1f}{t['c_hat']:>7.2f}")
    model = load_model(doc)
    r = 0.5 * sum(rm["valid_range_m"])
    tilt_max = math.acos(1.0 / terms["tilt"]["valid_x"][1]) if "valid_x" in terms.get("tilt", {}) else 0.0
    f_px = math.sqrt(cam["fx"] * cam["fy"])
    radius_max = f_px * math.sqrt(terms["radius"]["valid_x"][1] - 1.0) if "valid_x" in terms.get("radius", {}) else 0.0
    cells = [("face-on, centre", 0.0, 0.0), (f"tilt {math.degrees(tilt_max):.0f} deg", tilt_max, 0.0),
             (f"radius {radius_max:.0f} px", 0.0, radius_max),
             ("both", tilt_max, radius_max)]
    print(f"   sigma at {r:.2f} m (px): marginal sigma(range) {float(model.sigma_px(r)):.4f}; "
          + ", ".join(f"{label} {float(model.sigma_px(r, tilt_rad=t, radius_px=q)):.4f}" for label, t, q in cells))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sets", default=",".join(SETS), help=f"comma-separated, of {', '.join(SETS)}")
    args = ap.parse_args()
    print("R per observation: sigma = sigma_c(r) * m_tilt(x_t) * m_radius(x_r), x_t = 1 / cos(tilt), "
          "x_r = 1 + (radius / f)^2; a term kept when QAIC(constant) - QAIC(linear) > 4")
    with tempfile.TemporaryDirectory() as tmp:
        for name in args.sets.split(","):
            print_set(name, analyze(name, Path(tmp) / f"{name}.json"))


if __name__ == "__main__":
    main()

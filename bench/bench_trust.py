"""Can the noise model be trusted? Every figure of docs/trust.md, on known truth and real photographs.

1. Projection uncertainty against mrcal (Debian's python3-mrcal through /usr/bin/python3): the
   three real sets in tests/data solved by both, mrcal.projection_uncertainty over the imager at
   two ranges and at infinity; the ratio camsensor / mrcal.
2. Pure noise shaped like a toolbox example (640x480 radtan camera, 8x6 board, 10 images):
   the held-out mean NIS, coverage, per-image chi2 and smooth-part ratios over seeds, beside
   their expected values, and how often any validation finding fires.
3. The same with a smooth field in each image (about a third of the residual variance): the
   smooth ratio, how often the correlated-error finding fires, and the told std against the
   fold spread (the per-corner std beside it).
4. The model error in parts: each part injected alone (core/synthetic_residuals.py), recovered.
5. The real sets: verdict, model-error shares, cross-validation, told / per-corner std, form.
6. Check a camera: unseen images pass, a 0.5% longer focal length and another camera fail.

    python bench/bench_trust.py [--seeds 10] [--no-real]
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import argparse  # noqa: E402
import json  # noqa: E402
import subprocess  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

from camsensor.core.analysis import AnalysisOptions, ImageInput, SessionInput, run_analysis  # noqa: E402
from camsensor.core.board import BoardSpec  # noqa: E402
from camsensor.core.calibration import View, calibrate  # noqa: E402
from camsensor.core.calibration_state import CalibrationState  # noqa: E402
from camsensor.core.detection import Detection, detect_bytes  # noqa: E402
from camsensor.core.health_check import check_camera  # noqa: E402
from camsensor.core.model_error import model_error  # noqa: E402
from camsensor.core.projection_uncertainty import (  # noqa: E402
    pixel_grid,
    reference_projection_cov,
    unproject,
    worst_axis_sigma_px,
)
from camsensor.core.residuals import compute_residuals  # noqa: E402
from camsensor.core.synthetic_residuals import model_error_views  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "tests" / "data"
ORACLE = Path(__file__).with_name("mrcal_oracle.py")
REAL = {"opencv_left": ("opencv_left_right/left*.jpg", BoardSpec.chessboard(9, 6, 25), "radtan", "LENSMODEL_OPENCV4"),
        "studio_1080p": ("pycalib_chessboard_1080p/*.jpg", BoardSpec.chessboard(10, 7, 160), "opencv5",
                         "LENSMODEL_OPENCV5"),
        "gopro_charuco": ("pycalib_charuco_gopro_720p/*.jpg", BoardSpec.parse("charuco:18x9:20:15:DICT_4X4_250"),
                          "opencv5", "LENSMODEL_OPENCV5")}
VALIDATION_CODES = {"coverage_low", "coverage_high", "image_chi2_high", "correlated_within_image"}


def detections(pattern: str, board) -> list[Detection]:
    return [detect_bytes(p.read_bytes(), board, name=p.name) for p in sorted(DATA.glob(pattern))]


def analyse(board, dets, model, session=("all", None), plot_data=False) -> dict:
    images = [ImageInput(d.name, session[0], d) for d in dets]
    return run_analysis(board, [SessionInput(*session)], images, AnalysisOptions(model=model), plot_data=plot_data)


def sample_analysis(sample, model="radtan") -> dict:
    dets = [Detection(v.name, True, None, sample.image_size_px, v.image_points_px, v.ids) for v in sample.views]
    return analyse(sample.board, dets, model, ("45-90cm", (0.45, 0.9)))


def toolbox_like(seed: int, field_px: float = 0.0):
    return model_error_views(np.random.default_rng(seed), board=BoardSpec.chessboard(8, 6, 30.0), n_per_band=10,
                             bands=((0.45, 0.9),), camera_model="radtan", per_image_field_px=field_px)


def against_mrcal(real_dets) -> None:
    print("1. projection uncertainty, camsensor / mrcal.projection_uncertainty (worst direction), 8x6 grid")
    for name, (_, board, model, lensmodel) in REAL.items():
        dets = [d for d in real_dets[name] if d.found]
        views = [View(d.name, board.object_points_m(d.ids), d.corners_px, d.ids) for d in dets]
        cal = calibrate(views, dets[0].image_size_px, model=model)
        u, v = pixel_grid(cal.camera.image_size_px, (8, 6))
        uu, vv = np.meshgrid(u, v)
        px = np.c_[uu.ravel(), vv.ravel()]
        rays = unproject(cal.camera, px)
        board_range = round(float(np.median([np.linalg.norm(T[:3, 3]) for T in cal.T_cam_board])), 2)
        job = {"lensmodel": lensmodel, "imagersize": list(cal.camera.image_size_px), "spacing_m": board.square_m,
               "board_wh": [board.cols, board.rows],
               "frames": [{"ids": x.ids.tolist(), "uv": x.image_points_px.tolist()} for x in views],
               "intrinsics": cal.camera.params.tolist(), "T_cam_board": [T.tolist() for T in cal.T_cam_board],
               "pixels": px.tolist(), "ranges_m": [board_range], "observed_pixel_uncertainty": cal.sigma0_px}
        run = subprocess.run(["/usr/bin/python3", str(ORACLE)], input=json.dumps(job), capture_output=True, text=True)
        if run.returncode:
            print(f"   {name}: mrcal not available ({run.stderr.strip().splitlines()[-1:]})")
            continue
        theirs = json.loads(run.stdout)["worstdirection_stdev"]
        for key, r in ((str(board_range), board_range), ("inf", None)):
            if r is None:
                ours = worst_axis_sigma_px(reference_projection_cov(cal, rays, at_infinity=True))
            else:
                ours = worst_axis_sigma_px(reference_projection_cov(cal, rays / np.linalg.norm(rays, axis=1)[:, None] * r))
            m = np.array(theirs[key], dtype=float)
            ok = np.isfinite(m) & np.isfinite(ours)
            ratio = ours[ok] / m[ok]
            where = "infinity" if r is None else f"{r:.2f} m"
            print(f"   {name:<14} at {where:<9} median {np.median(ours[ok]):.4f} px (mrcal {np.median(m[ok]):.4f}), "
                  f"ratio {ratio.min():.6f}-{ratio.max():.6f} over {ok.sum()} cells")


def pure_noise(seeds: int) -> None:
    print(f"\n2. pure noise, 8x6 board, 10 images, radtan, {seeds} seeds: held-out statistics and their expected values")
    rows, fired = [], 0
    for seed in range(seeds):
        r = sample_analysis(toolbox_like(seed))
        v = r["validation"]
        rows.append((v["mean_nis"], v["mean_nis_expected"], v["coverage95"], v["coverage95_expected"],
                     v["images"]["chi2_ratio"], v["images"]["smooth_chi2_ratio"]))
        fired += bool({f["code"] for f in r["trust"]["findings"]} & VALIDATION_CODES)
    a = np.array(rows)
    nis = a[:, 0] / a[:, 1]
    print(f"   mean NIS {a[:, 0].mean():.4f} against expected {a[:, 1].mean():.4f} (2 without the fold calibration's "
          f"error): ratio {nis.mean():.4f} (per-seed sd {nis.std(ddof=1):.4f})")
    print(f"   coverage95 {a[:, 2].mean():.4f} against expected {a[:, 3].mean():.4f}; per-image chi2/dof "
          f"{a[:, 4].mean():.4f} (sd {a[:, 4].std(ddof=1):.4f}); smooth part {a[:, 5].mean():.4f} "
          f"(sd {a[:, 5].std(ddof=1):.4f})")
    print(f"   a validation finding fired on {fired} of {seeds} seeds")


def correlated(seeds: int) -> None:
    print(f"\n3. a smooth field in each image, 8x6 board, 10 images, {seeds} seeds")
    shares, smooth, fired, told, corner = [], [], 0, [], []
    for seed in range(seeds):
        r = sample_analysis(toolbox_like(seed, 0.35))
        shares.append(r["model_error"]["shares"]["per_image"])
        smooth.append(r["validation"]["images"]["smooth_chi2_ratio"])
        cov = r["validation"]["coverage95"]
        fired += "correlated_within_image" in {f["code"] for f in r["trust"]["findings"]}
        for p in r["precision"].values():
            told.append(p["fold_spread"] / p["std"])
            corner.append(p["fold_spread"] / p["std_per_corner"])
    print(f"   per-image share {np.mean(shares):.3f}, held-out coverage (last seed) {cov:.3f}; smooth chi2/dof "
          f"{np.mean(smooth):.2f} ({np.min(smooth):.2f}-{np.max(smooth):.2f}); the finding fired on {fired} of {seeds}")
    print(f"   fold spread over the told std, rms over intrinsics and seeds: {np.sqrt(np.mean(np.square(told))):.2f} "
          f"(over the per-corner std: {np.sqrt(np.mean(np.square(corner))):.2f})")


def parts() -> None:
    print("\n4. model error in parts, each injected alone (opencv5, 10x7 board, 30 images, 0.2 px noise): "
          "recovered share (truth)")
    for name, kw in (("image_field", {"image_field_px": 1.5}), ("board_field", {"board_bow_mm": 1.5}),
                     ("square_colour", {"colour_offset_px": 0.3}), ("per_image", {"per_image_field_px": 0.15}),
                     ("none", {})):
        smp = model_error_views(np.random.default_rng(1), **kw)
        cal = calibrate(smp.views, smp.image_size_px, model="opencv5")
        c = compute_residuals(cal.camera, smp.views, cal.T_cam_board, leverage=cal.leverage)
        state = CalibrationState(cal)
        found = model_error(cal, smp.views, c, smp.board.cols, smp.image_size_px, state=state)
        total = float(np.sum(c.residual_px ** 2))
        truth = {k: float(np.sum((f - state.absorbed(f[:, :, None])[:, :, 0]) ** 2)) / total
                 for k, f in smp.parts_px.items()}
        print(f"   {name:<14} " + ", ".join(f"{k} {found.shares[k]:+.3f} ({truth[k]:.3f})" for k in truth))


def real(real_dets) -> None:
    print("\n5. the real sets in tests/data, one untagged session each")
    for name, (_, board, model, _) in REAL.items():
        t = time.perf_counter()
        r = analyse(board, [d for d in real_dets[name] if d.found], model)
        dt = time.perf_counter() - t
        sm, v = r["sensor_model"], r["validation"]
        sh = r["model_error"]["shares"]
        print(f"   {name} ({model}, {sm['calibration']['n_images_used']} images, analysis {dt:.1f} s): verdict "
              f"{sm['trust']['verdict']}; next step: {sm['trust']['next_step']}")
        print("     model error: " + ", ".join(f"{k} {x:.2f}" for k, x in sh.items())
              + f"; R inflated by the target {r['model_error']['r_inflation_from_target']:.2f}x")
        if "skipped" not in v:
            im = v["images"]
            print(f"     cross-validation: coverage {v['coverage95']:.3f} (expected {v['coverage95_expected']:.3f}), "
                  f"mean NIS {v['mean_nis']:.2f} (expected {v['mean_nis_expected']:.2f}), image chi2/dof "
                  f"{im['chi2_ratio']:.2f}, smooth {im['smooth_chi2_ratio']:.2f}")
        prec = r["precision"]
        print("     told / per-corner std: " + ", ".join(f"{k} {p['std'] / p['std_per_corner']:.1f}x" for k, p in prec.items()
                                                      if p["std_per_corner"]))
        print("     fold spread / told std: " + ", ".join(f"{k} {p['fold_spread'] / p['std']:.1f}" for k, p in prec.items()
                                                       if p.get("fold_spread") is not None and p["std"]))
        rm = sm["range_model"]
        print(f"     form {rm['form']} ({rm['fit']['form_choice']}); projection uncertainty median "
              f"{sm['projection_uncertainty']['median_px']:.3f} px, at infinity "
              f"{sm['projection_uncertainty']['at_infinity']['median_px']:.3f} px")


def checks(real_dets) -> None:
    print("\n6. check a camera")
    board = REAL["studio_1080p"][1]
    dets = real_dets["studio_1080p"]
    model = analyse(board, dets[:20], "opencv5")["sensor_model"]
    c = (model["camera"]["cx"], model["camera"]["cy"])
    scaled = [Detection(d.name, True, None, d.image_size_px, (d.corners_px - c) * 1.005 + c, d.ids) for d in dets[20:]]
    for tag, fresh in (("studio: 9 unseen images", dets[20:]), ("studio: the same, focal +0.5%", scaled)):
        out = check_camera(model, board, fresh)
        d = out["drift"]
        print(f"   {tag:<34} verdict {out['verdict']:<8} coverage {out['held_out']['coverage95']:.3f}, drift chi2 "
              f"{d['chi2']:.1f} on {d['dof']} dof (p {d['p_value_chi2']:.2g}), focal z {d['focal_scale']['z']:+.1f}, "
              f"p {d['p_value']:.2g}; flags a focal change of {100 * d['focal_scale']['smallest_focal_change']:.2f}%")
    board = REAL["opencv_left"][1]
    left = analyse(board, real_dets["opencv_left"], "radtan")["sensor_model"]
    right = detections("opencv_left_right/right*.jpg", board)
    out = check_camera(left, board, right)
    print(f"   {'OpenCV left model, right images':<34} verdict {out['verdict']:<8} coverage "
          f"{out['held_out']['coverage95']:.3f}, drift p {out['drift']['p_value']:.2g}")
    b = BoardSpec.chessboard(10, 7, 40.0)
    bands = ((0.5, 0.7), (0.7, 0.9), (0.9, 1.1))
    train = model_error_views(np.random.default_rng(1), n_per_band=12, camera_model="radtan", board=b, bands=bands,
                              noise_px=0.1)
    fresh = model_error_views(np.random.default_rng(2), n_per_band=6, camera_model="radtan", board=b, bands=bands,
                              noise_px=0.1)
    dets = lambda s, k=1.0, c=(0, 0): [Detection(v.name, True, None, s.image_size_px,  # noqa: E731
                                                 (v.image_points_px - c) * k + c, v.ids) for v in s.views]
    model = analyse(b, dets(train), "radtan", ("50-110cm", (0.5, 1.1)))["sensor_model"]
    c = np.array([model["camera"]["cx"], model["camera"]["cy"]])
    for tag, fresh_dets in (("synthetic: 18 unseen images", dets(fresh)),
                            ("synthetic: the same, focal +0.5%", dets(fresh, 1.005, c))):
        out = check_camera(model, b, fresh_dets)
        d = out["drift"]
        print(f"   {tag:<34} verdict {out['verdict']:<8} drift chi2 {d['chi2']:.1f} on {d['dof']} dof "
              f"(p {d['p_value_chi2']:.2g}), focal z {d['focal_scale']['z']:+.1f}, p {d['p_value']:.2g}")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=10)
    parser.add_argument("--no-real", action="store_true")
    args = parser.parse_args()
    started = time.perf_counter()
    real_dets = {} if args.no_real else {name: detections(p, b) for name, (p, b, _, _) in REAL.items()}
    if not args.no_real:
        against_mrcal(real_dets)
    pure_noise(args.seeds)
    correlated(max(3, args.seeds // 3))
    parts()
    if not args.no_real:
        real(real_dets)
        checks(real_dets)
    print(f"\nruntime {time.perf_counter() - started:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

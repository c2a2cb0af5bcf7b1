"""The rig pipeline: pair -> joint calibration -> each camera's analysis -> pair noise -> checks.

`run_rig_analysis` returns one result document: camera 0's analysis as run_analysis gives it (so
every single-camera view and export reads it unchanged), plus
- "rig": the joint calibration, the transforms, the baselines, the pair noise, the rectification,
  the checks and the pairing (every image that paired with nothing, with the reason);
- "rig_cameras": {name: the analysis of each other camera};
- "rig_plots": what the dashboard draws (board poses, rectified corners, depth-noise curves).
Its "sensor_model" is camera 0's model with a "rig" section: one camera block per camera, the
transforms named with their direction, the pair noise (docs/rigs.md, docs/sensor-model.md).
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, replace
from functools import partial
from typing import Any

import numpy as np
import numpy.typing as npt

from .analysis import ImageInput, SessionInput, _select_images, run_analysis
from .board import BoardSpec
from .calibration import View
from .detection import Detection
from .groups import bin_edges_m, measured_groups
from .options import AnalysisOptions
from .rig import rotation_vector, skew, transform_name
from .rig_calibration import RigCalibration, RigObservation, calibrate_rig
from .rig_checks import (check_baseline_units, check_direction, check_expected_baseline, check_rectification)
from .rig_noise import DEPTH_FORMULA, PairGroup, camera_sigma_rows, depth_curve, pair_noise
from .rig_options import RigOptions
from .rig_pairing import pair_images
from .rig_rectify import epipolar_residuals, rectify_pair, summarize_across

STD_NOISE_MODEL = ("1 sigma by the delta method on the joint solve's covariance under the noise as measured: "
                   "each camera's own sigma per axis and the left/right correlation of the same corner "
                   "(the *_independent_* values assume one sigma and no correlation, as the solve alone does)")
RIG_CONVENTION = ("T_<to>_<from> maps points in camera <from>'s frame into camera <to>'s: p_to = R p_from + t, "
                  "metres (the direction of cv2.stereoCalibrate's R, T and Kalibr's T_cn_cnm1); camera 0 is the "
                  "reference frame")


@dataclass
class RigImageInput:
    name: str              # unique in the analysis (e.g. "cam0/left01.jpg")
    session: str
    camera: str
    detection: Detection
    pair_name: str = ""    # the name pairing compares (default: the last part of `name`)

    def __post_init__(self) -> None:
        if not self.pair_name:
            self.pair_name = self.name.replace("\\", "/").rsplit("/", 1)[-1]


Progress = Callable[[str, float], None]


def run_rig_analysis(board: BoardSpec, sessions: list[SessionInput], images: list[RigImageInput],
                     options: AnalysisOptions | None = None, rig_options: RigOptions | None = None,
                     progress: Progress | None = None, inputs: dict[str, Any] | None = None, plot_data: bool = True,
                     executor: Any = None) -> dict[str, Any]:   # executor: run_analysis's (submit(fn) -> future)
    """Analyse a rig's detected images: the whole single-camera method per camera, on the joint solve.

    Parameters
    ----------
    board : BoardSpec
    sessions : list of SessionInput
        Range-tagged sessions as for run_analysis; each holds images of every camera.
    images : list of RigImageInput
        Each with its session, its camera (one of rig_options.cameras) and its Detection.
    options : AnalysisOptions
        Applied to every camera (model, fix, range bins, bootstrap, ...); `exclude` by image name.
    rig_options : RigOptions
        Camera names (camera 0 first), the pairing rule, the datasheet baseline, the rectification alpha.

    Returns
    -------
    dict
        The result document (module docstring). ValueError when it cannot run (fewer than 3 usable
        images of a camera, cameras that share no frame, unknown cameras or sessions).
    """
    options = options or AnalysisOptions()
    rig_options = rig_options or RigOptions()
    report = progress or (lambda stage, fraction: None)
    cameras = rig_options.cameras
    if options.board_warp:
        raise ValueError("the board warp is not estimated for rigs yet: analyse without --board-warp")
    _check_inputs(sessions, images, cameras, options)

    # 1. frames: pairing within each session
    report("pair images", 0.0)
    frame_of: dict[str, int] = {}
    unpaired: list[dict[str, Any]] = []
    session_of_frame: dict[int, str] = {}
    rules = {}
    for s in sessions:
        mine = [img for img in images if img.session == s.label]
        # the name pairing compares; where two images of one camera share it, their full names
        twice = {k for k, n in Counter((img.camera, img.pair_name) for img in mine).items() if n > 1}
        key_of = {img.name: img.name if (img.camera, img.pair_name) in twice else img.pair_name for img in mine}
        name_of = {(img.camera, key_of[img.name]): img.name for img in mine}
        present = {c: [key_of[img.name] for img in mine if img.camera == c] for c in cameras}
        present = {c: n for c, n in present.items() if n}
        if len(present) < 2:
            for img in mine:
                unpaired.append({"camera": img.camera, "name": img.name, "session": s.label,
                                 "reason": f"session {s.label} has no images of the other cameras: "
                                           f"used for {img.camera} alone"})
                frame_of[f"{img.camera}\0{img.name}"] = len(session_of_frame)
                session_of_frame[len(session_of_frame)] = s.label
            continue
        pairing = pair_images(present, rig_options.pair_by, rig_options.max_skew_ms / 1e3)
        rules[s.label] = pairing.rule
        for fr in pairing.frames:
            fid = len(session_of_frame)
            session_of_frame[fid] = s.label
            for c, n in fr.images.items():
                frame_of[f"{c}\0{name_of[(c, n)]}"] = fid
        for u in pairing.unpaired:
            unpaired.append({**u, "name": name_of[(u["camera"], u["name"])], "session": s.label})

    # 2. each camera's usable images, as run_analysis would select them
    per_cam_rows, observations = {}, []
    for ci, c in enumerate(cameras):
        imgs = [ImageInput(img.name, img.session, img.detection) for img in images if img.camera == c]
        rows, used = _select_images(imgs, _camera_options(options, imgs))
        per_cam_rows[c] = rows
        for used_img in used:
            det = used_img.detection
            observations.append(RigObservation(ci, frame_of[f"{c}\0{used_img.name}"],
                                               View(used_img.name, board.object_points_m(det.ids),
                                                    det.corners_px, det.ids)))
    sizes = []
    for ci, c in enumerate(cameras):
        obs = [o for o in observations if o.camera == ci]
        if len(obs) < 3:
            reasons = sorted({r["reason"] for r in per_cam_rows[c] if not r["used"] and r["reason"]})[:3]
            raise ValueError(f"camera {c}: only {len(obs)} usable image(s) (need at least 3)"
                             + (f": {'; '.join(reasons)}" if reasons else ""))
        size = next(tuple(r["image_size_px"]) for r in per_cam_rows[c] if r["used"])
        sizes.append(size)

    # 3. the joint solve (fixed intrinsics: each camera's own calibration, as stereoCalibrate's FIX_INTRINSIC)
    report("calibrate the rig", 0.05)
    fixed_cameras = None
    if rig_options.fix_intrinsics:
        from .calibration import calibrate
        fixed_cameras = [calibrate([o.view for o in observations if o.camera == ci], sizes[ci], model=options.model,
                                   fix_aspect_ratio=options.fix_aspect_ratio, fix=options.fix, leverage=False).camera
                         for ci in range(len(cameras))]
    rc = calibrate_rig(observations, cameras, sizes, model=options.model, fix_aspect_ratio=options.fix_aspect_ratio,
                       fix=options.fix, fixed_cameras=fixed_cameras,
                       progress=lambda f: report("calibrate the rig", 0.05 + 0.25 * f))

    # 4. each camera's analysis on its share of the joint solve (range tags as today)
    results = {}
    for ci, c in enumerate(cameras):
        order = {o.view.name: k for k, o in enumerate(rc.camera_observations(ci))}
        imgs = [ImageInput(img.name, img.session, img.detection) for img in images if img.camera == c]
        imgs.sort(key=lambda img: order.get(img.name, len(order)))
        cam_sessions = [s for s in sessions if any(img.session == s.label for img in imgs)]
        start, span = 0.3 + 0.5 * ci / len(cameras), 0.5 / len(cameras)
        results[c] = run_analysis(
            board, cam_sessions, imgs, _camera_options(options, imgs),
            progress=partial(_camera_progress, report, c, start, span),
            inputs={**(inputs or {}), "camera": c}, plot_data=plot_data, executor=executor,
            calibration=rc.camera_calibration(ci))

    # 5. pair noise, rectification, checks
    report("pair noise", 0.82)
    rng = np.random.default_rng(options.bootstrap_seed)
    pair_docs: list[dict[str, Any]] = []
    rect_docs: list[dict[str, Any]] = []
    plots: dict[str, Any] = {"pairs": []}
    warnings = list(rc.warnings)
    checks: dict[str, Any] = {}
    for ci in range(1, len(cameras)):
        if (0, ci) not in rc.corner_pairs:
            warnings.append(f"{cameras[ci]} never saw a board corner at the same instant as {cameras[0]}: "
                            "no pair noise or rectification for them")
            continue
        rect, rect_error = None, None
        try:
            rect = rectify_pair(rc.cameras[0], rc.cameras[ci], rc.T(ci, 0), alpha=rig_options.rectify_alpha)
        except ValueError as exc:
            rect_error = str(exc)
        groups = _pair_groups(rc, 0, ci, sessions, session_of_frame, options)
        noise = pair_noise(rc, 0, ci, groups, session_of_frame, rect, n_resamples=options.bootstrap_resamples, rng=rng)
        pair_docs.append(noise)
        plots["pairs"].append(_pair_plot(rc, 0, ci, rect, noise))
        if rect is not None:
            across = _across(rc, 0, ci, rect)
            summary = summarize_across(across)
            predicted = _predicted_across(noise)
            rect_docs.append({"pair": [cameras[0], cameras[ci]], **rect, "epipolar": summary,
                              "predicted_across_rms_px": predicted})
            warnings += check_rectification(summary, predicted, (cameras[0], cameras[ci]))
        else:
            rect_docs.append({"pair": [cameras[0], cameras[ci]], "skipped": rect_error})
    # the extrinsics' covariance under the noise as measured: each camera's sigma and the pairs' correlation
    extrinsics_cov = rc.extrinsics_covariance_with(camera_sigma_rows(rc), _pair_correlation(pair_docs, cameras))
    baselines = []
    for ci in range(1, len(cameras)):
        plain = rc.baseline(ci)
        baselines.append({**rc.baseline(ci, extrinsics_cov=extrinsics_cov[ci]), **_epipolar_matrices(rc, 0, ci),
                          "baseline_std_independent_m": plain["baseline_std_m"],
                          "rotation_std_independent_deg": plain["rotation_std_deg"],
                          "std_noise_model": STD_NOISE_MODEL})
    for b in baselines:
        warnings += check_baseline_units(b, board.square_m)
        finding, w = check_direction(b, (b["pair"][0], b["pair"][1]))
        checks.setdefault("direction", []).append(finding)
        warnings += w
    if baselines:
        expected, w = check_expected_baseline(baselines[0], rig_options.expected_baseline_mm)
        if expected:
            checks["expected_baseline"] = expected
        warnings += w

    report("rig model", 0.95)
    rig_section = _rig_section(rc, results, baselines, extrinsics_cov, pair_docs, rect_docs, checks, warnings,
                               unpaired, rules, session_of_frame, rig_options)
    doc = dict(results[cameras[0]])
    doc["warnings"] = warnings + [f"{cameras[0]}: {w}" for w in doc.get("warnings", [])]
    doc["sensor_model"] = {**doc["sensor_model"], "rig": _model_rig_section(rig_section)}
    doc["rig"] = rig_section
    doc["rig_cameras"] = {c: results[c] for c in cameras[1:]}
    if plot_data:
        plots["frames"] = [{"frame": f, "session": session_of_frame.get(f),
                            "T_cam0_board": np.round(T[:3], 6).tolist()}
                           for f, T in enumerate(rc.T_cam0_board) if T is not None]
        doc["rig_plots"] = plots
    report("done", 1.0)
    return doc


def _camera_progress(report: Progress, camera: str, start: float, span: float, stage: str, f: float) -> None:
    """A camera's run_analysis progress as its share [start, start + span] of the rig's."""
    report(f"{camera}: {stage}", start + span * f)


def _check_inputs(sessions: list[SessionInput], images: list[RigImageInput], cameras: list[str],
                  options: AnalysisOptions) -> None:
    labels = [s.label for s in sessions]
    if len(set(labels)) < len(labels):
        raise ValueError("session labels must be unique")
    unknown = sorted({img.session for img in images} - set(labels))
    if unknown:
        raise ValueError(f"images refer to unknown session(s): {', '.join(unknown)}")
    strangers = sorted({img.camera for img in images} - set(cameras))
    if strangers:
        raise ValueError(f"images of unknown camera(s) {', '.join(strangers)}: the rig has {', '.join(cameras)}")
    names = [img.name for img in images]
    if len(set(names)) < len(names):
        raise ValueError("image names must be unique in a rig analysis (prefix them with their camera)")
    missing = [c for c in cameras if not any(img.camera == c for img in images)]
    if missing:
        raise ValueError(f"camera(s) {', '.join(missing)} have no images")
    unknown_ex = sorted(set(options.exclude) - set(names))
    if unknown_ex:
        raise ValueError(f"cannot exclude unknown image(s): {', '.join(unknown_ex)}")


def _camera_options(options: AnalysisOptions, imgs: list[ImageInput]) -> AnalysisOptions:
    names = {img.name for img in imgs}
    return replace(options, exclude=tuple(x for x in options.exclude if x in names))


def _pair_correlation(pair_docs: list[dict[str, Any]], cameras: list[str]
                      ) -> dict[tuple[int, int], npt.ArrayLike]:
    """{(0, c): (rho_u, rho_v)} of every pair's "all" group (0 where it has none)."""
    out: dict[tuple[int, int], npt.ArrayLike] = {}
    for pn in pair_docs:
        g = next((g for g in pn["groups"] if g["source"] == "all"), None)
        rho = [0.0 if (g is None or v is None) else float(np.clip(v, -0.99, 0.99)) for v in
               (g["correlation_uv"] if g else (None, None))]
        out[(cameras.index(pn["pair"][0]), cameras.index(pn["pair"][1]))] = tuple(rho)
    return out


def _pair_groups(rc: RigCalibration, a: int, b: int, sessions: list[SessionInput], session_of_frame: dict[int, str],
                 options: AnalysisOptions) -> list[PairGroup]:
    """The pairs grouped as each camera's corners are: by session tag (tagged sessions), by
    measured range from camera a (options.range_bins), and all together."""
    rows_a, _ = rc.corner_pairs[(a, b)]
    frame = np.array([rc.observations[k].frame for k in rc.observation_of_row[rows_a]])
    session = np.array([session_of_frame.get(int(f), "") for f in frame])
    points = _fitted_points(rc, a, rows_a)
    range_m = (np.linalg.norm(points, axis=1) if options.range_kind == "euclidean" else points[:, 2])
    groups = [PairGroup(s.label, "tag", s.range_m, np.flatnonzero(session == s.label))
              for s in sessions if s.range_m is not None and np.any(session == s.label)]
    groups += [PairGroup(g.label, "measured", g.range_m, g.index)
               for g in measured_groups(range_m, bin_edges_m(range_m, options.range_bins))]
    groups.append(PairGroup("all", "all", None, np.arange(len(rows_a))))
    return [g for g in groups if len(g.index) >= 3]


def _fitted_points(rc: RigCalibration, a: int, rows: np.ndarray) -> np.ndarray:
    """The fitted board corners of these rows, in camera a's frame."""
    board_m = np.concatenate([o.view.object_points_m for o in rc.observations])[rows]
    obs_k = rc.observation_of_row[rows]
    out = np.empty((len(rows), 3))
    for k in np.unique(obs_k):
        sel = obs_k == k
        T = rc.T_cam_cam0[a] @ rc.frame_pose(rc.observations[k].frame)
        out[sel] = board_m[sel] @ T[:3, :3].T + T[:3, 3]
    return out


def _observed(rc: RigCalibration, rows: np.ndarray) -> np.ndarray:
    observed_px: np.ndarray = np.concatenate([o.view.image_points_px for o in rc.observations])[rows]
    return observed_px


def _across(rc: RigCalibration, a: int, b: int, rect: dict[str, Any]) -> np.ndarray:
    rows_a, rows_b = rc.corner_pairs[(a, b)]
    ep = epipolar_residuals(rect, rc.cameras[a], rc.cameras[b], _observed(rc, rows_a), _observed(rc, rows_b))
    across_px: np.ndarray = ep["across_px"]
    return across_px


def _predicted_across(noise: dict[str, Any]) -> float | None:
    """RMS disparity across the epipolar lines the corners' own noise gives: the across-axis
    sigma_a^2 + sigma_b^2 - 2 rho sigma_a sigma_b of the whole set of pairs."""
    g = next((g for g in noise["groups"] if g["source"] == "all"), None)
    if g is None:
        return None
    (sa, sb) = (np.array(v) for v in g["sigma_px"].values())
    rho = g["correlation_uv"][1]
    if rho is None:
        return None
    return float(math.sqrt(max(sa[1] ** 2 + sb[1] ** 2 - 2 * rho * sa[1] * sb[1], 0.0)))


def _epipolar_matrices(rc: RigCalibration, a: int, b: int) -> dict[str, Any]:
    """OpenCV's essential and fundamental matrices of the pair (x_b^T E x_a = 0 in normalised
    coordinates, u_b^T F u_a = 0 in undistorted pixels): E = [t]x R, F = K_b^-T E K_a^-1."""
    T = rc.T(b, a)
    E = skew(T[:3, 3]) @ T[:3, :3]
    F = np.linalg.inv(rc.cameras[b].camera_matrix()).T @ E @ np.linalg.inv(rc.cameras[a].camera_matrix())
    return {"E": E.tolist(), "F": (F / F[2, 2] if abs(F[2, 2]) > 1e-12 else F).tolist()}


def _pair_plot(rc: RigCalibration, a: int, b: int, rect: dict[str, Any] | None,
               noise: dict[str, Any]) -> dict[str, Any]:
    """The dashboard's data of a pair: rectified corners with their disparity across the epipolar
    lines (or raw pixels without a rectification) and the depth-noise curve with its group points."""
    rows_a, rows_b = rc.corner_pairs[(a, b)]
    frame = [int(rc.observations[k].frame) for k in rc.observation_of_row[rows_a]]
    out: dict[str, Any] = {"pair": [rc.camera_names[a], rc.camera_names[b]], "frame": frame}
    r6: Callable[[np.ndarray], list[float]] = lambda x: [round(float(v), 6) for v in x]  # noqa: E731
    if rect is not None:
        ep = epipolar_residuals(rect, rc.cameras[a], rc.cameras[b], _observed(rc, rows_a), _observed(rc, rows_b))
        out.update({"rect_u_px": r6(ep["rect_a_px"][:, 0]), "rect_v_px": r6(ep["rect_a_px"][:, 1]),
                    "across_px": r6(ep["across_px"]), "disparity_px": r6(ep["disparity_px"]),
                    "horizontal": rect["horizontal"]})
        points = [g for g in noise["groups"] if g.get("depth_sigma_m") is not None and g["source"] != "all"]
        all_g = next((g for g in noise["groups"] if g["source"] == "all" and g.get("disparity_sigma_px")), None)
        if all_g:
            depth = _fitted_points(rc, a, rows_a)[:, 2]
            z = np.linspace(max(0.05, depth.min() * 0.8), depth.max() * 1.25, 60)
            sd = all_g["disparity_sigma_px"]
            lo_hi = all_g.get("disparity_sigma_ci95_px") or [sd, sd]
            f, B = noise["f_px"], noise["baseline_m"]
            out["depth_noise"] = {
                "formula": DEPTH_FORMULA, "f_px": f, "baseline_m": B, "disparity_sigma_px": sd,
                "depth_m": z.tolist(), "sigma_m": depth_curve(f, B, sd, z).tolist(),
                "lo_m": depth_curve(f, B, lo_hi[0], z).tolist(), "hi_m": depth_curve(f, B, lo_hi[1], z).tolist(),
                "points": [{"label": g["label"], "source": g["source"], "mean_depth_m": g["mean_depth_m"],
                            "depth_sigma_m": g["depth_sigma_m"], "depth_sigma_ci95_m": g["depth_sigma_ci95_m"],
                            "triangulation_sigma_m": g["triangulation_sigma_m"],
                            "triangulation_sigma_ci95_m": g["triangulation_sigma_ci95_m"]} for g in points]}
    else:
        obs = _observed(rc, rows_a)
        out.update({"rect_u_px": r6(obs[:, 0]), "rect_v_px": r6(obs[:, 1])})
    return out


def _rig_section(rc: RigCalibration, results: dict[str, dict[str, Any]], baselines: list[dict[str, Any]],
                 extrinsics_cov: list[np.ndarray | None], pair_docs: list[dict[str, Any]],
                 rect_docs: list[dict[str, Any]], checks: dict[str, Any], warnings: list[str],
                 unpaired: list[dict[str, Any]], rules: dict[str, str], session_of_frame: dict[int, str],
                 rig_options: RigOptions) -> dict[str, Any]:
    names = rc.camera_names
    cameras = []
    for ci, c in enumerate(names):
        model = results[c]["sensor_model"]
        entry = {"name": c, "camera": model["camera"], "range_model": model["range_model"],
                 "range_definition": model.get("range_definition", "euclidean"),
                 "calibration": {k: model["calibration"][k] for k in ("rms_px", "n_images_used", "n_images_rejected")},
                 "T_cam_cam0": np.asarray(rc.T_cam_cam0[ci]).tolist(),
                 "rt_cam_cam0": [*rotation_vector(rc.T_cam_cam0[ci][:3, :3]).tolist(), *rc.T_cam_cam0[ci][:3, 3].tolist()]}
        if ci > 0:
            entry["T_cam_cam0_covariance"] = {"names": ["wx_rad", "wy_rad", "wz_rad", "tx_m", "ty_m", "tz_m"],
                                              "matrix": np.asarray(extrinsics_cov[ci]).tolist(),
                                              "noise_model": STD_NOISE_MODEL}
        cameras.append(entry)
    transforms = {}
    for i in range(len(names)):
        for j in range(len(names)):
            if i != j:
                transforms[transform_name(names[i], names[j])] = rc.T(i, j).tolist()
    return {
        "reference": names[0], "convention": RIG_CONVENTION, "cameras": cameras, "transforms": transforms,
        "baselines": baselines,
        "joint_calibration": {
            "rms_px": rc.rms_px, "sigma0_px": rc.sigma0_px,
            "per_camera_rms_px": dict(zip(names, rc.per_camera_rms_px)), "iterations": rc.iterations,
            "converged": rc.converged, "stop_reason": rc.message, "fixed_intrinsics": rc.fixed_intrinsics,
            "n_frames": len({o.frame for o in rc.observations}),
            "n_corner_pairs": {f"{names[a]}-{names[b]}": int(len(p[0])) for (a, b), p in rc.corner_pairs.items()},
            "covariance": {"names": rc.covariance_names, "matrix": rc.covariance.tolist()}},
        "pairing": {"rule": rules, "max_skew_ms": rig_options.max_skew_ms, "n_frames": len(session_of_frame),
                    "unpaired": unpaired},
        "pair_noise": pair_docs, "rectification": rect_docs, "checks": checks, "warnings": warnings,
        "options": rig_options.to_dict(),
    }


def _model_rig_section(rig: dict[str, Any]) -> dict[str, Any]:
    """The rig section of the sensor-model file: everything a consumer needs, no plot data."""
    keep = ("reference", "convention", "cameras", "transforms", "baselines", "pair_noise", "rectification",
            "checks", "warnings")
    out = {k: rig[k] for k in keep}
    jc = rig["joint_calibration"]
    out["joint_calibration"] = dict(jc.items())
    out["pairing"] = {"rule": rig["pairing"]["rule"], "n_frames": rig["pairing"]["n_frames"],
                      "n_unpaired": len(rig["pairing"]["unpaired"])}
    return out


__all__ = ["RigImageInput", "RigOptions", "run_rig_analysis"]

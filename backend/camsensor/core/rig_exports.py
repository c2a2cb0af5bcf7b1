"""A rig's sensor model as the files SLAM systems and calibration tools read, each in its
consumer's own convention (checked key by key against their readers in tests/core/test_rig_exports.py):

- ``kalibr``   one camchain: cam0..camN, each camN with T_cn_cnm1 (maps camera n-1's points into
               camera n: camsensor's T_camn_camn-1, as Kalibr's ConfigReader reads it);
- ``ros``      one camera_info per camera of the pair, rectified as camera_calibration's stereo
               calibrator writes them: R = R1 / R2 and P = P1 / P2 of cv2.stereoRectify, the right
               camera's P[0, 3] = -f' B (Tx, px m);
- ``orbslam3`` stereo settings for ORB-SLAM3's Settings.cc: Camera1 and Camera2 blocks, Stereo.T_c1_c2
               (maps camera 2's points into camera 1: the inverse of T_cam1_cam0, a float 4x4 as
               Converter::toSophus reads it), Stereo.ThDepth in baselines (Tracking: b * ThDepth);
               for fisheye (KannalaBrandt8) the overlap columns and a warning: readCamera2 takes camera
               2's distortion from the Camera1.k1..k4 keys;
- ``opencv``   one FileStorage YAML with stereo_calib.cpp's keys M1 D1 M2 D2 R T E F R1 R2 P1 P2 Q
               (R, T: cv2.stereoCalibrate's, camera 0 into camera 1, metres);
- ``mrcal``    one .cameramodel per camera, its extrinsics rt_fromref = camera 0 into that camera;
- ``json``     the camsensor sensor model itself (a rig section beside camera 0's model).

Each camera's own keys come from the single-camera writers of export_formats.py; this module adds
what a pair needs. Numpy-free, like export_formats (the web process writes downloads).
`rig_export_files(doc, fmt)` -> (files, warnings), files = [(file key, name suffix, text)].
"""

from __future__ import annotations

import json
import math
import re
from functools import partial
from collections.abc import Callable, Iterable, Sequence
from typing import Any

from .export_formats import (_camera, _cv_matrix, _num, _nums, _pinhole5, _MODEL_COEFFS, kalibr_yaml,
                             mrcal_cameramodel, noise_comment_lines, orbslam3_yaml, ros_camera_info_yaml)
from .text_policy import one_line

RIG_FORMATS = ("json", "kalibr", "ros", "orbslam3", "opencv", "mrcal")
DEFAULT_TH_DEPTH_BASELINES = 40.0   # ORB-SLAM2/3's close-point threshold: 40 baselines (Mur-Artal 2017, sec. III)


def rig_section(doc: dict[str, Any]) -> dict[str, Any]:
    rig: dict[str, Any] | None = doc.get("rig") if isinstance(doc, dict) else None
    if not rig or len(rig.get("cameras") or []) < 2:
        raise ValueError("this sensor model is of one camera, not a rig: analyse the cameras together "
                         "(camsensor analyze --rig cam0=... --rig cam1=...)")
    return rig


def camera_document(doc: dict[str, Any], index: int) -> dict[str, Any]:
    """Camera `index` of the rig as a single-camera sensor model (what export_formats writes)."""
    rig = rig_section(doc)
    cam = rig["cameras"][index]
    return {"schema": doc.get("schema"), "camera": cam["camera"], "range_model": cam.get("range_model"),
            "range_definition": cam.get("range_definition", doc.get("range_definition", "euclidean")),
            "calibration": cam.get("calibration", {}), "groups": []}


def rig_export_files(doc: dict[str, Any], fmt: str, *, fps: int = 30, th_depth_baselines: float = DEFAULT_TH_DEPTH_BASELINES,
                     pair: tuple[int, int] = (0, 1)) -> tuple[list[tuple[str, str, str]], list[str]]:
    """The files of the rig `doc` in `fmt` and the warnings its consumer's conventions call for.

    pair: the two cameras (rig indices) of the pair formats (ros, orbslam3, opencv); default the
    first two. ValueError with a reason when the format cannot express the rig."""
    if fmt not in RIG_FORMATS:
        raise ValueError(f"unknown rig export format {fmt!r}: use one of {', '.join(RIG_FORMATS)}")
    rig = rig_section(doc)
    if fmt == "json":
        return [("model", ".json", json.dumps(doc, indent=2))], []
    if fmt == "kalibr":
        return [("camchain", "-camchain.yaml", kalibr_camchain(doc))], []
    if fmt == "mrcal":
        return [(c["name"], f"-{c['name']}.cameramodel", mrcal_rig_camera(doc, i))
                for i, c in enumerate(rig["cameras"])], []
    a, b = _check_pair(rig, pair)
    if fmt == "ros":
        left, right, warnings = ros_stereo(doc, a, b)
        return [(rig["cameras"][a]["name"], f"-{rig['cameras'][a]['name']}-ros.yaml", left),
                (rig["cameras"][b]["name"], f"-{rig['cameras'][b]['name']}-ros.yaml", right)], warnings
    if fmt == "orbslam3":
        text, warnings = orbslam3_stereo(doc, a, b, fps=fps, th_depth_baselines=th_depth_baselines)
        return [("stereo", "-orbslam3-stereo.yaml", text)], warnings
    return [("stereo", "-stereo-opencv.yaml", opencv_stereo(doc, a, b))], []


def rig_export_support(doc: dict[str, Any]) -> dict[str, str | None]:
    """{format: None | the reason it cannot express this rig}."""
    return {fmt: _why_not(partial(rig_export_files, doc, fmt)) for fmt in RIG_FORMATS}


def _why_not(write: Callable[[], object]) -> str | None:
    try:
        write()
    except ValueError as exc:
        return str(exc)
    return None


# ---------------------------------------------------------------- helpers

def _check_pair(rig: dict[str, Any], pair: Sequence[int]) -> tuple[int, int]:
    a, b = (int(v) for v in pair)
    n = len(rig["cameras"])
    if not (0 <= a < n and 0 <= b < n and a != b):
        raise ValueError(f"pair {pair!r}: give two different cameras of the rig's {n}")
    return a, b


def _T(rig: dict[str, Any], to: int, frm: int) -> list[list[float]]:
    names = [c["name"] for c in rig["cameras"]]
    key = f"T_{names[to]}_{names[frm]}"
    try:
        T: list[list[float]] = rig["transforms"][key]
        return T
    except KeyError:
        raise ValueError(f"the rig section lacks {key}: re-run the analysis") from None


def _rectification(rig: dict[str, Any], a: int, b: int) -> dict[str, Any]:
    names = [rig["cameras"][a]["name"], rig["cameras"][b]["name"]]
    for r in rig.get("rectification", []):
        if r.get("pair") == names:
            if r.get("skipped"):
                raise ValueError(f"{names[0]} - {names[1]} has no rectification ({r['skipped']})")
            rectification: dict[str, Any] = r
            return rectification
    raise ValueError(f"the rig has no rectification of {names[0]} - {names[1]} (rectification is computed for "
                     f"pairs with camera {rig['cameras'][0]['name']})")


def _baseline(rig: dict[str, Any], a: int, b: int) -> dict[str, Any] | None:
    names = [rig["cameras"][a]["name"], rig["cameras"][b]["name"]]
    return next((x for x in rig.get("baselines", []) if x.get("pair") == names), None)


def _rig_header(doc: dict[str, Any], rig: dict[str, Any], what: str) -> str:
    """Comment lines: what the file holds, the transform convention, each camera's noise model,
    the baselines and the pair noise."""
    lines = [f"camsensor rig model ({doc.get('schema', 'camsensor.sensor_model/1')}): {what}",
             f"cameras: {', '.join(c['name'] for c in rig['cameras'])} (the first is the reference frame)"]
    for i, c in enumerate(rig["cameras"]):
        for line in noise_comment_lines(camera_document(doc, i))[1:2]:
            lines.append(f"{c['name']}: {line.replace('camsensor noise model: ', 'noise ')}")
    for bl in rig.get("baselines", []):
        lines.append(f"baseline {bl['pair'][0]} - {bl['pair'][1]}: {1e3 * bl['baseline_m']:.3f} +- "
                     f"{1e3 * bl['baseline_std_m']:.3f} mm, rotation {bl['rotation_deg']:.3f} +- "
                     f"{bl['rotation_std_deg']:.3f} deg (1 sigma)")
    for pn in rig.get("pair_noise", []):
        g = next((g for g in pn.get("groups", []) if g.get("source") == "all"), None)
        if g and g.get("correlation") is not None:
            ci = g.get("correlation_ci95") or [math.nan, math.nan]
            lines.append(f"left/right noise correlation {pn['pair'][0]} - {pn['pair'][1]}: {g['correlation']:.3f} "
                         f"(95% {ci[0]:.3f} to {ci[1]:.3f})" + (
                             f"; disparity sigma {g['disparity_sigma_px']:.3f} px, {pn['depth_formula']}"
                             if g.get("disparity_sigma_px") is not None else ""))
    return "".join(f"# {one_line(line)}\n" for line in lines)


def _after_header(text: str) -> str:
    """A single-camera export without its leading '#' comment lines (and %YAML line)."""
    lines = text.splitlines(keepends=True)
    k = 0
    while k < len(lines) and (lines[k].startswith("#") or lines[k].startswith("%YAML")):
        k += 1
    return "".join(lines[k:])


def _matrix_rows(M: Iterable[Iterable[float]]) -> str:
    return "[" + ", ".join(_nums(row) for row in M) + "]"


# ---------------------------------------------------------------- Kalibr

def kalibr_camchain(doc: dict[str, Any]) -> str:
    """Kalibr camchain: cam0..camN (in rig order), camN's T_cn_cnm1 = T_camn_camn-1."""
    rig = rig_section(doc)
    n = len(rig["cameras"])
    out = [_rig_header(doc, rig, "Kalibr camchain"),
           "# T_cn_cnm1 maps points in camera n-1's frame into camera n's (Kalibr's convention), metres\n"]
    for i, c in enumerate(rig["cameras"]):
        mono = kalibr_yaml(camera_document(doc, i))
        note = "".join(line for line in mono.splitlines(keepends=True) if line.startswith("# k3 "))
        body = _after_header(mono)
        overlaps = [j for j in range(n) if j != i]
        body = body.replace("cam0:\n", f"cam{i}:\n", 1).replace(
            "  cam_overlaps: []\n", f"  cam_overlaps: [{', '.join(map(str, overlaps))}]\n", 1)
        body = body.replace("  rostopic: /cam0/image_raw\n", f"  rostopic: /cam{i}/image_raw\n", 1)
        out.append(f"# cam{i}: camsensor camera {c['name']}\n" + note.replace("# k3", f"# cam{i}: k3", 1))
        out.append(body)
        if i > 0:
            out.append(f"  T_cn_cnm1: {_matrix_rows(_T(rig, i, i - 1))}\n")
    return "".join(out)


# ---------------------------------------------------------------- ROS

def _replace_block(text: str, key: str, block: str) -> str:
    """Replace YAML key `key:` and its indented lines by `block`."""
    pattern = re.compile(rf"^{re.escape(key)}:\n(?:  .*\n)*", re.M)
    if not pattern.search(text):
        raise ValueError(f"internal: no {key} in the ROS file")
    return pattern.sub(lambda _m: block, text, count=1)


def ros_stereo(doc: dict[str, Any], a: int, b: int) -> tuple[str, str, list[str]]:
    """The pair's two camera_info files, rectified (R1, P1 / R2, P2 of cv2.stereoRectify)."""
    rig = rig_section(doc)
    rect = _rectification(rig, a, b)
    warnings = []
    files = []
    for idx, (R, P) in ((a, (rect["R1"], rect["P1"])), (b, (rect["R2"], rect["P2"]))):
        name = rig["cameras"][idx]["name"]
        text = _after_header(ros_camera_info_yaml(camera_document(doc, idx), camera_name=name))
        text = _replace_block(text, "rectification_matrix",
                              f"rectification_matrix:\n  rows: 3\n  cols: 3\n  data: {_nums(sum(R, []))}\n")
        text = _replace_block(text, "projection_matrix",
                              f"projection_matrix:\n  rows: 3\n  cols: 4\n  data: {_nums(sum(P, []))}\n")
        files.append(text)
    tx = rect["Tx_px_m"]
    if rect["horizontal"] and tx > 0:
        warnings.append(f"{rig['cameras'][b]['name']} is to the left of {rig['cameras'][a]['name']}: its P[0,3] = "
                        f"{tx:.4g} is positive, and ROS stereo nodes (stereo_image_proc) expect the right camera's "
                        "to be negative (-fx*B): export the pair the other way round")
    what = (f"ROS camera_info of {rig['cameras'][a]['name']} and {rig['cameras'][b]['name']}, rectified by "
            f"cv2.stereoRectify (alpha {rect['alpha']:g}, CALIB_ZERO_DISPARITY)")
    note = (f"# P[0,3] of the second camera = -f' * B = {_num(tx)} px m (f' = {_num(rect['f_px'])} px, "
            f"B = {_num(rect['baseline_m'])} m); the first camera's P[0,3] = 0\n")
    head = _rig_header(doc, rig, what)
    return head + files[0], head + note + files[1], warnings


# ---------------------------------------------------------------- ORB-SLAM3

def orbslam3_stereo(doc: dict[str, Any], a: int, b: int, fps: int = 30,
                    th_depth_baselines: float = DEFAULT_TH_DEPTH_BASELINES) -> tuple[str, list[str]]:
    """ORB-SLAM3 stereo settings: Camera1 = camera a, Camera2 = camera b, Stereo.T_c1_c2 = T_a_b."""
    rig = rig_section(doc)
    if not (isinstance(th_depth_baselines, (int, float)) and math.isfinite(th_depth_baselines)
            and th_depth_baselines > 0):
        raise ValueError(f"ThDepth must be a positive number of baselines, got {th_depth_baselines!r}")
    first = orbslam3_yaml(camera_document(doc, a), fps=fps)
    second = orbslam3_yaml(camera_document(doc, b), fps=fps)
    model = rig["cameras"][a]["camera"]["model"]
    cam2 = [line.replace("Camera1.", "Camera2.", 1) for line in second.splitlines() if line.startswith("Camera1.")]
    T_ab = _T(rig, a, b)                              # camera b's points into camera a: ORB-SLAM3's T_c1_c2
    baseline = math.sqrt(sum(T_ab[i][3] ** 2 for i in range(3)))
    warnings, extra = [], []
    if model == "fisheye":
        w = int(rig["cameras"][a]["camera"]["image_size_px"][0])
        w2 = int(rig["cameras"][b]["camera"]["image_size_px"][0])
        extra += ["# the columns both fisheye cameras see (Settings.cc reads them for KannalaBrandt8 stereo):",
                  "# the whole width here; narrow them to the overlap for speed",
                  "Camera1.overlappingBegin: 0", f"Camera1.overlappingEnd: {w - 1}",
                  "Camera2.overlappingBegin: 0", f"Camera2.overlappingEnd: {w2 - 1}"]
        d1 = rig["cameras"][a]["camera"]["distortion"]
        d2 = rig["cameras"][b]["camera"]["distortion"]
        differ = max(abs(float(d1[k]) - float(d2[k])) for k in ("k1", "k2", "k3", "k4"))
        msg = ("ORB-SLAM3's Settings::readCamera2 reads the second fisheye camera's distortion from the Camera1.k1..k4 "
               "keys: Camera2.k1..k4 below are ignored and camera 2 is undistorted with camera 1's coefficients"
               + (f" (they differ by up to {differ:.3g})" if differ > 0 else " (identical here)")
               + "; patch readCamera2 to read Camera2.k1..k4, or use Kalibr's or mrcal's files")
        warnings.append(msg)
        extra.insert(0, f"# WARNING: {msg}")
    th_m = th_depth_baselines * baseline
    stereo = [
        "# Stereo.T_c1_c2 maps points in camera 2's frame into camera 1's (camsensor's "
        f"T_{rig['cameras'][a]['name']}_{rig['cameras'][b]['name']}); ORB-SLAM3 rectifies with it (stereoRectify)",
        "Stereo.T_c1_c2: !!opencv-matrix", "   rows: 4", "   cols: 4", "   dt: f",
        # every digit of the double: ORB-SLAM3 rounds it to float32 as it reads (dt: f, at<float>), and a
        # reader in double gets the exact transform
        f"   data: {_nums(T_ab[i][j] for i in range(4) for j in range(4))}",
        f"# Stereo.ThDepth counts baselines (Tracking: close points are nearer than b * ThDepth): "
        f"{th_depth_baselines:g} x {baseline:.4g} m = {th_m:.3g} m" + _depth_note(rig, a, b, th_m),
        f"Stereo.ThDepth: {_num(th_depth_baselines)}"]
    text = first.replace("\nCamera.width:", "\n" + "\n".join(cam2 + extra + [""] + stereo) + "\n\nCamera.width:", 1)
    what = (f"ORB-SLAM3 stereo settings, Camera1 = {rig['cameras'][a]['name']}, "
            f"Camera2 = {rig['cameras'][b]['name']}")
    text = "%YAML:1.0\n" + _rig_header(doc, rig, what) + _after_header(text)
    return text, warnings


def _depth_note(rig: dict[str, Any], a: int, b: int, z_m: float) -> str:
    names = [rig["cameras"][a]["name"], rig["cameras"][b]["name"]]
    pn = next((p for p in rig.get("pair_noise", []) if p.get("pair") == names), None)
    g = next((g for g in (pn or {}).get("groups", []) if g.get("source") == "all"), None) if pn else None
    if not pn or not g or g.get("disparity_sigma_px") is None:   # (no pn: no g)
        return ""
    sigma_z = z_m * z_m * g["disparity_sigma_px"] / (pn["f_px"] * pn["baseline_m"])
    return f", where camsensor's depth noise Z^2 sigma_d / (f B) is {sigma_z:.3g} m ({100 * sigma_z / z_m:.2g}%)"


# ---------------------------------------------------------------- OpenCV

def opencv_stereo(doc: dict[str, Any], a: int, b: int) -> str:
    """FileStorage YAML with stereo_calib.cpp's keys (M1 D1 M2 D2 R T R1 R2 P1 P2 Q) and E, F."""
    rig = rig_section(doc)
    out = ["%YAML:1.0\n---\n", _rig_header(doc, rig, "OpenCV stereo calibration (cv2.stereoCalibrate's R, T, E, F; "
                                                     "cv2.stereoRectify's R1 R2 P1 P2 Q)")]
    for key, idx in (("1", a), ("2", b)):
        model, w, h, k, dist = _camera(camera_document(doc, idx))
        d = _pinhole5(dist) if model == "paper" else [dist[n] for n in _MODEL_COEFFS[model]]
        out.append(_cv_matrix(f"M{key}", 3, 3, [k["fx"], 0.0, k["cx"], 0.0, k["fy"], k["cy"], 0.0, 0.0, 1.0]))
        out.append(_cv_matrix(f"D{key}", 1, len(d), d))
        out.append(f"image_width{key}: {w}\nimage_height{key}: {h}\n")
    T = _T(rig, b, a)
    out.append("# R, T map points in camera 1's frame into camera 2's (cv2.stereoCalibrate), T in metres\n")
    out.append(_cv_matrix("R", 3, 3, [T[i][j] for i in range(3) for j in range(3)]))
    out.append(_cv_matrix("T", 3, 1, [T[i][3] for i in range(3)]))
    bl = _baseline(rig, a, b)
    if bl is not None and "E" in bl:
        out.append(_cv_matrix("E", 3, 3, sum(bl["E"], [])))
        out.append(_cv_matrix("F", 3, 3, sum(bl["F"], [])))
        out.append(f"baseline_m: {_num(bl['baseline_m'])}\nbaseline_std_m: {_num(bl['baseline_std_m'])}\n")
    try:
        rect = _rectification(rig, a, b)
    except ValueError:
        rect = None
    if rect is not None:
        out += [_cv_matrix("R1", 3, 3, sum(rect["R1"], [])), _cv_matrix("R2", 3, 3, sum(rect["R2"], [])),
                _cv_matrix("P1", 3, 4, sum(rect["P1"], [])), _cv_matrix("P2", 3, 4, sum(rect["P2"], [])),
                _cv_matrix("Q", 4, 4, sum(rect["Q"], [])), f"rectify_alpha: {_num(rect['alpha'])}\n"]
    return "".join(out)


# ---------------------------------------------------------------- mrcal

def mrcal_rig_camera(doc: dict[str, Any], index: int) -> str:
    """Camera `index`'s .cameramodel with its extrinsics rt_fromref: camera 0's frame -> this camera's."""
    rig = rig_section(doc)
    cam = rig["cameras"][index]
    text = mrcal_cameramodel(camera_document(doc, index))
    rt = cam.get("rt_cam_cam0") or [0.0] * 6
    if len(rt) != 6 or not all(isinstance(v, (int, float)) and math.isfinite(v) for v in rt):
        raise ValueError(f"camera {cam['name']}: rt_cam_cam0 must be 6 finite numbers")
    text = text.replace("    # extrinsics are rt_fromref: identity, the camera frame is the reference frame\n",
                        f"    # extrinsics are rt_fromref: the reference frame is camera {rig['cameras'][0]['name']}'s "
                        f"(camsensor's T_{cam['name']}_{rig['cameras'][0]['name']}: rotation vector rad, then "
                        "translation m)\n", 1)
    text = text.replace("    'extrinsics': [0.0, 0.0, 0.0, 0.0, 0.0, 0.0],\n", f"    'extrinsics': {_nums(rt)},\n", 1)
    return _rig_header(doc, rig, f"mrcal camera model of {cam['name']}") + _after_header(text)


__all__ = [
    "DEFAULT_TH_DEPTH_BASELINES", "RIG_FORMATS", "camera_document", "kalibr_camchain", "mrcal_rig_camera",
    "opencv_stereo", "orbslam3_stereo", "rig_export_files", "rig_export_support", "rig_section", "ros_stereo",
]

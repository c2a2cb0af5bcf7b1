"""`camsensor analyze --rig CAM=PATH ...`: a rig's images in, its joint model and exports out.

A spec is CAMERA=PATH or CAMERA:SESSION=PATH (PATH a folder or a quoted glob, as --session takes
it; SESSION a range tag such as 60-90cm, or any name). Cameras are listed in the order their first
spec gives; the first is the rig's reference frame. cli/main.py parses the command line and calls
`analyze` with its own input and output helpers.
"""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

from ..core.rig_exports import DEFAULT_TH_DEPTH_BASELINES
from ..core.rig_pairing import DEFAULT_MAX_SKEW_S, PAIR_RULES

DEFAULT_SESSION = "rig"


def add_arguments(a) -> None:
    """The rig's options of `analyze` (the --rig source itself is in main's source group)."""
    g = a.add_argument_group("rigs (with --rig)")
    g.add_argument("--pair-by", default="auto", choices=PAIR_RULES,
                   help="how images of the cameras are paired into frames: the same name, the same number in the "
                        "name (left01.jpg with right01.jpg), the nearest time stamp in the name, or auto (default)")
    g.add_argument("--max-skew-ms", type=float, default=1e3 * DEFAULT_MAX_SKEW_S, metavar="MS",
                   help=f"--pair-by timestamp: largest time difference of a pair (default {1e3 * DEFAULT_MAX_SKEW_S:g} ms)")
    g.add_argument("--expected-baseline-mm", type=float, default=None, metavar="MM",
                   help="the datasheet's baseline between the first two cameras: the measured one is compared with it")
    g.add_argument("--rectify-alpha", type=float, default=-1.0, metavar="A",
                   help="cv2.stereoRectify's alpha for the ROS and OpenCV exports: -1 OpenCV's default scaling "
                        "(default), 0 valid pixels only (ROS camera_calibration's), 1 every pixel kept")
    g.add_argument("--fix-intrinsics", action="store_true",
                   help="hold each camera at its own calibration and solve only the extrinsics "
                        "(cv2.stereoCalibrate's CALIB_FIX_INTRINSIC); default: everything jointly")
    g.add_argument("--th-depth", type=float, default=DEFAULT_TH_DEPTH_BASELINES, metavar="BASELINES",
                   help=f"--format orbslam3: Stereo.ThDepth, in baselines (default {DEFAULT_TH_DEPTH_BASELINES:g})")


def parse_specs(specs: list[str], check_label) -> list[tuple[str, str, str]]:
    """[(camera, session label, pattern)]; ValueError with the fix for a malformed spec."""
    out = []
    for spec in specs:
        head, sep, pattern = spec.partition("=")
        camera, colon, session = head.partition(":")
        camera, session, pattern = camera.strip(), session.strip(), pattern.strip()
        if not sep or not camera or not pattern or (colon and not session):
            raise ValueError(f"--rig {spec!r}: write CAMERA=PATH or CAMERA:SESSION=PATH, e.g. --rig cam0=photos/left "
                             "or --rig cam0:60-90cm='near/left*.jpg'")
        out.append((camera, check_label(session) if session else DEFAULT_SESSION, pattern))
    seen = Counter((c, s) for c, s, _ in out)
    twice = [f"{c} ({s})" for (c, s), n in seen.items() if n > 1]
    if twice:
        raise ValueError(f"--rig gives {', '.join(twice)} twice: one folder or glob per camera and session")
    return out


def analyze(args, options, log, *, expand, check_label, shown_name, sha256, write, summary, executor=None) -> int:
    """Detect, pair, solve and write. The helpers are cli/main.py's (expanding a path, checking a
    label, cleaning a shown name, hashing a file, writing a file, the single-camera summary)."""
    from ..core.analysis import SessionInput
    from ..core.board import BoardSpec
    from ..core.groups import session_range_from_label
    from ..core.rig_analysis import RigImageInput, run_rig_analysis
    from ..core.rig_exports import rig_export_files
    from ..core.rig_options import RigOptions, check_camera_names
    from ..service.jobs.file_detection import detect_files
    from ..worker_limits import apply_decode_limits

    if not args.board:
        raise ValueError("--board is required with --rig (e.g. --board chessboard:9x6:25)")
    board = BoardSpec.parse(args.board)
    specs = parse_specs(args.rig, check_label)
    cameras = check_camera_names(list(dict.fromkeys(c for c, _, _ in specs)))
    rig_options = RigOptions(cameras=cameras, pair_by=args.pair_by, max_skew_ms=args.max_skew_ms,
                             expected_baseline_mm=args.expected_baseline_mm, rectify_alpha=args.rectify_alpha,
                             fix_intrinsics=args.fix_intrinsics)
    files = []   # (camera, session, path)
    for camera, session, pattern in specs:
        paths = expand(pattern)
        if not paths:
            raise ValueError(f"camera {camera} ({session}): no image files at {pattern!r}")
        files += [(camera, session, p) for p in paths]
    _refuse_shared_files(files, sha256)
    names = [f"{c}/{shown_name(Path(p).name)}" for c, _s, p in files]
    clash = [n for n, k in Counter(zip(names, (s for _c, s, _p in files))).items() if k > 1]
    if clash:
        raise ValueError(f"{clash[0][0]} appears twice in session {clash[0][1]} (from different folders): "
                         "rename one, or give the folders as separate sessions")
    sessions = [SessionInput(s, session_range_from_label(s)) for s in dict.fromkeys(s for _c, s, _p in files)]
    names = [f"{s}/{n}" if len(sessions) > 1 else n for n, (_c, s, _p) in zip(names, files)]
    log.line(f"detecting {board} in {len(files)} images of {len(cameras)} cameras ({', '.join(cameras)})")
    apply_decode_limits()   # the service's decode limits here too, as for --session

    def on_image(done, total, det):
        if not det.found:
            log.line(f"  {det.name}: {det.reason}")
        log.fraction("detect", done / total)

    detections = detect_files([p for _c, _s, p in files], board, method=args.detector, workers=args.workers,
                              progress=on_image)
    images = []
    for (camera, session, path), name, det in zip(files, names, detections):
        det.name = name
        images.append(RigImageInput(name, session, camera, det, pair_name=shown_name(Path(path).name)))

    result = run_rig_analysis(board, sessions, images, options, rig_options, progress=log.stage,
                              inputs={"board": board.to_dict(),
                                      "sessions": [{"label": s.label, "range_m": s.range_m} for s in sessions],
                                      "cameras": cameras, "command": "camsensor analyze --rig"},
                              plot_data=bool(args.result or args.report), executor=executor)
    for u in result["rig"]["pairing"]["unpaired"]:
        log.line(f"  unpaired {u['name']}: {u['reason']}")

    written = []
    if args.out:
        exported, export_warnings = rig_export_files(result["sensor_model"], args.format, fps=args.fps,
                                                     th_depth_baselines=args.th_depth)
        for path, text in export_paths(args.out, exported):
            write(path, text)
            written.append(path)
        for w in export_warnings:
            print(f"warning ({args.format}): {w}")
    if args.result:
        write(args.result, json.dumps(result))
        written.append(args.result)
    if args.report:
        from ..report import render_report_html
        write(args.report, render_report_html(result, title=f"camsensor report: {Path(args.report).stem} ({cameras[0]})"))
        written.append(args.report)
    print(summary(result))
    print("\n" + rig_summary(result))
    print(f"\nwrote {', '.join(written)}")
    return 0


def _refuse_shared_files(files, sha256) -> None:
    """The same photo given to two cameras is a mistake (a zero baseline): said before detection."""
    first: dict[str, tuple[str, str]] = {}
    for camera, _session, path in files:
        digest = sha256(path)
        if digest is None:
            continue
        if digest in first and first[digest][0] != camera:
            raise ValueError(f"{path} ({camera}) is the same photo as {first[digest][1]} ({first[digest][0]}): "
                             "each camera's folder must hold that camera's own images")
        first.setdefault(digest, (camera, path))


def export_paths(out: str, exported: list[tuple[str, str, str]]) -> list[tuple[str, str]]:
    """Where each exported file goes: `out` itself for a single file; for several (one per camera),
    out's stem + each file's suffix beside it (rig.yaml -> rig-cam0-ros.yaml, rig-cam1-ros.yaml)."""
    if len(exported) == 1:
        return [(out, exported[0][2])]
    p = Path(out)
    stem = p.with_suffix("") if p.suffix else p
    return [(f"{stem}{suffix}", text) for _key, suffix, text in exported]


def rig_summary(result: dict) -> str:
    """The rig's lines of the summary: joint solve, baselines, correlation, depth noise, checks."""
    rig = result["rig"]
    jc = rig["joint_calibration"]
    per_cam = ", ".join(f"{c} {v:.4f}" for c, v in jc["per_camera_rms_px"].items())
    lines = [f"rig {', '.join(c['name'] for c in rig['cameras'])}: joint solve RMS {jc['rms_px']:.4f} px ({per_cam}), "
             f"{jc['n_frames']} frames, {jc['iterations']} iterations"
             + (" (intrinsics fixed)" if jc["fixed_intrinsics"] else ""),
             f"  {rig['convention']}"]
    for b in rig["baselines"]:
        t = b["translation_m"]
        lines.append(f"  {b['transform']}: baseline {1e3 * b['baseline_m']:.3f} +- {1e3 * b['baseline_std_m']:.3f} mm, "
                     f"rotation {b['rotation_deg']:.3f} +- {b['rotation_std_deg']:.3f} deg, "
                     f"t = [{t[0]:+.5f}, {t[1]:+.5f}, {t[2]:+.5f}] m")
    for pn in rig["pair_noise"]:
        pair = f"{pn['pair'][0]} - {pn['pair'][1]}"
        lines.append(f"  {pair} noise correlation per group (u, v, with 95% intervals):")
        for g in pn["groups"]:
            cu, cv = g["correlation_uv"]
            ci = g["correlation_ci95_uv"]
            lines.append(f"    {g['label'][:14]:<15}{g['n_pairs']:>6} pairs  rho_u {_f(cu)} {_ci(ci[0])}  "
                         f"rho_v {_f(cv)} {_ci(ci[1])}")
        depth = [g for g in pn["groups"] if g.get("disparity_sigma_px") is not None]
        if depth:
            lines.append(f"  {pair} disparity and depth noise per group (95% intervals; depth sigma = Z^2 sigma_d / (f B) "
                         "predicted | the triangulated corners' scatter):")
        for g in depth:
            lines.append(f"    {g['label'][:14]:<15} at {g['mean_depth_m']:.2f} m  sigma_d {g['disparity_sigma_px']:.3f} "
                         f"{_interval(g['disparity_sigma_ci95_px'])} px  sigma_Z {1e3 * g['depth_sigma_m']:.3f} "
                         f"{_interval(g['depth_sigma_ci95_m'], 1e3)} | {1e3 * g['triangulation_sigma_m']:.3f} "
                         f"{_interval(g['triangulation_sigma_ci95_m'], 1e3)} mm")
    for r in rig["rectification"]:
        if r.get("skipped"):
            lines.append(f"  rectification {r['pair'][0]} - {r['pair'][1]}: {r['skipped']}")
            continue
        e = r["epipolar"]
        lines.append(f"  rectified {r['pair'][0]} - {r['pair'][1]} (alpha {r['alpha']:g}): f' {r['f_px']:.2f} px, "
                     f"P2[0,3] = {r['Tx_px_m']:.3f} px m; corners off their epipolar lines {e['rms_px']:.3f} px RMS, "
                     f"{e['max_px']:.3f} px max (noise explains {r['predicted_across_rms_px'] or float('nan'):.3f})")
    exp = rig["checks"].get("expected_baseline")
    if exp:
        lines.append(f"  datasheet baseline {exp['expected_mm']:g} mm: measured {exp['measured_mm']:.2f} +- "
                     f"{exp['std_mm']:.2f} mm ({exp['difference_mm']:+.2f} mm, {exp['difference_sigmas']:.1f} sigma)")
    n_unpaired = len(rig["pairing"]["unpaired"])
    lines.append(f"  pairing: {', '.join(f'{s}: {r}' for s, r in rig['pairing']['rule'].items()) or 'none'}, "
                 f"{rig['pairing']['n_frames']} frames, "
                 + (f"{n_unpaired} image{'s' if n_unpaired != 1 else ''} paired with nothing" if n_unpaired
                    else "every image paired"))
    for name, res in result.get("rig_cameras", {}).items():
        rm = res["sensor_model"]["range_model"]
        lines.append(f"  {name}: RMS {res['sensor_model']['calibration']['rms_px']:.4f} px, sigma(range) "
                     f"{rm.get('formula', rm.get('form'))}")
        for w in res.get("warnings", []):
            lines.append(f"  warning: {name}: {w}")
    return "\n".join(lines)


def _f(x) -> str:
    return "  n/a" if x is None else f"{x:+.3f}"


def _ci(ci) -> str:
    return "[n/a]" if not ci else f"[{ci[0]:+.2f}, {ci[1]:+.2f}]"


def _interval(ci, scale: float = 1.0) -> str:
    return "[n/a]" if not ci else f"[{scale * ci[0]:.3f}, {scale * ci[1]:.3f}]"

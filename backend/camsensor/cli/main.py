"""The `camsensor` command line: analyze, demo, serve, simulate.

Bad input ends with a one-line message on stderr and exit code 2, never a traceback.
"""

from __future__ import annotations

import argparse
import gc
import glob
import json
import os
import signal
import sys
import time
from pathlib import Path

from .. import __version__
from ..core.failure_kinds import PHRASES, failure_text   # numpy-free, as the next line
from ..core.exports.estimator_formats import FOLDER_FORMATS, FORMATS   # numpy-free: the parser stays light
from ..core.sensor_model_schema import CAMERA_DISTORTION, RANGE_FORM_EXPRESSIONS
from . import forked
from . import rig as rig_cli
from .output import check_outputs, write_text

RANGE_FORMS = tuple(RANGE_FORM_EXPRESSIONS)

EXIT_BAD_INPUT = 2


class UserError(ValueError):
    """A problem with what the user asked for; printed as one line."""


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return EXIT_BAD_INPUT
    try:
        return int(args.func(args) or 0)
    except ValueError as exc:   # UserError included
        print(f"camsensor: error: {exc}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print("camsensor: interrupted", file=sys.stderr)
        return 130


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="camsensor",
        description="Camera calibration plus a range-dependent pixel-noise model R(range) for visual SLAM.")
    parser.add_argument("--version", action="version", version=f"camsensor {__version__}")
    sub = parser.add_subparsers(title="commands", metavar="COMMAND")

    a = sub.add_parser("analyze", help="calibrate and build the sensor model from images or corner files",
                       description="Detect the board, calibrate, compute residual statistics per range and "
                                   "fit sigma(range); write the sensor model.")
    src = a.add_mutually_exclusive_group(required=True)
    src.add_argument("--session", action="append", metavar="LABEL=PATH",
                     help="a session: LABEL is its range tag (60-90cm, 0.6-0.9m) or any name for an untagged "
                          "session; PATH a folder of images or a glob. Repeat for each session.")
    src.add_argument("--corners", metavar="FILE", help="pre-detected corners JSON (format in docs/cli.md)")
    src.add_argument("--rig", action="append", metavar="CAM[:SESSION]=PATH",
                     help="a camera of a rig: CAM its name (cam0, left ...), SESSION an optional range tag or name, "
                          "PATH a folder or a quoted glob; repeat per camera (and session): the cameras are solved "
                          "jointly and --format writes the whole rig (docs/rigs.md)")
    a.add_argument("--board", metavar="SPEC",
                   help="chessboard:COLSxROWS:SQUARE_MM (inner corners, as OpenCV counts them) or "
                        "charuco:SQUARESXxSQUARESY:SQUARE_MM:MARKER_MM:DICT; not needed with --corners")
    a.add_argument("--model", default="opencv5", choices=tuple(CAMERA_DISTORTION),
                   help="camera model (default opencv5; paper = fx fy cx cy k1, the paper's eq. 4-5; "
                        "radtan = k1 k2 p1 p2, the model of Kalibr, ORB-SLAM3 and Bouguet's toolbox)")
    a.add_argument("--fix-aspect-ratio", action="store_true", help="estimate one focal length (fx = fy)")
    a.add_argument("--fix", action="append", default=[], metavar="NAME",
                   help="hold a parameter, as OpenCV's CALIB_FIX_* flags: k1..k6 (at 0), tangential (p1 = p2 = 0), "
                        "principal_point (at the image centre), aspect_ratio (fx = fy); repeat for more")
    a.add_argument("--board-warp", action="store_true",
                   help="also estimate the board's bow along x and y (mm, with std), like mrcal's calobject_warp")
    a.add_argument("--range-bins", default="auto", metavar="auto|N|EDGES",
                   help="measured-range bins: auto, a count, or comma-separated edges in metres (0.6,0.9,1.2)")
    a.add_argument("--range-kind", default="euclidean", choices=("euclidean", "depth"),
                   help="a corner's range: distance from the camera centre (default) or depth z")
    a.add_argument("--outlier-k", type=float, default=3.0, help="flag corners beyond k robust sigmas (default 3)")
    a.add_argument("--exclude", action="append", default=[], metavar="NAME", help="leave an image out (repeat)")
    a.add_argument("--range-form", default="auto", choices=("auto", *RANGE_FORMS),
                   help="the sigma(range) form: auto (default: the one QAIC chooses) or one to force; the others "
                        "are reported as alternatives either way")
    a.add_argument("--folds", type=int, default=5, metavar="K",
                   help="cross-validation by image: K folds (default 5; 0 skips it, saving K calibrations)")
    a.add_argument("--bootstrap-seed", type=int, default=0, metavar="SEED",
                   help="seed of the image bootstrap behind every interval (default 0: re-runs give the same file)")
    a.add_argument("--detector", default="auto", choices=("auto", "classic", "sb"),
                   help="chessboard detector (default auto: the better per image)")
    a.add_argument("--workers", type=int, default=None, help="detection processes (default: all cores)")
    a.add_argument("--dask", metavar="ADDR", default=None,
                   help="detect on the Dask cluster whose scheduler is at ADDR (e.g. tcp://10.0.0.5:8786) "
                        "instead of local processes; needs `pip install 'camsensor[dask]'`")
    a.add_argument("--dask-data", default="auto", choices=("auto", "shared", "send"),
                   help="with --dask: the workers read the image files at the same paths (shared), or are sent "
                        "their bytes (send); auto (default) reads where a worker sees the file, else sends")
    a.add_argument("--out", metavar="FILE", help="where to write the sensor model (needed unless --result "
                                                  "or --report is given)")
    a.add_argument("--format", default="json", choices=FORMATS,
                   help="format of --out (default json); openvins, basalt, kimera and vins write several files: "
                        "--out names a folder")
    a.add_argument("--detector-noise", default="", metavar="DETECTORS",
                   help="also measure the pixel noise of these front-end features on the images: orb, fast, klt, "
                        "sift (comma-separated; e.g. orb,klt), into the model's detector_noise section")
    a.add_argument("--working-range-m", type=float, default=None, metavar="R",
                   help="the range (metres) an estimator's constant noise key is evaluated at (default: the "
                        "largest sigma over the measured ranges)")
    a.add_argument("--camera-name", default="camera", metavar="NAME",
                   help="--format ros: the camera_name (default camera)")
    a.add_argument("--fps", type=int, default=30,
                   help="--format orbslam3: Camera.fps; kimera: rate_hz (default 30)")
    a.add_argument("--result", metavar="FILE", help="also write the full analysis result (JSON, all residuals)")
    a.add_argument("--report", metavar="FILE", help="also write a self-contained HTML report")
    a.add_argument("--quiet", action="store_true", help="no progress lines")
    rig_cli.add_arguments(a)
    a.set_defaults(func=cmd_analyze)

    d = sub.add_parser("demo", help="write the built-in synthetic demo sessions (three range bands) to a folder")
    d.add_argument("outdir", help="folder to create (one sub-folder per session)")
    d.add_argument("--images-per-session", type=int, default=12)
    d.add_argument("--seed", type=int, default=0)
    d.set_defaults(func=cmd_demo)

    s = sub.add_parser("serve", help="start the web service and dashboard")
    s.add_argument("--host", default=None, help="address to bind (default 127.0.0.1: this machine only)")
    s.add_argument("--port", type=int, default=None, help="port (default 8000)")
    s.add_argument("--data-dir", default=None, help="where the database and images live (default ./camsensor-data)")
    s.add_argument("--no-demo", action="store_true", help="do not create the demo project on a fresh data dir")
    s.add_argument("--dask-scheduler", metavar="ADDR", default=None,
                   help="run detection, analyses and simulations on the Dask cluster whose scheduler is at ADDR "
                        "(default: local processes; CAMSENSOR_DASK_SCHEDULER)")
    s.add_argument("--tls", action="store_true",
                   help="serve https (a phone's browser gives the capture page its camera only over https): with "
                        "--tls-cert/--tls-key, or a self-signed certificate generated once into the data dir")
    s.add_argument("--tls-cert", metavar="PEM", default=None, help="the TLS certificate (implies --tls)")
    s.add_argument("--tls-key", metavar="PEM", default=None, help="the TLS certificate's private key")
    s.set_defaults(func=cmd_serve)

    sch = sub.add_parser("schema", help="print the JSON Schema (draft 2020-12) of the sensor-model file",
                         description="The JSON Schema of camsensor.sensor_model/1: every key, its type and "
                                     "units, and how to evaluate R(range) from the file alone.")
    sch.set_defaults(func=cmd_schema)

    from . import simulate

    simulate.add_parser(sub)
    from . import check

    check.add_parser(sub)
    from . import clip

    clip.add_parser(sub)
    return parser


# ---------------------------------------------------------------- analyze

def cmd_analyze(args) -> int:
    # (one OpenBLAS thread: camsensor/cli/__init__.py sets it before numpy loads)
    from ..core.analysis import AnalysisOptions, run_analysis
    from ..core.board import BoardSpec
    from ..core.exports.constant_sigma import check_working_range
    from ..core.exports.estimator_formats import export_files, folder_probe_name

    if not (args.out or args.result or args.report):
        raise UserError("say where to write: --out FILE (the sensor model), --result FILE or --report FILE")
    log = _Progress(args.quiet)
    options = AnalysisOptions(model=args.model, fix_aspect_ratio=args.fix_aspect_ratio, fix=tuple(args.fix),
                              board_warp=args.board_warp,
                              range_bins=_parse_bins(args.range_bins), range_kind=args.range_kind,
                              outlier_k=args.outlier_k, exclude=tuple(args.exclude),
                              validation_folds=args.folds, bootstrap_seed=args.bootstrap_seed,
                              range_form=args.range_form, detector_noise=args.detector_noise)
    check_working_range(args.working_range_m)
    out = args.out
    if args.out and args.format in FOLDER_FORMATS and not args.rig:   # a folder: checked by a file it will always hold
        if Path(args.out).exists() and not Path(args.out).is_dir():
            raise UserError(f"--format {args.format} writes several files: --out {args.out} must be a folder, "
                            "and it is a file")
        if Path(args.out).parent.is_dir():
            Path(args.out).mkdir(exist_ok=True)
        out = str(Path(args.out) / folder_probe_name(args.format))
    check_outputs({"--out": out, "--result": args.result, "--report": args.report}, _input_files(args))
    if args.rig:
        from ..service.jobs.file_detection import IMAGE_SUFFIXES

        return rig_cli.analyze(args, options, log, expand=lambda pattern: _expand(pattern, IMAGE_SUFFIXES),
                               check_label=_check_label, shown_name=_shown_name, sha256=_sha256, write=write_text,
                               summary=format_summary,
                               executor=forked.ForkExecutor() if forked.available() else None)
    paths: dict[str, str] = {}
    if args.corners:
        board, sessions, images = _inputs_from_corners(args.corners)
        if args.board and BoardSpec.parse(args.board) != board:
            raise UserError(f"--board {args.board} differs from the corners file's board {board}")
    else:
        if not args.board:
            raise UserError("--board is required with --session (e.g. --board chessboard:9x6:25)")
        board = BoardSpec.parse(args.board)
        sessions, images, paths = _inputs_from_images(args.session, board, args.detector, args.workers, log,
                                                      dask=args.dask, dask_data=args.dask_data)

    found = sum(1 for img in images if img.detection.found)
    log.line(f"detected the board in {found} of {len(images)} images")
    started = time.monotonic()
    # No cyclic garbage collection during the analysis: it makes its objects (numpy arrays,
    # result rows) without reference cycles, so the collector's passes over them find nothing.
    # What cycles there are, are collected after.
    gc.disable()
    try:
        # the plot data (per-corner columns, Q-Q, histograms) is only read by --result and --report
        result = run_analysis(board, sessions, images, options, progress=log.stage,
                              plot_data=bool(args.result or args.report),
                              # the cross-validation on the other core, beside the statistics
                              executor=forked.ForkExecutor() if forked.available() else None,
                              pixels=_pixels_of(paths) if paths else None,
                              inputs={"board": board.to_dict(),
                                      "sessions": [{"label": s.label, "range_m": s.range_m} for s in sessions],
                                      "command": "camsensor analyze"})
    finally:
        gc.enable()
    log.line(f"analysis took {time.monotonic() - started:.1f} s")

    if args.out:
        files = export_files(result["sensor_model"], args.format, camera_name=args.camera_name, fps=args.fps,
                             working_range_m=args.working_range_m)
        if args.format in FOLDER_FORMATS:
            for name, text in files.items():
                write_text(str(Path(args.out) / name), text)
        else:
            write_text(args.out, next(iter(files.values())))
    if args.result:
        write_text(args.result, json.dumps(result))
    if args.report:
        from ..report import render_report_html
        stem = Path(args.out or args.report).stem
        write_text(args.report, render_report_html(result, title=f"camsensor report: {stem}"))
    print(format_summary(result))
    written = [p for p in (args.out, args.result, args.report) if p]
    if args.out and args.format in FOLDER_FORMATS:
        written[0] = f"{args.out}{os.sep} ({', '.join(files)})"
    print(f"\nwrote {', '.join(written)}")
    print("\n".join(closing_lines(result)))
    return 0


def closing_lines(result: dict) -> list[str]:
    """The end of `analyze`, printed even with --quiet: the images not used with their reasons
    (in core/failure_kinds.py's words), the verdict and the one best next step."""
    out = [""]
    unused = [r for r in result.get("images", []) if not r.get("used")]
    if unused:
        out.append(f"{len(unused)} image{'s' if len(unused) != 1 else ''} not used:")
        out += [f"  {r['name']}: {PHRASES['excluded'] if r.get('excluded') else failure_text(r.get('reason'))}"
                for r in unused]
    trust = result["sensor_model"].get("trust") or {}
    if trust:
        out.append(f"verdict: {trust['verdict'].upper()}")
        out.append(f"next step: {trust.get('next_step', '')}")
    return out


def _input_files(args) -> dict[str, list[str]]:
    """What the run reads, so that no output overwrites it: the corners file, or the images."""
    if args.corners:
        return {"corners file": [args.corners]}
    from ..service.jobs.file_detection import IMAGE_SUFFIXES

    patterns = [spec.partition("=")[2].strip() for spec in [*(args.session or ()), *(args.rig or ())]]
    return {"image": [p for pattern in patterns if pattern for p in _expand(pattern, IMAGE_SUFFIXES)]}


def _parse_bins(text: str):
    if text == "auto":
        return "auto"
    if text.isdigit():
        return int(text)
    try:
        return [float(v) for v in text.split(",")]
    except ValueError:
        raise UserError(f"--range-bins {text!r}: use auto, a count, or edges in metres like 0.6,0.9,1.2") from None


def _inputs_from_images(session_args, board, detector, workers, log, dask=None, dask_data="auto"):
    from ..core.analysis import ImageInput, SessionInput
    from ..core.detection import duplicate_detection
    from ..core.groups import session_range_from_label
    from ..core.text_policy import name_key
    from ..service.jobs.file_detection import IMAGE_SUFFIXES, detect_files
    from ..worker_limits import apply_decode_limits

    apply_decode_limits()   # the service's decode limits here too (the pool's workers set their own)
    sessions, files = [], []
    for spec in session_args:
        label, sep, pattern = spec.partition("=")
        if not sep or not label.strip() or not pattern.strip():
            raise UserError(f"--session {spec!r}: write LABEL=PATH, e.g. --session 60-90cm=photos/near")
        label = _check_label(label.strip())
        twin = next((s.label for s in sessions if name_key(s.label) == name_key(label)), None)
        if twin is not None:
            alike = "" if twin == label else f" (as {twin!r}, which looks the same)"
            raise UserError(f"session {label!r} is given twice{alike}; merge its paths into one folder or glob")
        paths = _expand(pattern.strip(), IMAGE_SUFFIXES)
        if not paths:
            raise UserError(f"session {label}: no image files at {pattern!r}")
        sessions.append(SessionInput(label, session_range_from_label(label)))
        files += [(label, p) for p in paths]

    names = [_shown_name(Path(p).name) for _, p in files]
    clash = len(set(names)) < len(names)
    shown = _unique([f"{label}/{name}" if clash else name for (label, _path), name in zip(files, names)])
    # The same photo twice (copied into two folders, or under two names) would count twice: keep the first.
    first_with, duplicate_of = {}, {}
    for k, (_label, path) in enumerate(files):
        digest = _sha256(path)
        if digest is not None and digest in first_with:
            duplicate_of[k] = first_with[digest]
        elif digest is not None:
            first_with[digest] = k
    unique = [k for k in range(len(files)) if k not in duplicate_of]
    log.line(f"detecting {board} in {len(unique)} images ({len(sessions)} sessions)")
    for k, first in duplicate_of.items():
        log.line(f"  {shown[k]}: {failure_text(duplicate_detection(shown[k], shown[first]).reason)}")

    def on_image(done, total, det):
        if not det.found:
            log.line(f"  {det.name}: {failure_text(det.reason)}")
        log.fraction("detect", done / total)

    if dask:
        detections = _detect_on_dask(dask, [files[k][1] for k in unique], board, detector, dask_data, on_image, log)
    else:
        detections = detect_files([files[k][1] for k in unique], board, method=detector, workers=workers,
                                  progress=on_image)
    by_index = dict(zip(unique, detections))
    images = []
    for k, (label, _path) in enumerate(files):
        det = by_index.get(k) or duplicate_detection(shown[k], shown[duplicate_of[k]])
        det.name = shown[k]
        images.append(ImageInput(det.name, label, det))
    return sessions, images, {shown[k]: path for k, (_label, path) in enumerate(files)}


def _pixels_of(paths: dict[str, str]):
    """name -> the image's gray pixels, read again (for --detector-noise)."""
    from ..core.detection import decode_image

    return lambda name: decode_image(Path(paths[name]).read_bytes())


def _detect_on_dask(address, paths, board, detector, data_mode, on_image, log):
    from ..core.detection import Detection
    from ..service.jobs.executors.dask_cluster import ClusterUnavailable, detect_files_on_dask

    log.line(f"on the Dask cluster at {address} (images: {data_mode})")
    try:
        dicts = detect_files_on_dask(address, paths, board, method=detector, data_mode=data_mode,
                                     progress=lambda done, total, det: on_image(done, total, Detection.from_dict(det)),
                                     wait_s=_dask_wait_s())
    except ClusterUnavailable as exc:
        raise UserError(str(exc).replace("(CAMSENSOR_DASK_SCHEDULER)", "(--dask)")) from None
    return [Detection.from_dict(d) for d in dicts]


def _dask_wait_s() -> float:
    """How long to wait for the scheduler and a worker: the server's setting, CAMSENSOR_DASK_WAIT_S."""
    from ..settings import Settings

    return Settings.from_env().dask_wait_s


def _sha256(path: str) -> str | None:
    """The file's content hash; None if it cannot be read (detection then reports why)."""
    import hashlib

    digest = hashlib.sha256()
    try:
        with open(path, "rb") as f:
            while chunk := f.read(1 << 20):
                digest.update(chunk)
    except OSError:
        return None
    return digest.hexdigest()


def _expand(pattern: str, suffixes) -> list[str]:
    path = Path(pattern).expanduser()
    try:
        if path.is_dir():
            candidates = [str(p) for p in path.iterdir() if p.is_file()]
        else:
            candidates = [p for p in glob.glob(str(path)) if os.path.isfile(p)]
    except OSError as exc:
        raise UserError(f"cannot read {pattern}: {exc.strerror or exc}") from None
    return sorted(p for p in candidates if p.lower().endswith(suffixes))


def _inputs_from_corners(path: str):
    from ..core.analysis import ImageInput, SessionInput
    from ..core.corners_file import detections_from_corners_json
    from ..core.groups import session_range_from_label
    from ..core.text_policy import name_key

    try:
        doc = json.loads(Path(path).read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise UserError(f"no corners file at {path}") from None
    except OSError as exc:   # a folder, no permission ...
        raise UserError(f"cannot read the corners file {path}: {exc.strerror or exc}") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise UserError(f"{path} is not valid JSON: {exc}") from None
    except RecursionError:   # the decoder recurses once per nested array or object
        raise UserError(f"{path} nests its JSON arrays or objects too deeply to read (a corners file is a "
                        "few levels deep: see the format in docs/cli.md)") from None
    board, _size, entries = detections_from_corners_json(doc)
    sessions, images = {}, []
    shown = _unique([_shown_name(name) for name, _label, _det in entries])
    labels_by_key: dict[str, str] = {}
    for (_name, label, det), name in zip(entries, shown):
        label = _check_label(label) if label else "untagged"
        det.name = name
        first = labels_by_key.setdefault(name_key(label), label)
        if first != label:
            raise UserError(f"session labels {first!r} and {label!r} look the same; give them one label or two "
                            "that differ")
        if label not in sessions:
            sessions[label] = SessionInput(label, session_range_from_label(label))
        images.append(ImageInput(name, label, det))
    return board, list(sessions.values()), images


def _check_label(label: str) -> str:
    """Session labels follow the web service's rule (core/text_policy.py): refused, with the reason."""
    from ..core.text_policy import check_label

    try:
        return check_label(label)
    except ValueError as exc:
        raise UserError(f"session label {label!r} {exc}") from None


def _shown_name(file_name: str) -> str:
    """An image's name as printed and stored in the result: control and bidirectional-control
    characters removed (a name "\u202egnp.thgie" would print as "eight.png"), as the service does."""
    from ..core.text_policy import clean_file_name_part

    return clean_file_name_part(file_name) or "unnamed"


def _unique(names: list[str]) -> list[str]:
    """Names made distinct ("a.png", "a (2).png") where cleaning made two alike."""
    seen, out = set(names), []
    counts: dict[str, int] = {}
    for name in names:
        counts[name] = counts.get(name, 0) + 1
        if counts[name] > 1:
            stem, dot, ext = name.rpartition(".")
            k = counts[name]
            while (candidate := f"{stem} ({k}).{ext}" if dot else f"{name} ({k})") in seen:
                k += 1
            seen.add(candidate)
            name = candidate
        out.append(name)
    return out


def verdict_lines(trust: dict | None) -> list[str]:
    """The verdict first: ok / caution / poor, its reasons and the one next step."""
    if not trust:
        return []
    out = [f"verdict: {trust['verdict'].upper()}"]
    out += [f"  {reason}" for reason in trust.get("reasons", [])[:3]]
    if len(trust.get("reasons", [])) > 3:
        out.append(f"  (and {len(trust['reasons']) - 3} more below)")
    out.append(f"next step: {trust.get('next_step', '')}")
    return out + [""]


def format_summary(result: dict) -> str:
    """The table printed at the end of `analyze`: the verdict, intrinsics +- std, groups, Geary
    verdicts, the fit."""
    model = result["sensor_model"]
    cam, cal, rm = model["camera"], model["calibration"], model["range_model"]
    lines = verdict_lines(model.get("trust"))
    lines += [f"camera model {cam['model']}, {cam['image_size_px'][0]}x{cam['image_size_px'][1]} px, "
              f"{cal['n_images_used']} images used, {cal['n_images_rejected']} rejected, RMS {cal['rms_px']:.4f} px"]
    if "converged" in cal:
        lines.append(f"solver: {cal.get('stop_reason') or 'converged'}, {cal['iterations']} iterations"
                     if cal["converged"] else
                     f"solver: DID NOT CONVERGE ({cal.get('stop_reason', '')}), {cal['iterations']} iterations")
    lines += ["", f"{'parameter':<10}{'value':>14}{'std':>12}{'per-corner':>12}"]
    values = {k: cam[k] for k in ("fx", "fy", "cx", "cy")} | cam["distortion"]
    fixed = set(cal.get("fixed", ()))
    per_corner = cam.get("std_per_corner") or cam["std"]
    for name, value in values.items():
        if cam["std"].get(name, 0.0) == 0.0 and fixed:
            lines.append(f"{name:<10}{value:>14.6g}{'fixed':>12}{'':>12}")
            continue
        lines.append(f"{name:<10}{value:>14.6g}{cam['std'].get(name, 0.0):>12.3g}{per_corner.get(name, 0.0):>12.3g}")
    lines.append("std: what holds on images the calibration was not fitted to (the per-corner std of mrcal and "
                 "OpenCV, or the image-clustered one where that is significantly larger)")
    if cal.get("board_warp_mm"):
        w = cal["board_warp_mm"]
        lines.append(f"board warp: x {w['x']:+.3f} +- {w['x_std']:.3f} mm, y {w['y']:+.3f} +- {w['y_std']:.3f} mm "
                     "(positive: the board's middle is farther from the camera than its edges)")
    lines += ["", f"{'group':<16}{'source':<9}{'range m':>13}{'n':>7}{'sigma_u':>9}{'sigma_v':>9}{'noise':>8}"
                  f"{'random':>8}{'syst':>6}{'Geary u':>14}{'Geary v':>14}"]
    for g in model["groups"]:
        band = g["range_m"] or [g["min_range_m"], g["max_range_m"]]
        geary_u, geary_v = (_geary_verdict(g["tests"][axis].get("geary", {})) for axis in ("u", "v"))
        lines.append(f"{g['label'][:15]:<16}{g['source']:<9}{band[0]:>6.2f}-{band[1]:<6.2f}{g['n']:>7}"
                     f"{g['sigma_px'][0]:>9.4f}{g['sigma_px'][1]:>9.4f}{sum(g['noise_sigma_px']) / 2:>8.4f}"
                     f"{_mean_text(g.get('random_sigma_px'), 8, '.4f')}{_percent_text(g.get('systematic_fraction'), 6)}"
                     f"{geary_u:>14}{geary_v:>14}")
    lines += ["sigma_u, sigma_v: residual sigma per axis (eq. 9); noise: the corner-noise sigma after the "
              "leverage correction, which sigma(range) is fitted to; random: noise with each image's smooth "
              "field removed; syst: that field's share of the variance", "",
              f"sigma(range) fit ({rm['form']}, {_form_choice(rm)}): {rm.get('formula', '')}".rstrip()]
    if rm["form"] == "linear" and rm.get("a_stderr") is not None:
        lines.append(f"  a = {rm['a_px_per_m']:.4f} +- {rm['a_stderr']:.4f} px/m, "
                     f"b = {rm['b_px']:.4f} +- {rm['b_stderr']:.4f} px, valid "
                     f"{rm['valid_range_m'][0]:.2f}-{rm['valid_range_m'][1]:.2f} m")
    others = sorted((a for a in rm.get("alternatives", []) if "skipped" not in a and a["form"] != rm["form"]),
                    key=lambda a: a.get("delta_qaic") if a.get("delta_qaic") is not None else float("inf"))
    if others:
        lines.append("  alternatives: " + ", ".join(f"{a['form']} (dQAIC {a['delta_qaic']:.1f})"
                                                    if a.get("delta_qaic") is not None else a["form"] for a in others))
    lines += terms_lines(rm)
    lines += ["", *trust_lines(result)]
    noise = model.get("detector_noise")
    if noise and noise.get("detectors"):
        from ..core.detector_noise_model import GATE_NOTE, summary_table

        header, rows = summary_table(noise)
        lines += ["", "front-end feature noise, per-axis sigma (px) by range band (docs: detector noise):",
                  "".join(f"{h:<22}" if i == 0 else f"{h:>13}" for i, h in enumerate(header))]
        lines += ["".join(f"{c:<22}" if i == 0 else f"{c:>13}" for i, c in enumerate(row)) for row in rows]
        if any(">=" in c for row in rows for c in row):
            lines.append(GATE_NOTE)
    for w in result.get("warnings", []):
        lines.append(f"warning: {w}")
    for note in (model.get("trust") or {}).get("notes", []):
        lines.append(f"note: {note}")
    return "\n".join(lines)


def terms_lines(rm: dict) -> list[str]:
    """R per observation: each tilt and image-radius term, kept or not, and by how much QAIC prefers it."""
    terms = rm.get("terms") or {}
    out = []
    for name in ("tilt", "radius"):
        term = terms.get(name)
        if not term:
            continue
        if "params" not in term:
            out.append(f"  {name} term: left out ({term.get('reason', '')})")
            continue
        ci = term.get("ci95") or {}
        a_ci = ci.get("a") or [float("nan")] * 2
        out.append(f"  {name} term: {'KEPT' if term['kept'] else 'left out'}, m = {term['params']['a']:.3f} x "
                   f"{term['params']['b']:+.3f} (a in [{a_ci[0]:.3f}, {a_ci[1]:.3f}]), x in "
                   f"{term['valid_x'][0]:.3f}-{term['valid_x'][1]:.3f}, QAIC gain {term['qaic_gain']:.1f}")
    if out:
        out.insert(0, "R per observation, sigma = sigma(r) * m_tilt * m_radius (tilt: x = 1/cos(tilt); radius: "
                      "x = 1 + (radius/f)^2; a term is kept when QAIC prefers it by more than 4):")
    return out


def _form_choice(rm: dict) -> str:
    fit = rm.get("fit") or {}
    return "forced" if fit.get("forced") else "chosen by QAIC" if fit.get("form_choice") == "QAIC" else "given"


def trust_lines(result: dict) -> list[str]:
    """"Can I trust this R?" in a few lines: model error, cross-validation, intervals, projection."""
    model = result["sensor_model"]
    rm, out = model["range_model"], ["can I trust this R?"]
    parts = model.get("model_error") or {}
    if parts.get("shares"):
        sh = parts["shares"]
        out.append(f"  model error: lens-model field {sh['image_field']:.0%}, target shape {sh['board_field']:.0%}, "
                   f"square colours {sh['square_colour']:.0%}, per image {sh['per_image']:.0%}, noise {sh['noise']:.0%} "
                   f"of the residual variance; the target's parts inflate sigma by "
                   f"{parts['r_inflation_from_target']:.2f}x for use")
    val = model.get("validation") or {}
    if val.get("coverage95") is not None:
        images = val.get("images") or {}
        out.append(f"  cross-validation ({val['k']}-fold by image): {val['coverage95']:.1%} of held-out corners inside "
                   f"their predicted 95% ellipse (expected {val['coverage95_expected']:.1%}), mean NIS "
                   f"{val['mean_nis']:.2f} (expected {val['mean_nis_expected']:.2f})")
        if images.get("chi2_ratio") is not None:
            out.append(f"  held-out images: chi2 / dof {images['chi2_ratio']:.2f}, smooth part "
                       f"{images['smooth_chi2_ratio']:.2f} (1 if R is right and the errors of one image independent)")
    elif val.get("skipped"):
        out.append(f"  cross-validation: skipped ({val['skipped']})")
    if rm.get("ci95_method"):
        c_hat = (rm.get("fit") or {}).get("c_hat")
        out.append(f"  intervals: {rm['ci95_method']}" + (f"; c-hat {c_hat:.2f}" if c_hat else ""))
    pu = model.get("projection_uncertainty") or {}
    if pu.get("median_px") is not None:
        inf = pu.get("at_infinity") or {}
        out.append(f"  projection uncertainty (mrcal's definition, the calibration's own error, not part of R): "
                   f"median {pu['median_px']:.3f} px at the groups' ranges"
                   + (f", {inf['median_px']:.3f} px at infinity" if inf.get("median_px") is not None else ""))
    return out


def _mean_text(pair, width: int, spec: str) -> str:
    return f"{sum(pair) / len(pair):>{width}{spec}}" if pair else f"{'-':>{width}}"


def _percent_text(value, width: int) -> str:
    if not isinstance(value, (int, float)):
        return f"{'-':>{width}}"
    return f"{round(value, 2) + 0.0:>{width}.0%}"   # + 0.0: no "-0%"


def _geary_verdict(geary: dict) -> str:
    if "reject" not in geary:
        return "n/a"
    return ("reject" if geary["reject"] else "normal") + f" p={geary['p']:.2f}"


class _Progress:
    """Progress lines on stderr (stdout stays for the summary)."""

    def __init__(self, quiet: bool):
        self.quiet = quiet
        self._last = ("", -1.0)

    def line(self, text: str):
        if not self.quiet:
            print(text, file=sys.stderr, flush=True)

    def fraction(self, stage: str, fraction: float):
        # one line per stage change or per 10% step: readable in logs, not a flood
        last_stage, last_fraction = self._last
        if stage != last_stage or fraction >= last_fraction + 0.1 or fraction >= 1.0 > last_fraction:
            self._last = (stage, fraction)
            self.line(f"[{stage}] {fraction:4.0%}")

    def stage(self, stage: str, fraction: float):
        self.fraction(stage, fraction)


# ---------------------------------------------------------------- demo, serve

def cmd_demo(args) -> int:
    import numpy as np

    from ..core.synthetic import demo_sessions

    out = Path(args.outdir)
    if out.exists() and any(out.iterdir()):
        raise UserError(f"{out} exists and is not empty; choose a new folder")
    if args.images_per_session < 3:
        raise UserError("--images-per-session must be at least 3")
    log = _Progress(False)
    log.line(f"rendering {3 * args.images_per_session} demo images ...")
    sessions, truth = demo_sessions(np.random.default_rng(args.seed), n_per_session=args.images_per_session)
    for session in sessions:
        folder = out / session["label"]
        folder.mkdir(parents=True, exist_ok=True)
        for name, data in session["images"]:
            (folder / name).write_bytes(data)
    (out / "truth.json").write_text(json.dumps(truth.to_dict(), indent=2), encoding="utf-8")
    args_hint = " ".join(f"--session {s['label']}={out / s['label']}" for s in sessions)
    print(f"wrote {sum(len(s['images']) for s in sessions)} images in {len(sessions)} sessions to {out}")
    print(f"known truth (camera, board, sigma(range)): {out / 'truth.json'}; "
          f"sigma(range) truth: {truth.sigma_model.formula}")
    print(f"analyse them with:\n  camsensor analyze --board {truth.board} --model paper {args_hint} "
          f"--out model.json")
    return 0


def cmd_schema(_args) -> int:
    from ..core.sensor_model_schema import sensor_model_schema

    print(json.dumps(sensor_model_schema(), indent=2))
    return 0


def cmd_serve(args) -> int:
    from ..api.serve import serve

    overrides = {"demo": False} if args.no_demo else {}
    if args.dask_scheduler:
        overrides["dask_scheduler"] = args.dask_scheduler
    # uvicorn stops gracefully on SIGTERM or SIGINT, then raises the signal again for the handler it
    # found. SIGTERM's default action ends the process on the spot: without the interpreter's exit,
    # where multiprocessing releases the worker pool's semaphores (the resource tracker would report
    # them as leaked). SIGINT's default, KeyboardInterrupt, is raised at the end of asyncio.run's
    # task, which asyncio may or may not turn into KeyboardInterrupt (exit status 130 or 0, by
    # timing). So both, or one before uvicorn listens, end the process the ordinary way with the
    # status a shell gives a command stopped by that signal.
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, _exit_on_signal)
    serve(host=args.host, port=args.port, data_dir=args.data_dir, tls=args.tls, tls_cert=args.tls_cert,
          tls_key=args.tls_key, **overrides)
    return 0


def _exit_on_signal(signum, _frame) -> None:
    raise SystemExit(128 + signum)   # the status a shell reports for a process ended by the signal


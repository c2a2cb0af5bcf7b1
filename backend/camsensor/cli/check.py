"""`camsensor check`: fresh photos of the board judged against a stored sensor model.

camsensor's CLI (cli/main.py) adds it with `add_parser(subparsers)`. The judgement itself is
core/health_check.py; this module reads the files, detects the board, prints the verdict first
and writes the check document. Exit status: 0 for ok or caution, 1 for poor (so a script can
stop on a camera that no longer matches its model), 2 for bad input.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .output import check_outputs, write_text

EXIT_POOR = 1


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser(
        "check", help="check a deployed camera: fresh board photos against a stored sensor model",
        description="Detect the board in fresh photos and judge them against a sensor model: held-out coverage "
                    "of R's 95%% ellipses, the per-image chi2, the intrinsics' drift, and a verdict. Exit status 1 "
                    "when the verdict is poor.")
    p.add_argument("--model", required=True, metavar="FILE", help="the sensor model JSON (camsensor analyze --out)")
    p.add_argument("--session", required=True, metavar="PATH", help="a folder of fresh photos of the board, or a glob")
    p.add_argument("--board", metavar="SPEC", help="the board (default: the one the model was made with), e.g. "
                                                  "chessboard:9x6:25")
    p.add_argument("--out", metavar="FILE", help="also write the check document (JSON)")
    p.add_argument("--workers", type=int, default=None, help="detection processes (default: all cores)")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    from ..core.board import BoardSpec
    from ..core.health_check import check_camera
    from ..core.sensor_model import load_model
    from ..service.jobs.file_detection import IMAGE_SUFFIXES, detect_files

    model = load_model(args.model)
    doc = model.document
    stored_board = ((doc.get("provenance") or {}).get("inputs") or {}).get("board")
    if args.board:
        board = BoardSpec.parse(args.board)
    elif stored_board:
        board = BoardSpec.from_dict(stored_board)
    else:
        raise ValueError("the model does not say which board it was made with: give --board (e.g. chessboard:9x6:25)")
    paths = _image_paths(args.session, IMAGE_SUFFIXES)
    if not paths:
        raise ValueError(f"no image files at {args.session!r}")
    check_outputs({"--out": args.out}, {"model file": [args.model], "image": paths})
    say = (lambda text: None) if args.quiet else (lambda text: print(text, file=sys.stderr, flush=True))
    say(f"detecting {board} in {len(paths)} images ...")
    detections = detect_files(paths, board, workers=args.workers)
    for det, path in zip(detections, paths):
        det.name = Path(path).name
    result = check_camera(doc, board, detections)
    if args.out:
        write_text(args.out, json.dumps(result, indent=1))
    print(format_check(result, args.model))
    if args.out:
        print(f"\nwrote {args.out}")
    return EXIT_POOR if result["verdict"] == "poor" else 0


def _image_paths(pattern: str, suffixes) -> list[str]:
    import glob

    path = Path(pattern).expanduser()
    found = [str(p) for p in path.iterdir() if p.is_file()] if path.is_dir() else glob.glob(str(path))
    return sorted(p for p in found if p.lower().endswith(suffixes) and Path(p).is_file())


def format_check(result: dict, model_path: str = "") -> str:
    """The check as text: the verdict and next step first, then the held-out figures, the drift and the images."""
    h, d = result["held_out"], result["drift"]
    lines = [f"verdict: {result['verdict'].upper()}" + (f" (against {model_path})" if model_path else "")]
    lines += [f"  {r}" for r in result["reasons"]]
    lines += [f"next step: {result['next_step']}", ""]
    lines.append(f"held-out corners inside R's 95% ellipse: {h['coverage95']:.1%} (expected {h['coverage95_expected']:.1%}, "
                 f"band {h['coverage95_band'][0]:.1%}-{h['coverage95_band'][1]:.1%}); mean NIS {h['mean_nis']:.2f} "
                 f"(expected {h['mean_nis_expected']:.2f})")
    im = h["images"]
    lines.append(f"per image: chi2 / dof {im['chi2_ratio']:.2f} (p = {im['p_value']:.2g}), smooth part "
                 f"{im['smooth_chi2_ratio']:.2f} (1 if R is right and an image's corner errors independent)")
    if "chi2" in d:
        lines.append(f"intrinsics' drift from {d['n_images']} images: chi2 {d['chi2']:.1f} on {d['dof']} dof "
                     f"(p = {d['p_value_chi2']:.2g}); p = {d['p_value']:.2g} with the focal test")
        f = d["focal_scale"]
        if f["z"] is not None:
            lines.append(f"  focal length: {100 * f['change']:+.2f}% +- {100 * f['std']:.2f}% (z {f['z']:+.1f}); "
                         f"these images flag a change of {100 * f['smallest_focal_change']:.2f}% or more")
        lines.append(f"  {'parameter':<10}{'stored':>14}{'fresh':>14}{'change':>12}{'z':>8}")
        for name, v in d["parameters"].items():
            z = f"{v['z']:+.1f}" if v["z"] is not None else "-"
            lines.append(f"  {name:<10}{v['stored']:>14.6g}{v['fresh']:>14.6g}{v['change']:>+12.3g}{z:>8}")
    else:
        lines.append(f"intrinsics' drift: not checked ({d['skipped']})")
    lines.append("")
    lines.append(f"{'image':<28}{'used':>6}{'chi2/dof':>10}{'p':>9}  reason")
    for r in result["images"]:
        ratio = f"{r['chi2'] / r['dof']:.2f}" if r.get("dof") else "-"
        p = f"{r['p_value']:.2g}" if r.get("p_value") is not None else "-"
        lines.append(f"{r['name'][:27]:<28}{'yes' if r['used'] else 'no':>6}{ratio:>10}{p:>9}  {r.get('reason') or ''}")
    for w in result["warnings"]:
        lines.append(f"warning: {w}")
    for n in result["notes"]:
        lines.append(f"note: {n}")
    return "\n".join(lines)

"""`camsensor clip`: a rendered board clip (.y4m) for a browser's fake camera, to try or test the capture
page without a camera: chromium --use-fake-device-for-media-stream --use-fake-ui-for-media-stream
--use-file-for-fake-video-capture=CLIP.y4m."""

from __future__ import annotations

import argparse
import json
import sys

from .output import check_outputs, write_bytes, write_text


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("clip", help="write a rendered board clip (.y4m) for a browser's fake camera",
                              description="Render the demo camera's view of a board at poses over range bands, each "
                                          "held still for a while, as a YUV4MPEG2 clip Chromium plays as a camera.")
    p.add_argument("out", help="the .y4m file to write")
    p.add_argument("--board", default="chessboard:9x6:20", help="the board (default chessboard:9x6:20)")
    p.add_argument("--bands", default="60-90,90-120,120-150", help="range bands in cm (default 60-90,90-120,120-150)")
    p.add_argument("--poses-per-band", type=int, default=2)
    p.add_argument("--hold-frames", type=int, default=20, help="frames each pose is held (default 20)")
    p.add_argument("--fps", type=int, default=10)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--truth", default=None, help="also write the poses' truth (JSON) here")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    import numpy as np

    from ..core.board import BoardSpec
    from ..core.synthetic_clip import board_clip, encode_y4m

    try:
        board = BoardSpec.parse(args.board)
        bands = [tuple(float(v) / 100 for v in b.split("-")) for b in args.bands.split(",")]
        if any(len(b) != 2 or not 0 < b[0] < b[1] for b in bands):
            raise ValueError(f"--bands: write LO-HI in cm, comma separated, e.g. 60-90,90-120; got {args.bands!r}")
        if args.poses_per_band < 1 or args.hold_frames < 1 or not 1 <= args.fps <= 60:
            raise ValueError("--poses-per-band and --hold-frames must be >= 1 and --fps 1..60")
        check_outputs({"out": args.out, "--truth": args.truth}, {})
        frames, truth = board_clip(board, bands, args.poses_per_band, args.hold_frames, np.random.default_rng(args.seed))
    except ValueError as exc:
        print(f"camsensor clip: error: {exc}", file=sys.stderr)
        return 2
    write_bytes(args.out, encode_y4m(frames, args.fps))
    if args.truth:
        write_text(args.truth, json.dumps({"board": str(board), "bands_m": bands, "fps": args.fps,
                                           "hold_frames": args.hold_frames, "poses": truth}))
    print(f"camsensor clip: {len(frames)} frames ({len(truth)} poses, {frames[0].shape[1]}x{frames[0].shape[0]}) "
          f"-> {args.out}", file=sys.stderr)
    return 0

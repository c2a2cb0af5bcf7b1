"""The worst decode time and memory over the hostile corpus, beside a normal image of the same size.

    python bench/bench_decode_bombs.py [--repeats 3] [--raw]

Each file is decoded the way a pool worker decodes it (worker_limits.apply_worker_limits, then
core.decode.decode_image: the header checks first, then OpenCV), in a fresh process, whole
process against whole process: the wall time and the child's peak RSS (its VmHWM) include its
interpreter and imports, the same for both sides. Hostile file and normal image alternate
(bomb, normal, bomb, normal ...), every side the same number of repeats; the medians and the
ratio bomb / normal are printed. The hostile corpus is camsensor/handmade_images.py's; the
normal images are gray boards with noise at the bombs' pixel sizes, in the same format.

--raw also decodes each hostile file with cv2.imdecode alone (no header checks), once, with a
60 s cap: what the checks keep a worker from doing. It takes minutes (the 20,000-scan JPEG alone
about 35 s).
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "backend"))
from machine import cpu_model, reference_loop_s  # noqa: E402  (bench/ is the script folder)

from camsensor import handmade_images as hm  # noqa: E402

RAW_TIMEOUT_S = 60

# The child's own peak RSS: VmHWM of its address space (made new by exec; the parent's getrusage
# ru_maxrss of a child carries the parent's peak at the fork on Linux).
PEAK = """
def _peak_mb():
    for line in open("/proc/self/status"):
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) / 1024
"""
DECODE = PEAK + """
import sys, time
import cv2
from camsensor.core.decode import decode_image
from camsensor.worker_limits import apply_worker_limits
cv2.setNumThreads(1)
apply_worker_limits()
data = open(sys.argv[1], "rb").read()
t0 = time.perf_counter()
try:
    decode_image(data)
    outcome = "decoded"
except ValueError as exc:
    outcome = "refused: " + str(exc)[:60]
print(f"{time.perf_counter() - t0:.4f} {_peak_mb():.0f} {outcome}")
"""
RAW = PEAK + """
import sys, time
import cv2, numpy as np
cv2.setNumThreads(1)
data = np.fromfile(sys.argv[1], np.uint8)
t0 = time.perf_counter()
image = cv2.imdecode(data, cv2.IMREAD_UNCHANGED)
print(f"{time.perf_counter() - t0:.4f} {_peak_mb():.0f} {'decoded' if image is not None else 'failed'}")
"""


def _board(w: int, h: int, dtype=np.uint8) -> np.ndarray:
    """A gray board with noise: real entropy, so the normal files compress like photos."""
    square = max(8, min(w, h) // 12)
    y, x = np.ogrid[:h, :w]
    board = (((x // square) + (y // square)) % 2 * 160 + 40).astype(np.float32)
    board += np.random.default_rng(0).normal(0, 6, (h, w)).astype(np.float32)
    img = np.clip(board, 0, 255).astype(np.uint8)
    return img.astype(np.uint16) * 257 if dtype == np.uint16 else img


def _encode(ext: str, image: np.ndarray, *params: int) -> bytes:
    ok, data = cv2.imencode(ext, image, list(params))
    assert ok
    return data.tobytes()


def cases() -> list[tuple[str, bytes, str, bytes]]:
    """(what, hostile file, its normal counterpart, the normal file)."""
    progressive = (cv2.IMWRITE_JPEG_PROGRESSIVE, 1)
    big = _board(4000, 4000)
    return [
        ("JPEG 4000x4000, 20,000 scans (0.67 MB)", hm.progressive_jpeg_bomb(4000, 4000, 20_000),
         "progressive JPEG 4000x4000", _encode(".jpg", big, *progressive)),
        ("JPEG 4000x4000, 100 scans (the most accepted)", hm.progressive_jpeg_bomb(4000, 4000, 99),
         "progressive JPEG 4000x4000", _encode(".jpg", big, *progressive)),
        ("TIFF 1024x1024, one 16000 px tile", hm.tiff_tile_bomb(1024, 16000),
         "TIFF 1024x1024 in strips", hm.tiff(_board(1024, 1024), compression=8)),
        ("PNG 30000x30000 of zeros (0.85 MB)", hm.png_bomb(30000, 30000),
         "PNG 7000x7000 (the largest accepted size)", _encode(".png", _board(7000, 7000))),
        ("PNG 7000x7000 16-bit RGBA (392 MB decoded)", hm.deep_rgba_png(7000, 7000),
         "PNG 7000x7000 8-bit gray", _encode(".png", _board(7000, 7000))),
        ("PNG 5600x5600 16-bit RGBA of zeros (239 MB decoded, the most accepted)", hm.deep_rgba_png(5600, 5600),
         "PNG 5600x5600 16-bit RGBA", _encode(".png", cv2.merge([_board(5600, 5600, np.uint16)] * 4))),
        ("PGM 64x48 with a 45 MB comment", hm.pgm_comment_bomb(45),
         "PGM 64x48", hm.pnm(_board(64, 48))),
    ]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=3, help="decodes per side, interleaved (default 3)")
    parser.add_argument("--raw", action="store_true", help="also decode each hostile file with OpenCV alone")
    args = parser.parse_args()
    print(f"machine: {cpu_model()}, {os.cpu_count()} cores; load {os.getloadavg()[0]:.2f}; "
          f"reference loop {reference_loop_s():.2f} s; {time.strftime('%Y-%m-%d %H:%M')}")
    print(f"each decode in a fresh process (worker limits applied); median of {args.repeats}, interleaved\n")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for what, bomb, normal_what, normal in cases():
            paths = Path(tmp) / "bomb", Path(tmp) / "normal"
            paths[0].write_bytes(bomb)
            paths[1].write_bytes(normal)
            runs: dict[int, list] = {0: [], 1: []}
            for _ in range(args.repeats):
                for side in (0, 1):
                    runs[side].append(run(DECODE, paths[side]))
            med = [(statistics.median(r[0] for r in runs[s]), statistics.median(r[1] for r in runs[s]), runs[s][0][2])
                   for s in (0, 1)]
            raw = run(RAW, paths[0], RAW_TIMEOUT_S) if args.raw else None
            rows.append((what, normal_what, med, raw))
            print(f"{what}\n  bomb   {med[0][0]:7.2f} s {med[0][1]:7.0f} MB  {med[0][2]}\n"
                  f"  normal {med[1][0]:7.2f} s {med[1][1]:7.0f} MB  {normal_what}: {med[1][2]}\n"
                  f"  ratio  {med[0][0] / med[1][0]:7.2f} x {med[0][1] / med[1][1]:7.2f} x"
                  + (f"\n  OpenCV alone on the bomb: {raw[0]:.2f} s, {raw[1]:.0f} MB, {raw[2]}" if raw else ""),
                  flush=True)
    worst_time = max(rows, key=lambda r: r[2][0][0] / r[2][1][0])
    worst_rss = max(rows, key=lambda r: r[2][0][1] / r[2][1][1])
    print(f"\nworst time:   {worst_time[0]}: {worst_time[2][0][0]:.2f} s against {worst_time[2][1][0]:.2f} s "
          f"({worst_time[2][0][0] / worst_time[2][1][0]:.2f} x)")
    print(f"worst memory: {worst_rss[0]}: {worst_rss[2][0][1]:.0f} MB against {worst_rss[2][1][1]:.0f} MB "
          f"({worst_rss[2][0][1] / worst_rss[2][1][1]:.2f} x)")


def run(script: str, path: Path, timeout_s: float | None = None) -> tuple[float, float, str]:
    """(wall s of the whole process, its peak RSS in MB, its answer): one decode in a fresh process."""
    env = {**os.environ, "PYTHONPATH": str(Path(__file__).resolve().parents[1] / "backend")}
    t0 = time.perf_counter()
    try:
        out = subprocess.run([sys.executable, "-c", script, str(path)], capture_output=True, text=True, env=env,
                             timeout=timeout_s).stdout.strip()
    except subprocess.TimeoutExpired:
        return time.perf_counter() - t0, float("nan"), f"still decoding after {timeout_s:.0f} s (killed)"
    wall = time.perf_counter() - t0
    if out.count(" ") < 2:
        return wall, float("nan"), "crashed"
    _decode_s, peak_mb, answer = out.split(" ", 2)
    return wall, float(peak_mb), answer

if __name__ == "__main__":
    main()

"""Peak memory of `camsensor analyze` on 200 twelve-megapixel photos (the whole process tree).

    python bench/bench_memory.py [--images 200] [--workers 2] [--cache DIR]

The images: native 4000x3000 renders from core/synthetic (render_board_image, the opencv5
camera's lens at 4000x3000; a 10x7 board of 60 mm squares at 1.0-2.0 m, 1.5 px blur, 2 gray
levels of noise; not upscaled photos), 25 poses saved as JPEG quality 90 and cycled; copy k
gets one pixel of the top-left corner set to k so that no two files are byte-identical (the
CLI skips duplicate files). Made once into --cache (default ~/.cache/camsensor-bench/12mp).

`camsensor analyze` runs in a subprocess; every 50 ms the process tree (the CLI, its pool
workers and multiprocessing's helper) is found through /proc/<pid>/stat and summed:
VmRSS (what top shows; counts shared library pages once per process, so it overstates)
and Pss from /proc/<pid>/smaps_rollup (shared pages split between the processes that map
them: the tree's real footprint). The peak of each sum, the largest single process, and
the wall time are printed. Goal: under 2 GB peak.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import cv2
from machine import cpu_model  # noqa: E402  (bench/ is the script folder)

DATA = Path(__file__).resolve().parents[1] / "tests" / "data" / "pycalib_chessboard_1080p"
SIZE = (4000, 3000)
CACHE_VERSION = "v2-native"
N_POSES = 25
GOAL_BYTES = 2 * 1024 ** 3




def make_images(folder: Path, n: int) -> list[Path]:
    folder.mkdir(parents=True, exist_ok=True)
    stamp = folder / f"complete-{CACHE_VERSION}-{n}"
    paths = [folder / f"img{k:04d}.jpg" for k in range(n)]
    if stamp.exists() and all(p.exists() for p in paths):
        return paths
    from bench_detection import native_12mp_images

    print(f"making {n} images of {SIZE[0]}x{SIZE[1]} in {folder} (once: {min(n, N_POSES)} native renders) ...",
          flush=True)
    t0 = time.perf_counter()
    _board, renders = native_12mp_images(min(n, N_POSES))
    for i, gray in enumerate(renders):
        big = cv2.cvtColor(gray, cv2.COLOR_GRAY2BGR)
        for k in range(i, n, len(renders)):
            big[0, 0] = (k % 256, k // 256, 0)          # distinct bytes, same picture
            if not cv2.imwrite(str(paths[k]), big, [cv2.IMWRITE_JPEG_QUALITY, 90]):
                raise SystemExit(f"cannot write {paths[k]}")
    stamp.write_text("ok\n")
    print(f"  made in {time.perf_counter() - t0:.0f} s", flush=True)
    return paths


def _children_map() -> dict[int, list[int]]:
    children: dict[int, list[int]] = {}
    for entry in os.scandir("/proc"):
        if not entry.name.isdigit():
            continue
        try:
            with open(f"/proc/{entry.name}/stat") as f:
                stat = f.read()
        except OSError:
            continue
        ppid = int(stat.rsplit(")", 1)[1].split()[1])   # the name may contain spaces or ')'
        children.setdefault(ppid, []).append(int(entry.name))
    return children


def _tree(root: int) -> list[int]:
    children, out, todo = _children_map(), [], [root]
    while todo:
        pid = todo.pop()
        out.append(pid)
        todo.extend(children.get(pid, []))
    return out


def _kib(path: str, key: str) -> int:
    try:
        with open(path) as f:
            for line in f:
                if line.startswith(key):
                    return int(line.split()[1])
    except OSError:
        pass
    return 0


class TreeSampler(threading.Thread):
    """Samples the summed VmRSS and Pss of a process tree until stopped."""

    def __init__(self, root: int, interval_s: float = 0.05):
        super().__init__(daemon=True)
        self.root, self.interval_s = root, interval_s
        self.peak_rss = self.peak_pss = self.peak_single = 0
        self.max_processes = self.samples = 0
        self._halt = threading.Event()

    def run(self) -> None:
        while not self._halt.is_set():
            pids = _tree(self.root)
            rss = [_kib(f"/proc/{p}/status", "VmRSS:") for p in pids]
            pss = sum(_kib(f"/proc/{p}/smaps_rollup", "Pss:") for p in pids)
            self.peak_rss = max(self.peak_rss, sum(rss) * 1024)
            self.peak_pss = max(self.peak_pss, pss * 1024)
            self.peak_single = max(self.peak_single, max(rss, default=0) * 1024)
            self.max_processes = max(self.max_processes, sum(1 for r in rss if r > 0))
            self.samples += 1
            self._halt.wait(self.interval_s)

    def stop(self) -> None:
        self._halt.set()
        self.join()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--images", type=int, default=200)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--cache", type=Path,
                        default=Path(os.environ.get("XDG_CACHE_HOME", Path.home() / ".cache")) / "camsensor-bench" / "12mp")
    parser.add_argument("--timeout", type=float, default=1800.0, help="seconds before the run is stopped")
    args = parser.parse_args()
    print(f"load average {os.getloadavg()[0]:.1f} (other processes share the cores); machine: nproc={os.cpu_count()}, cpu={cpu_model()}, OpenCV {cv2.__version__}, "
          f"RAM {os.sysconf('SC_PAGE_SIZE') * os.sysconf('SC_PHYS_PAGES') / 1024 ** 3:.1f} GB")
    paths = make_images(args.cache / f"{SIZE[0]}x{SIZE[1]}", args.images)
    total_mb = sum(p.stat().st_size for p in paths) / 1e6
    print(f"{len(paths)} images {SIZE[0]}x{SIZE[1]} ({SIZE[0] * SIZE[1] / 1e6:.1f} MP), {total_mb:.0f} MB of JPEG; "
          f"camsensor analyze --workers {args.workers}")
    with tempfile.TemporaryDirectory(prefix="camsensor-bench-memory-") as tmp:
        cmd = [sys.executable, "-c", "import sys; from camsensor.cli import main; sys.exit(main())",
               "analyze", "--board", "chessboard:10x7:60", "--session", f"100-200cm={paths[0].parent}",
               "--model", "opencv5", "--workers", str(args.workers), "--out", str(Path(tmp) / "model.json")]
        t0 = time.perf_counter()
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        sampler = TreeSampler(proc.pid)
        sampler.start()
        try:
            out, err = proc.communicate(timeout=args.timeout)
        except subprocess.TimeoutExpired:
            proc.kill()
            out, err = proc.communicate()
            print(f"stopped after the {args.timeout:.0f} s timeout")
        seconds = time.perf_counter() - t0
        sampler.stop()
    used = next((line.strip() for line in err.splitlines() if "detected the board" in line), "")
    if proc.returncode != 0:
        print(err[-2000:])
        raise SystemExit(f"camsensor analyze failed (exit {proc.returncode})")
    gib = 1024 ** 3
    print(f"{used}; exit {proc.returncode}; {sampler.samples} samples, up to {sampler.max_processes} processes")
    print(f"{'measure':44s} {'value':>10s}")
    print(f"{'wall time (whole run)':44s} {seconds:9.1f} s")
    print(f"{'images/s':44s} {len(paths) / seconds:10.2f}")
    print(f"{'peak sum of VmRSS over the process tree':44s} {sampler.peak_rss / gib:8.2f} GB")
    print(f"{'peak sum of Pss over the process tree':44s} {sampler.peak_pss / gib:8.2f} GB")
    print(f"{'peak VmRSS of the largest single process':44s} {sampler.peak_single / gib:8.2f} GB")
    print(f"goal: < 2 GB peak; summed VmRSS {'meets' if sampler.peak_rss < GOAL_BYTES else 'MISSES'} it")


if __name__ == "__main__":
    main()

"""Serial vs parallel corner detection of 100 VGA images: file_detection.detect_files with 1 vs N workers.

    python bench/bench_parallel.py [--images 100] [--workers 2] [--repeat 2] [--no-service]

The 26 OpenCV left/right photos (640x480, 9x6 inner corners, tests/data/opencv_left_right)
copied under distinct names into a temporary folder until there are --images files.
Configurations, each timed as a whole call (best of --repeat):
- serial: workers=1, in this process; with OpenCV's default thread count and with 1 thread.
- parallel, cold: detect_files(workers=N) as `camsensor analyze` runs it: a fresh pool of
  N processes, forked (spawned where fork is unsafe), start-up included (what a CLI user
  waits for). Its first call is printed too.
- parallel, warm pool: a started file_detection.DetectionPool(N) (steady state, start-up excluded).
- fresh process: one detect_files call in a new interpreter, serial and parallel in turn
  (--repeat pairs): what a `camsensor analyze` run pays, first-call costs included.
- service: the server's JobRunner (service/jobs/runner.py) with its warmed worker pool, detecting a
  session's stored images, the web process saving each chunk's detections to SQLite (start-up
  excluded, like a running server), until every chunk is saved; then the rows are counted.
Workers run one OpenCV thread each, so N processes use N cores without oversubscribing them.
Every run's detections are checked to be identical to the serial ones.
"""

from __future__ import annotations

import argparse
import hashlib
import os
import shutil
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ThreadPoolExecutor
from concurrent.futures import wait as futures_wait
from pathlib import Path

import cv2
import numpy as np

from camsensor.service.jobs import file_detection
from camsensor.core.board import BoardSpec
from machine import cpu_model  # noqa: E402  (bench/ is the script folder)

DATA = Path(__file__).resolve().parents[1] / "tests" / "data" / "opencv_left_right"
BOARD = BoardSpec.chessboard(9, 6, 25)




def make_images(folder: Path, n: int) -> list[str]:
    sources = sorted(DATA.glob("*.jpg"))
    paths = []
    for k in range(n):
        src = sources[k % len(sources)]
        dst = folder / f"{k:04d}_{src.name}"
        shutil.copyfile(src, dst)
        paths.append(str(dst))
    return paths


def timed(paths, workers, repeat):
    best, dets = float("inf"), None
    for _ in range(repeat):
        t0 = time.perf_counter()
        dets = file_detection.detect_files(paths, BOARD, workers=workers)
        best = min(best, time.perf_counter() - t0)
    return best, dets


def same(a, b) -> bool:
    return all(x.found == y.found and np.array_equal(x.corners_px, y.corners_px) and np.array_equal(x.ids, y.ids)
               for x, y in zip(a, b)) and len(a) == len(b)


FRESH_CODE = """import sys, time
from camsensor.service.jobs import file_detection
from camsensor.core.board import BoardSpec
paths = sys.argv[2:]
t0 = time.perf_counter()
file_detection.detect_files(paths, BoardSpec.chessboard(9, 6, 25), workers=int(sys.argv[1]))
print(time.perf_counter() - t0)
"""


def fresh_process(paths, workers: int) -> float:
    """Seconds of one detect_files call in a new interpreter, as a `camsensor analyze` run makes
    it: nothing warmed up, the pool (if any) made for the call."""
    out = subprocess.run([sys.executable, "-c", FRESH_CODE, str(workers), *paths], capture_output=True, text=True,
                         check=True)
    return float(out.stdout.strip())


def pool_startup(workers: int) -> float:
    """Seconds to start `workers` spawned processes and import the detection stack in each."""
    t0 = time.perf_counter()
    with file_detection.DetectionPool(workers) as pool:
        pool.warm()
        return time.perf_counter() - t0


def service_run(paths, workers: int, repeat: int):
    """The server's path: JobRunner.detect_session on a stored session, until every
    detection is in SQLite. -> (best seconds, detections in path order)."""
    from camsensor.core.detection import Detection
    from camsensor.service.jobs import JobRunner
    from camsensor.store import Store, repo

    best, dets = float("inf"), None
    with tempfile.TemporaryDirectory(prefix="camsensor-bench-service-") as tmp:
        store = Store(Path(tmp))
        store.initialise()
        runner = JobRunner(store, workers)
        try:
            from camsensor.service.jobs.channel import preload_task

            with ThreadPoolExecutor(4 * workers) as preload:   # every worker has imported the pipeline
                list(preload.map(lambda _: runner.call(preload_task), range(4 * workers)))
            with store.connect() as conn:
                project = repo.create_project(conn, "bench")
                for _ in range(repeat):
                    session = repo.create_session(conn, project["id"], f"s{_}", None, BOARD)
                    ids = []
                    for k, path in enumerate(paths):
                        file_name = f"{_:02d}{k:06d}.jpg"
                        target = store.files.path(file_name)
                        target.parent.mkdir(parents=True, exist_ok=True)
                        shutil.copyfile(path, target)
                        ids.append(repo.add_image(conn, session["id"], name=Path(path).name, file_name=file_name,
                                                  sha256=hashlib.sha256(f"{_}-{k}".encode()).hexdigest(), fmt="jpeg", width_px=640,
                                                  height_px=480, size_bytes=target.stat().st_size)[1]["id"])
                    t0 = time.perf_counter()
                    saved = runner.detect_session_now(session["id"])   # each resolves once saved
                    _, not_done = futures_wait(saved, timeout=300)
                    elapsed = time.perf_counter() - t0
                    key = repo.board_key(BOARD)
                    sql = (f"SELECT COUNT(*) FROM detections WHERE board_key = ? AND image_id IN "
                           f"({','.join('?' * len(ids))})")
                    if not_done or conn.execute(sql, (key, *ids)).fetchone()[0] < len(ids):
                        raise SystemExit("the service path did not store every detection within 300 s")
                    best = min(best, elapsed)
                    cached = repo.cached_detections(conn, ids, key)
                    dets = [Detection.from_dict(cached[i]) for i in ids]
        finally:
            runner.shutdown()
            store.close()
    return best, dets


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--images", type=int, default=100)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--repeat", type=int, default=2, help="best of N runs per configuration")
    parser.add_argument("--no-service", action="store_true", help="skip the JobRunner (server) path")
    args = parser.parse_args()
    print(f"load average {os.getloadavg()[0]:.1f} (other processes share the cores); machine: nproc={os.cpu_count()}, "
          f"usable cores={file_detection.default_workers()}, cpu={cpu_model()}, "
          f"OpenCV {cv2.__version__} (default threads {cv2.getNumThreads()}), Python {sys.version.split()[0]}")
    with tempfile.TemporaryDirectory(prefix="camsensor-bench-parallel-") as tmp:
        paths = make_images(Path(tmp), args.images)
        n = len(paths)
        print(f"{n} VGA images (OpenCV left/right, 9x6), best of {args.repeat}")
        file_detection.detect_files(paths[:3], BOARD, workers=1)          # warm-up: imports, first-call costs

        default_threads = cv2.getNumThreads()
        t_serial_mt, serial = timed(paths, 1, args.repeat)
        cv2.setNumThreads(1)
        t_serial_1t, serial_1t = timed(paths, 1, args.repeat)
        cv2.setNumThreads(default_threads)
        t0 = time.perf_counter()
        first = file_detection.detect_files(paths, BOARD, workers=args.workers)
        t_cold_first = time.perf_counter() - t0
        t_cold, cold = timed(paths, args.workers, args.repeat)
        with file_detection.DetectionPool(args.workers) as pool:
            pool.warm()
            best_warm, warm = float("inf"), None
            for _ in range(args.repeat):
                t0 = time.perf_counter()
                warm = file_detection.detect_files(paths, BOARD, pool=pool)
                best_warm = min(best_warm, time.perf_counter() - t0)
        t_start = pool_startup(args.workers)
        fresh = [(fresh_process(paths, 1), fresh_process(paths, args.workers)) for _ in range(args.repeat)]
        rows = [(f"serial, OpenCV threads={default_threads}", t_serial_mt, serial),
                ("serial, OpenCV threads=1", t_serial_1t, serial_1t),
                (f"parallel {args.workers}, cold, first call", t_cold_first, first),
                (f"parallel {args.workers}, cold (start-up incl.)", t_cold, cold),
                (f"parallel {args.workers}, warm pool", best_warm, warm)]
        if not args.no_service:
            t_service, service = service_run(paths, args.workers, args.repeat)
            rows.append((f"service JobRunner {args.workers}, warm, +SQLite", t_service, service))

        ok = all(same(serial, dets) for _, _, dets in rows)
        print(f"board found in {sum(d.found for d in serial)}/{n}; detections identical to serial in every run: {ok}")
        print(f"{'configuration':44s} {'seconds':>8s} {'images/s':>9s} {'vs serial':>10s} {'vs 1-thread':>12s}")
        for label, t, _ in rows:
            print(f"{label:44s} {t:8.2f} {n / t:9.1f} {t_serial_mt / t:9.2f}x {t_serial_1t / t:11.2f}x")
        print(f"fresh process per call (like `camsensor analyze`), {args.repeat} pairs: serial "
              + ", ".join(f"{a:.3f}" for a, _ in fresh) + f" s; parallel {args.workers}: "
              + ", ".join(f"{b:.3f}" for _, b in fresh) + " s; ratios "
              + ", ".join(f"{a / b:.2f}x" for a, b in fresh))
        print(f"pool start-up alone ({args.workers} spawned workers, imports): {t_start:.2f} s; "
              f"serial work per image: {1000 * t_serial_1t / n:.1f} ms")
        print("goal: >= 1.7x on 2 cores")
        if not ok:
            raise SystemExit("parallel detections differ from the serial ones")


if __name__ == "__main__":
    main()

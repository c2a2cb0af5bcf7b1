"""Detection over many image files, fanned out over a process pool.

Each worker reads one file and returns only its small Detection, so memory stays
flat however many images there are (no image is kept after its corners are found).

Each worker runs OpenCV on one thread (`worker_init`): the pool already keeps every core
busy, and OpenCV's own threads on top would only oversubscribe them. The thread count
does not change the corners, nor does which process finds them (tests/test_speed_equivalence.py).
"""

from __future__ import annotations

import os
import threading
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, as_completed, wait
from multiprocessing import get_context
from pathlib import Path
from typing import Callable, Iterable

import numpy as np

from .core.board import BoardSpec
from .core.detection import Detection, detect_bytes

MAX_FILE_BYTES = 200 * 1024 * 1024
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".bmp", ".pgm", ".ppm")


def default_workers() -> int:
    return max(1, len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1))


def detect_file(path: str, board: BoardSpec, method: str = "auto") -> Detection:
    """Detection of one file; unreadable or oversized files become found=False with the reason."""
    name = Path(path).name
    try:
        size = os.path.getsize(path)
        if size > MAX_FILE_BYTES:
            return _failed(name, f"file is {size / 1e6:.0f} MB, over the {MAX_FILE_BYTES / 1e6:.0f} MB limit")
        with open(path, "rb") as f:
            data = f.read()
    except OSError as exc:
        return _failed(name, f"cannot read the file ({exc.strerror or exc})")
    return detect_bytes(data, board, name=name, method=method)


def _failed(name: str, reason: str) -> Detection:
    return Detection(name=name, found=False, reason=reason, image_size_px=None,
                     corners_px=np.zeros((0, 2)), ids=np.zeros(0, dtype=int), detector=None, square_px=None)


def _detect_task(args) -> Detection:
    return detect_file(*args)


PARENT_POLL_S = 1.0   # how often a pool worker checks that the process that started it is still there


def worker_init(parent_pid: int | None = None) -> None:
    """Runs once in every pool worker (CLI and service): one OpenCV thread per process (the
    processes are the parallelism), and exit as soon as the parent process is gone.

    A parent killed with SIGKILL (OOM killer, `docker kill`, a crash) cannot stop its pool, and
    a worker never notices on its own: it would keep computing (in the service: writing into a
    data dir the next server now owns) and then idle forever."""
    import cv2

    cv2.setNumThreads(1)
    if parent_pid is not None:
        threading.Thread(target=_exit_with_parent, args=(parent_pid,), name="watch-parent", daemon=True).start()


def _exit_with_parent(parent_pid: int) -> None:
    while os.getppid() == parent_pid:
        time.sleep(PARENT_POLL_S)
    os._exit(1)


def warm_task(_=None) -> None:
    """A no-op task: waiting for it on every worker waits for the pool to be up."""
    return None


def _spawn_pool(workers: int) -> ProcessPoolExecutor:
    # spawn: a fresh interpreter per worker, safe beside threads (uvicorn, OpenCV's and BLAS' pools)
    return ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn"), initializer=worker_init,
                               initargs=(os.getpid(),))


class DetectionPool:
    """A reusable pool of `workers` detection processes, started once (for callers that detect
    several batches, like a server): `with DetectionPool(2) as pool: detect_files(..., pool=pool)`.
    `warm()` waits until every worker is up."""

    def __init__(self, workers: int | None = None):
        self.workers = max(1, workers or default_workers())
        self.executor = _spawn_pool(self.workers)

    def warm(self) -> "DetectionPool":
        list(self.executor.map(warm_task, range(self.workers)))
        return self

    def close(self) -> None:
        self.executor.shutdown(wait=True, cancel_futures=True)

    def __enter__(self) -> "DetectionPool":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def detect_files(paths: Iterable[str], board: BoardSpec, method: str = "auto", workers: int | None = None,
                 progress: Callable[[int, int, Detection], None] | None = None,
                 pool: DetectionPool | None = None) -> list[Detection]:
    """Detections in the order of `paths`; `progress(done, total, detection)` after each image
    (in the order they finish).

    workers <= 1 (or fewer than 4 files, without a pool): one by one in this process. Else,
    without `pool`: `workers` processes in all, this one included: it starts workers - 1
    spawned processes and detects images itself meanwhile, so the pool's start-up (a fresh
    interpreter importing numpy and OpenCV, ~0.3 s each) costs no idle time and one
    process' imports less. With a started `pool`: its workers do all the work.
    """
    paths = [str(p) for p in paths]
    tasks = [(p, board, method) for p in paths]
    results: list[Detection | None] = [None] * len(tasks)
    finished = 0

    def record(i: int, det: Detection) -> None:
        nonlocal finished
        results[i] = det
        finished += 1
        if progress:
            progress(finished, len(tasks), det)

    if pool is not None:
        futures = {pool.executor.submit(_detect_task, task): i for i, task in enumerate(tasks)}
        for future in as_completed(futures):
            record(futures[future], future.result())
        return results  # type: ignore[return-value]

    workers = min(workers or default_workers(), len(tasks))
    if workers <= 1 or len(tasks) < 4:
        for i, task in enumerate(tasks):
            record(i, _detect_task(task))
        return results  # type: ignore[return-value]

    import cv2

    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)            # this process is one of the `workers`, like the others
    executor = _spawn_pool(workers - 1)
    try:
        _share_work(tasks, executor, workers - 1, record)
    finally:
        executor.shutdown(wait=True, cancel_futures=True)
        cv2.setNumThreads(threads)
    return results  # type: ignore[return-value]


def _share_work(tasks, executor: ProcessPoolExecutor, n_pool: int, record) -> None:
    """Feed the pool (at most two tasks per worker queued, so none waits for this process)
    and do the next task here whenever the pool is fed; collect finished ones in between."""
    pending: dict = {}
    next_task = 0
    while next_task < len(tasks) or pending:
        while next_task < len(tasks) and len(pending) < 2 * n_pool:
            pending[executor.submit(_detect_task, tasks[next_task])] = next_task
            next_task += 1
        for future in [f for f in pending if f.done()]:
            record(pending.pop(future), future.result())
        if next_task < len(tasks):
            record(next_task, _detect_task(tasks[next_task]))
            next_task += 1
        elif pending:
            done, _ = wait(pending, return_when=FIRST_COMPLETED)
            for future in done:
                record(pending.pop(future), future.result())

"""Detection over many image files (the CLI's `camsensor analyze`), fanned out over a process pool.

Each worker reads its files (a few per task, `chunk_size`) and returns only their small
Detections, so memory stays flat however many images there are (no image is kept after its
corners are found). OpenCV is imported only where detection runs, not by a server importing
this module for its pool.

Each worker runs OpenCV on one thread (pool.worker_init, as the service's workers): the pool already keeps every core
busy, and OpenCV's own threads on top would only oversubscribe them. The thread count
does not change the corners, nor does which process finds them (tests/test_speed_equivalence.py).
"""

from __future__ import annotations

import os
import sys
import threading
from concurrent.futures import ProcessPoolExecutor, as_completed
from multiprocessing import get_all_start_methods, get_context
from pathlib import Path
from typing import TYPE_CHECKING
from collections.abc import Callable, Iterable

from ...core.board import BoardSpec
from ...settings import default_workers
from .pool import worker_init

if TYPE_CHECKING:
    from ...core.detection import Detection

MB = 1024 * 1024
MAX_FILE_BYTES = 200 * MB
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".tif", ".tiff", ".bmp", ".pgm", ".ppm")


def detect_file(path: str, board: BoardSpec, method: str = "auto") -> Detection:
    """Detection of one file; unreadable or oversized files become found=False with the reason."""
    from ...core.detection import Detection, detect_bytes

    name = Path(path).name
    try:
        size = os.path.getsize(path)
        if size > MAX_FILE_BYTES:
            return Detection(name, False, f"file is {size / 1e6:.0f} MB, over the {MAX_FILE_BYTES / 1e6:.0f} MB limit", None)
        with open(path, "rb") as f:
            data = f.read()
    except OSError as exc:
        return Detection(name, False, f"cannot read the file ({exc.strerror or exc})", None)
    return detect_bytes(data, board, name=name, method=method)


def _detect_task(args) -> Detection:
    return detect_file(*args)


def warm_task(_=None) -> None:
    """A no-op task: waiting for it on every worker waits for the pool to be up."""
    return None


def process_pool(workers: int, start_method: str = "spawn") -> ProcessPoolExecutor:
    """A pool whose workers run pool.worker_init (one OpenCV thread, the decode caps, exit with this process)."""
    return ProcessPoolExecutor(max_workers=workers, mp_context=get_context(start_method), initializer=worker_init,
                               initargs=(os.getpid(),))


def chunk_size(n_tasks: int, workers: int) -> int:
    """Images per task: about 8 tasks per worker, at most 4 images. One round trip to a worker
    costs ~0.5 ms of the parent's time, which on 2 cores is taken from the workers, against ~6 ms
    to detect a VGA image; 4 images per trip measured 9% faster on 100 VGA images than 1."""
    return max(1, min(4, n_tasks // (8 * max(1, workers))))


def _one_run_start_method() -> str:
    """fork where it is safe, else spawn. A forked worker starts with numpy, OpenCV and camsensor
    already imported: milliseconds, where a spawned one spends ~0.2-0.3 s importing them, which is
    a third of the work for 100 VGA images. Safe only on Linux, with no other Python thread that
    could hold a lock at the fork; OpenCV's threads are stopped by the caller (setNumThreads(1))
    and OpenBLAS stops its own at a fork."""
    if sys.platform.startswith("linux") and threading.active_count() == 1 and "fork" in get_all_start_methods():
        return "fork"
    return "spawn"


class DetectionPool:
    """A reusable pool of `workers` detection processes, started once (for callers that detect
    sets of files, like a benchmark): `with DetectionPool(2) as pool: detect_files(..., pool=pool)`.
    `warm()` waits until every worker is up."""

    def __init__(self, workers: int | None = None):
        self.workers = max(1, workers or default_workers())
        # spawn: a fresh interpreter per worker, safe beside threads (uvicorn, OpenCV's and BLAS' pools)
        self.executor = process_pool(self.workers, "spawn")

    def warm(self) -> DetectionPool:
        list(self.executor.map(warm_task, range(self.workers)))
        return self

    def close(self) -> None:
        self.executor.shutdown(wait=True, cancel_futures=True)

    def __enter__(self) -> DetectionPool:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def detect_files(paths: Iterable[str], board: BoardSpec, method: str = "auto", workers: int | None = None,
                 progress: Callable[[int, int, Detection], None] | None = None,
                 pool: DetectionPool | None = None) -> list[Detection]:
    """Detections in the order of `paths`; `progress(done, total, detection)` after each image
    (in the order they finish).

    workers <= 1 (or fewer than 4 files, without a pool): one by one in this process. Else, a
    started `pool` does the work, or without one a pool of `workers` processes made for this
    call (forked where safe, so it starts in milliseconds). This process only hands out the
    paths and collects the small results: the images are read by the workers.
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
        _run_on(pool.executor, tasks, record, pool.workers)
        return results  # type: ignore[return-value]

    workers = min(workers or default_workers(), len(tasks))
    if workers <= 1 or len(tasks) < 4:
        for i, task in enumerate(tasks):
            record(i, _detect_task(task))
        return results  # type: ignore[return-value]

    import cv2

    threads = cv2.getNumThreads()
    cv2.setNumThreads(1)            # stops OpenCV's threads here before any fork (see _one_run_start_method)
    executor = process_pool(workers, _one_run_start_method())
    try:
        _run_on(executor, tasks, record, workers)
    finally:
        executor.shutdown(wait=True, cancel_futures=True)
        cv2.setNumThreads(threads)
    return results  # type: ignore[return-value]


def _run_on(executor: ProcessPoolExecutor, tasks, record, workers: int) -> None:
    size = chunk_size(len(tasks), workers)
    chunks = [list(range(i, min(i + size, len(tasks)))) for i in range(0, len(tasks), size)]
    futures = {executor.submit(_detect_chunk, [tasks[i] for i in chunk]): chunk for chunk in chunks}
    for future in as_completed(futures):
        for i, det in zip(futures[future], future.result()):
            record(i, det)


def _detect_chunk(tasks) -> list[Detection]:
    return [detect_file(*task) for task in tasks]

"""Detection over many image files, fanned out over a process pool.

Each worker reads one file and returns only its small Detection, so memory stays
flat however many images there are (no image is kept after its corners are found).
"""

from __future__ import annotations

import os
from concurrent.futures import ProcessPoolExecutor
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


def detect_files(paths: Iterable[str], board: BoardSpec, method: str = "auto", workers: int | None = None,
                 progress: Callable[[int, int, Detection], None] | None = None) -> list[Detection]:
    """Detections in the order of `paths`; `progress(done, total, detection)` after each image."""
    paths = [str(p) for p in paths]
    workers = workers or default_workers()
    results: list[Detection] = []
    tasks = [(p, board, method) for p in paths]
    if workers <= 1 or len(paths) < 4:
        for task in tasks:
            results.append(_detect_task(task))
            if progress:
                progress(len(results), len(paths), results[-1])
        return results
    # forkserver/spawn: a fresh interpreter per worker, safe beside threads (uvicorn, OpenCV's pool)
    with ProcessPoolExecutor(max_workers=workers, mp_context=get_context("spawn")) as pool:
        for det in pool.map(_detect_task, tasks, chunksize=1):
            results.append(det)
            if progress:
                progress(len(results), len(paths), det)
    return results

"""Analyses and corner detection outside the request, in a pool of worker processes.

The server process keeps one `JobRunner`: a ProcessPoolExecutor ('spawn', one process
per core) does the work, and a few coordinator threads drive each analysis:

  queued -> running: detect the corners of images without a cached detection (fanned
  out over the pool, each worker saves its Detection to SQLite) -> run the pipeline in
  a worker, which writes progress to SQLite as it goes and the result, with the state
  `succeeded`, in one transaction at the end -> succeeded | failed (with the reason).

Cancel sets the state at once; the worker sees it at its next progress report and stops,
and a late result is dropped. A server that stops marks its unfinished jobs `interrupted`
(store.repo.interrupt_unfinished), at shutdown or, after a crash, at the next start.

Worker functions are top-level and take only paths and ids, so 'spawn' can pickle them,
and each opens its own database connection.
"""

from __future__ import annotations

import logging
import math
import sqlite3
import threading
import time
from collections import Counter
from concurrent.futures import CancelledError, Future, ProcessPoolExecutor, ThreadPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path

from .batch import chunk_size, process_pool
from .core.board import BoardSpec
from .store import Store, repo
from .store.db import connect

log = logging.getLogger("camsensor.jobs")

DETECTION_SHARE = 0.5          # of the progress bar, when every image still needs detection
PROGRESS_INTERVAL_S = 0.2      # write progress at most this often (plus at every stage change)


class _Cancelled(Exception):
    pass


# --- worker-process functions ----------------------------------------------------------

def detect_task(db_path: str, image_path: str, image_id: int, board_dict: dict, key: str, name: str) -> bool:
    """Find the corners of one stored image and cache them; returns whether a board was found."""
    from .core.detection import Detection, detect_bytes

    board = BoardSpec.from_dict(board_dict)
    try:
        data = Path(image_path).read_bytes()
        det = detect_bytes(data, board, name=name)
    except OSError as exc:
        det = Detection(name, False, f"cannot read the stored file ({exc.strerror or exc})", None)
    conn = connect(Path(db_path))
    try:
        repo.save_detection(conn, image_id, key, det.to_dict())
    finally:
        conn.close()
    return bool(det.found)


def detect_chunk_task(db_path: str, board_dict: dict, key: str, items: list[tuple[str, int, str]]) -> list[bool]:
    """detect_task for a few images, (image_path, image_id, name) each, one after the other:
    each is saved as soon as it is found, so a failure later in the chunk loses none."""
    return [detect_task(db_path, image_path, image_id, board_dict, key, name) for image_path, image_id, name in items]


def warm_task() -> None:
    """Import the heavy modules once per worker, so the first analysis does not wait for it."""
    from .core import analysis, detection  # noqa: F401


class _ProgressWriter:
    """progress(stage, fraction) for run_analysis (or a simulation, with its set_progress):
    persisted, throttled, and the place a cancel is noticed (the row is no longer 'running')."""

    def __init__(self, conn, analysis_id: int, start: float, span: float, set_progress=repo.set_progress):
        self.conn, self.analysis_id, self.start, self.span = conn, analysis_id, start, span
        self._set_progress = set_progress
        self._last_stage, self._last_time = None, 0.0

    def __call__(self, stage: str, fraction: float) -> None:
        now = time.monotonic()
        if stage == self._last_stage and now - self._last_time < PROGRESS_INTERVAL_S:
            return
        self._last_stage, self._last_time = stage, now
        if not self._set_progress(self.conn, self.analysis_id, stage, self.start + self.span * float(fraction)):
            raise _Cancelled


def run_job_body(kind: str, job_id: int, body, end) -> str:
    """The final state of a worker job: body() -> "succeeded"/"dropped", or cancelled/failed.

    end(state, message) records a failure. A ValueError is the job's "cannot run" with a reason
    for the user; anything else is a bug, still a failed job with words, never a stuck one.
    """
    try:
        return body()
    except _Cancelled:
        return "cancelled"
    except ValueError as exc:
        end("failed", str(exc))
        return "failed"
    except Exception as exc:
        log.exception("%s %s crashed", kind, job_id)
        end("failed", f"the {kind} crashed ({type(exc).__name__}: {exc})")
        return "failed"


def analyse_task(db_path: str, analysis_id: int, progress_start: float = 0.0) -> str:
    """Run the pipeline on the analysis' snapshot of inputs; returns the final state."""
    conn = connect(Path(db_path))
    try:
        return run_job_body("analysis", analysis_id, lambda: _analyse(conn, analysis_id, progress_start),
                            lambda state, message: repo.end_analysis(conn, analysis_id, state, message))
    finally:
        conn.close()


def _analyse(conn, analysis_id: int, progress_start: float) -> str:
    from .core.analysis import AnalysisOptions, ImageInput, SessionInput, run_analysis
    from .core.detection import Detection, duplicate_detection

    inputs = repo.analysis_inputs(conn, analysis_id)
    board = BoardSpec.from_dict(inputs["board"])
    cached = repo.cached_detections(conn, [img["image_id"] for img in inputs["images"]], repo.board_key(board))
    sessions = [SessionInput(s["label"], tuple(s["range_m"]) if s["range_m"] else None)
                for s in inputs["sessions"]]
    images, missing = [], []
    for img in inputs["images"]:
        if "duplicate_of" in img:
            images.append(ImageInput(img["name"], img["session"], duplicate_detection(img["name"], img["duplicate_of"])))
            continue
        if img["image_id"] not in cached:
            missing.append(img["name"])   # deleted meanwhile, or its detection failed to save
            continue
        images.append(ImageInput(img["name"], img["session"], Detection.from_dict(cached[img["image_id"]])))
    options = AnalysisOptions.from_dict(
        {**inputs["options"], "exclude": [img["name"] for img in inputs["images"]
                                          if img["excluded"] and img["image_id"] in cached]})
    provenance = {"project": inputs["project_name"], "analysis_id": analysis_id, "board": inputs["board"],
                  "sessions": [{"label": s["label"], "range_m": s["range_m"]} for s in inputs["sessions"]]}
    progress = _ProgressWriter(conn, analysis_id, progress_start, 1.0 - progress_start)
    result = run_analysis(board, sessions, images, options, progress=progress, inputs=provenance)
    if missing:
        result.setdefault("warnings", []).append(
            f"{len(missing)} image(s) had no detection and were left out: {', '.join(missing[:5])}")
    summary = _summary(result)
    return "succeeded" if repo.finish_analysis(conn, analysis_id, json_safe(result), summary) else "dropped"


def _summary(result: dict) -> str:
    images = result.get("images", [])
    used = sum(1 for r in images if r.get("used"))
    rms = (result.get("sensor_model", {}).get("calibration", {}) or {}).get("rms_px")
    text = f"{used} of {len(images)} images used"
    if isinstance(rms, (int, float)):
        text += f", RMS {rms:.3f} px"
    return text


def json_safe(value):
    """NaN/inf -> None, so the stored result is strict JSON a browser can parse."""
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    return value


# --- the server-side runner ------------------------------------------------------------

class JobRunner:
    def __init__(self, store: Store, workers: int):
        self.store = store
        self.workers = workers
        self._pool: ProcessPoolExecutor | None = None
        self._lock = threading.Lock()
        self._inflight: dict[tuple[int, str], Future] = {}   # one detection per image and board at a time
        self._coordinators = ThreadPoolExecutor(max_workers=max(1, workers), thread_name_prefix="analysis")
        self._stopping = False

    # pool ---------------------------------------------------------------------------
    def _get_pool(self) -> ProcessPoolExecutor:
        with self._lock:
            if self._stopping:
                raise RuntimeError("the job runner is shutting down")
            if self._pool is not None and getattr(self._pool, "_broken", False):
                self._pool = None   # a worker died; start a fresh pool rather than failing every job
            if self._pool is None:
                self._pool = process_pool(self.workers, "spawn")
            return self._pool

    def _reset_pool(self, broken: ProcessPoolExecutor) -> None:
        with self._lock:
            if self._pool is broken:
                self._pool = None
        broken.shutdown(wait=False, cancel_futures=True)

    # detection ----------------------------------------------------------------------
    def _detect(self, images: list[tuple[int, str, str]], board: BoardSpec) -> list[Future]:
        """Detect these images, (image_id, file_name, name) each, a few per worker task
        (batch.chunk_size); an image already being detected for this board is not started again.
        One future per image, in order (the images of a task share theirs)."""
        key, board_dict = repo.board_key(board), board.to_dict()
        with self._lock:
            running = {img[0]: self._inflight[(img[0], key)] for img in images if (img[0], key) in self._inflight}
        todo = [img for img in images if img[0] not in running]
        pool = self._get_pool() if todo else None
        size = chunk_size(len(todo), self.workers)
        for start in range(0, len(todo), size):
            chunk = todo[start:start + size]
            items = [(str(self.store.files.path(file_name)), image_id, name) for image_id, file_name, name in chunk]
            future = pool.submit(detect_chunk_task, str(self.store.db_path), board_dict, key, items)
            ids = [image_id for image_id, _, _ in chunk]
            with self._lock:
                for image_id in ids:
                    self._inflight[(image_id, key)] = future
            future.add_done_callback(lambda _f, ids=ids: self._forget(ids, key))
            running.update(dict.fromkeys(ids, future))
        return [running[img[0]] for img in images]

    def _forget(self, image_ids: list[int], key: str) -> None:
        with self._lock:
            for image_id in image_ids:
                self._inflight.pop((image_id, key), None)

    def detect_session(self, session_id: int) -> int:
        """Start corner detection for a session's new images (after an upload); returns how many."""
        with self.store.connect() as conn:
            board = repo.session_board(conn, session_id)
            pending = repo.undetected_images(conn, session_id)
        try:
            self._detect(list(pending), board)
        except (RuntimeError, BrokenProcessPool):   # shutting down: the analysis will detect them later
            log.warning("background detection of session %s not started", session_id)
        return len(pending)

    # analyses -----------------------------------------------------------------------
    def submit(self, analysis_id: int) -> None:
        self._coordinators.submit(self._run, analysis_id)

    def _run(self, analysis_id: int) -> None:
        pool = None
        with self.store.connect() as conn:
            try:
                if not repo.start_analysis(conn, analysis_id):
                    return   # cancelled (or deleted) while queued
                inputs = repo.analysis_inputs(conn, analysis_id)
                board = BoardSpec.from_dict(inputs["board"])
                ids = [img["image_id"] for img in inputs["images"]]
                cached = repo.detected_ids(conn, ids, repo.board_key(board))
                missing = [img for img in inputs["images"] if img["image_id"] not in cached and "duplicate_of" not in img]
                share = DETECTION_SHARE * len(missing) / max(len(ids), 1)
                repo.count_detections(conn, analysis_id, computed=len(missing), cached=len(cached))
                if missing and not self._detect_all(conn, analysis_id, missing, board, share):
                    return
                pool = self._get_pool()
                pool.submit(analyse_task, str(self.store.db_path), analysis_id, share).result()
            except Exception as exc:   # a lost worker, a shutdown, a bug: see _end_unfinished
                self._end_unfinished(conn, "analysis", analysis_id, repo.end_analysis, repo.INTERRUPTED_REASON, exc, pool)

    def _end_unfinished(self, conn, what: str, job_id: int, end, stopped_reason: str, exc: BaseException,
                        pool: ProcessPoolExecutor | None) -> None:
        """A job whose worker was lost, or whose coordinator crashed, ends with a reason (never stuck
        'running'): interrupted if the server is stopping, else failed. end(conn, id, state, message)."""
        if isinstance(exc, (BrokenProcessPool, CancelledError, RuntimeError)):
            if pool is not None and isinstance(exc, BrokenProcessPool):
                self._reset_pool(pool)
            if self._stopping:
                end(conn, job_id, "interrupted", stopped_reason)
                return
            log.error("%s %s: worker lost", what, job_id, exc_info=exc)
            message = f"a worker process died during the {what} (out of memory?); re-run it"
        else:
            log.error("%s %s crashed", what, job_id, exc_info=exc)
            message = f"the {what} crashed ({type(exc).__name__}: {exc})"
        try:
            end(conn, job_id, "failed", message)
        except sqlite3.Error:   # e.g. the disk is full: the next start marks it interrupted
            log.exception("%s %s: cannot record the failure", what, job_id)

    def _detect_all(self, conn, analysis_id: int, missing: list[dict], board: BoardSpec, share: float) -> bool:
        """Detect the missing images, reporting progress; False if the job was cancelled."""
        images_of = Counter(self._detect([(img["image_id"], img["file_name"], img["name"]) for img in missing], board))
        futures, total, done = set(images_of), len(missing), 0
        while futures:
            finished, futures = wait(futures, timeout=1.0, return_when="FIRST_COMPLETED")
            for f in finished:
                f.result()   # re-raise a broken pool
                done += images_of[f]
            if not repo.set_progress(conn, analysis_id, f"detecting corners ({done}/{total})", share * done / total):
                return False
        return True

    # simulations (the same pool, coordinators and failure handling) ---------------------
    def submit_simulation(self, simulation_id: int) -> None:
        self._coordinators.submit(self._run_simulation, simulation_id)

    def _run_simulation(self, simulation_id: int) -> None:
        from .simulation_jobs import simulate_task
        from .store import simulations

        pool = None
        with self.store.connect() as conn:
            try:
                if not simulations.start_simulation(conn, simulation_id):
                    return   # cancelled while queued
                pool = self._get_pool()
                pool.submit(simulate_task, str(self.store.db_path), simulation_id).result()
            except Exception as exc:
                self._end_unfinished(conn, "simulation", simulation_id, simulations.end_simulation,
                                     simulations.INTERRUPTED_REASON, exc, pool)

    # lifecycle ----------------------------------------------------------------------
    def warm_up(self) -> None:
        """Start the worker processes now (in the background) instead of at the first job."""
        pool = self._get_pool()
        for _ in range(self.workers):
            pool.submit(warm_task)

    def shutdown(self) -> None:
        """Stop now: running jobs end `interrupted` (and would be marked so at the next start anyway)."""
        with self._lock:
            self._stopping = True
            pool, self._pool = self._pool, None
        if pool is not None:
            for process in list((getattr(pool, "_processes", None) or {}).values()):
                process.terminate()   # analyses are not resumable; don't make shutdown wait for them
            pool.shutdown(wait=False, cancel_futures=True)
        self._coordinators.shutdown(wait=False, cancel_futures=True)

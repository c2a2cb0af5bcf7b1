"""Analyses, simulations and corner detection outside the request; the store's single writer.

The server process keeps one `JobRunner`. Work runs on an executor (executors/: supervised
processes on this machine, or a Dask cluster), whose tasks never touch SQLite: they return
plain data and report progress as events. A few coordinator threads here drive each job and
write everything to the store:

  queued -> running: detect the corners of images without a cached detection (fanned out in
  chunks; each chunk's detections are checked and saved here as it comes back) -> run the
  pipeline as a task, moving its progress to the job's row -> check the result and store it,
  with the state `succeeded`, in one transaction -> succeeded | failed (with the reason).

Cancel is its own signal: the API marks the row cancelled and calls `cancel()`, which reaches
the task at once (it stops at its next progress point); a late result is dropped. A server that
stops marks its unfinished jobs `interrupted` (store.job_state.interrupt_unfinished), at shutdown
or, after a crash, at the next start.
"""

from __future__ import annotations

import logging
import sqlite3
import threading
import time
from collections import Counter
from concurrent.futures import Future, ThreadPoolExecutor, wait

from ...core.board import BoardSpec
from ...store import Store, job_state, repo, simulations
from .analysis_task import analyse, summary
from .executors.base import Executor
from .executors.local import LocalExecutor
from .file_detection import chunk_size
from .outcome import BadOutcome, read_analysis_result, read_simulation_result
from .pool import TaskCancelled, TaskFailed
from .simulation_task import simulate
from .simulation_task import summary as simulation_summary

log = logging.getLogger("camsensor.jobs")

DETECTION_SHARE = 0.5   # of the progress bar, when every image still needs detection
POLL_S = 0.25           # how often a coordinator moves progress to the row and looks for a cancel
STATE_CHECK_S = 1.0     # how often it also reads the row (a job deleted with its project stops too)


class JobRunner:
    def __init__(self, store: Store, workers: int = 1, executor: Executor | None = None):
        self.store = store
        self.executor = executor or LocalExecutor(workers)
        self._lock = threading.Lock()
        self._inflight: dict[tuple[int, str], Future] = {}   # one detection per image and board at a time
        self._cancels: dict[tuple[str, int], threading.Event] = {}
        # one coordinator per job that may run at once: the local pool's size, or the cluster's (max_jobs)
        self._coordinators = ThreadPoolExecutor(max_workers=max(1, self.executor.max_jobs),
                                                thread_name_prefix="job")
        self._writer = ThreadPoolExecutor(max_workers=1, thread_name_prefix="store-writer")   # saves detections
        self._starter = ThreadPoolExecutor(max_workers=1, thread_name_prefix="detect-start")  # off the upload's request
        self._stopping = False

    # detection ----------------------------------------------------------------------
    def _detect(self, images: list[tuple[int, str, str]], board: BoardSpec) -> list[Future]:
        """Detect these images, (image_id, file_name, name) each, a few per task (chunk_size); an image
        already being detected for this board is not started again. One future per image, in order
        (the images of a task share theirs), resolved once their detections are saved."""
        key, board_dict = repo.board_key(board), board.to_dict()
        with self._lock:
            running = {img[0]: self._inflight[(img[0], key)] for img in images if (img[0], key) in self._inflight}
        todo = [img for img in images if img[0] not in running]
        if todo and self._stopping:
            raise RuntimeError("the job runner is shutting down")
        size = chunk_size(len(todo), self.executor.parallelism())
        for start in range(0, len(todo), size):
            chunk = todo[start:start + size]
            saved: Future = Future()
            ids = [image_id for image_id, _, _ in chunk]
            with self._lock:
                for image_id in ids:
                    self._inflight[(image_id, key)] = saved
            saved.add_done_callback(lambda _f, ids=ids: self._forget(ids, key))
            try:
                detected = self.executor.detect(self.store, board_dict, chunk)
            except BaseException as exc:
                saved.set_exception(exc)
                raise
            detected.add_done_callback(lambda f, chunk=chunk, saved=saved: self._save_later(f, key, chunk, saved))
            running.update(dict.fromkeys(ids, saved))
        return [running[img[0]] for img in images]

    def _save_later(self, detected: Future, key: str, chunk, saved: Future) -> None:
        try:
            self._writer.submit(self._save, detected, key, chunk, saved)
        except RuntimeError as exc:   # the writer stopped: the server is shutting down
            saved.set_exception(exc)

    def _save(self, detected: Future, key: str, chunk, saved: Future) -> None:
        try:
            detections = detected.result()
            with self.store.connect() as conn:
                repo.save_detections(conn, key, [(image_id, det) for (image_id, _, _), det in zip(chunk, detections)])
            saved.set_result([bool(det["found"]) for det in detections])
        except BaseException as exc:   # a lost worker, a full disk: the coordinator says which
            saved.set_exception(exc)

    def _forget(self, image_ids: list[int], key: str) -> None:
        with self._lock:
            for image_id in image_ids:
                self._inflight.pop((image_id, key), None)

    def _undetected(self, session_id: int) -> tuple[list, BoardSpec]:
        with self.store.connect() as conn:
            return list(repo.undetected_images(conn, session_id)), repo.session_board(conn, session_id)

    def detect_session(self, session_id: int) -> int:
        """Start corner detection for a session's new images (after an upload), in the background (a
        cluster may take CAMSENSOR_DASK_WAIT_S to say it has no worker); returns how many."""
        pending, board = self._undetected(session_id)
        if pending:
            try:
                self._starter.submit(self._detect_logged, session_id, pending, board)
            except RuntimeError:   # shutting down: the analysis will detect them
                pass
        return len(pending)

    def detect_session_now(self, session_id: int) -> list[Future]:
        """Start corner detection for a session's images without a cached detection from this thread
        (what detect_session does in the background): one future per image, resolved once its
        detection is saved, for a caller that waits for them (a bench, a tool)."""
        pending, board = self._undetected(session_id)
        return self._detect(pending, board) if pending else []

    def _detect_logged(self, session_id: int, pending, board: BoardSpec) -> None:
        try:
            self._detect(pending, board)
        except Exception as exc:   # shutting down, no cluster: the analysis will detect them (or say why)
            log.warning("background detection of session %s not started (%s)", session_id, exc)

    # cancel ---------------------------------------------------------------------------
    def cancel(self, kind: str, job_id: int) -> None:
        """Stop a job's work now (after its row was marked cancelled): the running task stops at its
        next progress point, a queued one never starts."""
        with self._lock:
            signal = self._cancels.get((kind, job_id))
        if signal is not None:
            signal.set()

    def _signal(self, kind: str, job_id: int) -> threading.Event:
        with self._lock:
            return self._cancels.setdefault((kind, job_id), threading.Event())

    def _drop_signal(self, kind: str, job_id: int) -> None:
        with self._lock:
            self._cancels.pop((kind, job_id), None)

    # analyses -----------------------------------------------------------------------
    def submit(self, analysis_id: int) -> None:
        self._coordinators.submit(self._run, analysis_id)

    def _run(self, analysis_id: int) -> None:
        self._coordinate("analysis", analysis_id, self._analyse, repo.INTERRUPTED_REASON)

    def _analyse(self, conn, analysis_id: int, cancel: threading.Event) -> None:
        inputs = repo.analysis_inputs(conn, analysis_id)
        board = BoardSpec.from_dict(inputs["board"])
        key = repo.board_key(board)
        counted = [img for img in inputs["images"] if "duplicate_of" not in img]   # a copy is never detected
        ids = [img["image_id"] for img in counted]
        done_ids = repo.detected_ids(conn, ids, key)
        missing = [img for img in counted if img["image_id"] not in done_ids]
        share = DETECTION_SHARE * len(missing) / max(len(ids), 1)
        repo.count_detections(conn, analysis_id, computed=len(missing), cached=len(done_ids))
        if missing and not self._detect_all(conn, analysis_id, missing, board, share, cancel):
            return
        cached = repo.cached_detections(conn, [img["image_id"] for img in inputs["images"]], key)
        # the detector-noise stage reads the images' pixels again, from the stored files
        paths = ({img["name"]: str(self.store.files.path(img["file_name"])) for img in inputs["images"]
                  if "file_name" in img} if (inputs.get("options") or {}).get("detector_noise") else None)
        job = self.executor.start(analyse, inputs, cached, analysis_id, share, self.executor.provenance(), paths,
                                  name=f"analysis-{analysis_id}")
        data = self._follow(conn, job, "analysis", analysis_id, cancel)
        if data is not None:
            result = read_analysis_result(data)
            repo.finish_analysis(conn, analysis_id, result, summary(result))

    def _coordinate(self, kind: str, job_id: int, body, stopped_reason: str) -> None:
        """A job's life in its coordinator thread: queued -> running, body(conn, job_id, cancel signal),
        and a reason for whatever ended it otherwise (_end)."""
        with self.store.connect() as conn:
            cancel = self._signal(kind, job_id)
            try:
                if job_state.start(conn, kind, job_id):   # False: cancelled (or deleted) while queued
                    body(conn, job_id, cancel)
            except Exception as exc:
                self._end(conn, kind, job_id, stopped_reason, exc)
            finally:
                self._drop_signal(kind, job_id)

    def _follow(self, conn, job, kind: str, job_id: int, cancel: threading.Event) -> bytes | None:
        """Wait for the job's task, moving its progress to the row; None if it was cancelled."""
        last, next_check = None, time.monotonic() + STATE_CHECK_S
        while not job.wait(POLL_S):
            latest = job.progress()
            if latest is not None and latest != last:
                job_state.set_progress(conn, kind, job_id, *latest)
                last = latest
            if time.monotonic() > next_check:
                next_check = time.monotonic() + STATE_CHECK_S
                if not job_state.is_running(conn, kind, job_id):
                    cancel.set()   # cancelled elsewhere, or deleted with its project
                job.check()
            if cancel.is_set():
                job.cancel()
                return None
        try:
            return job.result()
        except TaskCancelled:
            return None

    def _end(self, conn, what: str, job_id: int, stopped_reason: str, exc: BaseException) -> None:
        """A job that did not succeed ends with a reason (never stuck 'running'): failed with the task's
        own words (a ValueError in it, a result that fails its checks), interrupted if the server is
        stopping, failed with the reason when its worker or the cluster was lost, or as a crash."""
        if isinstance(exc, TaskCancelled):
            return
        if isinstance(exc, TaskFailed) and exc.kind == "invalid":
            message = exc.message
        elif isinstance(exc, (BadOutcome, ValueError)) and not isinstance(exc, TaskFailed):
            log.error("%s %s: %s", what, job_id, exc)
            message = str(exc)
        else:
            lost = self.executor.lost_work(exc, what)
            if lost is not None and self._stopping:
                job_state.end(conn, what, job_id, "interrupted", stopped_reason)
                return
            if lost is not None:
                log.error("%s %s: %s", what, job_id, lost)
                message = lost
            else:
                detail = exc.message if isinstance(exc, TaskFailed) else f"{type(exc).__name__}: {exc}"
                log.error("%s %s crashed: %s", what, job_id, detail, exc_info=not isinstance(exc, TaskFailed))
                message = f"the {what} crashed ({detail})"
        try:
            job_state.end(conn, what, job_id, "failed", message)
        except sqlite3.Error:   # e.g. the disk is full: the next start marks it interrupted
            log.exception("%s %s: cannot record the failure", what, job_id)

    def _detect_all(self, conn, analysis_id: int, missing: list[dict], board: BoardSpec, share: float,
                    cancel: threading.Event) -> bool:
        """Detect (and save) the missing images, reporting progress; False if the job was cancelled."""
        images_of = Counter(self._detect([(img["image_id"], img["file_name"], img["name"]) for img in missing], board))
        futures, total, done = set(images_of), len(missing), 0
        next_check = time.monotonic() + STATE_CHECK_S
        while futures:
            finished, futures = wait(futures, timeout=POLL_S, return_when="FIRST_COMPLETED")
            for f in finished:
                f.result()   # re-raise a lost worker or cluster
                done += images_of[f]
            if finished:
                job_state.set_progress(conn, "analysis", analysis_id, f"detecting corners ({done}/{total})",
                                       share * done / total)
            if time.monotonic() > next_check:
                next_check = time.monotonic() + STATE_CHECK_S
                if not job_state.is_running(conn, "analysis", analysis_id):
                    cancel.set()
                self.executor.check()   # a cluster gone for CAMSENSOR_DASK_WAIT_S: the job fails with the reason
            if cancel.is_set():
                return False
        return True

    # simulations (the same executor, coordinators and failure handling) ---------------------
    def submit_simulation(self, simulation_id: int) -> None:
        self._coordinators.submit(self._run_simulation, simulation_id)

    def _run_simulation(self, simulation_id: int) -> None:
        self._coordinate("simulation", simulation_id, self._simulate, simulations.INTERRUPTED_REASON)

    def _simulate(self, conn, simulation_id: int, cancel: threading.Event) -> None:
        job = self.executor.start(simulate, simulations.simulation_inputs(conn, simulation_id),
                                  name=f"simulation-{simulation_id}")
        data = self._follow(conn, job, "simulation", simulation_id, cancel)
        if data is not None:
            result = read_simulation_result(data)
            simulations.finish_simulation(conn, simulation_id, result, simulation_summary(result))

    @property
    def stopping(self) -> bool:
        return self._stopping

    # one-off work ------------------------------------------------------------------
    def call(self, fn, *args) -> bytes:
        """fn(channel, *args) in a worker process, waiting for what it returns (e.g. rendering, which needs OpenCV)."""
        return self.executor.call(fn, *args)

    def interactive(self, fn, *args, priority: int = 0) -> Future:
        """fn(channel, *args) on the executor's small pool for what a user waits for (previews, comparisons)."""
        return self.executor.interactive(fn, *args, priority=priority)

    # lifecycle ----------------------------------------------------------------------
    def warm_up(self) -> None:
        """Start the worker processes (or the cluster connection) now, in the background, not at the first job."""
        self.executor.warm_up()

    def shutdown(self) -> None:
        """Stop now: running jobs end `interrupted` (and would be marked so at the next start anyway)."""
        with self._lock:
            self._stopping = True
        self.executor.shutdown()   # analyses are not resumable; don't make shutdown wait for them
        for pool in (self._coordinators, self._starter, self._writer):
            pool.shutdown(wait=False, cancel_futures=True)

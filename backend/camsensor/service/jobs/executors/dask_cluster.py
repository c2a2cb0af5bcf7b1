"""The Dask executor: detection chunks, analyses and simulations as tasks on a Dask cluster.

This process (the web server, or the CLI) holds a `distributed.Client` to the scheduler at
CAMSENSOR_DASK_SCHEDULER and stays the store's single writer: the tasks (dask_tasks.py) return
detections and results, and the callbacks and coordinator threads here save them.

- Images: a worker reads them from the data dir when it sees it, at the same path or at
  CAMSENSOR_DASK_DATA_DIR (the server's data dir as mounted on the workers); else their bytes
  travel with the task. CAMSENSOR_DASK_DATA chooses: auto (read if visible, else send), shared,
  send.
- Progress: workers publish it as events on dask_tasks.PROGRESS_TOPIC; the coordinator thread
  writes the latest to the job's row, where the dashboard polls it.
- Cancel: the coordinator notices the row is no longer running, sets the job's
  `distributed.Event` (the task checks it at its progress points and stops) and cancels the future.
- Faults: a worker that dies mid-task is the scheduler's to handle: it reruns the task
  elsewhere (KilledWorker after distributed.scheduler.allowed-failures deaths). An unreachable
  scheduler, or one without workers for CAMSENSOR_DASK_WAIT_S, fails the job with the reason.
"""

from __future__ import annotations

import logging
import threading
import time
import uuid
from concurrent.futures import CancelledError, Future
from pathlib import Path

from ....core.board import BoardSpec
from ....store import job_state, repo, simulations
from .base import Executor
from .dask_tasks import PROGRESS_TOPIC, analyse_on_worker, detect_on_worker, failed_detection, simulate_on_worker

log = logging.getLogger("camsensor.jobs")

POLL_S = 0.25             # how often a coordinator moves progress to SQLite and looks for a cancel
WORKERS_CHECK_S = 2.0     # how often a waiting job asks the scheduler whether any worker is left
DATA_MODES = ("auto", "shared", "send")


class ClusterUnavailable(Exception):
    """The scheduler cannot be reached, or has no workers: the message says what to do."""


def unreachable_message(address: str) -> str:
    return (f"cannot reach the Dask scheduler at {address}: is `dask scheduler` running? "
            "(CAMSENSOR_DASK_SCHEDULER)")


def open_client(address: str, wait_s: float):
    """A distributed.Client on `address`, or ClusterUnavailable saying what to do."""
    try:
        from distributed import Client
    except ImportError:
        raise ClusterUnavailable("the dask executor needs the `distributed` package: pip install 'camsensor[dask]' "
                                 "(or unset CAMSENSOR_DASK_SCHEDULER)") from None
    try:
        return Client(address, timeout=wait_s, set_as_default=False)
    except Exception as exc:   # OSError/TimeoutError, or a malformed address (ValueError)
        raise ClusterUnavailable(f"{unreachable_message(address)} ({exc})") from exc


def no_workers_message(address: str, wait_s: float) -> str:
    return (f"the Dask scheduler at {address} has no workers: start some with `dask worker {address}` "
            f"(waited {wait_s:g} s, CAMSENSOR_DASK_WAIT_S)")


def wait_for_a_worker(client, address: str, wait_s: float) -> None:
    if int(client.scheduler_info(n_workers=0).get("n_workers", 0)) == 0:
        try:
            client.wait_for_workers(1, timeout=wait_s)
        except Exception as exc:   # distributed's WorkerStartTimeoutError (a TimeoutError), or a lost scheduler
            raise ClusterUnavailable(no_workers_message(address, wait_s)) from exc


class DaskExecutor(Executor):
    kind = "dask"
    max_jobs = 64   # jobs followed at once (a thread each, mostly waiting); the scheduler queues their tasks

    def __init__(self, settings):
        self.address = settings.dask_scheduler
        if settings.dask_data not in DATA_MODES:
            raise ValueError(f"CAMSENSOR_DASK_DATA must be one of {', '.join(DATA_MODES)}, got {settings.dask_data!r}")
        self.data_mode = settings.dask_data
        self.worker_data_dir = settings.dask_data_dir   # None: the workers see the data dir where the server does
        self.wait_s = float(settings.dask_wait_s)
        self._client = None
        self._lock = threading.Lock()           # one connection attempt at a time
        self._state_lock = threading.Lock()     # _futures, _progress
        self._futures: dict[str, object] = {}   # key -> distributed.Future of the work in flight
        self._progress: dict[str, tuple[str, float]] = {}   # job key -> latest (stage, progress) from its worker
        self._message: str | None = None        # the last connection problem, for /api/health
        self._connecting = False
        self._stopping = False

    # connection -------------------------------------------------------------------------
    def _connect(self):
        with self._lock:
            if self._stopping:
                raise RuntimeError("the job runner is shutting down")
            client = self._client
            if client is not None and client.status in ("running", "connecting"):
                return client
            self._client = None
            if client is not None:   # it gave up on a lost scheduler: start afresh
                client.close(timeout=1)
            try:
                client = open_client(self.address, self.wait_s)
            except ClusterUnavailable as exc:
                self._message = str(exc).split(" (Timed out")[0]
                raise
            client.subscribe_topic(PROGRESS_TOPIC, self._on_progress)
            self._client, self._message = client, None
            log.info("connected to the Dask scheduler at %s", self.address)
            return client

    def _ready(self):
        """A connected client with at least one worker, waiting up to CAMSENSOR_DASK_WAIT_S for one."""
        client = self._connect()
        wait_for_a_worker(client, self.address, self.wait_s)
        return client

    def _no_workers_message(self) -> str:
        return no_workers_message(self.address, self.wait_s)

    @staticmethod
    def _n_workers(client) -> int:
        return int(client.scheduler_info(n_workers=0).get("n_workers", 0))

    def _connect_in_background(self) -> None:
        with self._state_lock:
            if self._connecting or self._stopping:
                return
            self._connecting = True

        def attempt():
            try:
                self._connect()
            except (ClusterUnavailable, RuntimeError) as exc:
                log.warning("%s", exc)
            finally:
                with self._state_lock:
                    self._connecting = False

        threading.Thread(target=attempt, name="dask-connect", daemon=True).start()

    def _on_progress(self, event) -> None:
        _timestamp, msg = event
        with self._state_lock:
            if isinstance(msg, dict) and msg.get("job") in self._futures:
                self._progress[msg["job"]] = (str(msg["stage"]), float(msg["progress"]))

    def _track(self, key: str, future) -> None:
        with self._state_lock:
            self._futures[key] = future

    def _untrack(self, key: str) -> None:
        with self._state_lock:
            self._futures.pop(key, None)
            self._progress.pop(key, None)

    # the interface -----------------------------------------------------------------------
    def parallelism(self) -> int:
        client = self._client
        try:
            return max(1, int(client.scheduler_info(n_workers=0).get("total_threads", 1))) if client else 1
        except Exception:
            return 1

    def submit_detection(self, store, board_dict, key, images) -> Future:
        client = self._ready()
        done: Future = Future()
        found: dict[int, bool] = {}

        def finish() -> None:
            done.set_result([found.get(image_id, False) for image_id, _, _ in images])

        self._detect_round(client, store, board_dict, key, images, self.data_mode, found, finish, done)
        return done

    def _worker_path(self, store, file_name: str) -> str:
        path = store.files.path(file_name).resolve()
        if self.worker_data_dir is None:
            return str(path)
        return str(Path(self.worker_data_dir) / path.relative_to(Path(store.data_dir).resolve()))

    def _detect_round(self, client, store, board_dict, key, images, mode, found, finish, done) -> None:
        items, unreadable = [], []
        for image_id, file_name, name in images:
            data = None
            if mode == "send":
                try:
                    data = store.files.path(file_name).read_bytes()
                except OSError as exc:
                    unreadable.append((image_id, failed_detection(name, f"cannot read the stored file "
                                                                        f"({exc.strerror or exc})")))
                    continue
            items.append((image_id, name, self._worker_path(store, file_name), data))
        if unreadable:
            self._save(store, key, unreadable, found)
        if not items:
            finish()
            return
        by_id = {image_id: (image_id, file_name, name) for image_id, file_name, name in images}
        task_key = f"camsensor-detect-{uuid.uuid4().hex}"
        future = client.submit(detect_on_worker, board_dict, items, mode, key=task_key, pure=False)
        self._track(task_key, future)

        def detected(f) -> None:   # runs in a thread of the client's: save, or send what the worker could not see
            self._untrack(task_key)
            try:
                detections = f.result()
                self._save(store, key, [(item[0], det) for item, det in zip(items, detections) if det is not None],
                           found)
                resend = [by_id[item[0]] for item, det in zip(items, detections) if det is None]
                if resend:
                    self._detect_round(client, store, board_dict, key, resend, "send", found, finish, done)
                else:
                    finish()
            except BaseException as exc:   # a lost worker or scheduler, a full disk: the coordinator says which
                if not done.done():
                    done.set_exception(exc)

        future.add_done_callback(detected)

    @staticmethod
    def _save(store, key: str, detections: list[tuple[int, dict]], found: dict[int, bool]) -> None:
        with store.connect() as conn:
            for image_id, det in detections:
                repo.save_detection(conn, image_id, key, det)
                found[image_id] = bool(det.get("found"))

    def analyse(self, store, analysis_id, progress_start) -> None:
        client = self._ready()
        with store.connect() as conn:
            inputs = repo.analysis_inputs(conn, analysis_id)
            cached = repo.cached_detections(conn, [img["image_id"] for img in inputs["images"]],
                                            repo.board_key(BoardSpec.from_dict(inputs["board"])))
        self._run(client, store, "analysis", analysis_id, analyse_on_worker, (inputs, cached, analysis_id, progress_start),
                  repo.finish_analysis, repo.end_analysis)

    def simulate(self, store, simulation_id) -> None:
        client = self._ready()
        with store.connect() as conn:
            job_inputs = simulations.simulation_inputs(conn, simulation_id)
        self._run(client, store, "simulation", simulation_id, simulate_on_worker, (job_inputs, simulation_id),
                  simulations.finish_simulation, simulations.end_simulation)

    def _run(self, client, store, kind: str, job_id: int, task, args: tuple, finish, end) -> None:
        """task(*args, job) on a worker, followed to its end, and its outcome written here:
        finish(conn, id, result, summary) or end(conn, id, "failed", message)."""
        job = self._job(kind, job_id)
        future = client.submit(task, *args, job, key=job["key"], pure=False)
        outcome = self._follow(client, future, job, store, kind, job_id)
        with store.connect() as conn:
            if outcome["state"] == "succeeded":
                finish(conn, job_id, outcome["result"], outcome["summary"])
            elif outcome["state"] == "failed":
                end(conn, job_id, "failed", outcome["message"])

    def _job(self, kind: str, job_id: int) -> dict:
        token = uuid.uuid4().hex[:12]   # unique per run: servers may share a scheduler, a rerun is a new task
        return {"key": f"camsensor-{kind}-{job_id}-{token}", "cancel": f"camsensor-cancel-{token}",
                "scheduler": self.address}

    def _follow(self, client, future, job: dict, store, kind: str, job_id: int) -> dict:
        """Wait for the task, moving its progress to the job's row; on a cancel, stop it."""
        key, last = job["key"], None
        self._track(key, future)
        next_check, no_workers_since = time.monotonic() + WORKERS_CHECK_S, None
        # Wait on a local event, not future.result(timeout=...): under load, distributed's sync() with a
        # timeout can lose the outcome (UnboundLocalError in distributed.utils.sync, seen with 2026.11).
        finished = threading.Event()
        future.add_done_callback(lambda _f: finished.set())
        try:
            with store.connect() as conn:
                while True:
                    if finished.wait(POLL_S):
                        return future.result()
                    with self._state_lock:
                        latest = self._progress.get(key)
                    if latest is not None and latest != last:
                        running, last = job_state.set_progress(conn, kind, job_id, *latest), latest
                    else:
                        running = job_state.is_running(conn, kind, job_id)
                    if not running:
                        self._cancel(client, job, future)
                        return {"state": "cancelled"}
                    if time.monotonic() > next_check:   # a task never runs on a cluster with no workers left
                        next_check = time.monotonic() + WORKERS_CHECK_S
                        if self._n_workers(client) > 0:
                            no_workers_since = None
                        elif no_workers_since is None:
                            no_workers_since = time.monotonic()
                        elif time.monotonic() - no_workers_since > self.wait_s:
                            self._cancel(client, job, future)
                            raise ClusterUnavailable(self._no_workers_message())
        finally:
            self._untrack(key)

    @staticmethod
    def _cancel(client, job: dict, future) -> None:
        from distributed import Event

        try:
            Event(job["cancel"], client=client).set()   # the running task stops at its next progress point
            future.cancel()
        except Exception:   # the scheduler is gone: so is the task
            log.debug("could not cancel %s", job["key"], exc_info=True)

    def call(self, fn, *args):
        return self._ready().submit(fn, *args, pure=False).result()

    def lost_work(self, exc, what):
        from distributed.scheduler import KilledWorker

        if isinstance(exc, ClusterUnavailable):
            return str(exc)
        if isinstance(exc, KilledWorker):
            return (f"every Dask worker that ran the {what} died while running it (out of memory?): give the "
                    "workers more memory, then re-run it")
        if isinstance(exc, (CancelledError, OSError)):   # the client lost the scheduler, so the task was cancelled
            return (f"lost the connection to the Dask scheduler at {self.address} during the {what}: is "
                    "`dask scheduler` still running? (CAMSENSOR_DASK_SCHEDULER); re-run it")
        if isinstance(exc, RuntimeError):
            return f"the {what} was stopped ({exc}); re-run it"
        return None

    def describe(self) -> dict:
        client, message, workers = self._client, self._message, 0
        if client is not None and client.status == "running":
            try:
                workers = self._n_workers(client)
            except Exception as exc:
                message = f"{unreachable_message(self.address)} ({exc})"
            else:
                message = None if workers else self._no_workers_message().split(" (waited")[0]
        elif not self._stopping:
            self._connect_in_background()   # health is often the first to ask
            message = message or f"connecting to the Dask scheduler at {self.address}"
        return {"kind": self.kind, "workers": workers, "scheduler": self.address, "message": message}

    def warm_up(self) -> None:
        self._connect_in_background()

    def shutdown(self) -> None:
        with self._lock:
            self._stopping = True
            client, self._client = self._client, None
        if client is None:
            return
        with self._state_lock:
            futures = list(self._futures.items())
        for key, future in futures:
            self._cancel(client, {"key": key, "cancel": f"camsensor-cancel-{key.rsplit('-', 1)[-1]}"}, future)
        client.close(timeout=2)


# --- the CLI: `camsensor analyze --dask ADDR` -------------------------------------------------

def detect_files_on_dask(address: str, paths: list[str], board: BoardSpec, method: str = "auto",
                         data_mode: str = "auto", progress=None, wait_s: float = 10.0) -> list[dict]:
    """Detection dicts of image files, in the order of `paths`, found by the workers of the Dask
    scheduler at `address`: they read the files when they see the same paths (auto, shared), else
    this process sends the bytes (auto falls back to it per image; send always does).
    progress(done, total, detection_dict) after each image, in the order they finish."""
    from distributed import as_completed

    from ..pool import chunk_size

    if data_mode not in DATA_MODES:
        raise ValueError(f"--dask-data must be one of {', '.join(DATA_MODES)}, got {data_mode!r}")
    client = open_client(address, wait_s)
    try:
        wait_for_a_worker(client, address, wait_s)
        threads = max(1, int(client.scheduler_info(n_workers=0).get("total_threads", 1)))
        paths = [str(Path(p).resolve()) for p in paths]
        results: list[dict | None] = [None] * len(paths)
        done = 0

        indices_of: dict[str, list[int]] = {}   # task key -> the images it detects

        def submit(indices: list[int], mode: str):
            items = [(i, Path(paths[i]).name, paths[i], Path(paths[i]).read_bytes() if mode == "send" else None)
                     for i in indices]
            future = client.submit(detect_on_worker, board.to_dict(), items, mode, method, pure=False)
            indices_of[future.key] = indices
            return future

        size = chunk_size(len(paths), threads)
        pending = as_completed([submit(list(range(k, min(k + size, len(paths)))), data_mode)
                                for k in range(0, len(paths), size)], loop=client.loop, with_results=True)
        for future, detections in pending:
            resend = []
            for i, det in zip(indices_of.pop(future.key), detections):
                if det is None:
                    resend.append(i)
                    continue
                results[i] = det
                done += 1
                if progress:
                    progress(done, len(paths), det)
            if resend:   # this worker cannot see these paths: send their bytes
                pending.add(submit(resend, "send"))
        return results  # type: ignore[return-value]
    finally:
        client.close()

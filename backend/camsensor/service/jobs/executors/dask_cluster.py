"""The Dask executor: detection chunks, analyses, simulations, previews and comparisons as tasks on a
Dask cluster.

This process (the web server, or the CLI) holds a `distributed.Client` to the scheduler at
CAMSENSOR_DASK_SCHEDULER. The tasks (dask_tasks.run_on_dask) return envelopes of plain data that
this client reads with msgpack only, so a result is never unpickled here; the runner checks and
stores them (it is the store's single writer).

- Trust: whoever reaches the scheduler runs code on the workers, and Dask's own protocol (errors,
  task metadata) is pickled, so the scheduler belongs to the server's trust domain. Off loopback,
  the address must be tls:// with the server's certificate (CAMSENSOR_DASK_TLS_*, mutual TLS
  through distributed.Security), or the network stated private (CAMSENSOR_DASK_PRIVATE_NETWORK).
- No unbounded wait: a background thread connects and asks the scheduler how many workers it has,
  every call with a time limit (CAMSENSOR_DASK_WAIT_S); describe(), parallelism() and the jobs'
  checks read that cached status and never block on the cluster.
- Images: a worker reads them from the data dir when it sees it, at the same path or at
  CAMSENSOR_DASK_DATA_DIR; else their bytes travel with the task (CAMSENSOR_DASK_DATA: auto,
  shared, send). Previews always send the bytes unless the data dir is `shared`.
- Progress: worker events on dask_tasks.PROGRESS_TOPIC; checked and kept per job for the runner.
- Cancel: the job's `distributed.Event`, which the task checks at its progress points.
- Faults: a worker that dies mid-task is the scheduler's to handle (it reruns the task; KilledWorker
  after distributed.scheduler.allowed-failures deaths). A scheduler unreachable, or without workers,
  for CAMSENSOR_DASK_WAIT_S fails the job with the reason.
"""

from __future__ import annotations

import asyncio
import concurrent.futures
import ipaddress
import logging
import threading
import time
import uuid
from concurrent.futures import CancelledError, Future
from pathlib import Path
from urllib.parse import urlsplit

from ....core.board import BoardSpec
from ..analysis_task import detect_images, failed_detection
from ..channel import progress_event
from ..outcome import BadOutcome, read_detections
from ..pool import PoolFull, TaskCancelled, TaskFailed
from .base import DETECT_HELP, ClusterUnavailable, Executor, RunningJob
from .dask_tasks import PROGRESS_TOPIC, run_on_dask

log = logging.getLogger("camsensor.jobs")

DATA_MODES = ("auto", "shared", "send")
STATUS_EVERY_S = 2.0          # how often the background thread asks the scheduler about its workers
STATUS_RETRY_S = 0.5          # ... while it has no answer (or no workers)
MIN_GATHER_S = 60.0           # a result is fetched within max(this, CAMSENSOR_DASK_WAIT_S)
INTERACTIVE_PRIORITY = 100    # Dask runs higher priorities first: a user waits for these
INTERACTIVE_PATIENCE_S = 2.0  # how long a preview or a comparison waits for the cluster to have a worker
DESERIALIZERS = ("msgpack",)  # what this client accepts from the cluster as data: plain data, never pickle
ALONE_RETRIES = 1             # an image alone on the cluster whose workers died is tried once more before it is blamed


def unreachable_message(address: str) -> str:
    return (f"cannot reach the Dask scheduler at {address}: is `dask scheduler` running? "
            "(CAMSENSOR_DASK_SCHEDULER)")


def no_workers_message(address: str, wait_s: float) -> str:
    return (f"the Dask scheduler at {address} has no workers: start some with `dask worker {address}` "
            f"(waited {wait_s:g} s, CAMSENSOR_DASK_WAIT_S)")


def is_loopback(address: str) -> bool:
    host = urlsplit(address if "://" in address else f"tcp://{address}").hostname or ""
    if host == "localhost":
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def check_trust(address: str, tls_files: tuple, private_network: bool, name: str = "CAMSENSOR_DASK_SCHEDULER") -> None:
    """ValueError unless talking to this scheduler cannot hand the server to a stranger: tls://
    with the server's certificate files, loopback, or a network the operator states is private.
    `name`: what the user set the address with (the setting, or the CLI's --dask)."""
    scheme = address.split("://", 1)[0] if "://" in address else "tcp"
    if any(tls_files) and not all(tls_files):
        raise ValueError("CAMSENSOR_DASK_TLS_CA_FILE, CAMSENSOR_DASK_TLS_CERT and CAMSENSOR_DASK_TLS_KEY go "
                         "together: set all three (docs/scaling.md, TLS)")
    if scheme == "tls":
        if not all(tls_files):
            raise ValueError(f"{name} {address} is TLS: set CAMSENSOR_DASK_TLS_CA_FILE, "
                             "CAMSENSOR_DASK_TLS_CERT and CAMSENSOR_DASK_TLS_KEY (docs/scaling.md, TLS)")
        return
    if all(tls_files):
        raise ValueError(f"CAMSENSOR_DASK_TLS_* are set but {name} {address} is not "
                         "tls://: write it as tls://host:port")
    if not is_loopback(address) and not private_network:
        raise ValueError(
            f"{name} {address} is plain TCP off this machine: whoever can reach that "
            "scheduler can run code on its workers and in this server. Use tls:// with "
            "CAMSENSOR_DASK_TLS_CA_FILE/_CERT/_KEY (docs/scaling.md, TLS), or, if only machines you control "
            "can reach it, state so with CAMSENSOR_DASK_PRIVATE_NETWORK=on")


def security_for(tls_files: tuple):
    """distributed.Security for the server's certificate files (mutual TLS), or None for tcp://."""
    if not all(tls_files):
        return None
    from distributed import Security

    ca, cert, key = (str(p) for p in tls_files)
    return Security(tls_ca_file=ca, tls_client_cert=cert, tls_client_key=key, require_encryption=True)


def open_client(address: str, wait_s: float, security=None):
    """A distributed.Client on `address` that accepts only plain data, or ClusterUnavailable."""
    try:
        from distributed import Client
    except ImportError:
        raise ClusterUnavailable("the dask executor needs the `distributed` package: pip install 'camsensor[dask]' "
                                 "(or unset CAMSENSOR_DASK_SCHEDULER)") from None
    try:
        return Client(address, timeout=wait_s, set_as_default=False, security=security,
                      deserializers=list(DESERIALIZERS))
    except Exception as exc:   # OSError/TimeoutError, a TLS refusal, or a malformed address (ValueError)
        raise ClusterUnavailable(f"{unreachable_message(address)} ({str(exc).split(' (Timed out')[0][:300]})") \
            from exc


def on_loop(client, make_coro, timeout_s: float, what: str):
    """await make_coro() on the client's event loop, at most timeout_s; ClusterUnavailable after that.
    (Not client.sync(..., callback_timeout=): under load it could lose the outcome.)"""
    async def bounded():
        return await asyncio.wait_for(make_coro(), timeout_s)

    future = asyncio.run_coroutine_threadsafe(bounded(), client.loop.asyncio_loop)
    try:
        return future.result(timeout_s + 1.0)
    except (TimeoutError, concurrent.futures.TimeoutError):
        future.cancel()
        raise ClusterUnavailable(f"the Dask scheduler did not answer {what} within {timeout_s:g} s "
                                 "(CAMSENSOR_DASK_WAIT_S)") from None


def unwrap(envelope) -> bytes:
    """The value of a run_on_dask envelope (checked), or the task's failure raised as the local pool's."""
    if not isinstance(envelope, dict) or not isinstance(envelope.get("ok"), bool):
        raise BadOutcome(f"a Dask worker sent {type(envelope).__name__}, not a camsensor task's answer")
    if envelope["ok"]:
        value = envelope.get("value")
        if not isinstance(value, bytes):
            raise BadOutcome("a Dask worker sent an answer without its bytes")
        return value
    kind, message = envelope.get("kind"), envelope.get("message")
    if not isinstance(message, str):
        raise BadOutcome("a Dask worker sent a failure without its message")
    if kind == "cancelled":
        raise TaskCancelled()
    if kind not in ("invalid", "crash"):
        raise BadOutcome(f"a Dask worker sent a failure of unknown kind {str(kind)[:40]!r}")
    raise TaskFailed(kind, message[:2000])


class DaskJob(RunningJob):
    def __init__(self, executor: DaskExecutor, client, future, job: dict):
        self._executor, self._client, self._future, self._job = executor, client, future, job
        # Wait on a local event, not future.result(timeout=...): under load, distributed's sync() with a
        # timeout can lose the outcome (UnboundLocalError in distributed.utils.sync, seen with 2026.11).
        self._done = threading.Event()
        future.add_done_callback(lambda _f: self._done.set())

    def wait(self, timeout_s):
        return self._done.wait(timeout_s)

    def result(self):
        try:
            return unwrap(self._executor.gather(self._client, self._future))
        finally:
            self._executor.untrack(self._job["key"])

    def progress(self):
        return self._executor.latest_progress(self._job["key"])

    def cancel(self):
        self._executor.cancel(self._client, self._job, self._future)

    def check(self):
        self._executor.check()


class DaskExecutor(Executor):
    kind = "dask"
    max_jobs = 64   # jobs followed at once (a thread each, mostly waiting); the scheduler queues their tasks

    def __init__(self, settings):
        self.address = settings.dask_scheduler
        if settings.dask_data not in DATA_MODES:
            raise ValueError(f"CAMSENSOR_DASK_DATA must be one of {', '.join(DATA_MODES)}, got {settings.dask_data!r}")
        tls_files = (settings.dask_tls_ca_file, settings.dask_tls_cert, settings.dask_tls_key)
        check_trust(self.address, tls_files, settings.dask_private_network)
        self.security = security_for(tls_files)
        self.data_mode = settings.dask_data
        self.worker_data_dir = settings.dask_data_dir   # None: the workers see the data dir where the server does
        self.wait_s = float(settings.dask_wait_s)
        self.detect_time_limit_s = float(settings.detect_time_limit_s)
        self.preview_time_limit_s = float(settings.preview_time_limit_s)
        self.max_interactive = settings.preview_queue   # previews and comparisons in flight on the cluster at once
        self._client = None
        self._lock = threading.Lock()           # _client, _status, _stopping
        self._changed = threading.Condition(self._lock)
        self._stop = threading.Event()
        self._status_thread: threading.Thread | None = None
        # the last answer about the cluster: reachable (None: not asked yet), workers, threads, since when
        self._status = {"reachable": None, "workers": 0, "threads": 1, "since": time.monotonic(),
                        "message": f"connecting to the Dask scheduler at {self.address}"}
        self._progress: dict[str, tuple[str, float]] = {}   # job key -> latest checked (stage, fraction)
        self._interactive = 0

    # the cluster's status, kept by one background thread ---------------------------------------
    def _watch(self) -> None:
        with self._lock:
            if self._status_thread is not None or self._stop.is_set():
                return
            self._status_thread = threading.Thread(target=self._status_loop, name="dask-status", daemon=True)
            self._status_thread.start()

    def _status_loop(self) -> None:
        while not self._stop.is_set():
            ok = self._refresh()
            self._stop.wait(STATUS_EVERY_S if ok else STATUS_RETRY_S)

    def _refresh(self) -> bool:
        """Connect if need be, then ask the scheduler for its workers (each step within wait_s)."""
        try:
            client = self._connected()
            info = on_loop(client, lambda: client.scheduler.identity(n_workers=0), self.wait_s, "about its workers")
            workers, threads = int(info.get("n_workers", 0)), max(1, int(info.get("total_threads", 1) or 1))
            message = None if workers else no_workers_message(self.address, self.wait_s).split(" (waited")[0]
            self._set_status(True, workers, threads, message)
            return workers > 0
        except ClusterUnavailable as exc:
            self._set_status(False, 0, 1, str(exc))
        except Exception as exc:   # a closed client, a lost connection
            self._set_status(False, 0, 1, f"{unreachable_message(self.address)} ({type(exc).__name__}: {exc})")
        return False

    def _set_status(self, reachable: bool, workers: int, threads: int, message: str | None) -> None:
        with self._lock:
            before = self._status
            if (before["reachable"], before["workers"] > 0) != (reachable, workers > 0):
                since = time.monotonic()
                if message and not reachable:
                    log.warning("%s", message)
            else:
                since = before["since"]
            self._status = {"reachable": reachable, "workers": workers, "threads": threads, "since": since,
                            "message": message}
            self._changed.notify_all()

    def _connected(self):
        with self._lock:
            if self._stop.is_set():
                raise ClusterUnavailable("the job runner is shutting down")
            client = self._client
        if client is not None and client.status in ("running", "connecting"):
            return client
        if client is not None:   # it gave up on a lost scheduler: start afresh
            self._client = None
            try:
                client.close(timeout=1)
            except Exception:
                pass
        client = open_client(self.address, self.wait_s, self.security)
        client.subscribe_topic(PROGRESS_TOPIC, self._on_progress)
        with self._lock:
            if self._stop.is_set():
                client.close(timeout=1)
                raise ClusterUnavailable("the job runner is shutting down")
            self._client = client
        log.info("connected to the Dask scheduler at %s", self.address)
        return client

    def _ready(self, patience_s: float | None = None):
        """The client, once the scheduler has a worker; waits up to patience_s for that (default
        CAMSENSOR_DASK_WAIT_S; a first connection attempt, itself bounded by wait_s twice, may end first)."""
        self._watch()
        wait_s = self.wait_s if patience_s is None else min(patience_s, self.wait_s)
        deadline = time.monotonic() + wait_s
        first_answer = time.monotonic() + (2 * self.wait_s + 1.0 if patience_s is None else wait_s)
        with self._lock:
            while not (self._status["reachable"] and self._status["workers"] > 0 and self._client is not None):
                now = time.monotonic()
                left = (first_answer if self._status["reachable"] is None else deadline) - now
                if left <= 0 or self._stop.is_set():
                    break
                self._changed.wait(left)
            status, client = dict(self._status), self._client
        if self._stop.is_set():
            raise RuntimeError("the job runner is shutting down")
        if status["reachable"] and status["workers"] > 0 and client is not None:
            return client
        if status["reachable"]:
            raise ClusterUnavailable(no_workers_message(self.address, self.wait_s))
        if status["reachable"] is None:
            raise ClusterUnavailable(f"{unreachable_message(self.address)} (no answer within {self.wait_s:g} s, "
                                     "CAMSENSOR_DASK_WAIT_S)")
        raise ClusterUnavailable(status["message"] or unreachable_message(self.address))

    def check(self) -> None:
        """ClusterUnavailable once the scheduler has been unreachable, or without workers, for wait_s."""
        with self._lock:
            status = dict(self._status)
        if status["reachable"] and status["workers"] > 0:
            return
        if time.monotonic() - status["since"] > self.wait_s:
            if status["reachable"]:
                raise ClusterUnavailable(no_workers_message(self.address, self.wait_s))
            raise ClusterUnavailable(status["message"] or unreachable_message(self.address))

    # progress ----------------------------------------------------------------------------------
    def _on_progress(self, event) -> None:
        try:
            _timestamp, msg = event
        except (TypeError, ValueError):
            return
        if not isinstance(msg, dict) or not isinstance(msg.get("job"), str):
            return
        checked = progress_event(("progress", msg.get("stage"), msg.get("progress")))
        with self._lock:
            if checked is not None and msg["job"] in self._progress:
                self._progress[msg["job"]] = checked

    def _track(self, key: str) -> None:
        with self._lock:
            self._progress[key] = None

    def untrack(self, key: str) -> None:
        with self._lock:
            self._progress.pop(key, None)

    def latest_progress(self, key: str):
        with self._lock:
            return self._progress.get(key)

    # cluster calls, each with a time limit -----------------------------------------------------
    def gather(self, client, future):
        """A finished task's result, read as plain data only (BadOutcome for anything else)."""
        try:
            return on_loop(client, lambda: client.gather(future, asynchronous=True), max(MIN_GATHER_S, self.wait_s),
                           "with a task's result")
        except TypeError as exc:   # distributed refuses what is not msgpack: "Data serialized with pickle ..."
            raise BadOutcome(f"a Dask worker sent a result that is not plain data, refused unread ({exc})") from None

    def cancel(self, client, job: dict, future) -> None:
        """Set the job's cancel event (the running task stops at its next progress point) and let the
        future go (a queued task is dropped)."""
        try:
            on_loop(client, lambda: client.scheduler.event_set(name=job["cancel"]), self.wait_s, "a cancel")
        except Exception:   # the scheduler is gone: so is the task
            log.debug("could not cancel %s", job["key"], exc_info=True)
        try:
            future.release()
        except Exception:
            pass

    def _job(self, name: str, time_limit_s: float | None = None) -> dict:
        token = uuid.uuid4().hex[:12]   # unique per run: servers may share a scheduler, a rerun is a new task
        return {"key": f"camsensor-{name}-{token}", "cancel": f"camsensor-cancel-{token}",
                "time_limit_s": time_limit_s}

    # the interface -----------------------------------------------------------------------------
    def parallelism(self) -> int:
        self._watch()
        with self._lock:
            return self._status["threads"]

    def provenance(self) -> dict:
        return {"kind": self.kind, "scheduler": self.address}

    def start(self, fn, *args, name: str = "job") -> RunningJob:
        client = self._ready()
        job = self._job(name)
        self._track(job["key"])
        future = client.submit(run_on_dask, fn, job, *args, key=job["key"], pure=False)
        return DaskJob(self, client, future, job)

    def detect(self, store, board_dict, images) -> Future:
        """Detections in chunks as given. A chunk whose workers all died running it (KilledWorker: out of
        memory, or ended by the watchdog) is tried again one image at a time, each alone on the
        cluster, so only the image that kills its worker fails, with the reason, as in the local pool."""
        client = self._ready()
        done: Future = Future()
        found: dict[int, dict] = {}
        order = [image_id for image_id, _, _ in images]
        rounds = [0]   # rounds in flight
        lock = threading.Lock()
        alone: dict = {"queue": [], "running": False}   # images retried one at a time, in one queue per call

        def started() -> None:
            with lock:
                rounds[0] += 1

        def ended(exc: BaseException | None = None) -> None:
            with lock:
                rounds[0] -= 1
                last = rounds[0] == 0
            if exc is not None:
                if not done.done():
                    done.set_exception(exc)
            elif last and not done.done():
                done.set_result([found[image_id] for image_id in order])

        def retry_alone(more: list) -> None:
            """Detect these images again, each alone on the cluster, after any already waiting."""
            with lock:
                alone["queue"].extend(more)
                if alone["running"]:
                    return
                alone["running"] = True
            next_alone()

        def next_alone() -> None:
            with lock:
                if not alone["queue"]:
                    alone["running"] = False
                    return
                image = alone["queue"].pop(0)
            self._detect_round(client, store, board_dict, [image], self.data_mode, found, started, ended,
                               then=next_alone, retry_alone=retry_alone, tries_left=ALONE_RETRIES)

        self._detect_round(client, store, board_dict, images, self.data_mode, found, started, ended,
                           retry_alone=retry_alone)
        return done

    def _worker_path(self, store, file_name: str) -> str:
        path = store.files.path(file_name).resolve()
        if self.worker_data_dir is None:
            return str(path)
        return str(Path(self.worker_data_dir) / path.relative_to(Path(store.data_dir).resolve()))

    def _detect_round(self, client, store, board_dict, images, mode, found, started, ended, then=None,
                      retry_alone=None, tries_left: int = 0) -> None:
        """One task detecting `images`; then() once they all have a detection (the next image retried
        alone); retry_alone(images) when the task's workers all died running it. An image alone whose
        workers died is tried again `tries_left` more times before it is blamed: a worker that dies
        the moment it is handed a task (a neighbour's death, its restart) takes that task with it."""
        started()
        items, ids = [], []
        for image_id, file_name, name in images:
            data = None
            if mode == "send":
                try:
                    data = store.files.path(file_name).read_bytes()
                except OSError as exc:
                    found[image_id] = failed_detection(name, f"cannot read the stored file ({exc.strerror or exc})")
                    continue
            items.append((name, self._worker_path(store, file_name), data))
            ids.append(image_id)
        if not items:
            if then is not None:
                then()
            ended()
            return
        by_id = {image_id: (image_id, file_name, name) for image_id, file_name, name in images}
        job = self._job("detect", self.detect_time_limit_s * len(items))
        if_unseen = {"auto": "skip", "shared": "fail", "send": "read"}[mode]
        future = client.submit(run_on_dask, detect_images, job, board_dict, items, if_unseen, key=job["key"],
                               pure=False)

        def detected(f) -> None:   # runs in a thread of the client's: check, or send what the worker could not see
            from distributed.scheduler import KilledWorker

            try:
                try:
                    dets = read_detections(unwrap(self.gather(client, f)), [name for name, _, _ in items])
                except KilledWorker:
                    if then is not None and tries_left > 0:   # alone, and its workers died: once more
                        self._detect_round(client, store, board_dict, [by_id[ids[0]]], self.data_mode, found,
                                           started, ended, then, retry_alone, tries_left - 1)
                    elif then is not None:   # alone, and its workers died every time: this image is why
                        found[ids[0]] = failed_detection(items[0][0], self._killed_reason())
                        then()
                    else:   # which image kills its worker? each alone, one after the other
                        retry_alone([by_id[image_id] for image_id in ids])
                    ended()
                    return
                found.update({image_id: det for image_id, det in zip(ids, dets) if det is not None})
                resend = [by_id[image_id] for image_id, det in zip(ids, dets) if det is None]
                if resend:
                    self._detect_round(client, store, board_dict, resend, "send", found, started, ended, then,
                                       retry_alone)
                elif then is not None:
                    then()
                ended()
            except BaseException as exc:   # a lost scheduler, a bad answer: the coordinator says which
                ended(exc)

        future.add_done_callback(detected)

    def _killed_reason(self) -> str:
        return (f"every Dask worker that detected this image died doing it (out of memory, or its detection ran "
                f"past {self.detect_time_limit_s:g} s); {DETECT_HELP}")

    def interactive(self, fn, *args, priority=0) -> Future:
        client = self._ready(INTERACTIVE_PATIENCE_S)   # a user waits: say at once when the cluster is gone
        with self._lock:
            if self._interactive >= self.max_interactive:
                raise PoolFull(f"{self._interactive} previews and comparisons are running on the Dask cluster, "
                               "its limit here")
            self._interactive += 1
        job = self._job("preview", self.preview_time_limit_s)
        done: Future = Future()
        future = client.submit(run_on_dask, fn, job, *args, key=job["key"], pure=False,
                               priority=INTERACTIVE_PRIORITY - priority)

        def finished(f) -> None:
            try:
                done.set_result(unwrap(self.gather(client, f)))
            except BaseException as exc:
                done.set_exception(exc)
            finally:
                with self._lock:
                    self._interactive -= 1

        future.add_done_callback(finished)
        return done

    def image_for_worker(self, store, file_name):
        if self.data_mode == "shared":
            return self._worker_path(store, file_name)
        return store.files.path(file_name).read_bytes()   # auto or send: the worker may not see the data dir

    def call(self, fn, *args):
        client = self._ready()
        job = self._job("call")
        future = client.submit(run_on_dask, fn, job, *args, key=job["key"], pure=False)
        done = threading.Event()
        future.add_done_callback(lambda _f: done.set())
        while not done.wait(1.0):
            self.check()
        return unwrap(self.gather(client, future))

    def lost_work(self, exc, what):
        from distributed.scheduler import KilledWorker

        if isinstance(exc, ClusterUnavailable):
            return str(exc)
        if isinstance(exc, KilledWorker):
            return (f"every Dask worker that ran the {what} died while running it (out of memory, or over its time "
                    f"limit?): give the workers more memory, then re-run it")
        if isinstance(exc, (CancelledError, OSError)):   # the client lost the scheduler, so the task was cancelled
            return (f"lost the connection to the Dask scheduler at {self.address} during the {what}: is "
                    "`dask scheduler` still running? (CAMSENSOR_DASK_SCHEDULER); re-run it")
        if isinstance(exc, RuntimeError):
            return f"the {what} was stopped ({exc}); re-run it"
        return None

    def killed_by_its_task(self, exc):
        from distributed.scheduler import KilledWorker

        return isinstance(exc, KilledWorker)   # every worker that ran it died: the watchdog, or its memory

    def describe(self) -> dict:
        self._watch()   # health is often the first to ask
        with self._lock:
            status = dict(self._status)
        return {"kind": self.kind, "workers": status["workers"], "scheduler": self.address,
                "message": status["message"]}

    def warm_up(self) -> None:
        self._watch()

    def shutdown(self) -> None:
        self._stop.set()
        with self._lock:
            client, self._client = self._client, None
            keys = list(self._progress)
            self._changed.notify_all()
        if client is None:
            return
        for key in keys:   # the running tasks stop at their next progress point
            token = key.rsplit("-", 1)[-1]
            try:
                on_loop(client, lambda t=token: client.scheduler.event_set(name=f"camsensor-cancel-{t}"),
                        min(2.0, self.wait_s or 2.0), "a cancel")
            except Exception:
                pass
        try:
            client.close(timeout=2)
        except Exception:
            pass


# --- the CLI: `camsensor analyze --dask ADDR` -------------------------------------------------

def detect_files_on_dask(address: str, paths: list[str], board: BoardSpec, method: str = "auto",
                         data_mode: str = "auto", progress=None, wait_s: float = 10.0, settings=None) -> list[dict]:
    """Detection dicts of image files, in the order of `paths`, found by the workers of the Dask
    scheduler at `address`: they read the files when they see the same paths (auto, shared), else
    this process sends the bytes (auto falls back to it per image; send always does).
    progress(done, total, detection_dict) after each image, in the order they finish. The TLS files
    and the private-network statement come from `settings` (default: the CAMSENSOR_* environment)."""
    from distributed import as_completed

    from ....settings import Settings
    from ..file_detection import chunk_size

    if data_mode not in DATA_MODES:
        raise ValueError(f"--dask-data must be one of {', '.join(DATA_MODES)}, got {data_mode!r}")
    settings = settings or Settings.from_env()
    tls_files = (settings.dask_tls_ca_file, settings.dask_tls_cert, settings.dask_tls_key)
    try:
        check_trust(address, tls_files, settings.dask_private_network, name="--dask")
    except ValueError as exc:
        raise ClusterUnavailable(str(exc)) from None
    client = open_client(address, wait_s, security_for(tls_files))
    try:
        info = on_loop(client, lambda: client.scheduler.identity(n_workers=0), wait_s, "about its workers")
        if not int(info.get("n_workers", 0)):
            try:
                client.wait_for_workers(1, timeout=wait_s)
            except Exception as exc:   # distributed's WorkerStartTimeoutError (a TimeoutError), or a lost scheduler
                raise ClusterUnavailable(no_workers_message(address, wait_s)) from exc
        threads = max(1, int(info.get("total_threads", 1) or 1))
        paths = [str(Path(p).resolve()) for p in paths]
        results: list[dict | None] = [None] * len(paths)
        done = 0
        indices_of: dict[str, list[int]] = {}   # task key -> the images it detects

        def submit(indices: list[int], mode: str):
            items = [(Path(paths[i]).name, paths[i], Path(paths[i]).read_bytes() if mode == "send" else None)
                     for i in indices]
            key = f"camsensor-detect-{uuid.uuid4().hex}"
            future = client.submit(run_on_dask, detect_images, {"key": key}, board.to_dict(), items,
                                   {"auto": "skip", "shared": "fail", "send": "read"}[mode], method, key=key,
                                   pure=False)
            indices_of[future.key] = indices
            return future

        size = chunk_size(len(paths), threads)
        pending = as_completed([submit(list(range(k, min(k + size, len(paths)))), data_mode)
                                for k in range(0, len(paths), size)], loop=client.loop)
        for future in pending:
            indices = indices_of.pop(future.key)
            try:
                envelope = on_loop(client, lambda f=future: client.gather(f, asynchronous=True),
                                   max(MIN_GATHER_S, wait_s), "with a task's result")
                detections = read_detections(unwrap(envelope), [Path(paths[i]).name for i in indices])
            except TypeError as exc:   # not msgpack: refused unread
                raise ClusterUnavailable(f"a Dask worker sent a result that is not plain data, refused unread ({exc})") \
                    from None
            except BadOutcome as exc:
                raise ClusterUnavailable(str(exc)) from None
            resend = []
            for i, det in zip(indices, detections):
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


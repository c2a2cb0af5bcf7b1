"""A supervised pool of worker processes, each running one task at a time, watched from this process.

concurrent.futures.ProcessPoolExecutor cannot stop one task: a decode that runs for minutes (a
hostile progressive JPEG) holds its worker for as long, and killing that worker breaks the whole
pool and every task in it. Here each worker has its own pipe, and one supervisor thread

- hands queued tasks to idle workers, lowest `priority` first, then in the order submitted (submit
  itself hands a task to a worker that is idle then);
- passes each task's events (progress, per-image results) to its `on_event` as they come;
- replaces a worker whose task has sent nothing for its `quiet_limit_s` (the watchdog), or that
  died, and fails only that task (TimeLimitExceeded, WorkerLost);
- cancels a running task on request: its worker sees the request at its next progress point.

Tasks are top-level functions `fn(channel, *args)` (spawn pickles them by reference) that return
plain data; a ValueError is the task's "cannot do it" with a message for the user (TaskFailed).
Nothing here touches SQLite: results and events go back to the caller, who stores them.
"""

from __future__ import annotations

import heapq
import itertools
import logging
import os
import threading
import time
import traceback
from concurrent.futures import Future
from dataclasses import dataclass, field
from multiprocessing import connection, get_context
from typing import Any
from collections.abc import Callable

from .channel import Cancelled, Channel

log = logging.getLogger("camsensor.jobs")

PARENT_POLL_S = 1.0   # how often a worker checks that the process that started it is still there
STOP_WAIT_S = 2.0     # how long a stopping worker may take to exit before it is killed


class PoolClosed(RuntimeError):
    """The pool is shutting down (the server stops)."""


class PoolFull(RuntimeError):
    """More tasks are queued than the pool accepts (`max_queued`); retry later."""


class WorkerLost(RuntimeError):
    """The worker process running the task died (out of memory, killed)."""


class TimeLimitExceeded(RuntimeError):
    """The task sent nothing for its quiet_limit_s: its worker was replaced."""


class TaskFailed(Exception):
    """The task raised: kind "invalid" (a ValueError: `message` is for the user) or "crash" (a bug)."""

    def __init__(self, kind: str, message: str):
        super().__init__(message)
        self.kind, self.message = kind, message


class TaskCancelled(Exception):
    """The task stopped at a progress point after `WorkerPool.cancel`."""


# --- the worker side ------------------------------------------------------------------------

def worker_init(parent_pid: int | None = None) -> None:
    """Runs once in every worker process (service and CLI pools): one OpenCV thread per process
    (the processes are the parallelism), the decode limits' per-process caps when the image
    decoding code sets (worker_limits.apply_worker_limits), and exit as soon as the parent is gone.

    A parent killed with SIGKILL (OOM killer, `docker kill`) cannot stop its workers, and a worker
    never notices on its own: it would keep computing and then idle forever."""
    import cv2

    from ...worker_limits import apply_worker_limits

    cv2.setNumThreads(1)
    apply_worker_limits()   # decode limits and a memory cap (RLIMIT_AS), after the imports it holds
    if parent_pid is not None:
        threading.Thread(target=_exit_with_parent, args=(parent_pid,), name="watch-parent", daemon=True).start()


def _exit_with_parent(parent_pid: int) -> None:
    while os.getppid() == parent_pid:
        time.sleep(PARENT_POLL_S)
    os._exit(1)


class PipeChannel(Channel):
    """A task's channel in a pool worker: events go up the worker's pipe; a cancel is the parent
    writing this task's id into the worker's shared `cancel` slot."""

    def __init__(self, conn, task_id: int, cancel):
        super().__init__()
        self._conn, self._task_id, self._cancel = conn, task_id, cancel

    def cancelled(self) -> bool:
        return self._cancel.value == self._task_id

    def send(self, event: tuple) -> None:
        self._conn.send(("event", self._task_id, event))


def _worker_main(conn, cancel, parent_pid: int, initializer) -> None:
    if initializer is not None:
        initializer(parent_pid)
    while True:
        try:
            message = conn.recv()
        except (EOFError, OSError):
            return
        if message[0] == "stop":
            return
        _, task_id, fn, args = message
        # the watchdog counts from here: a fresh worker may still have been importing at the hand-over
        conn.send(("event", task_id, ("started",)))
        try:
            reply = ("done", task_id, fn(PipeChannel(conn, task_id, cancel), *args))
        except Cancelled:
            reply = ("failed", task_id, "cancelled", "")
        except ValueError as exc:
            reply = ("failed", task_id, "invalid", str(exc))
        except BaseException as exc:   # a bug: said in words, the worker carries on
            traceback.print_exc()
            reply = ("failed", task_id, "crash", f"{type(exc).__name__}: {exc}")
        try:
            conn.send(reply)
        except (OSError, ValueError):   # the parent is gone
            return


# --- the parent side ------------------------------------------------------------------------

@dataclass(order=True)
class _Task:
    priority: int
    seq: int
    fn: Callable = field(compare=False)
    args: tuple = field(compare=False)
    future: Future = field(compare=False)
    on_event: Callable[[tuple], None] | None = field(compare=False, default=None)
    quiet_limit_s: float | None = field(compare=False, default=None)
    last_heard: float = field(compare=False, default=0.0)


class _Worker:
    def __init__(self, ctx, initializer):
        self.conn, child_conn = ctx.Pipe(duplex=True)
        self.cancel = ctx.Value("q", 0, lock=False)
        self.process = ctx.Process(target=_worker_main, args=(child_conn, self.cancel, os.getpid(), initializer),
                                   daemon=True, name="camsensor-worker")
        self.process.start()
        child_conn.close()
        self.task: _Task | None = None

    def stop(self, wait_s: float = STOP_WAIT_S) -> None:
        try:
            self.conn.send(("stop",))
        except (OSError, ValueError):
            pass
        self.process.join(wait_s)
        if self.process.is_alive():
            self.process.kill()
            self.process.join(wait_s)
        self.conn.close()

    def kill(self) -> None:
        self.process.kill()
        self.process.join(STOP_WAIT_S)
        self.conn.close()


class WorkerPool:
    """`workers` processes (started at once, 'spawn': safe beside the server's threads) fed from a
    priority queue; see the module doc. submit() returns a concurrent.futures.Future."""

    def __init__(self, workers: int, name: str = "pool", max_queued: int | None = None,
                 initializer: Callable[[int | None], None] | None = worker_init, start_method: str = "spawn"):
        self.workers, self.name, self.max_queued = max(1, workers), name, max_queued
        self._ctx, self._initializer = get_context(start_method), initializer
        self._lock = threading.Lock()
        # who may hand tasks to workers or swap a worker: the supervisor, or submit() when it is free
        self._dispatch_lock = threading.Lock()
        self._queue: list[_Task] = []
        self._seq = itertools.count(1)
        self._closed = False
        self._wake_r, self._wake_w = self._ctx.Pipe(duplex=False)
        # One OpenBLAS thread per worker (the processes are the parallelism), read by numpy as the
        # spawned worker loads it: however the server was started (the CLI sets it too, uvicorn or a
        # script need not), else a worker's small products spin threads against the other workers
        # for the cores (a frame's 108 x 9 SVD: 150 ms instead of 0.6). A user's own setting wins.
        os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
        self._workers = [_Worker(self._ctx, initializer) for _ in range(self.workers)]
        self.replaced = 0   # workers replaced after a death or the watchdog (tests and /api/health read it)
        self._supervisor = threading.Thread(target=self._supervise, name=f"{name}-supervisor", daemon=True)
        self._supervisor.start()

    # the caller's side -------------------------------------------------------------------------
    def submit(self, fn: Callable, *args: Any, priority: int = 0, quiet_limit_s: float | None = None,
               on_event: Callable[[tuple], None] | None = None) -> Future:
        """Run fn(channel, *args) in a worker. on_event(event) gets the task's events (in the
        supervisor thread: keep it short). quiet_limit_s: the watchdog's limit on silence."""
        future: Future = Future()
        with self._lock:
            if self._closed:
                raise PoolClosed(f"the {self.name} is shutting down")
            if self.max_queued is not None and len(self._queue) >= self.max_queued:
                raise PoolFull(f"the {self.name} has {len(self._queue)} tasks waiting, its limit")
            heapq.heappush(self._queue, _Task(priority, next(self._seq), fn, args, future, on_event, quiet_limit_s))
        # An idle worker gets the task from the caller's thread at once (a live-capture frame does not
        # wait for the supervisor to be scheduled); if the supervisor is dispatching or swapping a
        # worker, it hands it over. Woken either way: it watches the task's time limit from now.
        if self._dispatch_lock.acquire(blocking=False):
            try:
                self._dispatch_locked()
            finally:
                self._dispatch_lock.release()
        self._wake()
        return future

    def cancel(self, future: Future) -> None:
        """Stop the task of `future`: dropped if still queued, asked to stop if running."""
        if future.cancel():
            return
        with self._lock:
            for worker in self._workers:
                if worker.task is not None and worker.task.future is future:
                    worker.cancel.value = worker.task.seq

    def queued(self) -> int:
        with self._lock:
            return len(self._queue)

    def shutdown(self) -> None:
        """Stop every worker now; queued and running tasks fail with PoolClosed."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            queued, self._queue = self._queue, []
        self._wake()
        self._supervisor.join(STOP_WAIT_S + 1)
        for task in queued:
            _fail(task.future, PoolClosed(f"the {self.name} stopped"))
        for worker in self._workers:
            if worker.task is None:
                worker.stop()
            else:   # analyses are not resumable: stopped, not waited for
                _fail(worker.task.future, PoolClosed(f"the {self.name} stopped"))
                worker.kill()
        self._wake_r.close()
        self._wake_w.close()

    def _wake(self) -> None:
        try:
            self._wake_w.send_bytes(b"!")
        except (OSError, ValueError):
            pass

    # the supervisor ----------------------------------------------------------------------------
    def _supervise(self) -> None:
        while True:
            with self._lock:
                if self._closed:
                    return
            self._dispatch()
            waitables = [self._wake_r] + [w.conn for w in self._workers] + [w.process.sentinel for w in self._workers]
            try:
                ready = connection.wait(waitables, timeout=self._next_deadline_s())
            except OSError:   # a pipe closed under us at shutdown
                continue
            if self._wake_r in ready:
                while self._wake_r.poll():
                    self._wake_r.recv_bytes()
            for worker in list(self._workers):
                if worker.conn in ready:
                    self._read(worker)
                if worker.process.sentinel in ready and not worker.process.is_alive():
                    self._replace(worker, WorkerLost(f"a {self.name} process died (exit code "
                                                     f"{worker.process.exitcode}; out of memory?)"))
            self._watchdog()

    def _dispatch(self) -> None:
        with self._dispatch_lock:
            self._dispatch_locked()

    def _dispatch_locked(self) -> None:
        for worker in self._workers:
            if worker.task is not None:
                continue
            task = self._next_task()
            if task is None:
                return
            task.last_heard = time.monotonic()
            worker.task = task
            try:
                worker.conn.send(("task", task.seq, task.fn, task.args))
            except (OSError, ValueError) as exc:   # the worker died: the sentinel says so next
                log.debug("could not hand a task to a worker: %s", exc)

    def _next_task(self) -> _Task | None:
        """The first queued task not cancelled meanwhile, marked running; None if there is none."""
        while True:
            with self._lock:
                task = heapq.heappop(self._queue) if self._queue else None
            if task is None or task.future.set_running_or_notify_cancel():
                return task

    def _read(self, worker: _Worker) -> None:
        try:
            while worker.conn.poll():
                message = worker.conn.recv()
                task = worker.task
                if task is None or message[1] != task.seq:
                    continue   # a late message of a task already given up
                task.last_heard = time.monotonic()
                if message[0] == "event":
                    if task.on_event is not None and message[2][0] != "started":
                        try:
                            task.on_event(message[2])
                        except Exception:
                            log.exception("the event handler of a %s task failed", self.name)
                    continue
                worker.task = None
                if message[0] == "done":
                    task.future.set_result(message[2])
                elif message[2] == "cancelled":
                    task.future.set_exception(TaskCancelled())
                else:
                    task.future.set_exception(TaskFailed(message[2], message[3]))
        except (EOFError, OSError):
            pass   # it died: its sentinel is ready too

    def _next_deadline_s(self) -> float | None:
        limits = [w.task.last_heard + w.task.quiet_limit_s - time.monotonic() for w in self._workers
                  if w.task is not None and w.task.quiet_limit_s is not None]
        return max(0.0, min(limits)) + 0.01 if limits else None

    def _watchdog(self) -> None:
        now = time.monotonic()
        for worker in list(self._workers):
            task = worker.task
            if task is not None and task.quiet_limit_s is not None and now - task.last_heard > task.quiet_limit_s:
                log.warning("%s: a task sent nothing for %.0f s, its limit: replacing its worker process",
                            self.name, now - task.last_heard)
                worker.process.kill()
                self._replace(worker, TimeLimitExceeded(f"the task sent nothing for {task.quiet_limit_s:g} s"))

    def _replace(self, worker: _Worker, why: Exception) -> None:
        with self._dispatch_lock:   # no task is handed to it once it is out of the list
            task, worker.task = worker.task, None
            self.replaced += 1
            with self._lock:
                closed = self._closed
            if not closed:
                self._workers[self._workers.index(worker)] = _Worker(self._ctx, self._initializer)
        worker.kill()
        if task is not None:
            _fail(task.future, why)


def _fail(future: Future, exc: BaseException) -> None:
    if not future.done():
        try:
            future.set_exception(exc)
        except Exception:   # InvalidStateError: it finished meanwhile
            pass

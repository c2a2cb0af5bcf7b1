"""The local executor: supervised worker processes on this machine (pool.WorkerPool).

Two pools: the job pool (`workers` processes: detections, analyses, simulations) and a small
interactive pool (previews and comparisons, which a user waits for, so they never queue behind
an analysis). Both have a watchdog: a detection that finishes no image for detect_time_limit_s,
or a preview that renders for longer than preview_time_limit_s, has its worker replaced, and
only that image fails, with the reason.
"""

from __future__ import annotations

import threading
from concurrent.futures import Future, wait

from ..analysis_task import detect_images, failed_detection
from ..channel import preload_task, progress_event
from ..outcome import check_detection, read_detections
from ..pool import PoolClosed, TaskFailed, TimeLimitExceeded, WorkerLost, WorkerPool
from .base import DETECT_HELP, Executor, RunningJob


class LocalJob(RunningJob):
    def __init__(self, pool: WorkerPool, future: Future, latest: list):
        self._pool, self._future, self._latest = pool, future, latest

    def wait(self, timeout_s):
        return bool(wait([self._future], timeout_s).done)

    def result(self):
        return self._future.result()

    def progress(self):
        return self._latest[0]

    def cancel(self):
        self._pool.cancel(self._future)


class LocalExecutor(Executor):
    kind = "local"
    interactive_waits = False   # a queue push and a pipe write: the event loop may call it

    def __init__(self, workers: int, interactive_workers: int = 1, detect_time_limit_s: float = 120.0,
                 preview_time_limit_s: float = 20.0, max_interactive_queued: int = 16):
        self.workers, self.max_jobs = workers, workers
        self.interactive_workers = interactive_workers
        self.detect_time_limit_s, self.preview_time_limit_s = detect_time_limit_s, preview_time_limit_s
        self.max_interactive_queued = max_interactive_queued
        self._pools: dict[str, WorkerPool] = {}
        self._lock = threading.Lock()
        self._stopping = False

    def _pool(self, which: str) -> WorkerPool:
        with self._lock:
            if self._stopping:
                raise PoolClosed("the job runner is shutting down")
            if which not in self._pools:
                self._pools[which] = (WorkerPool(self.workers, "job pool") if which == "jobs" else
                                      WorkerPool(self.interactive_workers, "preview pool",
                                                 max_queued=self.max_interactive_queued))
            return self._pools[which]

    def parallelism(self) -> int:
        return self.workers

    def detect(self, store, board_dict, images) -> Future:
        """Detections in chunks as given; a chunk whose worker the watchdog (or a crash) stopped
        keeps the images it had handed over, fails the one it was on, and goes on with the rest."""
        done: Future = Future()
        names = [name for _, _, name in images]
        paths = [str(store.files.path(file_name)) for _, file_name, _ in images]
        results: dict[int, dict] = {}

        def submit(indices: list[int]) -> None:
            got: dict[int, dict] = {}

            def on_event(event) -> None:
                if event[0] == "item" and isinstance(event[1], int) and 0 <= event[1] < len(indices):
                    got[indices[event[1]]] = event[2]

            items = [(names[i], paths[i], None) for i in indices]
            future = self._pool("jobs").submit(detect_images, board_dict, items, "read", on_event=on_event,
                                               quiet_limit_s=self.detect_time_limit_s)
            future.add_done_callback(lambda f: finished(f, indices, got))

        def finished(future: Future, indices: list[int], got: dict[int, dict]) -> None:
            try:
                try:
                    results.update(zip(indices, read_detections(future.result(), [names[i] for i in indices])))
                except (TimeLimitExceeded, WorkerLost) as exc:
                    results.update({i: check_detection(det, names[i]) for i, det in got.items()})
                    rest = [i for i in indices if i not in got]
                    results[rest[0]] = failed_detection(names[rest[0]], self._stopped_reason(exc))
                    if rest[1:]:
                        submit(rest[1:])
                        return
            except BaseException as exc:   # the pool stopped, a bad reply: the coordinator says which
                if not done.done():
                    done.set_exception(exc)
                return
            if len(results) == len(images) and not done.done():
                done.set_result([results[i] for i in range(len(images))])

        submit(list(range(len(images))))
        return done

    def _stopped_reason(self, exc: BaseException) -> str:
        if isinstance(exc, TimeLimitExceeded):
            return (f"its detection was stopped after {self.detect_time_limit_s:g} s: decoding or searching this "
                    f"image takes too long; {DETECT_HELP}")
        return f"the worker process died while detecting this image (out of memory?); {DETECT_HELP}"

    def start(self, fn, *args, name: str = "job") -> RunningJob:
        latest: list = [None]

        def on_event(event) -> None:
            checked = progress_event(event)
            if checked is not None:
                latest[0] = checked

        pool = self._pool("jobs")
        return LocalJob(pool, pool.submit(fn, *args, on_event=on_event), latest)

    def interactive(self, fn, *args, priority=0) -> Future:
        return self._pool("interactive").submit(fn, *args, priority=priority, quiet_limit_s=self.preview_time_limit_s)

    def image_for_worker(self, store, file_name):
        return str(store.files.path(file_name))

    def call(self, fn, *args):
        return self._pool("jobs").submit(fn, *args).result()

    def lost_work(self, exc, what):
        if isinstance(exc, PoolClosed):
            return f"the {what} was stopped ({exc}); re-run it"
        if isinstance(exc, WorkerLost):
            return f"a worker process died during the {what} (out of memory?); re-run it"
        if isinstance(exc, TaskFailed) and exc.kind == "crash":
            return None
        return None

    def killed_by_its_task(self, exc):
        return isinstance(exc, (WorkerLost, TimeLimitExceeded))

    def describe(self) -> dict:
        return {"kind": self.kind, "workers": self.workers, "scheduler": None, "message": None}

    def warm_up(self) -> None:
        for which, n in (("jobs", self.workers), ("interactive", self.interactive_workers)):
            pool = self._pool(which)
            for _ in range(n):
                pool.submit(preload_task)

    def shutdown(self) -> None:
        with self._lock:
            self._stopping = True
            pools, self._pools = list(self._pools.values()), {}
        for pool in pools:
            pool.shutdown()   # analyses are not resumable: running tasks are stopped, not waited for

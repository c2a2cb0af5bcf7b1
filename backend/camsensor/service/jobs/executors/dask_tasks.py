"""What a Dask worker runs for the DaskExecutor (dask_cluster.py): any task under `run_on_dask`.

The tasks are the local pool's own (analysis_task, simulation_task, preview_task, ...): they never
touch SQLite and return bytes. `run_on_dask` gives them a DaskChannel and returns an envelope of
plain data, {"ok": true, "value": <bytes>} or {"ok": false, "kind", "message"}, which the web
process reads with msgpack only (never pickle) and checks (outcome.py) before it stores anything.

- Progress goes to the scheduler as worker events on PROGRESS_TOPIC, which the web process
  subscribes to and checks (finite, in [0, 1], a short stage).
- A cancel is a `distributed.Event` the task checks at its progress points.
- The watchdog: a task with a time limit that is still running at the limit ends its worker
  process (os._exit); the worker's nanny starts a fresh one, so a hostile decode never holds a
  worker for longer.

Workers need camsensor installed (same version as the server): Dask pickles these functions
by reference.
"""

from __future__ import annotations

import logging
import os
import threading

from ..channel import Cancelled, Channel

PROGRESS_TOPIC = "camsensor-progress"
WATCHDOG_EXIT_CODE = 70
log = logging.getLogger("camsensor.jobs")


class DaskChannel(Channel):
    """Progress as worker events; `item` sends nothing (a task's result comes back whole); a cancel is
    the job's distributed.Event (asked at most every channel.PROGRESS_INTERVAL_S: it is a round trip)."""

    def __init__(self, job: dict):
        from distributed import Event, get_worker

        super().__init__()
        self._worker, self._key = get_worker(), job["key"]
        self._cancel = Event(job["cancel"]) if job.get("cancel") else None
        self.where = {"worker": self._worker.address}

    def cancelled(self) -> bool:
        return self._cancel is not None and self._cancel.is_set()

    def send(self, event: tuple) -> None:
        if event[0] == "progress":
            self._worker.log_event(PROGRESS_TOPIC, {"job": self._key, "stage": event[1], "progress": event[2]})


def _one_opencv_thread() -> None:
    """Each Dask worker thread runs one task: OpenCV's own threads on top would oversubscribe the cores
    (as in the local pool, pool.worker_init). Detections do not depend on it."""
    import cv2

    if cv2.getNumThreads() != 1:
        cv2.setNumThreads(1)


def _end_this_worker(seconds: float) -> None:
    log.error("a camsensor task ran for more than its %g s limit: ending this worker process (its nanny "
              "starts a fresh one)", seconds)
    os._exit(WATCHDOG_EXIT_CODE)


def run_on_dask(fn, job: dict, *args) -> dict:
    """fn(DaskChannel(job), *args) as an envelope of plain data (see the module doc)."""
    _one_opencv_thread()
    limit = job.get("time_limit_s")
    watchdog = threading.Timer(limit, _end_this_worker, (limit,)) if limit else None
    if watchdog is not None:
        watchdog.daemon = True
        watchdog.start()
    try:
        channel = DaskChannel(job)
        value = fn(channel, *args)
        if not isinstance(value, bytes):
            raise TypeError(f"{fn.__name__} returned {type(value).__name__}, not bytes")
        return {"ok": True, "value": value, "worker": channel.where["worker"]}
    except Cancelled:
        return {"ok": False, "kind": "cancelled", "message": ""}
    except ValueError as exc:
        return {"ok": False, "kind": "invalid", "message": str(exc)}
    except Exception as exc:   # a bug: said in words, as in the local pool
        log.exception("camsensor task %s crashed", fn.__name__)
        return {"ok": False, "kind": "crash", "message": f"{type(exc).__name__}: {exc}"}
    finally:
        if watchdog is not None:
            watchdog.cancel()


__all__ = ["PROGRESS_TOPIC", "DaskChannel", "run_on_dask"]

"""Previews of stored images for the dashboard, rendered in a worker and kept in the store's cache,
without ever holding a server thread while they wait.

An uncached preview renders on the executor's interactive pool (previews and comparisons only:
they never queue behind detections), thumbnails first, under the per-render time limit
(CAMSENSOR_PREVIEW_TIME_LIMIT_S, the pool's watchdog). Many requests for one preview share one
render (the table of renders in flight holds only those). The answers, for the API to map:

- PreviewBusy (503 with Retry-After): the pool has too many renders waiting, or this one did not
  come back in time; PreviewUnavailable (503): the cluster is gone;
- PreviewFailed (422): the image cannot be shown (damaged, or its render went over the time
  limit); remembered for a while, so a hostile image does not take a worker again at every ask;
- an OSError or sqlite3.Error from keeping it: the disk is full (the API answers 507).
"""

from __future__ import annotations

import asyncio
import logging
import time
from collections import OrderedDict

from starlette.concurrency import run_in_threadpool

from ..store import Store, repo
from ..store.previews import OverQuota
from .jobs import JobRunner
from .jobs.executors.base import ClusterUnavailable
from .jobs.outcome import BadOutcome, read_jpeg
from .jobs.pool import PoolClosed, PoolFull, TaskFailed, TimeLimitExceeded, WorkerLost
from .jobs.preview_task import render_preview

log = logging.getLogger("camsensor.previews")

# Dask and the local pool run lower numbers first: thumbnails before the big views
PRIORITY_BY_SIZE = {160: 0, 320: 1, 640: 2, 1280: 3, 0: 4}
RETRY_AFTER_S = 2
FAILED_KEPT_S = 600.0    # how long a preview that failed is answered from memory
FAILED_KEPT_MAX = 512    # ... for at most this many previews


class PreviewBusy(Exception):
    def __init__(self, message: str, retry_after_s: int = RETRY_AFTER_S):
        super().__init__(message)
        self.retry_after_s = retry_after_s


class PreviewUnavailable(Exception):
    """No worker can render it now (the Dask cluster is gone); the message says why."""


class PreviewFailed(ValueError):
    """The image cannot be shown; the message says why."""


class Previews:
    def __init__(self, store: Store, runner: JobRunner, quota_bytes: int | None, time_limit_s: float):
        self.store, self.runner, self.quota_bytes, self.time_limit_s = store, runner, quota_bytes, time_limit_s
        self._inflight: dict[str, asyncio.Future] = {}
        self._failed: OrderedDict[str, tuple[float, str]] = OrderedDict()
        self.renders = 0   # renders started (a test counts them against the requests)

    async def get(self, image_id: int, file_name: str, variant: str, size: int, corners_px: list | None) -> bytes:
        """The JPEG of one preview variant of an image: from the cache, or rendered now (see the module doc)."""
        cached = await run_in_threadpool(self._cached, image_id, variant)
        if cached is not None:
            return cached
        key = f"{image_id}:{variant}"
        failed = self._failed.get(key)
        if failed is not None and failed[0] > time.monotonic():
            raise PreviewFailed(failed[1])
        render = self._inflight.get(key)
        if render is None:
            render = asyncio.ensure_future(self._render_and_keep(image_id, file_name, variant, size, corners_px))
            self._inflight[key] = render
            render.add_done_callback(lambda _f: self._inflight.pop(key, None))
        try:
            # shield: one client going away does not stop the render the others wait for
            return await asyncio.wait_for(asyncio.shield(render), self._patience_s())
        except TimeoutError:
            raise PreviewBusy(f"the preview is still rendering after {self._patience_s():g} s; retry shortly") from None
        except PreviewFailed as exc:
            self._remember(key, str(exc))
            raise

    def _patience_s(self) -> float:
        """How long a request waits for a render: its time limit, plus as long again for its turn."""
        return 2 * self.time_limit_s + 5

    def _remember(self, key: str, message: str) -> None:
        self._failed[key] = (time.monotonic() + FAILED_KEPT_S, message)
        self._failed.move_to_end(key)
        while len(self._failed) > FAILED_KEPT_MAX:
            self._failed.popitem(last=False)

    def _cached(self, image_id: int, variant: str) -> bytes | None:
        with self.store.connect() as conn:
            return self.store.files.previews.get(conn, image_id, variant)

    async def _render_and_keep(self, image_id: int, file_name: str, variant: str, size: int,
                               corners_px: list | None) -> bytes:
        self.renders += 1
        try:
            source = await run_in_threadpool(self.runner.executor.image_for_worker, self.store, file_name)
        except OSError as exc:
            raise PreviewFailed(f"image {image_id} cannot be shown: cannot read the stored file "
                                f"({exc.strerror or exc})") from None
        try:   # in a thread: on Dask it may wait a moment for a worker, never on the event loop
            future = await run_in_threadpool(self.runner.interactive, render_preview, source, size, corners_px,
                                             priority=PRIORITY_BY_SIZE.get(size, 4))
        except PoolFull as exc:
            raise PreviewBusy(f"too many previews are being rendered ({exc}); retry shortly") from None
        except (ClusterUnavailable, PoolClosed, RuntimeError) as exc:
            raise PreviewUnavailable(f"no worker can render previews now: {exc}") from None
        try:
            data = read_jpeg(await asyncio.wrap_future(future))
        except TaskFailed as exc:
            if exc.kind != "invalid":
                log.error("preview of image %s crashed: %s", image_id, exc.message)
            raise PreviewFailed(f"image {image_id} cannot be shown: {exc.message}") from None
        except TimeLimitExceeded:
            raise PreviewFailed(f"image {image_id} cannot be shown: rendering it took longer than "
                                f"{self.time_limit_s:g} s (CAMSENSOR_PREVIEW_TIME_LIMIT_S); re-encode it (e.g. as "
                                "PNG or a baseline JPEG) or reduce it") from None
        except WorkerLost:
            raise PreviewFailed(f"image {image_id} cannot be shown: its worker process died rendering it (out of "
                                "memory?); re-encode it or reduce it") from None
        except BadOutcome as exc:
            raise PreviewFailed(f"image {image_id} cannot be shown: {exc}") from None
        except (ClusterUnavailable, PoolClosed, OSError) as exc:
            raise PreviewUnavailable(f"no worker can render previews now: {exc}") from None
        except Exception as exc:   # a Dask worker lost mid-render (KilledWorker, CancelledError ...)
            if self.runner.executor.killed_by_its_task(exc):
                raise PreviewFailed(f"image {image_id} cannot be shown: every worker that rendered it died doing it "
                                    f"(out of memory, or past {self.time_limit_s:g} s, CAMSENSOR_PREVIEW_TIME_LIMIT_S); "
                                    "re-encode it (e.g. as PNG or a baseline JPEG) or reduce it") from None
            lost = self.runner.executor.lost_work(exc, "preview")
            if lost is None:
                raise
            raise PreviewUnavailable(lost) from None
        await run_in_threadpool(self._keep, image_id, file_name, variant, data)
        return data

    def _keep(self, image_id: int, file_name: str, variant: str, data: bytes) -> None:
        with self.store.connect() as conn:
            try:
                self.store.files.previews.put(conn, image_id, file_name, variant, data, self.quota_bytes,
                                              repo.image_project_usage)
            except OverQuota:   # shown, not kept: the project is at its quota
                log.info("preview of image %s not kept: its project is at CAMSENSOR_PROJECT_QUOTA_MB", image_id)

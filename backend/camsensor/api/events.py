"""One poller for every open Server-Sent-Event stream (GET /api/analyses/{id}/events).

Each stream used to poll the database every 0.5 s through the thread pool: 200 streams were
400 queries a second, and other requests waited behind them (p95 1.1 s). Now one task reads
the states of all watched analyses in one query per tick and hands each stream the latest
status; the streams only wait. The number of streams is capped per client address and in
total (a 429 with the limit beyond), so a stuck tab or a script cannot take the server's
connections.
"""

from __future__ import annotations

import asyncio
import logging
from collections import Counter
from collections.abc import Callable

from starlette.concurrency import run_in_threadpool

POLL_S = 0.5
log = logging.getLogger("camsensor.api")


class TooManyStreams(Exception):
    """The message says which limit and what to do."""


class Watcher:
    """One open stream: the latest status of its analysis (None once it is gone)."""

    def __init__(self, analysis_id: int, client: str):
        self.analysis_id, self.client = analysis_id, client
        self.status: dict | None = None
        self.gone = False
        self.changed = asyncio.Event()

    def push(self, status: dict | None) -> None:
        if status is None:
            self.gone = True
        elif status != self.status:
            self.status = status
        else:
            return
        self.changed.set()

    async def next(self, timeout_s: float) -> bool:
        """Wait for a new status (True) or the timeout (False)."""
        try:
            await asyncio.wait_for(self.changed.wait(), timeout_s)
        except TimeoutError:
            return False
        self.changed.clear()
        return True


class EventHub:
    def __init__(self, read_many: Callable[[list[int]], dict[int, dict]], max_total: int, max_per_client: int,
                 poll_s: float = POLL_S):
        """`read_many(ids) -> {id: status}` (blocking; run in the thread pool), missing ids = deleted."""
        self.read_many, self.max_total, self.max_per_client, self.poll_s = read_many, max_total, max_per_client, poll_s
        self.watchers: set[Watcher] = set()
        self.per_client: Counter[str] = Counter()
        self.ticks = 0                       # polls done (a test counts them against the streams)
        self._task: asyncio.Task | None = None

    def open(self, analysis_id: int, client: str, first: dict) -> Watcher:
        if len(self.watchers) >= self.max_total:
            raise TooManyStreams(f"the server has {len(self.watchers)} open event streams, the limit is "
                                 f"{self.max_total} (CAMSENSOR_MAX_EVENT_STREAMS); poll GET /api/analyses/{analysis_id} "
                                 "instead, or retry later")
        if self.per_client[client] >= self.max_per_client:
            raise TooManyStreams(f"this client has {self.per_client[client]} open event streams, the limit is "
                                 f"{self.max_per_client} (CAMSENSOR_MAX_EVENT_STREAMS_PER_CLIENT); close other "
                                 "dashboard tabs, or poll GET /api/analyses/{id}")
        watcher = Watcher(analysis_id, client)
        watcher.status = first
        self.watchers.add(watcher)
        self.per_client[client] += 1
        if self._task is None or self._task.done():
            self._task = asyncio.get_running_loop().create_task(self._run())
        return watcher

    def close(self, watcher: Watcher) -> None:
        if watcher in self.watchers:
            self.watchers.discard(watcher)
            self.per_client[watcher.client] -= 1
            if self.per_client[watcher.client] <= 0:
                del self.per_client[watcher.client]

    async def tick(self) -> None:
        ids = sorted({w.analysis_id for w in self.watchers})
        if not ids:
            return
        statuses = await run_in_threadpool(self.read_many, ids)
        self.ticks += 1
        for w in list(self.watchers):
            w.push(statuses.get(w.analysis_id))

    async def _run(self) -> None:
        while self.watchers:       # ends with the last stream; the next open starts it again
            await asyncio.sleep(self.poll_s)
            try:
                await self.tick()
            except Exception as exc:   # a locked or full database: the streams wait for the next tick
                log.warning("event streams: cannot read analysis states (%s); retrying", exc)

    async def stop(self) -> None:
        if self._task is not None:
            self._task.cancel()
            try:
                await self._task
            except (asyncio.CancelledError, Exception):
                pass

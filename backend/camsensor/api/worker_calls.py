"""A short task a user waits for (a comparison, a camera check), run in a worker off the request
path: its JSON document, or the HTTP answer that says why not.

The request awaits the worker's future without holding a thread; when no worker is free (the
interactive pool's queue is full) or the task ran past the interactive time limit
(CAMSENSOR_PREVIEW_TIME_LIMIT_S, shared with previews), the answer is a 503 with Retry-After; a
task that refuses its input (a ValueError in it) is a 409 in its own words."""

from __future__ import annotations

import asyncio

from fastapi import HTTPException
from starlette.concurrency import run_in_threadpool

from ..service.jobs.executors.base import ClusterUnavailable
from ..service.jobs.outcome import BadOutcome, read_document
from ..service.jobs.pool import PoolClosed, PoolFull, TaskFailed, TimeLimitExceeded, WorkerLost
from ..store import Conflict
from .bodies import Error

BUSY_RESPONSE = {503: {"model": Error, "description": "no worker free now: retry after Retry-After seconds"}}


async def in_worker(runner, fn, *args, what: str, refused: str, priority: int = 1) -> dict:
    """fn(channel, *args) -> JSON bytes on the runner's interactive pool, parsed (outcome.read_document).
    `what` names the work in messages ("comparison"); `refused` opens the 409 when the task says
    its input cannot be used (e.g. "cannot compare analyses 1 and 2")."""
    try:
        future = await run_in_threadpool(runner.interactive, fn, *args, priority=priority)
        return read_document(await asyncio.wrap_future(future), what)
    except TaskFailed as exc:
        if exc.kind != "invalid":
            raise HTTPException(500, f"the {what} crashed ({exc.message})") from None
        raise Conflict(f"{refused}: {exc.message}") from None
    except PoolFull as exc:
        raise HTTPException(503, f"no worker is free for the {what} now ({exc}); retry shortly",
                            headers={"Retry-After": "5"}) from None
    except TimeLimitExceeded as exc:   # a busy machine, or more work than the limit allows
        raise HTTPException(503, f"the {what} was stopped at its time limit ({exc}; CAMSENSOR_PREVIEW_TIME_LIMIT_S); "
                            "retry when the server is less busy, or raise the limit", headers={"Retry-After": "5"}) from None
    except (ClusterUnavailable, PoolClosed, WorkerLost, BadOutcome) as exc:
        raise HTTPException(503, f"the {what} could not run: {exc}", headers={"Retry-After": "10"}) from None
    except Exception as exc:   # a Dask worker lost mid-task (KilledWorker, a lost scheduler)
        lost = runner.executor.lost_work(exc, what)
        if lost is None:
            raise
        raise HTTPException(503, lost, headers={"Retry-After": "10"}) from None

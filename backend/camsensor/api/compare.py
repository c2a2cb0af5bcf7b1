"""/api/compare?a=ID&b=ID: two analyses' noise models compared with the photo as the unit.

Photos both analyses used (the same content, whatever their names) are resampled together (a
paired bootstrap), so re-analysing the same photos does not look like a difference; core/compare.py
has the method. The resamples run in a worker (service/jobs/compare_task.py), never here."""

from __future__ import annotations

import asyncio

from fastapi import APIRouter, HTTPException, Query
from fastapi.responses import Response
from starlette.concurrency import run_in_threadpool

from ..service.jobs.compare_task import comparable, compare
from ..service.jobs.executors.base import ClusterUnavailable
from ..service.jobs.outcome import BadOutcome, read_document
from ..service.jobs.pool import PoolClosed, PoolFull, TaskFailed, TimeLimitExceeded, WorkerLost
from ..store import Conflict, repo
from . import result_cache
from .deps import RunnerDep, StoreDep
from .errors import RESPONSES
from .bodies import Error

router = APIRouter(prefix="/api", tags=["results"], responses=RESPONSES)


def _inputs(store, analysis_id: int) -> tuple[dict, dict]:
    """The comparable part of an analysis' result, and its images' photo hashes by name."""
    with store.connect() as conn:
        doc = result_cache.load(conn, store.db_path, analysis_id)
        images = repo.analysis_inputs(conn, analysis_id)["images"]
        known = repo.image_hashes(conn, [img["image_id"] for img in images if "sha256" not in img])
    photos = {img["name"]: img.get("sha256") or known.get(img["image_id"]) for img in images}
    return comparable(doc), {name: sha for name, sha in photos.items() if sha}


@router.get("/compare", responses={503: {"model": Error, "description": "no worker free now: retry after "
                                                                         "Retry-After seconds"}})
async def compare_results(store: StoreDep, runner: RunnerDep, a: int = Query(description="the first analysis id"),
                          b: int = Query(description="the second analysis id")):
    """Shared photos (names, count), and per range group and range-model parameter: both values,
    their difference with its bootstrap sd and 95% interval, and delta/sd. 409 if either analysis
    has no result, or its result predates the per-image sums (re-run it)."""
    (doc_a, photo_a), (doc_b, photo_b) = [await run_in_threadpool(_inputs, store, i) for i in (a, b)]
    try:
        future = await run_in_threadpool(runner.interactive, compare, doc_a, doc_b, photo_a, photo_b, priority=1)
        out = read_document(await asyncio.wrap_future(future), "comparison")
    except TaskFailed as exc:   # e.g. a result stored before per-image sums existed
        if exc.kind != "invalid":
            raise HTTPException(500, f"the comparison crashed ({exc.message})") from None
        raise Conflict(f"cannot compare analyses {a} and {b}: {exc.message}") from None
    except (PoolFull, TimeLimitExceeded) as exc:
        raise HTTPException(503, f"no worker is free for the comparison now ({exc}); retry shortly",
                            headers={"Retry-After": "5"}) from None
    except (ClusterUnavailable, PoolClosed, WorkerLost, BadOutcome) as exc:
        raise HTTPException(503, f"the comparison could not run: {exc}", headers={"Retry-After": "10"}) from None
    except Exception as exc:   # a Dask worker lost mid-task (KilledWorker, a lost scheduler)
        lost = runner.executor.lost_work(exc, "comparison")
        if lost is None:
            raise
        raise HTTPException(503, lost, headers={"Retry-After": "10"}) from None
    return Response(result_cache.dumps(out), media_type="application/json")

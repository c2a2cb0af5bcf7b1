"""/api/compare?a=ID&b=ID: two analyses' noise models compared with the photo as the unit.

Photos both analyses used (the same content, whatever their names) are resampled together (a
paired bootstrap), so re-analysing the same photos does not look like a difference; core/compare.py
has the method. The resamples run in a worker (service/jobs/compare_task.py), never here."""

from __future__ import annotations

from fastapi import APIRouter, Query
from fastapi.responses import Response
from starlette.concurrency import run_in_threadpool

from ..service.jobs.compare_task import comparable, compare
from ..store import repo
from . import result_cache
from .deps import RunnerDep, StoreDep
from .errors import RESPONSES
from .worker_calls import BUSY_RESPONSE, in_worker

router = APIRouter(prefix="/api", tags=["results"], responses=RESPONSES)


def _inputs(store, analysis_id: int) -> tuple[dict, dict]:
    """The comparable part of an analysis' result, and its images' photo hashes by name."""
    with store.connect() as conn:
        doc = result_cache.load(conn, store.db_path, analysis_id)
        images = repo.analysis_inputs(conn, analysis_id)["images"]
        known = repo.image_hashes(conn, [img["image_id"] for img in images if "sha256" not in img])
    photos = {img["name"]: img.get("sha256") or known.get(img["image_id"]) for img in images}
    return comparable(doc), {name: sha for name, sha in photos.items() if sha}


@router.get("/compare", responses=BUSY_RESPONSE)
async def compare_results(store: StoreDep, runner: RunnerDep, a: int = Query(description="the first analysis id"),
                          b: int = Query(description="the second analysis id")):
    """Shared photos (names, count), and per range group and range-model parameter: both values,
    their difference with its bootstrap sd and 95% interval, and delta/sd. 409 if either analysis
    has no result, or its result predates the per-image sums (re-run it)."""
    (doc_a, photo_a), (doc_b, photo_b) = [await run_in_threadpool(_inputs, store, i) for i in (a, b)]
    out = await in_worker(runner, compare, doc_a, doc_b, photo_a, photo_b, what="comparison",
                          refused=f"cannot compare analyses {a} and {b}")   # e.g. a result from before per-image sums
    return Response(result_cache.dumps(out), media_type="application/json")

"""/api/projects/{id}/analyses and /api/analyses/{id}: start, watch (poll or SSE), cancel, re-run."""

from __future__ import annotations

import json

from fastapi import APIRouter, HTTPException, Request
from fastapi.responses import StreamingResponse
from starlette.concurrency import run_in_threadpool

from ..store import repo
from .deps import Conn, RunnerDep, StoreDep
from .errors import RESPONSES
from .events import EventHub, TooManyStreams
from .bodies import Analysis, AnalysisCreate, Error

router = APIRouter(prefix="/api", tags=["analyses"], responses=RESPONSES)

KEEPALIVE_S = 15.0


@router.post("/projects/{project_id}/analyses", status_code=202, response_model=Analysis)
def create_analysis(project_id: int, body: AnalysisCreate, conn: Conn, runner: RunnerDep):
    """Queue an analysis of the project's images as they are now (excluded images stay out).
    Poll GET /api/analyses/{id} or follow /api/analyses/{id}/events until it ends."""
    analysis = repo.create_analysis(conn, project_id, body.options(), body.session_ids)
    runner.submit(analysis["id"])
    return analysis


@router.get("/projects/{project_id}/analyses", response_model=list[Analysis])
def list_analyses(project_id: int, conn: Conn):
    """Newest first."""
    return repo.list_analyses(conn, project_id)


@router.get("/analyses/{analysis_id}", response_model=Analysis)
def get_analysis(analysis_id: int, conn: Conn):
    return repo.get_analysis(conn, analysis_id)


@router.post("/analyses/{analysis_id}/cancel", response_model=Analysis)
def cancel_analysis(analysis_id: int, conn: Conn, runner: RunnerDep):
    """Cancel a queued or running analysis: its row says so at once, and its task stops at its next
    progress point. 409 if it has already ended."""
    analysis = repo.cancel_analysis(conn, analysis_id)
    runner.cancel("analysis", analysis_id)
    return analysis


@router.post("/analyses/{analysis_id}/rerun", status_code=202, response_model=Analysis)
def rerun_analysis(analysis_id: int, conn: Conn, runner: RunnerDep):
    """A new analysis with the same options and sessions, on the images and exclusions as they are now.
    Cached corner detections are reused."""
    old = repo.get_analysis(conn, analysis_id)
    analysis = repo.create_analysis(conn, old["project_id"], old["options"], old["session_ids"],
                                    rerun_of=analysis_id)
    runner.submit(analysis["id"])
    return analysis


@router.get("/analyses/{analysis_id}/events", response_class=StreamingResponse,
            responses={200: {"content": {"text/event-stream": {}},
                             "description": "`data: <Analysis JSON>` on every change; ends when the job ends"},
                       429: {"model": Error, "description": "too many open event streams (per client or in total)"}})
async def analysis_events(analysis_id: int, request: Request, store: StoreDep):
    """Server-Sent Events: the analysis status (same JSON as GET /api/analyses/{id}) whenever it changes.
    All streams share one poller (api/events.py); their number is capped per client and in total."""
    def read():
        with store.connect() as conn:
            return repo.get_analysis(conn, analysis_id)

    first = await run_in_threadpool(read)   # 404 before the stream starts
    hub: EventHub = request.app.state.events
    client = request.client.host if request.client else "unknown"
    try:
        watcher = hub.open(analysis_id, client, first) if first["state"] not in repo.TERMINAL_STATES else None
    except TooManyStreams as exc:
        raise HTTPException(429, str(exc), headers={"Retry-After": "5"}) from None

    async def stream():
        try:
            yield f"event: progress\ndata: {json.dumps(first)}\n\n"
            while watcher is not None:
                if not await watcher.next(KEEPALIVE_S):
                    yield ": keep-alive\n\n"
                    continue
                if watcher.gone:          # deleted meanwhile
                    return
                yield f"event: progress\ndata: {json.dumps(watcher.status)}\n\n"
                if watcher.status["state"] in repo.TERMINAL_STATES:
                    return
        finally:                           # the end, a disconnect (cancellation) or an error: free the slot
            if watcher is not None:
                hub.close(watcher)

    return StreamingResponse(stream(), media_type="text/event-stream",
                             headers={"Cache-Control": "no-cache", "X-Accel-Buffering": "no"})

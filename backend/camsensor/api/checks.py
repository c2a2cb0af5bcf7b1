"""/api/analyses/{id}/check?session=ID: a session's photos judged against an analysis' sensor model
("Check a camera": the fresh photos of a deployed camera, core/health_check.py has the method).

This route only reads and validates: the check recalibrates the intrinsics from the photos, which
runs in a worker (service/jobs/check_task.py), never here."""

from __future__ import annotations

from fastapi import APIRouter, Query
from fastapi.responses import Response
from starlette.concurrency import run_in_threadpool

from ..core.board import BoardSpec
from ..service.jobs.check_task import check as check_task
from ..store import Conflict, repo
from . import result_cache
from .deps import RunnerDep, StoreDep
from .errors import RESPONSES
from .worker_calls import BUSY_RESPONSE, in_worker

router = APIRouter(prefix="/api/analyses", tags=["results"], responses=RESPONSES)


def _inputs(store, analysis_id: int, session_id: int) -> tuple[dict, dict, dict, list[dict]]:
    """The analysis' sensor model, the session, its board and its photos' cached detections (with
    their names); 409 when the session has no photos or some are still being detected."""
    with store.connect() as conn:
        model = result_cache.load(conn, store.db_path, analysis_id)["sensor_model"]
        session = repo.get_session(conn, session_id)
        board = BoardSpec.from_dict(session["board"])
        images = repo.list_images(conn, session_id)
        if not images:
            raise Conflict(f"session {session['label']} has no photos to check; upload some first")
        cached = repo.cached_detections(conn, [img["id"] for img in images], repo.board_key(board))
    waiting = [img["name"] for img in images if img["id"] not in cached]
    if waiting:
        raise Conflict(f"{len(waiting)} of {len(images)} photos of session {session['label']} are still being "
                       f"detected ({', '.join(waiting[:3])}{' ...' if len(waiting) > 3 else ''}); try again in a moment")
    return model, session, board.to_dict(), [{**cached[img["id"]], "name": img["name"]} for img in images]


@router.get("/{analysis_id}/check", responses=BUSY_RESPONSE)
async def check(analysis_id: int, store: StoreDep, runner: RunnerDep,
                session: int = Query(description="the session whose photos are checked against this analysis' model")):
    """The check document: "verdict", "reasons", "next_step", "held_out" (coverage and mean NIS of the
    session's corners under the model's R, per-image chi2), "drift" (the intrinsics recalibrated from
    the session, chi2 against the model's covariance), "images". 409 while the session's photos are
    still being detected, or when none of them is usable; 503 with Retry-After when no worker is free."""
    model, session_row, board, detections = await run_in_threadpool(_inputs, store, analysis_id, session)
    out = await in_worker(runner, check_task, model, board, detections, what="check",
                          refused=f"cannot check session {session_row['label']} against analysis {analysis_id}")
    out["analysis_id"], out["session"] = analysis_id, {"id": session, "label": session_row["label"]}
    return Response(result_cache.dumps(out), media_type="application/json")

"""/api/analyses/{id}/check?session=ID: a session's photos judged against an analysis' sensor model
("Check a camera": the fresh photos of a deployed camera, core/health_check.py has the method)."""

from __future__ import annotations

from fastapi import APIRouter, Query
from fastapi.responses import Response

from ..core.board import BoardSpec
from ..store import Conflict, repo
from . import result_cache
from .deps import Conn, StoreDep
from .errors import RESPONSES

router = APIRouter(prefix="/api/analyses", tags=["results"], responses=RESPONSES)


@router.get("/{analysis_id}/check")
def check(analysis_id: int, conn: Conn, store: StoreDep,
          session: int = Query(description="the session whose photos are checked against this analysis' model")):
    """The check document: "verdict", "reasons", "next_step", "held_out" (coverage and mean NIS of the
    session's corners under the model's R, per-image chi2), "drift" (the intrinsics recalibrated from
    the session, chi2 against the model's covariance), "images". 409 while the session's photos are
    still being detected, or when none of them is usable."""
    from ..core.detection import Detection
    from ..core.health_check import check_camera

    model = result_cache.load(conn, store.db_path, analysis_id)["sensor_model"]
    session_row = repo.get_session(conn, session)
    board = BoardSpec.from_dict(session_row["board"])
    images = repo.list_images(conn, session)
    if not images:
        raise Conflict(f"session {session_row['label']} has no photos to check; upload some first")
    cached = repo.cached_detections(conn, [img["id"] for img in images], repo.board_key(board))
    waiting = [img["name"] for img in images if img["id"] not in cached]
    if waiting:
        raise Conflict(f"{len(waiting)} of {len(images)} photos of session {session_row['label']} are still being "
                       f"detected ({', '.join(waiting[:3])}{' ...' if len(waiting) > 3 else ''}); try again in a moment")
    detections = []
    for img in images:
        det = Detection.from_dict(cached[img["id"]])
        det.name = img["name"]
        detections.append(det)
    try:
        out = check_camera(model, board, detections)
    except ValueError as exc:
        raise Conflict(f"cannot check session {session_row['label']} against analysis {analysis_id}: {exc}") from None
    out["analysis_id"], out["session"] = analysis_id, {"id": session, "label": session_row["label"]}
    return Response(result_cache.dumps(out), media_type="application/json")

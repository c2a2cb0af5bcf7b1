"""Coverage, measured distances, range-tag suggestions, splitting an untagged session, duplicate
photos across sessions and a rendered project's known truth:
/api/projects/{id}/coverage, /api/sessions/{id}/coverage, /api/sessions/{id}/split,
/api/projects/{id}/duplicates, /api/projects/{id}/truth."""

from __future__ import annotations

from fastapi import APIRouter

from ..core.coverage import band_cm, coverage_report, split_by_edges
from ..store import InvalidInput, organize, repo
from .bodies import SplitBody, check_session_label
from .deps import Conn
from .errors import RESPONSES

router = APIRouter(prefix="/api", tags=["coverage"], responses=RESPONSES)


def _report(conn, project_id: int, session_id: int | None = None) -> dict:
    items = organize.project_detections(conn, project_id, session_id)
    return coverage_report(items, organize.latest_camera(conn, project_id))


@router.get("/projects/{project_id}/coverage")
def project_coverage(project_id: int, conn: Conn):
    """Per session: ROS-style X / Y / size / skew bars (0..1), an occupancy grid of corner positions over
    the imager, suggestions in words, each image's measured distance and the distance clusters."""
    repo.get_project(conn, project_id)
    return _report(conn, project_id)


@router.get("/sessions/{session_id}/coverage")
def session_coverage(session_id: int, conn: Conn):
    """The coverage of one session (as /projects/{id}/coverage) with its images' measured distances."""
    session = repo.get_session(conn, session_id)
    report = _report(conn, session["project_id"], session_id)
    return {"distance_basis": report["distance_basis"], **(report["sessions"][0] if report["sessions"] else {})}


@router.post("/sessions/{session_id}/split", status_code=201)
def split_session(session_id: int, body: SplitBody, conn: Conn):
    """Split an untagged session into range-tagged sessions by each image's measured distance (with
    the latest calibration's camera, distortion included, when the project has one). Images without
    a distance (no board found, detection pending) stay in the session. Answers the new sessions,
    how many images stayed and the distance basis used."""
    session = repo.get_session(conn, session_id)
    organize.check_untagged(session)
    report = _report(conn, session["project_id"], session_id)
    rows = [r for s in report["sessions"] for r in s["images"] if r["distance_m"] is not None]
    if not rows:
        raise InvalidInput("no image of this session has a measured distance yet: "
                           + report["distance_basis"]["text"])
    dist = [r["distance_m"] for r in rows]
    if body.edges_cm is not None:
        if not body.edges_cm or any(not (e > 0) for e in body.edges_cm):
            raise InvalidInput("the distances to split at must be one or more positive numbers of cm, e.g. 90, 120")
        groups = split_by_edges(dist, [e / 100 for e in body.edges_cm])
    else:
        groups = next(s["clusters"] for s in report["sessions"])
        groups = [{"lo_m": g["lo_m"], "hi_m": g["hi_m"],
                   "indices": [i for i, r in enumerate(rows) if r["image_id"] in set(g["image_ids"])]} for g in groups]
    prefix = body.label_prefix or session["label"]
    planned = []
    for g in groups:
        lo, hi = band_cm(g["lo_m"], g["hi_m"])
        label = f"{prefix} {lo:g}-{hi:g}cm"
        try:   # the rule of every label, also for a prefix taken from a label stored before it
            check_session_label(label)
        except ValueError as exc:
            raise InvalidInput(f"label {label!r}: {exc}") from None
        planned.append({"label": label, "range_cm": [lo, hi],
                        "image_ids": [rows[i]["image_id"] for i in g["indices"]]})
    return {"sessions": organize.split_session(conn, session_id, planned), "kept": len(report["sessions"][0]["images"])
            - sum(len(p["image_ids"]) for p in planned), "distance_basis": report["distance_basis"]}


@router.get("/projects/{project_id}/duplicates")
def duplicates(project_id: int, conn: Conn):
    """Photos stored in more than one session: {image id: [copies]}; `counts` marks the copy the next
    analysis uses (exclude it to make another copy count)."""
    repo.get_project(conn, project_id)
    return {str(k): v for k, v in organize.duplicate_copies(conn, project_id).items()}


@router.get("/projects/{project_id}/truth")
def truth(project_id: int, conn: Conn):
    """The known truth of a rendered project (the demo), or {"truth": null}."""
    repo.get_project(conn, project_id)
    return {"truth": organize.project_truth(conn, project_id)}

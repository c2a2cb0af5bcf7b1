"""/api/projects/{id}/sessions and /api/sessions/{id}"""

from __future__ import annotations

from fastapi import APIRouter, Response

from ..store import repo
from .deps import Conn, StoreDep
from .errors import RESPONSES
from .bodies import Session, SessionCreate, SessionPatch

router = APIRouter(prefix="/api", tags=["sessions"], responses=RESPONSES)


@router.post("/projects/{project_id}/sessions", status_code=201, response_model=Session)
def create_session(project_id: int, body: SessionCreate, conn: Conn):
    """A range-tagged image session: range_cm [lo, hi] (or null) and the board it shows."""
    return repo.create_session(conn, project_id, body.label, body.range_cm, body.board)


@router.get("/projects/{project_id}/sessions", response_model=list[Session])
def list_sessions(project_id: int, conn: Conn):
    return repo.list_sessions(conn, project_id)


@router.get("/sessions/{session_id}", response_model=Session)
def get_session(session_id: int, conn: Conn):
    return repo.get_session(conn, session_id)


@router.patch("/sessions/{session_id}", response_model=Session)
def update_session(session_id: int, body: SessionPatch, conn: Conn):
    return repo.update_session(conn, session_id, {k: getattr(body, k) for k in body.model_fields_set})


@router.delete("/sessions/{session_id}", status_code=204)
def delete_session(session_id: int, conn: Conn, store: StoreDep):
    repo.delete_session(conn, store.files, session_id)
    return Response(status_code=204)

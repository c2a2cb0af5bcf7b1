"""/api/projects"""

from __future__ import annotations

from fastapi import APIRouter, Response

from ..store import repo
from .deps import Conn, StoreDep
from .errors import RESPONSES
from .bodies import Project, ProjectCreate, ProjectPatch

router = APIRouter(prefix="/api/projects", tags=["projects"], responses=RESPONSES)


@router.post("", status_code=201, response_model=Project)
def create_project(body: ProjectCreate, conn: Conn):
    return repo.create_project(conn, body.name, body.notes)


@router.get("", response_model=list[Project])
def list_projects(conn: Conn):
    return repo.list_projects(conn)


@router.get("/{project_id}", response_model=Project)
def get_project(project_id: int, conn: Conn):
    return repo.get_project(conn, project_id)


@router.patch("/{project_id}", response_model=Project)
def update_project(project_id: int, body: ProjectPatch, conn: Conn):
    return repo.update_project(conn, project_id, body.model_dump(exclude_unset=True))


@router.delete("/{project_id}", status_code=204)
def delete_project(project_id: int, conn: Conn, store: StoreDep):
    """Deletes the project with its sessions, images (files too) and analyses."""
    repo.delete_project(conn, store.files, project_id)
    return Response(status_code=204)

"""/api/health: liveness plus a real database round trip (for the container healthcheck)."""

from __future__ import annotations

import sqlite3

from fastapi import APIRouter
from fastapi.responses import JSONResponse

from .. import __version__
from .deps import StoreDep
from .schemas import Health

router = APIRouter(prefix="/api", tags=["health"])


@router.get("/health", response_model=Health, responses={503: {"model": Health}})
def health(store: StoreDep):
    try:
        with store.connect() as conn:
            conn.execute("SELECT version FROM schema_version").fetchone()
        return {"status": "ok", "version": __version__, "db": "ok"}
    except (sqlite3.Error, OSError) as exc:
        return JSONResponse({"status": "error", "version": __version__, "db": str(exc)}, status_code=503)

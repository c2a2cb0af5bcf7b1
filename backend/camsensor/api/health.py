"""/api/health: liveness plus a real database round trip (for the container healthcheck), and
where jobs run (the executor: local pool or Dask cluster, and how many workers it has now)."""

from __future__ import annotations

import sqlite3

from fastapi import APIRouter
from fastapi.responses import JSONResponse

from .. import __version__
from .deps import RunnerDep, StoreDep
from .bodies import Health

router = APIRouter(prefix="/api", tags=["health"])


@router.get("/health", response_model=Health, responses={503: {"model": Health}})
def health(store: StoreDep, runner: RunnerDep):
    # A cluster without workers is not a failed health check: the server still serves, and jobs say why.
    executor = runner.executor.describe()
    try:
        with store.connect() as conn:
            conn.execute("SELECT version FROM schema_version").fetchone()
        return {"status": "ok", "version": __version__, "db": "ok", "executor": executor}
    except (sqlite3.Error, OSError) as exc:
        return JSONResponse({"status": "error", "version": __version__, "db": str(exc), "executor": executor},
                            status_code=503)

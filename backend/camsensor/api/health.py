"""/api/health: liveness plus a real database round trip (for the container healthcheck), and how many
workers the executor has; /api/executor: where jobs run, with the Dask scheduler's address.

/api/health answers without the API token (a healthcheck has none), so it never names the
scheduler: that address is behind the token, on /api/executor. Neither waits on the cluster:
the executor's description is kept up to date in the background (executors/dask_cluster.py).
"""

from __future__ import annotations

import sqlite3

from fastapi import APIRouter, Request
from fastapi.responses import JSONResponse

from .._version import __version__
from .deps import RunnerDep, StoreDep
from .bodies import ExecutorHealth, Health

router = APIRouter(prefix="/api", tags=["health"])


def public(executor: dict) -> dict:
    """The executor's description without the scheduler's address (in the field and in the message)."""
    address, message = executor.get("scheduler"), executor.get("message")
    if address and message:
        message = message.replace(address, "(its address: GET /api/executor)")
    return {**executor, "scheduler": None, "message": message}


@router.get("/health", response_model=Health, responses={503: {"model": Health}})
def health(request: Request, store: StoreDep, runner: RunnerDep):
    # A cluster without workers is not a failed health check: the server still serves, and jobs say why.
    executor = public(runner.executor.describe())
    try:
        with store.connect() as conn:
            conn.execute("SELECT version FROM schema_version").fetchone()
        seeding = getattr(request.app.state, "demo_seeding", None)   # the thread, while it renders the demo
        return {"status": "ok", "version": __version__, "db": "ok", "executor": executor,
                "demo_creating": bool(seeding and seeding.is_alive())}
    except (sqlite3.Error, OSError) as exc:
        return JSONResponse({"status": "error", "version": __version__, "db": str(exc), "executor": executor},
                            status_code=503)


@router.get("/executor", response_model=ExecutorHealth)
def executor(runner: RunnerDep):
    """Where jobs run: kind (local or dask), workers now, the scheduler's address, and why there are
    no workers when there are none."""
    return runner.executor.describe()

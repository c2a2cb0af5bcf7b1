"""The life of a worker job's row, the same for analyses and simulations:
queued -> running -> succeeded | failed | interrupted | cancelled.

Every change happens in one transaction and only from a state that allows it, so a job
cancelled meanwhile never gets a result, and a result is never half-written.
"""

from __future__ import annotations

import json
import math

from .db import transaction, utc_now
from .errors import Conflict

TERMINAL_STATES = ("succeeded", "failed", "interrupted", "cancelled")
MAX_STAGE_CHARS = 120   # a stage is a short phrase; every poll of the job carries it

# kind -> (jobs table, results table, its key column); fixed names, never user input
_TABLES = {"analysis": ("analyses", "analysis_results", "analysis_id"),
           "simulation": ("simulations", "simulation_results", "simulation_id")}


def start(conn, kind: str, job_id: int) -> bool:
    """queued -> running; False if it is no longer queued (cancelled, deleted)."""
    with transaction(conn):
        cur = conn.execute(f"UPDATE {_TABLES[kind][0]} SET state = 'running', stage = 'starting', started_utc = ? "
                           "WHERE id = ? AND state = 'queued'", (utc_now(), job_id))
    return cur.rowcount == 1


def set_progress(conn, kind: str, job_id: int, stage: str, progress: float) -> bool:
    """Record progress of a running job (the stage cut to MAX_STAGE_CHARS, the progress clamped to
    [0, 1]; a progress that is not a finite number leaves the last one); False if the job is no
    longer running (e.g. cancelled)."""
    table = _TABLES[kind][0]
    fraction = float(progress)
    with transaction(conn):
        if math.isfinite(fraction):
            cur = conn.execute(f"UPDATE {table} SET stage = ?, progress = ? WHERE id = ? AND state = 'running'",
                               (str(stage)[:MAX_STAGE_CHARS], min(max(fraction, 0.0), 1.0), job_id))
        else:
            cur = conn.execute(f"UPDATE {table} SET stage = ? WHERE id = ? AND state = 'running'",
                               (str(stage)[:MAX_STAGE_CHARS], job_id))
    return cur.rowcount == 1


def is_running(conn, kind: str, job_id: int) -> bool:
    row = conn.execute(f"SELECT state FROM {_TABLES[kind][0]} WHERE id = ?", (job_id,)).fetchone()
    return row is not None and row[0] == "running"


def finish(conn, kind: str, job_id: int, result: dict, message: str = "") -> bool:
    """Store the result and mark the job succeeded in one transaction, if it is still running."""
    table, results, key = _TABLES[kind]
    with transaction(conn):
        if not is_running(conn, kind, job_id):
            return False   # cancelled or deleted meanwhile: the result is dropped
        conn.execute(f"INSERT OR REPLACE INTO {results} ({key}, result_json) VALUES (?, ?)",
                     (job_id, json.dumps(result, allow_nan=False)))
        conn.execute(f"UPDATE {table} SET state = 'succeeded', progress = 1, stage = 'done', message = ?, "
                     "finished_utc = ? WHERE id = ?", (message, utc_now(), job_id))
    return True


def end(conn, kind: str, job_id: int, state: str, message: str) -> bool:
    """Move an unfinished job to failed / interrupted / cancelled with its reason."""
    assert state in ("failed", "interrupted", "cancelled")
    with transaction(conn):
        cur = conn.execute(f"UPDATE {_TABLES[kind][0]} SET state = ?, message = ?, finished_utc = ? "
                           "WHERE id = ? AND state IN ('queued', 'running')", (state, message, utc_now(), job_id))
    return cur.rowcount == 1


def cancel(conn, kind: str, job_id: int, state: str) -> None:
    """Cancel a job whose current state is `state`; Conflict (409) if it has already ended."""
    if state in TERMINAL_STATES:
        raise Conflict(f"{kind} {job_id} has already ended ({state}); nothing to cancel")
    end(conn, kind, job_id, "cancelled", "cancelled by the user")


def check_has_result(kind: str, job_id: int, row) -> None:
    """Conflict (409) with the reason unless the job (its row) has succeeded."""
    if row["state"] != "succeeded":
        why = {"queued": "it is queued", "running": f"it is still running ({row['progress']:.0%}, {row['stage']})",
               "failed": f"it failed: {row['message']}", "interrupted": f"it was interrupted: {row['message']}",
               "cancelled": "it was cancelled"}[row["state"]]
        raise Conflict(f"{kind} {job_id} has no result: {why}")


def interrupt_unfinished(conn, kind: str, reason: str) -> list[int]:
    """On startup (and shutdown): jobs left queued or running can never finish; say so."""
    table = _TABLES[kind][0]
    with transaction(conn):
        ids = [r[0] for r in conn.execute(f"SELECT id FROM {table} WHERE state IN ('queued', 'running')")]
        conn.execute(f"UPDATE {table} SET state = 'interrupted', message = ?, finished_utc = ? "
                     "WHERE state IN ('queued', 'running')", (reason, utc_now()))
    return ids

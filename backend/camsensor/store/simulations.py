"""Repository functions of the SLAM simulations (table `simulations`, migration 2).

A simulation is a job like an analysis, with the same states and the same life:
queued -> running (progress, stage) -> succeeded (with its result) | failed | cancelled,
and `interrupted` when the server stopped meanwhile. It belongs to no project: the
sensor model it uses (an analysis' fitted one, or a built-in) is copied into its config
when it is created, so it stays reproducible whatever happens to the analysis later.
"""

from __future__ import annotations

import json
import sqlite3

from .db import transaction, utc_now
from . import job_state
from .repo import _one

INTERRUPTED_REASON = "the server stopped while this simulation was running; start it again"


def _dict(row) -> dict:
    request = json.loads(row["request_json"])
    return {"id": row["id"], "experiment": row["experiment"], "state": row["state"],
            "progress": row["progress"], "stage": row["stage"], "message": row["message"],
            **{k: request.get(k) for k in ("seeds", "steps", "particles", "association", "analysis_id",
                                           "builtin_model", "model_source")},
            "created_utc": row["created_utc"], "started_utc": row["started_utc"],
            "finished_utc": row["finished_utc"]}


def _row(conn, simulation_id: int) -> sqlite3.Row:
    return _one(conn, "SELECT * FROM simulations WHERE id = ?", (simulation_id,), "simulation", simulation_id)


def create_simulation(conn, experiment: str, request: dict, config: dict, seeds: list[int]) -> dict:
    """A queued simulation. request: what the user asked (shown back); config: run_experiment's."""
    with transaction(conn):
        cur = conn.execute(
            "INSERT INTO simulations (experiment, state, request_json, config_json, seeds_json, created_utc) "
            "VALUES (?, 'queued', ?, ?, ?, ?)",
            (experiment, json.dumps(request), json.dumps(config), json.dumps(seeds), utc_now()))
    return get_simulation(conn, cur.lastrowid)


def get_simulation(conn, simulation_id: int) -> dict:
    return _dict(_row(conn, simulation_id))


def list_simulations(conn) -> list[dict]:
    return [_dict(r) for r in conn.execute("SELECT * FROM simulations ORDER BY id DESC")]


def simulation_inputs(conn, simulation_id: int) -> dict:
    """What the worker runs: {"experiment", "config", "seeds"}."""
    row = _row(conn, simulation_id)
    return {"experiment": row["experiment"], "config": json.loads(row["config_json"]),
            "seeds": json.loads(row["seeds_json"])}


def start_simulation(conn, simulation_id: int) -> bool:
    """queued -> running; False if it is no longer queued (cancelled)."""
    return job_state.start(conn, "simulation", simulation_id)


def set_progress(conn, simulation_id: int, stage: str, progress: float) -> bool:
    """Record progress of a running simulation; False if it is no longer running (e.g. cancelled)."""
    return job_state.set_progress(conn, "simulation", simulation_id, stage, progress)


def finish_simulation(conn, simulation_id: int, result: dict, message: str = "") -> bool:
    """Store the result and mark it succeeded in one transaction, if the job is still running."""
    return job_state.finish(conn, "simulation", simulation_id, result, message)


def end_simulation(conn, simulation_id: int, state: str, message: str) -> bool:
    """Move an unfinished simulation to failed / interrupted / cancelled with its reason."""
    return job_state.end(conn, "simulation", simulation_id, state, message)


def cancel_simulation(conn, simulation_id: int) -> dict:
    job_state.cancel(conn, "simulation", simulation_id, _row(conn, simulation_id)["state"])
    return get_simulation(conn, simulation_id)


def interrupt_unfinished(conn) -> list[int]:
    """On startup and shutdown: simulations left queued or running can never finish; say so."""
    return job_state.interrupt_unfinished(conn, "simulation", INTERRUPTED_REASON)


def result_json(conn, simulation_id: int) -> str:
    """The stored result document (strict JSON text) of a succeeded simulation; Conflict (409) otherwise."""
    job_state.check_has_result("simulation", simulation_id, _row(conn, simulation_id))
    res = conn.execute("SELECT result_json FROM simulation_results WHERE simulation_id = ?",
                       (simulation_id,)).fetchone()
    return res[0]

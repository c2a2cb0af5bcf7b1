"""The database schema as an ordered list of migrations.

`schema_version` holds the number of the last applied migration. Each migration
runs in its own transaction, so a crash leaves the database at a whole version.
Add new migrations at the end; never edit one that has shipped.
"""

from __future__ import annotations

import sqlite3

from .db import transaction
from .rigs import SCHEMA_RIGS

# AUTOINCREMENT: ids are never reused, so a shared link or a cached result never points at a new thing.
SCHEMA_V1 = """
CREATE TABLE meta (
    key   TEXT PRIMARY KEY,
    value TEXT NOT NULL
);
CREATE TABLE projects (
    id          INTEGER PRIMARY KEY AUTOINCREMENT,
    name        TEXT NOT NULL,
    notes       TEXT NOT NULL DEFAULT '',
    created_utc TEXT NOT NULL,
    updated_utc TEXT NOT NULL
);
CREATE TABLE sessions (
    id          INTEGER PRIMARY KEY AUTOINCREMENT,
    project_id  INTEGER NOT NULL REFERENCES projects(id) ON DELETE CASCADE,
    label       TEXT NOT NULL,
    range_lo_m  REAL,
    range_hi_m  REAL,
    board_json  TEXT NOT NULL,
    created_utc TEXT NOT NULL,
    UNIQUE (project_id, label)
);
CREATE TABLE images (
    id           INTEGER PRIMARY KEY AUTOINCREMENT,
    session_id   INTEGER NOT NULL REFERENCES sessions(id) ON DELETE CASCADE,
    name         TEXT NOT NULL,          -- the uploaded name, for display only (never a path)
    file_name    TEXT NOT NULL UNIQUE,   -- generated name under images/
    sha256       TEXT NOT NULL,
    format       TEXT NOT NULL,          -- png | jpeg | tiff | bmp (sniffed from the content)
    width_px     INTEGER NOT NULL,
    height_px    INTEGER NOT NULL,
    size_bytes   INTEGER NOT NULL,
    excluded     INTEGER NOT NULL DEFAULT 0,
    created_utc  TEXT NOT NULL,
    UNIQUE (session_id, sha256),
    UNIQUE (session_id, name)
);
CREATE TABLE detections (
    image_id       INTEGER NOT NULL REFERENCES images(id) ON DELETE CASCADE,
    board_key      TEXT NOT NULL,        -- board spec + detection method the corners belong to
    found          INTEGER NOT NULL,
    reason         TEXT,
    n_corners      INTEGER NOT NULL,
    detector       TEXT,
    detection_json TEXT NOT NULL,        -- Detection.to_dict()
    created_utc    TEXT NOT NULL,
    PRIMARY KEY (image_id, board_key)
);
CREATE TABLE analyses (
    id                  INTEGER PRIMARY KEY AUTOINCREMENT,
    project_id          INTEGER NOT NULL REFERENCES projects(id) ON DELETE CASCADE,
    state               TEXT NOT NULL CHECK (state IN
                          ('queued', 'running', 'succeeded', 'failed', 'interrupted', 'cancelled')),
    progress            REAL NOT NULL DEFAULT 0,
    stage               TEXT NOT NULL DEFAULT 'queued',
    message             TEXT NOT NULL DEFAULT '',
    options_json        TEXT NOT NULL,   -- AnalysisOptions.to_dict() without `exclude`
    session_ids_json    TEXT,            -- null = every session of the project
    inputs_json         TEXT NOT NULL,   -- snapshot: board, sessions, images (id, name, excluded)
    rerun_of            INTEGER,
    detections_computed INTEGER NOT NULL DEFAULT 0,
    detections_cached   INTEGER NOT NULL DEFAULT 0,
    created_utc         TEXT NOT NULL,
    started_utc         TEXT,
    finished_utc        TEXT
);
CREATE INDEX analyses_by_project ON analyses(project_id, id);
CREATE INDEX analyses_by_state ON analyses(state);
CREATE TABLE analysis_results (
    analysis_id INTEGER PRIMARY KEY REFERENCES analyses(id) ON DELETE CASCADE,
    result_json TEXT NOT NULL
);
"""


def _run_script(conn: sqlite3.Connection, schema: str) -> None:
    for statement in schema.split(";"):
        if statement.strip():
            conn.execute(statement)


def _v1(conn: sqlite3.Connection) -> None:
    _run_script(conn, SCHEMA_V1)


# v2: SLAM simulations, jobs like analyses but of no project (store/simulations.py).
SCHEMA_V2 = """
CREATE TABLE simulations (
    id           INTEGER PRIMARY KEY AUTOINCREMENT,
    experiment   TEXT NOT NULL,           -- paper-table2 | visual
    state        TEXT NOT NULL CHECK (state IN
                   ('queued', 'running', 'succeeded', 'failed', 'interrupted', 'cancelled')),
    progress     REAL NOT NULL DEFAULT 0,
    stage        TEXT NOT NULL DEFAULT 'queued',
    message      TEXT NOT NULL DEFAULT '',
    request_json TEXT NOT NULL,           -- what was asked (seeds, steps, model source ...), shown back
    config_json  TEXT NOT NULL,           -- run_experiment's config, with a copy of the sensor model
    seeds_json   TEXT NOT NULL,
    created_utc  TEXT NOT NULL,
    started_utc  TEXT,
    finished_utc TEXT
);
CREATE INDEX simulations_by_state ON simulations(state);
CREATE TABLE simulation_results (
    simulation_id INTEGER PRIMARY KEY REFERENCES simulations(id) ON DELETE CASCADE,
    result_json   TEXT NOT NULL
);
"""


def _v2(conn: sqlite3.Connection) -> None:
    _run_script(conn, SCHEMA_V2)


# v3: the previews cached on disk (store/previews.py), one row per file: they count in the project's
# quota, and go with their image.
SCHEMA_V3 = """
CREATE TABLE previews (
    image_id    INTEGER NOT NULL REFERENCES images(id) ON DELETE CASCADE,
    variant     TEXT NOT NULL,            -- size and what is drawn, e.g. 320-plain
    file_name   TEXT NOT NULL UNIQUE,     -- under previews/
    size_bytes  INTEGER NOT NULL,
    created_utc TEXT NOT NULL,
    PRIMARY KEY (image_id, variant)
);
"""


def _v3(conn: sqlite3.Connection) -> None:
    _run_script(conn, SCHEMA_V3)


def _v4(conn: sqlite3.Connection) -> None:
    _run_script(conn, SCHEMA_RIGS)   # rig sessions and each image's camera (store/rigs.py)


MIGRATIONS = [_v1, _v2, _v3, _v4]   # MIGRATIONS[i] brings the schema from version i to i + 1


def current_version(conn: sqlite3.Connection) -> int:
    conn.execute("CREATE TABLE IF NOT EXISTS schema_version (version INTEGER NOT NULL)")
    row = conn.execute("SELECT version FROM schema_version").fetchone()
    return row[0] if row else 0


def migrate(conn: sqlite3.Connection) -> int:
    """Apply the pending migrations; returns the resulting version."""
    version = current_version(conn)
    if version > len(MIGRATIONS):
        raise RuntimeError(f"the database is at schema version {version}, newer than this camsensor "
                           f"({len(MIGRATIONS)}); upgrade camsensor or use another data dir")
    for number in range(version, len(MIGRATIONS)):
        with transaction(conn):   # one transaction per migration
            MIGRATIONS[number](conn)
            conn.execute("DELETE FROM schema_version")
            conn.execute("INSERT INTO schema_version (version) VALUES (?)", (number + 1,))
    return len(MIGRATIONS)

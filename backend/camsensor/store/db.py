"""SQLite connections: WAL mode, foreign keys on, explicit transactions.

Connections are opened in autocommit mode (isolation_level=None) and every write
goes through `transaction()`, which takes the write lock up front (BEGIN IMMEDIATE)
so read-then-write sequences (dedupe, unique names) cannot race.
"""

from __future__ import annotations

import sqlite3
from contextlib import contextmanager
from datetime import datetime, UTC
from pathlib import Path
from collections.abc import Iterator

BUSY_TIMEOUT_MS = 30_000


def connect(db_path: Path) -> sqlite3.Connection:
    conn = sqlite3.connect(str(db_path), isolation_level=None, timeout=BUSY_TIMEOUT_MS / 1000,
                           check_same_thread=False)
    conn.row_factory = sqlite3.Row
    conn.execute("PRAGMA foreign_keys = ON")
    conn.execute(f"PRAGMA busy_timeout = {BUSY_TIMEOUT_MS}")
    conn.execute("PRAGMA synchronous = NORMAL")   # durable at each checkpoint; WAL keeps it consistent
    return conn


def enable_wal(conn: sqlite3.Connection) -> None:
    mode = conn.execute("PRAGMA journal_mode = WAL").fetchone()[0]
    if mode.lower() != "wal":
        raise RuntimeError(f"cannot switch the database to WAL mode (got {mode!r}); is the data dir on a local disk?")


@contextmanager
def transaction(conn: sqlite3.Connection) -> Iterator[sqlite3.Connection]:
    conn.execute("BEGIN IMMEDIATE")
    try:
        yield conn
        conn.execute("COMMIT")   # can fail too (disk full): then roll back, or the connection stays stuck
    except BaseException:
        if conn.in_transaction:
            conn.execute("ROLLBACK")
        raise


_STORAGE_ERRORS = ("disk is full", "readonly", "read-only", "disk i/o error", "unable to open database")


def storage_failure(exc: BaseException) -> str | None:
    """The reason, if `exc` means the data dir cannot be written (disk full, read-only, I/O error), else None."""
    if isinstance(exc, sqlite3.OperationalError) and any(s in str(exc).lower() for s in _STORAGE_ERRORS):
        return str(exc)
    if isinstance(exc, OSError) and not isinstance(exc, (FileNotFoundError, IsADirectoryError)):
        return exc.strerror or str(exc)
    return None


def utc_now() -> str:
    """ISO 8601 UTC with millisecond precision, e.g. 2024-05-01T12:00:00.123Z."""
    return datetime.now(UTC).strftime("%Y-%m-%dT%H:%M:%S.%f")[:-3] + "Z"

"""What "nothing already stored changed" means, checked byte for byte: every database row
of every table, the sha256 of every stored image file, and the temporary-upload folder."""

from __future__ import annotations

import hashlib
import sqlite3
import time
from pathlib import Path

TERMINAL = ("succeeded", "failed", "interrupted", "cancelled")
WAIT_S = 300   # a deadline on a shared 2-core machine, never a timing assertion


def sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def db_rows(db_path: Path) -> dict[str, list[tuple]]:
    conn = sqlite3.connect(f"file:{db_path}?mode=ro", uri=True)
    try:
        tables = [r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type = 'table' ORDER BY name")]
        return {t: conn.execute(f"SELECT * FROM {t} ORDER BY rowid").fetchall() for t in tables}
    finally:
        conn.close()


def file_hashes(data_dir: Path) -> dict[str, str]:
    root = Path(data_dir) / "images"
    return {str(p.relative_to(root)): sha256(p.read_bytes()) for p in sorted(root.rglob("*")) if p.is_file()}


def temp_files(data_dir: Path) -> list[str]:
    return sorted(p.name for p in (Path(data_dir) / "tmp").iterdir())


def state(data_dir: Path) -> dict:
    data_dir = Path(data_dir)
    return {"db": db_rows(data_dir / "camsensor.sqlite3"), "files": file_hashes(data_dir),
            "tmp": temp_files(data_dir)}


def integrity_check(data_dir: Path) -> str:
    conn = sqlite3.connect(f"file:{Path(data_dir) / 'camsensor.sqlite3'}?mode=ro", uri=True)
    try:
        return conn.execute("PRAGMA integrity_check").fetchone()[0]
    finally:
        conn.close()


def stored_images(data_dir: Path) -> list[dict]:
    """Every image row with its file's path and the sha256 of the file's bytes (None if missing)."""
    data_dir = Path(data_dir)
    conn = sqlite3.connect(f"file:{data_dir / 'camsensor.sqlite3'}?mode=ro", uri=True)
    conn.row_factory = sqlite3.Row
    try:
        rows = [dict(r) for r in conn.execute("SELECT id, session_id, name, file_name, sha256 FROM images ORDER BY id")]
    finally:
        conn.close()
    for row in rows:
        path = data_dir / "images" / row["file_name"][:2] / row["file_name"]
        row["file_sha256"] = sha256(path.read_bytes()) if path.is_file() else None
    return rows


def wait_for(get_status, analysis_id: int, until=TERMINAL) -> dict:
    """Poll `get_status(id) -> dict` until its state is in `until` (or the deadline passes)."""
    deadline = time.monotonic() + WAIT_S
    while True:
        status = get_status(analysis_id)
        if status["state"] in until or time.monotonic() > deadline:
            return status
        time.sleep(0.1)

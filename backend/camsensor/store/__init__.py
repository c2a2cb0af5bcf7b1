"""Storage: one SQLite file (WAL, foreign keys, versioned migrations) plus image files on disk."""

from __future__ import annotations

import sqlite3
from contextlib import contextmanager
from pathlib import Path
from collections.abc import Iterator

from . import repo
from .db import connect, enable_wal
from .errors import Conflict, InvalidInput, NotFound
from .files import ImageFiles
from .migrations import migrate

__all__ = ["Store", "repo", "Conflict", "InvalidInput", "NotFound"]


class Store:
    """The data dir: `camsensor.sqlite3`, `images/`, `tmp/`. Cheap to create per process."""

    def __init__(self, data_dir: Path):
        self.data_dir = Path(data_dir)
        try:
            self.data_dir.mkdir(parents=True, exist_ok=True)
            self.files = ImageFiles(self.data_dir)
        except OSError as exc:
            raise RuntimeError(f"cannot use data dir {self.data_dir}: {exc.strerror or exc}") from None
        self.db_path = self.data_dir / "camsensor.sqlite3"
        self._keeper: sqlite3.Connection | None = None

    def initialise(self) -> None:
        """Create or migrate the database (call once per server start, before serving)."""
        try:
            conn = connect(self.db_path)
        except sqlite3.Error as exc:
            raise RuntimeError(f"cannot open the database {self.db_path}: {exc} (is the data dir writable?)") from None
        try:
            enable_wal(conn)
            migrate(conn)
        except sqlite3.Error as exc:
            conn.close()
            raise RuntimeError(f"cannot open the database {self.db_path}: {exc} (is the data dir writable and "
                               "the disk not full?)") from None
        except BaseException:
            conn.close()
            raise
        # Kept open for the life of the store: closing the *last* connection of a WAL database
        # checkpoints and fsyncs (~20 ms), which would otherwise happen after every request.
        if self._keeper is None:
            self._keeper = conn
        else:
            conn.close()

    def close(self) -> None:
        if self._keeper is not None:
            self._keeper.close()
            self._keeper = None

    @contextmanager
    def connect(self) -> Iterator[sqlite3.Connection]:
        conn = connect(self.db_path)
        try:
            yield conn
        finally:
            conn.close()

"""One server per data dir: an advisory lock held while the server runs.

Without it a second server on the same data dir would mark the first one's running
analyses `interrupted` at its startup and the two would race on the files.
"""

from __future__ import annotations

import fcntl
import os
from pathlib import Path


class DataDirLock:
    def __init__(self, data_dir: Path):
        self.path = Path(data_dir) / "server.lock"
        self._fd: int | None = None

    def acquire(self) -> None:
        try:
            fd = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as exc:
            raise RuntimeError(f"cannot use data dir {self.path.parent}: {exc.strerror or exc}") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            owner = os.read(fd, 32).decode(errors="replace").strip() or "?"
            os.close(fd)
            raise RuntimeError(f"the data dir {self.path.parent} is in use by another camsensor server "
                               f"(pid {owner}); stop it or choose another CAMSENSOR_DATA_DIR") from None
        os.ftruncate(fd, 0)
        os.write(fd, str(os.getpid()).encode())
        self._fd = fd

    def release(self) -> None:
        if self._fd is not None:
            os.close(self._fd)   # closing drops the lock
            self._fd = None

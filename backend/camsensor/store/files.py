"""Image files on disk, under generated names (never the uploaded name).

Layout: DATA_DIR/images/ab/<uuid>.<ext>, with temporary files in DATA_DIR/tmp/ and the
previews made from them in DATA_DIR/previews/ (previews.py), which go with their image.
A file becomes visible only by `os.replace` of a complete, fsynced temporary file,
so a crash never leaves a half-written image under a real name.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
import uuid
from pathlib import Path

from ..core.image_probe import SNIFF_BYTES
from .previews import PreviewCache

CHUNK_BYTES = 1024 * 1024


class ImageFiles:
    def __init__(self, data_dir: Path):
        self.root = Path(data_dir) / "images"
        self.tmp_dir = Path(data_dir) / "tmp"
        self.root.mkdir(parents=True, exist_ok=True)
        self.tmp_dir.mkdir(parents=True, exist_ok=True)
        self.previews = PreviewCache(data_dir, self.tmp_dir)

    def path(self, file_name: str) -> Path:
        return self.root / file_name[:2] / file_name

    def new_temp(self) -> TempFile:
        return TempFile(self.tmp_dir)

    def commit(self, temp: TempFile, extension: str) -> str:
        """Move a finished temporary file to a new generated name; returns that name."""
        file_name = uuid.uuid4().hex + extension
        target = self.path(file_name)
        target.parent.mkdir(exist_ok=True)
        temp.finish()
        os.replace(temp.path, target)
        _fsync_dir(target.parent)
        return file_name

    def delete(self, file_names) -> None:
        """Delete these images' files and every preview made from them."""
        file_names = list(file_names)
        for name in file_names:
            try:
                self.path(name).unlink()
            except FileNotFoundError:
                pass
        self.previews.delete_of(file_names)

    def clean_temp(self) -> None:
        """Remove temporary files a crash left behind (they were never visible as images)."""
        for p in self.tmp_dir.iterdir():
            if p.is_file():
                p.unlink(missing_ok=True)

    def remove_orphans(self, known_file_names: set[str]) -> int:
        """Delete image files no database row refers to (e.g. a crash between file and row)."""
        removed = 0
        for sub in self.root.iterdir():
            if not sub.is_dir():
                continue
            for p in sub.iterdir():
                if p.name not in known_file_names:
                    p.unlink(missing_ok=True)
                    removed += 1
        return removed


class TempFile:
    """A temporary file that counts and hashes what is written, and keeps only the first
    `limit_bytes` (the rest is counted, so the user hears how big the file really was)."""

    def __init__(self, tmp_dir: Path):
        fd, name = tempfile.mkstemp(dir=tmp_dir, suffix=".part")
        self.path = Path(name)
        self._file = os.fdopen(fd, "wb")
        self._hash = hashlib.sha256()
        self.size_bytes = 0
        self.head = b""
        self.limit_bytes: int | None = None

    @property
    def over_limit(self) -> bool:
        return self.limit_bytes is not None and self.size_bytes > self.limit_bytes

    def write(self, data: bytes) -> None:
        if len(self.head) < SNIFF_BYTES:
            self.head += data[:SNIFF_BYTES - len(self.head)]
        self.size_bytes += len(data)
        if not self.over_limit:
            self._file.write(data)
            self._hash.update(data)

    def sha256(self) -> str:
        return self._hash.hexdigest()

    def finish(self) -> None:
        if not self._file.closed:
            self._file.flush()
            os.fsync(self._file.fileno())
            self._file.close()

    def discard(self) -> None:
        if not self._file.closed:
            self._file.close()
        self.path.unlink(missing_ok=True)


def _fsync_dir(directory: Path) -> None:
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)

"""The preview cache: JPEGs rendered from stored images, kept on disk and owned like the images.

Layout: DATA_DIR/previews/ab/<image file stem>-<variant>.jpg (variant: size and what is drawn,
e.g. 320-plain), one row per file in the table `previews`. A file is written complete (a temp
file in DATA_DIR/tmp, then os.replace), counts in its project's quota (repo.project_usage_bytes),
goes with its image (and so with its session and project: ImageFiles.delete), and a file no
row refers to, or a left-over temp file, is swept at start (recovery.py).
"""

from __future__ import annotations

import os
import sqlite3
import tempfile
from pathlib import Path

from .db import transaction, utc_now


class OverQuota(Exception):
    """Storing the preview would take the project over its quota."""


class PreviewCache:
    def __init__(self, data_dir: Path, tmp_dir: Path):
        self.root = Path(data_dir) / "previews"
        self.tmp_dir = Path(tmp_dir)

    @staticmethod
    def file_name(image_file_name: str, variant: str) -> str:
        return f"{image_file_name.rsplit('.', 1)[0]}-{variant}.jpg"

    def path(self, file_name: str) -> Path:
        return self.root / file_name[:2] / file_name

    def get(self, conn, image_id: int, variant: str) -> bytes | None:
        """The cached preview, or None (never made, or its file is gone: then its row goes too)."""
        row = conn.execute("SELECT file_name FROM previews WHERE image_id = ? AND variant = ?",
                           (image_id, variant)).fetchone()
        if row is None:
            return None
        try:
            return self.path(row[0]).read_bytes()
        except FileNotFoundError:
            with transaction(conn):
                conn.execute("DELETE FROM previews WHERE image_id = ? AND variant = ?", (image_id, variant))
            return None

    def put(self, conn, image_id: int, image_file_name: str, variant: str, data: bytes,
            quota_bytes: int | None, usage) -> None:
        """Keep a rendered preview. usage(conn, image_id) -> the bytes its project holds now; OverQuota
        (nothing kept) when this preview would take it past `quota_bytes`. OSError / sqlite3.Error on a
        full disk, with nothing left behind."""
        fd, temp_name = tempfile.mkstemp(dir=self.tmp_dir, suffix=".preview.part")
        temp = Path(temp_name)
        try:
            with os.fdopen(fd, "wb") as f:
                f.write(data)
            name = self.file_name(image_file_name, variant)
            target = self.path(name)
            target.parent.mkdir(parents=True, exist_ok=True)
            with transaction(conn):
                if conn.execute("SELECT 1 FROM images WHERE id = ?", (image_id,)).fetchone() is None:
                    return   # the image was deleted meanwhile
                if quota_bytes is not None and usage(conn, image_id) + len(data) > quota_bytes:
                    raise OverQuota
                conn.execute("INSERT OR REPLACE INTO previews (image_id, variant, file_name, size_bytes, created_utc) "
                             "VALUES (?, ?, ?, ?, ?)", (image_id, variant, name, len(data), utc_now()))
                os.replace(temp, target)   # inside the transaction: a failed rename rolls the row back
        finally:
            temp.unlink(missing_ok=True)

    def delete_of(self, image_file_names) -> None:
        """Delete every preview of these images (their rows go with the images, ON DELETE CASCADE)."""
        for image_file_name in image_file_names:
            stem = image_file_name.rsplit(".", 1)[0]
            folder = self.root / stem[:2]
            if folder.is_dir():
                for p in folder.glob(f"{stem}-*.jpg"):
                    p.unlink(missing_ok=True)

    def remove_orphans(self, conn) -> int:
        """Delete preview files no row refers to, and temp files a crash left here; returns how many."""
        if not self.root.is_dir():
            return 0
        try:
            known = {r[0] for r in conn.execute("SELECT file_name FROM previews")}
        except sqlite3.Error:
            return 0
        removed = 0
        for sub in self.root.iterdir():
            if not sub.is_dir():
                continue
            for p in sub.iterdir():
                if p.name not in known:
                    p.unlink(missing_ok=True)
                    removed += 1
        return removed

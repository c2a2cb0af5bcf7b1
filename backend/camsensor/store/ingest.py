"""Turning one uploaded file (already streamed to a temporary file) into stored images.

Each upload answers per file: stored / duplicate / rejected with a reason. A zip is
unpacked member by member (nested folders are fine) under a member-count and an
unpacked-size limit. The content decides what a file is, never its name; the name is
kept for display only.
"""

from __future__ import annotations

import mmap
import re
import zipfile
import zlib
from dataclasses import dataclass
from pathlib import PurePosixPath

from ..core import image_probe, text_policy
from ..core.failure_kinds import failure_phrase
from ..core.image_probe import limit_mb, mb_text
from . import repo
from .files import CHUNK_BYTES, ImageFiles, TempFile

MB = 1024 * 1024
MAX_NAME_CHARS = 200


@dataclass(frozen=True)
class UploadLimits:
    max_file_bytes: int
    max_pixels: int
    max_zip_bytes: int
    max_zip_unpacked_bytes: int
    max_zip_members: int
    max_zip_ratio: float = 100.0
    max_decode_bytes: int = 256 * MB
    project_quota_bytes: int | None = None

    @classmethod
    def from_settings(cls, s) -> UploadLimits:
        return cls(int(s.max_upload_mb * MB), int(s.max_image_megapixels * 1e6), int(s.max_zip_mb * MB),
                   int(s.max_zip_unpacked_mb * MB), int(s.max_zip_members), float(s.max_zip_ratio),
                   int(s.max_decode_mb * MB), int(s.project_quota_mb * MB))

    def setting_for_head(self, head: bytes) -> str:
        return "CAMSENSOR_MAX_ZIP_MB" if image_probe.sniff(head) == "zip" else "CAMSENSOR_MAX_UPLOAD_MB"

    def for_head(self, head: bytes) -> int:
        """A zip may be larger than one image (it holds many)."""
        return self.max_zip_bytes if image_probe.sniff(head) == "zip" else self.max_file_bytes

    def decode(self) -> image_probe.Limits:
        """What decoding one stored image may cost (the messages name the settings)."""
        return image_probe.Limits(max_pixels=self.max_pixels, max_decoded_bytes=self.max_decode_bytes,
                                  name_settings=True)


def upload_item(name: str, status: str, reason: str | None = None, image_id: int | None = None) -> dict:
    return {"name": name, "status": status, "reason": reason, "image_id": image_id,
            "phrase": failure_phrase(reason) if status == "rejected" else None,
            "message": status if reason is None else f"{status}: {reason}"}


def _too_big(size_bytes: int, limit_bytes: int, setting: str) -> str:
    return f"file is {mb_text(size_bytes)}, the limit is {limit_mb(limit_bytes)} ({setting})"


def display_name(raw: str | None, keep_folders: bool = False) -> str:
    """A safe display name: no path components, no control or bidirectional-control characters
    (core/text_policy.py: removed, not refused), at most 200 characters."""
    parts = [text_policy.clean_file_name_part(p) for p in re.split(r"[\\/]", raw or "")]
    parts = [p for p in parts if p not in ("", ".", "..")]
    if not keep_folders:
        parts = parts[-1:]
    name = "/".join(parts) or "unnamed"
    if len(name) > MAX_NAME_CHARS:
        suffix = PurePosixPath(name).suffix[:16]
        name = name[:MAX_NAME_CHARS - len(suffix) - 1] + "~" + suffix
    return name


def ingest(conn, files: ImageFiles, session_id: int, temp: TempFile, uploaded_name: str | None,
           limits: UploadLimits, keep_folders: bool = False) -> list[dict]:
    """Results for one uploaded file (several for a zip). Consumes `temp`. keep_folders: the
    uploaded name's folders stay in the stored name (a rig's camera folders, store/rigs.py)."""
    name = display_name(uploaded_name, keep_folders)
    try:
        kind = image_probe.sniff(temp.head)
        if kind == "zip":
            if temp.over_limit:
                return [upload_item(name, "rejected", _too_big(temp.size_bytes, limits.max_zip_bytes,
                                                           "CAMSENSOR_MAX_ZIP_MB"))]
            temp.finish()
            return _ingest_zip(conn, files, session_id, temp, name, limits)
        return [_ingest_image(conn, files, session_id, temp, name, limits)]
    finally:
        temp.discard()


def _ingest_image(conn, files, session_id, temp: TempFile, name: str, limits: UploadLimits) -> dict:
    if temp.size_bytes == 0:
        return upload_item(name, "rejected", "empty file")
    if temp.over_limit:
        return upload_item(name, "rejected", _too_big(temp.size_bytes, limits.max_file_bytes, "CAMSENSOR_MAX_UPLOAD_MB"))
    kind = image_probe.sniff(temp.head)
    if kind == "zip":
        return upload_item(name, "rejected", "a zip inside a zip is not unpacked; upload it on its own")
    if kind is None:
        return upload_item(name, "rejected", image_probe.NOT_AN_IMAGE)
    temp.finish()
    with open(temp.path, "rb") as f, mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as data:
        info, problem = _checked(data, temp.size_bytes, limits)
    if problem:
        return upload_item(name, "rejected", problem)
    width_px, height_px = info.width_px, info.height_px
    sha256 = temp.sha256()
    existing = repo.find_image_by_hash(conn, session_id, sha256)
    if existing is None:
        file_name = files.commit(temp, image_probe.EXTENSIONS[kind])
        try:
            status, image = repo.add_image(conn, session_id, name=name, file_name=file_name, sha256=sha256,
                                           fmt=kind, width_px=width_px, height_px=height_px,
                                           size_bytes=temp.size_bytes, quota_bytes=limits.project_quota_bytes)
        except BaseException:   # the session deleted meanwhile, the disk full ...: no file without a row
            files.delete([file_name])
            raise
        if status == "stored":
            return upload_item(image["name"], "stored", None, image["id"])
        if status == "over_quota":
            files.delete([file_name])
            return upload_item(name, "rejected", image["reason"])
        files.delete([file_name])   # a concurrent upload stored the same content first
        existing = image
    return upload_item(name, "duplicate", f"same content as {existing['name']!r} (image {existing['id']}) "
                                      "already in this session", existing["id"])


def _checked(data, size_bytes: int, limits: UploadLimits) -> tuple[image_probe.ImageInfo | None, str | None]:
    """(what the file is, why it is refused or None). From the header first, before the pixel data
    is verified, so a bomb is never inflated:
    - what a decode would cost (pixels, memory, a JPEG's scans, a TIFF's tiles): refused here, no
      worker ever decodes it (and the worker checks again: core/decode.py);
    - the file's size: far more bytes than the pixels can need is padding, stored for nothing.
    Returns rather than raises: the caller's mmap must not outlive a traceback holding views of it."""
    try:
        info = image_probe.probe(data)
        refused = image_probe.refusal(info, limits.decode())
        if refused:
            return info, refused
        if size_bytes > info.max_file_bytes:
            return info, (f"file is {mb_text(size_bytes)}, more than a {info.width_px} x {info.height_px} px image "
                          f"needs ({mb_text(info.max_file_bytes)} at most): it carries padding or other data; "
                          "re-export it")
        image_probe.verify(data)
        return info, None
    except image_probe.Damaged as exc:
        return None, str(exc)


def _ingest_zip(conn, files, session_id, temp: TempFile, zip_name: str, limits: UploadLimits) -> list[dict]:
    try:
        archive = zipfile.ZipFile(temp.path)
    except (zipfile.BadZipFile, zipfile.LargeZipFile, OSError, ValueError, EOFError):   # ValueError: bad UTF-8 names
        return [upload_item(zip_name, "rejected", "damaged zip file (cannot read its table of contents)")]
    with archive:
        members = [m for m in archive.infolist()
                   if not m.is_dir() and not m.filename.startswith("__MACOSX/")]   # macOS resource forks
        if not members:   # one line per uploaded file, always
            every = archive.infolist()
            what = ("it is empty" if not every else "only folders" if all(m.is_dir() for m in every)
                    else "only folders and macOS __MACOSX metadata")
            return [upload_item(zip_name, "rejected", f"the zip holds no files ({what}); put the images in it")]
        if len(members) > limits.max_zip_members:
            return [upload_item(zip_name, "rejected", f"zip has {len(members)} files, the limit is "
                                                  f"{limits.max_zip_members} (CAMSENSOR_MAX_ZIP_MEMBERS)")]
        unpacked = sum(m.file_size for m in members)
        if unpacked > limits.max_zip_unpacked_bytes:
            return [upload_item(zip_name, "rejected", f"zip unpacks to {mb_text(unpacked)}, the limit is "
                                                  f"{limit_mb(limits.max_zip_unpacked_bytes)} "
                                                  "(CAMSENSOR_MAX_ZIP_UNPACKED_MB)")]
        return [_ingest_member(conn, files, session_id, archive, m, limits) for m in members]


def _ingest_member(conn, files, session_id, archive: zipfile.ZipFile, member: zipfile.ZipInfo,
                   limits: UploadLimits) -> dict:
    name = display_name(member.filename, keep_folders=True)
    if member.flag_bits & 0x1:
        return upload_item(name, "rejected", "encrypted zip members are not supported")
    if member.file_size > limits.max_file_bytes:
        return upload_item(name, "rejected", _too_big(member.file_size, limits.max_file_bytes, "CAMSENSOR_MAX_UPLOAD_MB"))
    ratio = member.file_size / max(1, member.compress_size)
    if member.file_size > MB and ratio > limits.max_zip_ratio:   # photos hardly compress; padding does
        return upload_item(name, "rejected",
                           f"zip member unpacks to {mb_text(member.file_size)} from {mb_text(member.compress_size)} "
                           f"({ratio:.0f} x), the limit is {limits.max_zip_ratio:g} x (CAMSENSOR_MAX_ZIP_RATIO): "
                           "image data does not compress like that")
    temp = files.new_temp()
    temp.limit_bytes = limits.max_file_bytes
    try:
        # zipfile stops at the declared size, so the central directory check above bounds the output.
        with archive.open(member) as src:
            while chunk := src.read(CHUNK_BYTES):
                temp.write(chunk)
                if temp.over_limit:
                    break
        return _ingest_image(conn, files, session_id, temp, name, limits)
    except (zipfile.BadZipFile, zlib.error, EOFError, NotImplementedError, ValueError) as exc:
        return upload_item(name, "rejected", f"damaged zip member ({exc})")
    finally:
        temp.discard()

"""/api/sessions/{id}/images (upload, list), /api/images/{id}, and /api/projects/{id}/images (exclude many)"""

from __future__ import annotations

import sqlite3

from fastapi import APIRouter, HTTPException, Request, Response
from fastapi.responses import FileResponse

from ..core.image_probe import CONTENT_TYPES
from ..store import organize, repo
from ..store.db import storage_failure
from ..store.ingest import UploadLimits, display_name, ingest, limit_mb, upload_item
from .deps import Conn, RunnerDep, SettingsDep, StoreDep
from .errors import RESPONSES
from .multipart import FileTooLarge, receive_files
from .bodies import Image, ImagePatch, ImagesPatch, UploadResult

router = APIRouter(prefix="/api", tags=["images"], responses=RESPONSES)

_UPLOAD_BODY = {"requestBody": {"required": True, "content": {"multipart/form-data": {"schema": {
    "type": "object", "required": ["files"],
    "properties": {"files": {"type": "array", "items": {"type": "string", "format": "binary"},
                             "description": "images (PNG, JPEG, TIFF, BMP) or one zip of them"}}}}}}}


@router.post("/sessions/{session_id}/images", response_model=UploadResult, openapi_extra=_UPLOAD_BODY)
async def upload_images(session_id: int, request: Request, store: StoreDep, settings: SettingsDep,
                        runner: RunnerDep):
    """Many images in the multipart field `files`, or one zip (folders inside are fine).
    Answers per file: stored, duplicate (same content already in this session) or rejected with the reason."""
    return await store_upload(session_id, request, store, settings, runner,
                              lambda conn, temp, name, limits: ingest(conn, store.files, session_id, temp, name, limits))


async def store_upload(session_id: int, request: Request, store, settings, runner, ingest_file) -> dict:
    """Receive a multipart upload into a session: ingest_file(conn, temp, uploaded name, limits) -> the
    results of one file (api/rigs.py's rig upload gives its own, which records each image's camera)."""
    with store.connect() as conn:
        repo.get_session(conn, session_id)   # 404 before reading the body
    limits = UploadLimits.from_settings(settings)

    def on_file(temp, name):
        if temp is None:
            return [upload_item(display_name(name), "rejected",
                                f"more than {settings.max_files_per_request} files in one request "
                                "(CAMSENSOR_MAX_FILES_PER_REQUEST); upload the rest in another request")]
        with store.connect() as conn:
            return ingest_file(conn, temp, name, limits)

    try:
        results = await receive_files(request, new_temp=store.files.new_temp, limit_for_head=limits.for_head,
                                      on_file=on_file, max_files=settings.max_files_per_request)
    except FileTooLarge as exc:
        raise HTTPException(413, f"file {display_name(exc.name)!r} is larger than {limit_mb(exc.limit_bytes)}, the limit "
                                 f"({limits.setting_for_head(exc.head)}); the upload stopped there without reading "
                                 "the rest: files before it in this request are stored (list the session's images), "
                                 "send the others in a new request") from None
    except (OSError, sqlite3.OperationalError) as exc:   # disk full, data dir unwritable: said plainly
        reason = storage_failure(exc)
        if reason is None:
            raise
        raise HTTPException(507, f"the server cannot store the upload ({reason}); earlier files of this request "
                                 "may be stored: list the session's images to see which") from None
    with store.connect() as conn:
        _note_copies_elsewhere(conn, results)
    counts = {s: sum(r["status"] == s for r in results) for s in ("stored", "duplicate", "rejected")}
    if counts["stored"] and settings.detect_on_upload:
        runner.detect_session(session_id)
    with store.connect() as conn:
        project_id, used = repo.session_usage(conn, session_id)
    return {"results": results, **counts, "project_id": project_id, "used_bytes": used,
            "quota_bytes": limits.project_quota_bytes}


def _note_copies_elsewhere(conn, results: list[dict]) -> None:
    """Name the other sessions holding the same photo (the analysis uses one copy; the user picks which)."""
    kept = [r for r in results if r["status"] in ("stored", "duplicate") and r.get("image_id") is not None]
    elsewhere = organize.copies_elsewhere(conn, [r["image_id"] for r in kept])
    for r in kept:
        r["also_in"] = elsewhere[r["image_id"]]
        if r["also_in"] and r["status"] == "stored":
            first = r["also_in"][0]
            r["message"] = (f"{r['message']}; the same photo is already in session {first['session']!r} as "
                            f"{first['name']!r}: the next analysis uses one copy, choose which on the session page")


@router.get("/sessions/{session_id}/images", response_model=list[Image])
def list_images(session_id: int, conn: Conn):
    """The session's images with their corner-detection status (pending, found, not_found)."""
    return repo.list_images(conn, session_id)


@router.get("/images/{image_id}", response_model=Image)
def get_image(image_id: int, conn: Conn):
    return repo.get_image(conn, image_id)


@router.get("/images/{image_id}/file", response_class=FileResponse,
            responses={200: {"content": {t: {} for t in CONTENT_TYPES.values()}}})
def image_file(image_id: int, conn: Conn, store: StoreDep):
    """The stored image as uploaded, with its sniffed content type."""
    file_name, fmt = repo.image_file_name(conn, image_id)
    return FileResponse(store.files.path(file_name), media_type=CONTENT_TYPES[fmt],
                        headers={"Cache-Control": "private, max-age=31536000, immutable"})


@router.patch("/images/{image_id}", response_model=Image)
def update_image(image_id: int, body: ImagePatch, conn: Conn):
    """Exclude an image from (or include it in) the next analyses."""
    return repo.set_excluded(conn, image_id, body.excluded)


@router.patch("/projects/{project_id}/images", response_model=list[Image])
def update_images(project_id: int, body: ImagesPatch, conn: Conn):
    """Exclude (or include) several images of a project at once, in one transaction: all of them or,
    if one id is not an image of this project (422), none. Answers the images as they are now."""
    return repo.set_excluded_many(conn, project_id, body.image_ids, body.excluded)


@router.delete("/images/{image_id}", status_code=204)
def delete_image(image_id: int, conn: Conn, store: StoreDep):
    repo.delete_image(conn, store.files, image_id)
    return Response(status_code=204)

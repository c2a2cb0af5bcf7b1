"""/api/images/{id}/preview: the stored photo as a JPEG any browser shows (TIFF, 16-bit, PGM, alpha
included), optionally with its detected corners drawn, answered with an ETag.

The route only looks the image up and waits: the rendering is the service's (service/previews.py:
a worker on its own small pool, under a time limit) and the cache the store's (store/previews.py).
A waiting preview holds no server thread."""

from __future__ import annotations

import hashlib
import sqlite3

from fastapi import APIRouter, HTTPException, Query, Request
from fastapi.responses import Response
from starlette.concurrency import run_in_threadpool

from ..service.previews import PreviewBusy, PreviewFailed, PreviewUnavailable
from ..store import InvalidInput, repo
from ..store.db import storage_failure
from .deps import PreviewsDep, StoreDep
from .errors import RESPONSES
from .etags import none_match
from .bodies import Error

router = APIRouter(prefix="/api", tags=["images"], responses=RESPONSES)

SIZES = (0, 160, 320, 640, 1280)   # 0 = the native size


def _look_up(store, image_id: int, size: int, corners: bool) -> dict:
    """What the preview of this image is: its file, the variant to render, the corners to draw, its ETag."""
    with store.connect() as conn:
        image = repo.get_image(conn, image_id)
        file_name, _fmt = repo.image_file_name(conn, image_id)
        corners_px, tag = None, "plain"
        pending = corners and image["detection"]["status"] == "pending"
        if corners and not pending:
            key = repo.board_key(repo.session_board(conn, image["session_id"]))
            det = repo.cached_detections(conn, [image_id], key).get(image_id) or {}
            corners_px = det.get("corners_px") if det.get("found") else None
            tag = "c" + hashlib.sha1(f"{key}|{bool(corners_px)}".encode()).hexdigest()[:10]
    return {"file_name": file_name, "variant": f"{size}-{tag}", "corners_px": corners_px,
            "etag": f'"{image["sha256"][:20]}-{size}-{"pending" if pending else tag}"',
            "cache": "no-cache" if pending else "private, max-age=600"}


@router.get("/images/{image_id}/preview", response_class=Response,
            responses={200: {"content": {"image/jpeg": {}}, "description": "a JPEG of the image"},
                       304: {"description": "not modified (If-None-Match)"},
                       503: {"model": Error, "description": "busy rendering other previews, or no worker: "
                                                             "retry after Retry-After seconds"}})
async def image_preview(image_id: int, request: Request, store: StoreDep, previews: PreviewsDep,
                        size: int = Query(320, description="longest side in px: 0 (native), 160, 320, 640 or 1280"),
                        corners: bool = Query(False, description="draw the detected corners")):
    """A gray JPEG of the stored image, as the corner detector sees it, fitted in size x size px."""
    if size not in SIZES:
        raise InvalidInput(f"size must be one of {', '.join(map(str, SIZES))} (0 = the native size), got {size}")
    it = await run_in_threadpool(_look_up, store, image_id, size, corners)
    headers = {"ETag": it["etag"], "Cache-Control": it["cache"]}
    if none_match(request.headers.get("if-none-match"), it["etag"]):
        return Response(status_code=304, headers=headers)
    try:
        data = await previews.get(image_id, it["file_name"], it["variant"], size, it["corners_px"])
    except PreviewFailed as exc:   # a damaged file, a render over its time limit: say why, as the detection does
        raise InvalidInput(str(exc)) from None
    except PreviewBusy as exc:
        raise HTTPException(503, str(exc), headers={"Retry-After": str(exc.retry_after_s)}) from None
    except PreviewUnavailable as exc:
        raise HTTPException(503, str(exc), headers={"Retry-After": "10"}) from None
    except (OSError, sqlite3.OperationalError) as exc:   # the disk is full: the preview cannot be kept
        reason = storage_failure(exc)
        if reason is None:
            raise
        raise HTTPException(507, f"the server cannot store the preview ({reason}); free disk space and retry") \
            from None
    return Response(data, media_type="image/jpeg", headers=headers)

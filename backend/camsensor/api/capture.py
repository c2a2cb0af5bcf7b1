"""Live capture: /api/capture/frame (one preview frame's corners, outline, distance and stillness) and
/api/capture/plan (per range band: shots, occupancy, tilt spread, the sigma interval; the next pose;
the stop rule). Kept frames are uploaded as images of range-tagged sessions (POST
/api/sessions/{id}/images) and analysed as any other.

Both run on the executor's interactive pool (service/jobs/capture_task.py): the web process never
decodes a frame. A client that sends frames faster than a worker detects them gets 503 with
Retry-After (the pool's queue is bounded), so it adapts its rate to the server's."""

from __future__ import annotations

import asyncio
import time
from collections import OrderedDict
from typing import Annotated
from urllib.parse import urlsplit

from fastapi import APIRouter, HTTPException, Query, Request
from fastapi.responses import JSONResponse
from pydantic import Field
from starlette.concurrency import run_in_threadpool

from ..core.board import BoardSpec
from ..service.jobs.capture_task import MAX_FRAME_BYTES, detect_frame, plan_capture
from ..service.jobs.outcome import BadOutcome, read_document
from ..service.jobs.pool import PoolClosed, PoolFull, TaskFailed, TimeLimitExceeded, WorkerLost
from ..store import InvalidInput, organize, repo
from .bodies import _Strict
from .deps import RunnerDep, StoreDep
from .errors import RESPONSES

router = APIRouter(prefix="/api", tags=["capture"], responses=RESPONSES)

CLIENTS_KEPT = 64        # capture clients whose last corners are remembered (for "the board is still")
FRAME_PRIORITY = 0       # frames before plans and previews: the overlay is what the user watches
PLAN_PRIORITY = 1
_last_corners: OrderedDict[str, list] = OrderedDict()


def _board(text: str) -> dict:
    try:
        return BoardSpec.parse(text).to_dict()
    except ValueError as exc:
        raise InvalidInput(f"board: {exc}") from None


def _camera(store, project_id: int | None, frame_w: int | None) -> dict | None:
    """The project's latest calibration, scaled to the frame's width (the preview is often smaller
    than the photos the calibration saw)."""
    if project_id is None:
        return None
    with store.connect() as conn:
        repo.get_project(conn, project_id)
        cam = organize.latest_camera(conn, project_id)
    if cam is None:
        return None
    scale = 1.0
    if frame_w and cam.get("image_size_px"):
        scale = frame_w / cam["image_size_px"][0]
    return {k: cam[k] * scale for k in ("fx", "fy")} | {k: (cam[k] + 0.5) * scale - 0.5 for k in ("cx", "cy")} | {
        "analysis_id": cam["analysis_id"]}


async def _run(runner, fn, *args, priority: int) -> dict:
    try:
        if runner.executor.interactive_waits:
            future = await run_in_threadpool(runner.interactive, fn, *args, priority=priority)
        else:   # no thread hop for a frame the user watches
            future = runner.interactive(fn, *args, priority=priority)
        return read_document(await asyncio.wrap_future(future), "capture answer")
    except PoolFull:
        raise HTTPException(503, "the workers are busy with other frames; send the next one shortly",
                            headers={"Retry-After": "1"}) from None
    except TaskFailed as exc:
        raise InvalidInput(f"the frame cannot be read: {exc.message}") from None
    except (TimeLimitExceeded, WorkerLost, BadOutcome) as exc:
        raise InvalidInput(f"the frame could not be processed: {exc}") from None
    except (PoolClosed, RuntimeError) as exc:
        raise HTTPException(503, f"no worker can detect frames now: {exc}", headers={"Retry-After": "5"}) from None


@router.post("/capture/frame", responses={200: {"description": "the frame's detection"}},
             openapi_extra={"requestBody": {"required": True, "content": {"image/jpeg": {}, "image/png": {}}}})
async def capture_frame(request: Request, store: StoreDep, runner: RunnerDep,
                        board: str = Query(..., description="e.g. chessboard:9x6:20 (inner corners, square mm)"),
                        project: int | None = Query(None, description="use this project's latest calibration for distances"),
                        client: str = Query("", max_length=64, description="a capture client's id (for stillness)"),
                        width: int | None = Query(None, ge=16, le=10000, description="the frame's width in px"),
                        hfov: float = Query(60.0, ge=10, le=170, description="horizontal field of view (deg) for "
                                            "distances until the project has a calibration")):
    """One preview frame (JPEG or PNG bytes as the body): found, corners_px, ids, outline_px (the grid's
    outer corners), sharpness (gray levels per px), distance_m and tilts, and still (its corners agree
    with this client's previous frame within 1.5 px)."""
    started = time.perf_counter()
    board_dict = _board(board)
    data = await request.body()
    if not data:
        raise InvalidInput("send the frame as the request body (a JPEG or PNG)")
    if len(data) > MAX_FRAME_BYTES:
        raise HTTPException(413, f"a frame is at most {MAX_FRAME_BYTES // 1024 // 1024} MB; send a smaller preview")
    camera = await run_in_threadpool(_camera, store, project, width) if project is not None else None
    prev = _last_corners.get(client) if client else None
    out = await _run(runner, detect_frame, data, board_dict, camera, prev, hfov, priority=FRAME_PRIORITY)
    if client:
        _last_corners[client] = out.get("corners_px")
        _last_corners.move_to_end(client)
        while len(_last_corners) > CLIENTS_KEPT:
            _last_corners.popitem(last=False)
    out["camera"], out["board"] = camera, board_dict
    worker = out.get("worker_ms") or {}
    server_ms = (time.perf_counter() - started) * 1e3
    timing = ", ".join(f"{k};dur={worker[k]:.1f}" for k in ("decode", "detect") if k in worker)
    # plain JSON (json.dumps of what the worker sent): FastAPI's encoder would walk every corner again
    return JSONResponse(out, headers={"Server-Timing": f"{timing}, worker;dur={worker.get('total', 0):.1f}, "
                                                      f"server;dur={server_ms:.1f}".lstrip(", ")})


# numbers as JSON numbers: no true/false or "1" taken for one
Number = Annotated[float, Field(strict=True)]
Count = Annotated[int, Field(strict=True)]


class ShotIn(_Strict):
    corners_px: list[list[Number]] = Field(..., max_length=20000)
    ids: list[Count] = Field(..., max_length=20000)
    distance_m: Number
    tilt_x_deg: Number
    tilt_y_deg: Number
    name: str = Field("", max_length=200)


class PlanIn(_Strict):
    board: str = Field(..., max_length=200, examples=["chessboard:9x6:20"])
    bands_m: list[tuple[Number, Number]] = Field(..., min_length=1, max_length=12, examples=[[[0.6, 0.9], [0.9, 1.2]]])
    image_size_px: tuple[Count, Count]
    shots: list[ShotIn] = Field(default_factory=list, max_length=400)
    target_half_width: Annotated[float, Field(strict=True, gt=0.005, le=1.0)] = 0.10
    distance_now_m: Number | None = None


@router.post("/capture/plan")
async def capture_plan(body: PlanIn, runner: RunnerDep):
    """Per band: shots, occupancy (share of the 3x3 imager cells with corners), tilt spread, the sigma
    interval (mean of the shots' sigmas, 95% Student-t); the held-out coverage; `next`: the band,
    distance, imager cell and tilt of the next shot, in words, and why; `stop`: the stop rule holds."""
    board_dict = _board(body.board)
    from ..core.capture_guidance import check_bands

    try:
        bands = check_bands(body.bands_m)
    except ValueError as exc:
        raise InvalidInput(str(exc)) from None
    for i, s in enumerate(body.shots):
        if len(s.corners_px) != len(s.ids) or any(len(p) != 2 for p in s.corners_px):
            raise InvalidInput(f"shot {i}: corners_px must be [u, v] pairs, one per id")
    shots = [s.model_dump() for s in body.shots]
    return await _run(runner, plan_capture, shots, bands, board_dict, list(body.image_size_px),
                      body.target_half_width, body.distance_now_m, priority=PLAN_PRIORITY)


@router.get("/capture/share")
def capture_share(request: Request, url: str = Query(..., max_length=2000, description="the capture page's address")):
    """The capture page's address for a phone (on the server's LAN https address when it serves TLS,
    `camsensor serve --tls --host 0.0.0.0`) and its QR code as an SVG data URL."""
    from .tls import qr_svg_data_url

    parts = urlsplit(url)
    if not parts.path.startswith("/projects/"):
        raise InvalidInput("url must be a capture page of this server (/projects/{id}/capture...)")
    base = getattr(request.app.state, "public_url", None) or str(request.base_url)
    shared = base.rstrip("/") + parts.path + (f"?{parts.query}" if parts.query else "")
    secure = shared.startswith("https://") or urlsplit(shared).hostname in ("localhost", "127.0.0.1")
    return {"url": shared, "qr_svg_data_url": qr_svg_data_url(shared), "secure": secure,
            "note": None if shared.startswith("https://") else
            "a phone's browser opens the camera only over https: start the server with `camsensor serve --tls --host 0.0.0.0`"}

"""create_app(settings): the API under /api, OpenAPI at /docs, the dashboard everywhere else.

The web process' composition root: it wires the store, the job runner (service/) and the routers,
so it sits at the top of the packages (api -> service -> store -> core)."""

from __future__ import annotations

import hmac
import logging
import re
import sqlite3
from contextlib import asynccontextmanager
from pathlib import Path

from fastapi import FastAPI, Request
from fastapi.middleware.cors import CORSMiddleware
from fastapi.middleware.gzip import GZipMiddleware
from fastapi.responses import FileResponse, HTMLResponse, JSONResponse, StreamingResponse
from fastapi.staticfiles import StaticFiles

from .._version import __version__
from ..service.demo import start_demo_seeding
from ..service.jobs import JobRunner
from ..service.jobs.executors import make_executor
from ..service.previews import Previews
from ..settings import Settings
from ..store import Store, repo, simulations
from ..store.db import storage_failure
from ..store.lock import DataDirLock
from ..store.recovery import recover
from ..vendor import plotly_bundle
from . import ROUTERS, errors, page_data
from .events import EventHub
from .middleware import BodyLimit, HeadAsGet, NoSniff, SameOrigin, warn_if_exposed
from .precompressed import FrontendFiles, PrecompressedFile

log = logging.getLogger("camsensor")

_PLOTLY_FILES: dict[Path, PrecompressedFile] = {}   # one compressed copy per bundle per process
PLACEHOLDER_HTML = """<!doctype html><html><head><meta charset="utf-8"><title>camsensor</title></head>
<body><h1>camsensor</h1><p>The dashboard is not installed here. The API is at <a href="/docs">/docs</a>.</p>
</body></html>"""
UNAUTHORIZED = ("missing or wrong API token: send the header 'Authorization: Bearer <token>' "
                "(the token is the server's CAMSENSOR_API_TOKEN)")


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or Settings.from_env()
    store = Store(settings.data_dir)
    store.initialise()
    runner = JobRunner(store, settings.workers, make_executor(settings))
    previews = Previews(store, runner, int(settings.project_quota_mb * 1024 * 1024), settings.preview_time_limit_s)
    lock = DataDirLock(settings.data_dir)

    @asynccontextmanager
    async def lifespan(app: FastAPI):
        lock.acquire()   # before recovery, which must only see jobs of servers that are gone
        try:
            recover(store)
        except (sqlite3.Error, OSError) as exc:   # e.g. a full disk: serve reads (and 507s) rather than crash-loop
            log.error("could not finish the previous server's work (%s); unfinished analyses stay as they are "
                      "until a restart with free disk space", storage_failure(exc) or exc)
        app.state.demo_seeding = start_demo_seeding(store, runner, settings) if settings.demo else None
        yield
        await app.state.events.stop()
        runner.shutdown()
        with store.connect() as conn:   # the workers are gone: say so now rather than at the next start
            repo.interrupt_unfinished(conn)
            simulations.interrupt_unfinished(conn)
        store.close()
        lock.release()

    app = FastAPI(title="camsensor", version=__version__, lifespan=lifespan,
                  description="Camera calibration plus a range-dependent pixel-noise model R(range) "
                              "from checkerboard images shot at known distances.")
    app.state.settings, app.state.store, app.state.runner, app.state.previews = settings, store, runner, previews

    def read_analyses(ids):
        with store.connect() as conn:
            return repo.get_analyses(conn, ids)

    app.state.events = EventHub(read_analyses, settings.max_event_streams, settings.max_event_streams_per_client)
    errors.install(app)
    # Inside the token check (added after it, so it runs after it): an unauthenticated body is never read.
    app.add_middleware(BodyLimit, max_bytes=int(settings.max_json_mb * 1024 * 1024))
    _install_auth(app, settings)

    app.add_middleware(NoSniff)

    # level 5: the 30k-residual payload in 63 ms and 636 KB; level 9 (the default) takes 290 ms for 620 KB
    app.add_middleware(GZipMiddleware, minimum_size=1000, compresslevel=5)
    app.add_middleware(HeadAsGet)   # outside GZip: a HEAD gets the very headers of its GET
    app.add_middleware(FrontendFiles, root=settings.frontend_dir)   # the page's modules, before all of the above
    if settings.cors_origins:
        app.add_middleware(CORSMiddleware, allow_origins=list(settings.cors_origins),
                           allow_methods=["*"], allow_headers=["*"])
    # outermost: a foreign Host or a cross-site change is refused before anything else runs
    app.add_middleware(SameOrigin, allowed_hosts=settings.allowed_hosts, cors_origins=settings.cors_origins)
    warn_if_exposed(settings.host, settings.api_token)
    for router in ROUTERS:
        app.include_router(router)
    _install_frontend(app, settings.frontend_dir, preload_results=not settings.api_token)
    return app


def _install_auth(app: FastAPI, settings: Settings) -> None:
    if not settings.api_token:
        return
    expected = settings.api_token.encode()

    @app.middleware("http")
    async def require_token(request: Request, call_next):
        path = request.url.path
        if path.startswith("/api/") and path != "/api/health" and request.method != "OPTIONS":
            header = request.headers.get("authorization", "")
            # <img src>, downloads and EventSource cannot send headers: allow ?access_token= too.
            given = header[7:] if header.lower().startswith("bearer ") else request.query_params.get("access_token", "")
            if not hmac.compare_digest(given.strip().encode(), expected):
                return JSONResponse({"detail": UNAUTHORIZED}, status_code=401, headers={"WWW-Authenticate": "Bearer"})
        return await call_next(request)


_ANALYSIS_PAGE = re.compile(r"analyses/(\d+)/?")


def _install_frontend(app: FastAPI, frontend_dir: Path, preload_results: bool = True) -> None:
    """preload_results: False with an API token (api/page_data.py: the HTML is served without one)."""
    index = frontend_dir / "index.html"

    # the slim bundle when scripts/setup.sh could build it, else the wheel's full one (camsensor/vendor.py)
    bundle = plotly_bundle(frontend_dir)
    if bundle.path not in _PLOTLY_FILES:
        _PLOTLY_FILES[bundle.path] = PrecompressedFile(bundle.path, "text/javascript", headers={
            "X-Plotly-Bundle": f"{bundle.kind} {bundle.version or 'unknown'}"})
    plotly_file = _PLOTLY_FILES[bundle.path]
    plotly_file.start()
    app.state.plotly_bundle, app.state.plotly_js = bundle, plotly_file
    if bundle.kind == "full":   # works, only slower: the page waits for 4.8 MB of script instead of 1.2
        log.warning("dashboard: serving %s (the 1.2 MB slim bundle is not in %s/vendor; "
                    "scripts/setup.sh builds it with npm)", bundle.describe(), frontend_dir)
    else:
        log.info("dashboard: serving %s", bundle.describe())

    @app.get("/static/vendor/plotly.min.js", include_in_schema=False)
    def plotly_js(request: Request):
        return plotly_file.response(request)

    app.mount("/static", StaticFiles(directory=frontend_dir, check_dir=False), name="static")

    @app.get("/{path:path}", include_in_schema=False)
    def spa(path: str, request: Request):
        """Every other GET is a dashboard URL (/projects/3, /analyses/7 ...): reloads and shared links work."""
        if path == "api" or path.startswith("api/"):
            allowed = errors.allowed_methods(request)   # a POST-only endpoint: GET is the wrong method there
            if allowed:
                return JSONResponse({"detail": "Method Not Allowed"}, status_code=405,
                                    headers={"Allow": ", ".join(sorted(allowed))})
            return JSONResponse({"detail": f"no such endpoint: GET /{path}"}, status_code=404)
        if not index.is_file():
            return HTMLResponse(PLACEHOLDER_HTML)
        page = _ANALYSIS_PAGE.fullmatch(path)
        if not (preload_results and page):
            return FileResponse(index, media_type="text/html", headers={"Cache-Control": "no-cache"})
        head, mark, tail = index.read_text(encoding="utf-8").partition(page_data.MARK)
        store, analysis_id = request.app.state.store, int(page.group(1))

        def parts():
            # the head (plotly.js, the stylesheet, the modules) goes out before the data is read:
            # the browser fetches them while the server parses the result (seconds on a cold cache)
            yield head
            yield page_data.page_extras(store, analysis_id) if mark else ""
            yield tail

        return StreamingResponse(parts(), media_type="text/html; charset=utf-8", headers={"Cache-Control": "no-cache"})

"""A large, never-changing static file (plotly.js, 1.5 or 4.8 MB) served gzip-compressed from memory.

GZipMiddleware would compress it again on every request, at level 9: 0.27 s of server time per
page load before the browser can even start on it. Here it is compressed once per process, in a
background thread started with the app, and then costs a memory copy. Browsers that send no
`Accept-Encoding: gzip` get the plain file.
"""

from __future__ import annotations

import gzip
import threading
from pathlib import Path

from fastapi import Request, Response
from fastapi.responses import FileResponse

from .etags import none_match

COMPRESS_LEVEL = 6        # 1.47 MB for the full plotly.js (0.41 MB slim), within 1% of level 9, at half the time
WAIT_S = 10.0             # a request that comes before the compression is done waits this long at most


class PrecompressedFile:
    def __init__(self, path: Path, media_type: str, max_age_s: int = 86400, headers: dict[str, str] | None = None):
        self.path, self.media_type = path, media_type
        self.headers = {"Cache-Control": f"public, max-age={max_age_s}", "Vary": "Accept-Encoding", **(headers or {})}
        self._gzip: bytes | None = None
        self._etag = ""
        self._done = threading.Event()
        self._lock = threading.Lock()
        self._started = False

    def start(self) -> None:
        """Begin compressing in the background (once per process, however many apps use it)."""
        with self._lock:
            if self._started:
                return
            self._started = True
        threading.Thread(target=self._compress, name="gzip-static", daemon=True).start()

    def _compress(self) -> None:
        try:
            stat = self.path.stat()
            self._etag = f'"{stat.st_mtime_ns:x}-{stat.st_size:x}-gz"'
            self._gzip = gzip.compress(self.path.read_bytes(), COMPRESS_LEVEL, mtime=0)
        except OSError:
            self._gzip = None     # served plain (FileResponse then reports a missing file itself)
        finally:
            self._done.set()

    def response(self, request: Request) -> Response:
        self.start()
        if "gzip" in request.headers.get("accept-encoding", "").lower() and self._done.wait(WAIT_S) and self._gzip:
            headers = {**self.headers, "ETag": self._etag}
            if none_match(request.headers.get("if-none-match"), self._etag):
                return Response(status_code=304, headers=headers)
            return Response(self._gzip, media_type=self.media_type, headers={**headers, "Content-Encoding": "gzip"})
        return FileResponse(self.path, media_type=self.media_type, headers=self.headers)


class FrontendFiles:
    """Pure ASGI: the dashboard's own modules and stylesheet (GET or HEAD /static/**.js|.css,
    vendor/ excepted) from memory, gzip-compressed once per file version (checked with one stat
    per request). A page asks for ~28 of them at once, each of which took ~2.5 ms of server time
    through the middleware stack and StaticFiles' thread hops, ahead of the page's data requests
    on the same server. Anything else goes on to the app (a missing file: StaticFiles' 404)."""

    TYPES = {".js": b"text/javascript; charset=utf-8", ".css": b"text/css; charset=utf-8"}

    def __init__(self, app, root: Path, prefix: str = "/static/"):
        self.app, self.root, self.prefix = app, Path(root).resolve(), prefix
        self._files: dict[Path, tuple] = {}   # path -> (stat key, etag, plain bytes, gzip bytes)

    def _lookup(self, path: str):
        rel = path[len(self.prefix):]
        kind = self.TYPES.get(Path(rel).suffix)
        if kind is None or rel.startswith(("vendor/", "/")) or ".." in rel.split("/") or "\\" in rel or "\0" in rel:
            return None
        try:
            file = (self.root / rel).resolve()
            if not file.is_relative_to(self.root):   # a symlink out of the frontend
                return None
            st = file.stat()
        except (OSError, ValueError):
            return None
        key = (st.st_mtime_ns, st.st_size)
        entry = self._files.get(file)
        if entry is None or entry[0] != key:
            try:
                plain = file.read_bytes()
            except OSError:
                return None
            entry = (key, f'"{st.st_mtime_ns:x}-{st.st_size:x}"'.encode(), plain, gzip.compress(plain, COMPRESS_LEVEL, mtime=0))
            self._files[file] = entry
        return kind, entry

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http" or scope["method"] not in ("GET", "HEAD") or not scope["path"].startswith(self.prefix):
            return await self.app(scope, receive, send)
        found = self._lookup(scope["path"])
        if found is None:
            return await self.app(scope, receive, send)
        kind, (_key, etag, plain, packed) = found
        request = {k.lower(): v for k, v in scope["headers"]}
        headers = [(b"content-type", kind), (b"etag", etag), (b"vary", b"accept-encoding"), (b"x-content-type-options", b"nosniff")]
        if none_match((request.get(b"if-none-match") or b"").decode("latin-1"), etag.decode("latin-1")):
            await send({"type": "http.response.start", "status": 304, "headers": headers})
            await send({"type": "http.response.body", "body": b""})
            return
        body = plain
        if b"gzip" in request.get(b"accept-encoding", b"").lower():
            body = packed
            headers.append((b"content-encoding", b"gzip"))
        headers.append((b"content-length", str(len(body)).encode()))
        await send({"type": "http.response.start", "status": 200, "headers": headers})
        await send({"type": "http.response.body", "body": b"" if scope["method"] == "HEAD" else body})

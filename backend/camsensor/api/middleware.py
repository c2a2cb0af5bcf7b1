"""Pure ASGI middleware: requests only from this server's own pages and names, a cap on request
bodies, HEAD wherever GET works, and no content sniffing.

Pure ASGI (not BaseHTTPMiddleware) so that a refused request is answered before its body is
read, and nothing is buffered beyond the cap.
"""

from __future__ import annotations

import ipaddress
import json
import logging
import re
from urllib.parse import urlsplit

from starlette.exceptions import HTTPException

UPLOAD_PATH = re.compile(r"^/api/sessions/[^/]+/images/?$")   # streamed by api/multipart.py, capped per file
SAFE_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})
log = logging.getLogger("camsensor")


def _plain(status: int, detail: str, headers: tuple = ()):
    body = json.dumps({"detail": detail}).encode()
    start = {"type": "http.response.start", "status": status,
             "headers": [(b"content-type", b"application/json"), (b"content-length", str(len(body)).encode()),
                         (b"connection", b"close"), *headers]}
    return start, {"type": "http.response.body", "body": body}


class BodyLimit:
    """Every request body but an image upload: at most `max_bytes` (JSON bodies are parsed whole,
    so a 200 MB one cost 600 MB of memory before its 422). A declared Content-Length over the cap
    is refused unread; a chunked body is refused as soon as it passes the cap."""

    def __init__(self, app, max_bytes: int, setting: str = "CAMSENSOR_MAX_JSON_MB"):
        self.app, self.max_bytes, self.setting = app, max_bytes, setting

    def _detail(self, size: str) -> str:
        return (f"the request body is {size}, the limit is {self.max_bytes / 1024 / 1024:g} MB ({self.setting}); "
                "images go to POST /api/sessions/{id}/images")

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http" or (scope["method"] == "POST" and UPLOAD_PATH.match(scope["path"])):
            return await self.app(scope, receive, send)
        declared = dict(scope["headers"]).get(b"content-length")
        if declared is not None:
            try:
                size = int(declared)
            except ValueError:
                size = -1
            if size > self.max_bytes:
                for message in _plain(413, self._detail(f"{size / 1024 / 1024:.1f} MB")):
                    await send(message)
                return
        received = 0

        async def capped_receive():
            nonlocal received
            message = await receive()
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > self.max_bytes:   # an HTTPException: FastAPI's body reader passes it on as is
                    raise HTTPException(413, self._detail(f"more than {self.max_bytes / 1024 / 1024:g} MB"))
            return message

        await self.app(scope, capped_receive, send)


class HeadAsGet:
    """HEAD is GET without the body: same status and headers (Content-Length and Content-Type
    of the GET), for every route, the dashboard and image files included. FastAPI routes only
    answer the methods they declare, so HEAD was a 405 everywhere but the static files."""

    def __init__(self, app):
        self.app = app

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http" or scope["method"] != "HEAD":
            return await self.app(scope, receive, send)
        done = False

        async def head_send(message):
            nonlocal done
            if done:
                return
            if message["type"] == "http.response.start":
                await send(message)
            elif message["type"] == "http.response.body":
                done = True            # one empty body ends the answer
                await send({"type": "http.response.body", "body": b"", "more_body": False})
                if message.get("more_body"):
                    raise _HeadDone    # a stream (SSE, a large file) is stopped, not run to its end

        async def head_receive():
            if done:
                return {"type": "http.disconnect"}
            return await receive()

        try:
            await self.app({**scope, "method": "GET"}, head_receive, head_send)
        except _HeadDone:
            pass


class _HeadDone(Exception):
    pass


class NoSniff:
    """X-Content-Type-Options: nosniff on every answer (browsers must take each content type as
    sent: images stay images). Pure ASGI: a BaseHTTPMiddleware here cost every request a task and
    a memory stream (a live-capture frame's answer waited for them)."""

    def __init__(self, app):
        self.app = app

    async def __call__(self, scope, receive, send):
        if scope["type"] != "http":
            return await self.app(scope, receive, send)

        async def nosniff_send(message):
            if message["type"] == "http.response.start":
                headers = list(message.get("headers", []))
                if not any(k.lower() == b"x-content-type-options" for k, _ in headers):
                    headers.append((b"x-content-type-options", b"nosniff"))
                message = {**message, "headers": headers}
            await send(message)

        await self.app(scope, receive, nosniff_send)


class SameOrigin:
    """What a page on another site could make a browser send is refused, token or not:
    - a Host this server does not answer to: DNS rebinding points a name the attacker owns
      (evil.example) at 127.0.0.1, and the browser then lets that site's page read and write
      everything here. Served: IP addresses (a page cannot rebind a literal address), localhost
      and *.localhost (browsers resolve those themselves), and CAMSENSOR_ALLOWED_HOSTS;
    - a state change (any method but GET, HEAD, OPTIONS) that a browser marks as coming from
      another site: an Origin that is not this server's own address, a configured name or a
      CORS origin, or, without an Origin, Sec-Fetch-Site "cross-site" or "same-site" (another
      port of localhost is another site). Clients that send neither (curl, scripts) are not
      browsers and pass. With no API token (the default) this is what stops a cross-site
      upload, rerun or cancel; with one, the token does too.
    """

    def __init__(self, app, allowed_hosts: tuple[str, ...] = (), cors_origins: tuple[str, ...] = ()):
        self.app = app
        self.any_host = "*" in allowed_hosts
        self.names = {_name(h) for h in allowed_hosts if h != "*" and not h.startswith("*.")}
        self.suffixes = tuple(h[1:].lower() for h in allowed_hosts if h.startswith("*."))
        self.cors_origins = {o.rstrip("/").lower() for o in cors_origins}

    async def __call__(self, scope, receive, send):
        if scope["type"] not in ("http", "websocket"):
            return await self.app(scope, receive, send)
        headers = {k.decode("latin-1"): v.decode("latin-1") for k, v in scope["headers"]}
        host = headers.get("host")
        if host is not None and not self._serves(host):
            port = (scope.get("server") or (None, 8000))[1]
            return await _refuse(send, 400, f"this server does not answer to the host name {_name(host)!r} (a page "
                                            f"of another site can point such a name at it): open it as "
                                            f"http://127.0.0.1:{port}/ or add the name to CAMSENSOR_ALLOWED_HOSTS")
        if scope["type"] == "http" and scope["method"] not in SAFE_METHODS:
            foreign = self._foreign(headers, host)
            if foreign:
                return await _refuse(send, 403, f"refused: a page of {foreign} may not change data here (this "
                                                "server takes changes only from its own pages; other sites' "
                                                "origins go in CAMSENSOR_CORS_ORIGINS)")
        return await self.app(scope, receive, send)

    def _serves(self, host: str) -> bool:
        name = _name(host)
        if self.any_host or _is_address(name) or name == "localhost" or name.endswith(".localhost"):
            return True
        return self._named(name)

    def _named(self, name: str) -> bool:
        return name in self.names or any(name.endswith(suffix) for suffix in self.suffixes)

    def _foreign(self, headers: dict[str, str], host: str | None) -> str | None:
        """The other site a browser says the request comes from, or None."""
        origin = headers.get("origin")
        if origin is not None:
            if origin.rstrip("/").lower() in self.cors_origins:
                return None
            parts = urlsplit(origin)
            own = host is not None and _netloc(parts.scheme, parts.netloc) == _netloc(parts.scheme, host)
            named = parts.hostname is not None and self._named(parts.hostname)
            return None if own or named else (origin if origin != "null" else "an opaque origin (a file or sandbox)")
        site = headers.get("sec-fetch-site")
        if site in ("cross-site", "same-site"):
            return f"another site (Sec-Fetch-Site: {site})"
        return None


def _name(host: str) -> str:
    """The host name of a Host header or setting: no port, no brackets, lower case, no final dot."""
    host = host.strip().lower()
    if host.startswith("["):
        return host[1:host.find("]")] if "]" in host else host
    if host.count(":") == 1:
        host = host.split(":")[0]
    return host.rstrip(".")


def _is_address(name: str) -> bool:
    try:
        ipaddress.ip_address(name)
    except ValueError:
        return False
    return True


def _netloc(scheme: str, netloc: str) -> str:
    """host:port with the scheme's default port written out, for comparing origins."""
    netloc = netloc.lower()
    if netloc.rsplit("]", 1)[-1].count(":") == 0:
        netloc += ":443" if scheme == "https" else ":80"
    return netloc


async def _refuse(send, status: int, detail: str) -> None:
    for message in _plain(status, detail):
        await send(message)


def warn_if_exposed(host: str, api_token: str | None) -> None:
    """Beyond loopback without a token, anyone who reaches the port reads and changes everything."""
    loopback = host == "localhost" or (_is_address(host) and ipaddress.ip_address(host).is_loopback)
    if api_token is None and not loopback:
        log.warning("serving on %s without CAMSENSOR_API_TOKEN: anyone who can reach this port can read, change "
                    "and delete every project; set a token (docs/security.md)", host)

"""Errors as {"detail": "<one readable line>"}: 404 unknown ids, 409 wrong state, 422 bad input."""

from __future__ import annotations

import logging
import re
import sqlite3

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from starlette.exceptions import HTTPException as StarletteHTTPException

from ..store.db import storage_failure
from ..store.errors import Conflict, InvalidInput, NotFound
from .bodies import Error

log = logging.getLogger("camsensor.api")

_PREFIXES = ("Value error, ", "Assertion failed, ")

# Declared on every API router, so the OpenAPI schema says what errors look like (FastAPI's
# default 422 schema is a list of pydantic errors; this API answers one line in `detail`).
RESPONSES = {
    400: {"model": Error, "description": "a body that cannot be parsed at all (e.g. not UTF-8)"},
    401: {"model": Error, "description": "missing or wrong API token (only when CAMSENSOR_API_TOKEN is set)"},
    404: {"model": Error, "description": "an unknown id"},
    409: {"model": Error, "description": "the current state does not allow it"},
    413: {"model": Error, "description": "a body or uploaded file over its limit, with the setting to raise"},
    422: {"model": Error, "description": "invalid input, with the reason"},
    429: {"model": Error, "description": "too many open event streams (per client or in total)"},
    507: {"model": Error, "description": "the server cannot write to its data dir (disk full, read-only)"},
}
STORAGE_FAILED = ("the server cannot write to its data dir ({reason}); nothing was changed: free disk space "
                  "(or make the data dir writable) and retry")


def describe_validation_error(exc: RequestValidationError) -> str:
    """pydantic's error list -> "range_cm: lo must be smaller than hi; name: field required"."""
    parts = []
    for err in exc.errors():
        loc = [str(p) for p in err.get("loc", ()) if p not in ("body", "query", "path", "header")]
        # Drop pydantic's union branch names ("str", "int", "list[float]") from the location.
        loc = [p for p in loc if not any(c in p for c in "[]") and p not in ("str", "int", "float", "bool")]
        msg = str(err.get("msg", "invalid value"))
        for prefix in _PREFIXES:
            if msg.startswith(prefix):
                msg = msg[len(prefix):]
        if err.get("type") == "missing":
            msg = "is required"
        elif err.get("type") == "extra_forbidden":
            msg = "is not a known field"
        elif err.get("type") == "json_invalid":
            msg = "the body is not valid JSON" + (f" ({err['ctx']['error']})" if err.get("ctx") else "")
            loc = []
        text = f"{'.'.join(loc)}: {msg}" if loc else msg
        if text not in parts:
            parts.append(text)
    return "; ".join(parts[:5]) or "invalid request"


def install(app: FastAPI) -> None:
    @app.exception_handler(RequestValidationError)
    async def _validation(_request: Request, exc: RequestValidationError):
        return JSONResponse({"detail": describe_validation_error(exc)}, status_code=422)

    @app.exception_handler(NotFound)
    async def _not_found(_request: Request, exc: NotFound):
        return JSONResponse({"detail": str(exc)}, status_code=404)

    @app.exception_handler(Conflict)
    async def _conflict(_request: Request, exc: Conflict):
        return JSONResponse({"detail": str(exc)}, status_code=409)

    @app.exception_handler(StarletteHTTPException)
    async def _http(request: Request, exc: StarletteHTTPException):
        headers = dict(exc.headers or {})
        if exc.status_code == 405:   # Starlette lists only the first matching route's methods
            headers["Allow"] = ", ".join(sorted(allowed_methods(request)))
        return JSONResponse({"detail": str(exc.detail)}, status_code=exc.status_code, headers=headers)

    @app.exception_handler(sqlite3.OperationalError)
    async def _storage(_request: Request, exc: sqlite3.OperationalError):
        reason = storage_failure(exc)
        if reason is None:
            raise exc   # a bug: a 500, logged
        log.error("cannot write the database: %s", reason)
        return JSONResponse({"detail": STORAGE_FAILED.format(reason=reason)}, status_code=507)

    @app.exception_handler(InvalidInput)
    async def _invalid(_request: Request, exc: InvalidInput):
        return JSONResponse({"detail": str(exc)}, status_code=422)


def allowed_methods(request: Request) -> set[str]:
    """Every method the API documents at this path (for the Allow header of a 405)."""
    path = request.scope["path"]
    methods = set()
    for template, operations in request.app.openapi()["paths"].items():   # cached after the first call
        pieces = re.split(r"\{[^}]+\}", template)
        if re.fullmatch("[^/]+".join(re.escape(p) for p in pieces), path):
            methods |= {m.upper() for m in operations}
    return methods

"""Errors as {"detail": "<one readable line>"}: 404 unknown ids, 409 wrong state, 422 bad input."""

from __future__ import annotations

import logging

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse

from ..store.errors import Conflict, InvalidInput, NotFound

log = logging.getLogger("camsensor.api")

_PREFIXES = ("Value error, ", "Assertion failed, ")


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

    @app.exception_handler(InvalidInput)
    async def _invalid(_request: Request, exc: InvalidInput):
        return JSONResponse({"detail": str(exc)}, status_code=422)

"""If-None-Match against an entity tag (RFC 9110, 13.1.2): `*`, a list, weak tags (W/"...") all match."""

from __future__ import annotations


def none_match(header: str | None, etag: str) -> bool:
    """Whether an If-None-Match header matches `etag` (weak comparison: W/ is ignored on both sides)."""
    if not header:
        return False
    if header.strip() == "*":
        return True
    mine = etag.strip().removeprefix("W/")
    return any(tag.strip().removeprefix("W/") == mine for tag in header.split(","))

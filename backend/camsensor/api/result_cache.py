"""Analysis results parsed once and their views compressed once, in this process.

A result never changes once written, so the parsed document (with "image_id" on each image row,
from the analysis' input snapshot) is kept for the last few analyses asked for, and each view of
it (result_slices.py) as gzip-compressed JSON beside it.
"""

from __future__ import annotations

import gzip
import json
import threading
from collections import OrderedDict

from ..store import repo

_cache: OrderedDict[tuple[str, int], dict] = OrderedDict()
_cache_lock = threading.Lock()
_loading: dict[tuple[str, int], threading.Lock] = {}   # one parse per result at a time
_CACHE_SIZE = 8
# Views of the cached documents as gzip-compressed JSON, made once: the 30k-corner residuals
# took ~150 ms of server time to encode and compress on every page load. They go when their
# document leaves _cache.
_encoded: dict[tuple[str, int], tuple[dict, dict[str, bytes]]] = {}   # key -> (the document, {view: gzip})
ENCODE_LEVEL = 6


def load(conn, db_path, analysis_id: int) -> dict:
    """The result document with "image_id" on each image row; parsed once, then cached
    (results never change once written)."""
    key = (str(db_path), analysis_id)
    state = repo.analysis_state(conn, analysis_id)   # 404 for unknown ids, even when cached
    with _cache_lock:
        if key in _cache and state == "succeeded":
            _cache.move_to_end(key)
            return _cache[key]
        loading = _loading.setdefault(key, threading.Lock())
    # The page asks for several views of one result at once: parse it once, not once per request.
    with loading:
        with _cache_lock:
            if key in _cache and state == "succeeded":
                _cache.move_to_end(key)
                return _cache[key]
        try:
            return _parse(conn, analysis_id, key)
        finally:
            with _cache_lock:
                _loading.pop(key, None)


def _parse(conn, analysis_id: int, key) -> dict:
    doc = repo.get_result(conn, analysis_id)            # 409 with the reason if there is none
    ids = {img["name"]: img["image_id"] for img in repo.analysis_inputs(conn, analysis_id)["images"]}
    for row in doc.get("images", []):
        row["image_id"] = ids.get(row["name"])
    with _cache_lock:
        _cache[key] = doc
        _encoded.pop(key, None)
        while len(_cache) > _CACHE_SIZE:
            _encoded.pop(_cache.popitem(last=False)[0], None)
    return doc


def encoded(conn, db_path, analysis_id: int, view: str, make) -> bytes:
    """make(doc) as gzip-compressed JSON; kept while the document is cached (load() caches
    finished results only: any other is encoded anew each time)."""
    doc = load(conn, db_path, analysis_id)
    key = (str(db_path), analysis_id)
    with _cache_lock:
        of, views = _encoded.get(key, (None, {}))
        if of is doc and view in views:
            return views[view]
    packed = gzip.compress(dumps(make(doc)).encode(), ENCODE_LEVEL, mtime=0)
    with _cache_lock:
        if _cache.get(key) is doc:
            of, views = _encoded.get(key, (None, {}))
            if of is not doc:
                _encoded[key] = (doc, views := {})
            views[view] = packed
    return packed


def dumps(value) -> str:
    return json.dumps(value, separators=(",", ":"))

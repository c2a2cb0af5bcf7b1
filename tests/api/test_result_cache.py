"""The result views the dashboard asks for on every visit are encoded once per cached document."""

from __future__ import annotations

import gzip
import json

from camsensor.api import result_cache


def test_a_view_is_encoded_once_while_its_document_is_cached(monkeypatch):
    doc, newer = {"x": [0.5, 1.25]}, {"x": [2.0]}
    key = ("/data/db.sqlite", 7)
    monkeypatch.setattr(result_cache, "_cache", {key: doc})
    monkeypatch.setattr(result_cache, "_encoded", {})
    monkeypatch.setattr(result_cache, "load", lambda conn, db_path, analysis_id: result_cache._cache[(str(db_path), analysis_id)])
    calls = []

    def make(d):
        calls.append(d)
        return {"sum": sum(d["x"]), "n": len(d["x"])}

    first = result_cache.encoded(None, key[0], 7, "totals", make)
    assert json.loads(gzip.decompress(first)) == {"sum": 1.75, "n": 2}   # oracle: make(doc) itself
    assert result_cache.encoded(None, key[0], 7, "totals", make) is first and len(calls) == 1
    # another view of the same document is its own entry
    assert json.loads(gzip.decompress(result_cache.encoded(None, key[0], 7, "n", lambda d: len(d["x"])))) == 2
    # the document was parsed anew (evicted, then loaded again): its views are made anew
    result_cache._cache[key] = newer
    assert json.loads(gzip.decompress(result_cache.encoded(None, key[0], 7, "totals", make))) == {"sum": 2.0, "n": 1}
    assert calls == [doc, newer]


def test_a_document_that_is_not_cached_is_encoded_every_time(monkeypatch):
    """load() caches finished results only; anything else it returns is never kept."""
    monkeypatch.setattr(result_cache, "_cache", {})
    monkeypatch.setattr(result_cache, "_encoded", {})
    monkeypatch.setattr(result_cache, "load", lambda conn, db_path, analysis_id: {"x": [1.0]})
    calls = []
    for _ in range(2):
        result_cache.encoded(None, "db", 1, "v", lambda d: calls.append(1) or d)
    assert len(calls) == 2 and result_cache._encoded == {}


def test_the_eviction_of_a_document_drops_its_views(monkeypatch):
    monkeypatch.setattr(result_cache, "_cache", result_cache.OrderedDict())
    monkeypatch.setattr(result_cache, "_encoded", {})
    monkeypatch.setattr(result_cache.repo, "get_result", lambda conn, analysis_id: {"images": [], "n": analysis_id})
    monkeypatch.setattr(result_cache.repo, "analysis_inputs", lambda conn, analysis_id: {"images": []})
    for i in range(result_cache._CACHE_SIZE + 1):
        result_cache._parse(None, i, ("db", i))
        result_cache._encoded[("db", i)] = (result_cache._cache[("db", i)], {"v": b"..."})
    assert ("db", 0) not in result_cache._cache and ("db", 0) not in result_cache._encoded
    assert len(result_cache._encoded) == len(result_cache._cache) == result_cache._CACHE_SIZE

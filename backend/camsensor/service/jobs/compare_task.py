"""The comparison task: two analyses' noise models compared by a paired image bootstrap (core/compare.py).

Its 999 resamples are CPU work, so they run in a worker, not in the web process; the web process
sends only what the method reads of each result (`comparable`) and the photos' content hashes.
"""

from __future__ import annotations

from . import outcome
from .channel import Channel

# What core.compare.compare_analyses reads of a result document
COMPARED_KEYS = ("image_sums", "fit_source", "groups")


def comparable(result: dict) -> dict:
    """The part of a result document the comparison reads (a few KB of a document of megabytes)."""
    out = {k: result.get(k) for k in COMPARED_KEYS}
    out["groups"] = [{"source": g.get("source"), "label": g.get("label")} for g in result.get("groups") or []]
    out["sensor_model"] = {"range_model": {"form": ((result.get("sensor_model") or {}).get("range_model") or {})
                                           .get("form")}}
    return out


def compare(_channel: Channel, result_a: dict, result_b: dict, photo_a: dict, photo_b: dict) -> bytes:
    """compare_analyses of the two (comparable) results, photos paired by content: photo_x maps
    each image name of result x to its photo's sha256. JSON bytes."""
    from ...core.compare import compare_analyses

    return outcome.encode(compare_analyses(result_a, result_b, photo_a=photo_a, photo_b=photo_b))

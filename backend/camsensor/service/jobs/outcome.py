"""Task results as plain data: JSON bytes written by the worker, read and checked by the web process.

A worker may be on another machine (Dask), and whoever controls it controls what it sends. So
nothing a task returns is unpickled as an object here: every task returns bytes (JSON, or a JPEG
for previews), and these readers parse them with the standard JSON parser (no NaN, no code) and
check their shape before anything is stored. What fails a check becomes the job's failure
reason (BadOutcome), never a crash of the server.
"""

from __future__ import annotations

import json
import math

from .channel import json_safe

MB = 1024 * 1024
MAX_RESULT_BYTES = 512 * MB      # a 405-image analysis result is ~5 MB
MAX_DETECTION_BYTES = 64 * MB    # one detection chunk (a 50 MP board of 10,000 corners is ~0.5 MB)
MAX_PREVIEW_BYTES = 64 * MB      # a native-size JPEG of a 50 MP image
MAX_TEXT_CHARS = 2000            # a reason or a message


class BadOutcome(ValueError):
    """What a worker sent is not what its task returns; the message says what is wrong."""


def encode(value) -> bytes:
    """The worker's side: strict JSON bytes (NaN and inf become null). Most values hold neither, and
    are written as they are; only one that does is walked to replace them (the walk visits every
    number: 2 ms of a live-capture frame's 20)."""
    try:
        return json.dumps(value, allow_nan=False, separators=(",", ":")).encode()
    except ValueError:   # a NaN or an infinity somewhere
        return json.dumps(json_safe(value), allow_nan=False, separators=(",", ":")).encode()


def _reject_constant(name: str):
    raise BadOutcome(f"a worker sent {name}, which is not JSON")


def _parse(data, limit: int, what: str):
    if not isinstance(data, (bytes, bytearray)):
        raise BadOutcome(f"a worker sent {type(data).__name__} for the {what}, not bytes")
    if len(data) > limit:
        raise BadOutcome(f"a worker sent {len(data) / MB:.0f} MB for the {what}, over the {limit / MB:.0f} MB limit")
    try:
        return json.loads(data, parse_constant=_reject_constant)
    except (ValueError, RecursionError) as exc:
        raise BadOutcome(f"a worker sent a {what} that is not valid JSON ({str(exc)[:200]})") from None


def read_document(data, what: str = "result") -> dict:
    """An analysis, simulation or comparison result: a JSON object."""
    doc = _parse(data, MAX_RESULT_BYTES, what)
    if not isinstance(doc, dict):
        raise BadOutcome(f"a worker sent a {what} that is not a JSON object")
    return doc


def read_analysis_result(data) -> dict:
    doc = read_document(data, "analysis result")
    for key, kind in (("sensor_model", dict), ("images", list)):
        if not isinstance(doc.get(key), kind):
            raise BadOutcome(f"a worker sent an analysis result without its {key!r}")
    return doc


def read_simulation_result(data) -> dict:
    doc = read_document(data, "simulation result")
    if not isinstance(doc.get("settings"), dict):
        raise BadOutcome("a worker sent a simulation result without its 'settings'")
    return doc


def _finite(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _text(value, what: str) -> str | None:
    if value is None:
        return None
    if not isinstance(value, str):
        raise BadOutcome(f"a worker sent a {what} that is not text")
    return value[:MAX_TEXT_CHARS]


def check_detection(det, name: str) -> dict:
    """A Detection.to_dict() as the store keeps it, checked field by field (with `name`, the
    image's own name, whatever the worker said)."""
    if not isinstance(det, dict) or not isinstance(det.get("found"), bool):
        raise BadOutcome(f"a worker sent a detection of {name!r} that is not a detection")
    corners, ids = det.get("corners_px") or [], det.get("ids") or []
    if not (isinstance(corners, list) and isinstance(ids, list) and len(corners) == len(ids)):
        raise BadOutcome(f"a worker sent a detection of {name!r} whose corners and ids do not match")
    if not all(isinstance(c, list) and len(c) == 2 and _finite(c[0]) and _finite(c[1]) for c in corners):
        raise BadOutcome(f"a worker sent a detection of {name!r} with corners that are not pairs of numbers")
    if not all(isinstance(i, int) and not isinstance(i, bool) and 0 <= i < 10**7 for i in ids):
        raise BadOutcome(f"a worker sent a detection of {name!r} with corner ids that are not small integers")
    size = det.get("image_size_px")
    if size is not None and not (isinstance(size, list) and len(size) == 2
                                 and all(isinstance(v, int) and 0 < v < 10**6 for v in size)):
        raise BadOutcome(f"a worker sent a detection of {name!r} with an image size that is not 2 integers")
    square = det.get("square_px")
    if square is not None and not _finite(square):
        raise BadOutcome(f"a worker sent a detection of {name!r} with a square size that is not a number")
    if det["found"] and not corners:
        raise BadOutcome(f"a worker sent a detection of {name!r} that was found without corners")
    seen = det.get("board_seen")
    if seen is not None and not (isinstance(seen, list) and len(seen) == 2
                                 and all(isinstance(v, int) and not isinstance(v, bool) and 0 < v < 10**4 for v in seen)):
        raise BadOutcome(f"a worker sent a detection of {name!r} with a measured board size that is not 2 integers")
    colour = det.get("colour_offset_px")
    if colour is not None and not (isinstance(colour, list) and len(colour) == 2 and all(map(_finite, colour))):
        raise BadOutcome(f"a worker sent a detection of {name!r} with a colour offset that is not 2 numbers")
    cov = det.get("corner_cov_px2")   # a variance the worker could not compute is null (encode)
    if cov is not None and not (isinstance(cov, list) and len(cov) == len(ids) and all(
            isinstance(row, list) and len(row) == 3 and all(v is None or _finite(v) for v in row) for row in cov)):
        raise BadOutcome(f"a worker sent a detection of {name!r} whose corner covariances do not match its corners")
    return {"name": name, "found": det["found"], "reason": _text(det.get("reason"), "reason"),
            "image_size_px": size, "corners_px": corners, "ids": ids,
            "detector": _text(det.get("detector"), "detector"), "square_px": square,
            "board_seen": seen, "colour_offset_px": colour, "corner_cov_px2": cov}


def read_detections(data, names: list[str]) -> list[dict | None]:
    """One checked detection per name, in order; None where the worker could not see the image
    (a Dask worker in `auto` mode, which the server then sends the bytes)."""
    dets = _parse(data, MAX_DETECTION_BYTES, "detections")
    if not isinstance(dets, list) or len(dets) != len(names):
        raise BadOutcome(f"a worker sent {len(dets) if isinstance(dets, list) else 'no list of'} detections "
                         f"for {len(names)} images")
    return [None if det is None else check_detection(det, name) for det, name in zip(dets, names)]


def read_jpeg(data) -> bytes:
    if not isinstance(data, (bytes, bytearray)) or len(data) > MAX_PREVIEW_BYTES or data[:3] != b"\xff\xd8\xff":
        raise BadOutcome("a worker sent a preview that is not a JPEG")
    return bytes(data)

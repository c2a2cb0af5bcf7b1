"""Property-based fuzzing of two parsers (hypothesis), shared by the bounded CI run
(tests/hardening/test_fuzz_parsers.py: a few seconds a property) and the long run
(bench/fuzz_long.py --minutes N).

Properties:
- the corners-file reader (core/corners_file.py detections_from_corners_json, which `camsensor
  analyze --corners` calls) never raises anything but ValueError, and its message is one
  non-empty line; a valid document, mutated anywhere, keeps to that;
- the multipart reader (api/multipart.py) gives back exactly the parts that were encoded
  (names, bytes, order), whatever the chunking of the stream; on arbitrary bytes it raises
  nothing but InvalidInput (a 422), never leaves a temporary file, and never a 500.
"""

from __future__ import annotations

import asyncio
import json

from hypothesis import assume, strategies as st

BOARD = {"type": "chessboard", "cols": 4, "rows": 3, "square_mm": 20}

# --------------------------------------------------------------------------- corners files

json_scalars = (st.none() | st.booleans() | st.integers() | st.sampled_from([2 ** 63, 2 ** 70, 10 ** 400])
                | st.floats(allow_nan=True, allow_infinity=True) | st.text(max_size=20))
json_values = st.recursive(json_scalars, lambda inner: st.lists(inner, max_size=6)
                           | st.dictionaries(st.text(max_size=12), inner, max_size=6), max_leaves=40)


def _valid_doc(n_images: int, with_ids: bool) -> dict:
    corners = [[10.0 + 20 * c, 10.0 + 20 * r] for r in range(3) for c in range(4)]
    images = []
    for k in range(n_images):
        item = {"name": f"img{k}.png", "session": "60-90cm", "corners_px": corners}
        if with_ids:
            item["ids"] = list(range(12))
        images.append(item)
    return {"image_size_px": [640, 480], "board": dict(BOARD), "images": images}


EXTREMES = [2 ** 63, -(2 ** 63) - 1, 2 ** 70, 10 ** 400, -(10 ** 400), 1e308, -0.0, 0, -1]


def _number_paths(node, path=()):
    if isinstance(node, dict):
        for k, v in node.items():
            yield from _number_paths(v, path + (k,))
    elif isinstance(node, list):
        for k, v in enumerate(node):
            yield from _number_paths(v, path + (k,))
    elif isinstance(node, (int, float)) and not isinstance(node, bool):
        yield path


@st.composite
def mutated_corner_docs(draw):
    """A valid corners document with one to three values replaced, anywhere in the tree."""
    doc = _valid_doc(draw(st.integers(1, 3)), draw(st.booleans()))
    if draw(st.integers(0, 2)) == 0:   # a number at its extreme: where parsers overflow
        leaves = list(_number_paths(doc))
        *path, last = draw(st.sampled_from(leaves))
        parent = doc
        for key in path:
            parent = parent[key]
        parent[last] = draw(st.sampled_from(EXTREMES))
        return doc
    for _ in range(draw(st.integers(1, 3))):
        node, path = doc, []
        while isinstance(node, (dict, list)) and node and draw(st.integers(0, 5)) > 0:   # mostly deep
            key = draw(st.sampled_from(sorted(node) if isinstance(node, dict) else range(len(node))))
            path.append(key)
            node = node[key]
        if not path:
            return draw(json_values)
        parent = doc
        for key in path[:-1]:
            parent = parent[key]
        if draw(st.integers(0, 4)) == 0 and isinstance(parent, dict):
            del parent[path[-1]]
        else:
            parent[path[-1]] = draw(json_values)
    return doc


def check_corners_reader(doc) -> None:
    from camsensor.core.corners_file import detections_from_corners_json

    text = json.dumps(doc)            # what the CLI reads: the document through JSON and back
    try:
        detections_from_corners_json(json.loads(text))
    except ValueError as exc:
        message = str(exc)
        assert message and "\n" not in message, repr(message)


# --------------------------------------------------------------------------- multipart

class FakeTemp:
    """store.files.TempFile's interface, in memory."""

    instances: list[FakeTemp] = []

    def __init__(self):
        self.data, self.head, self.size_bytes, self.limit_bytes, self.discarded = b"", b"", 0, None, False
        FakeTemp.instances.append(self)

    @property
    def over_limit(self):
        return self.limit_bytes is not None and self.size_bytes > self.limit_bytes

    def write(self, data):
        if len(self.head) < 16:
            self.head += data[:16 - len(self.head)]
        self.size_bytes += len(data)
        self.data += data

    def discard(self):
        self.discarded = True


class FakeRequest:
    def __init__(self, content_type: bytes, chunks: list[bytes]):
        self.headers = {"content-type": content_type.decode("latin-1")}
        self._chunks = chunks

    async def stream(self):
        for c in self._chunks:
            yield c


def run_reader(content_type: bytes, chunks: list[bytes], limit: int = 1 << 30):
    """[(uploaded name, bytes)] as the reader hands them to on_file, or the exception it raised."""
    from camsensor.api import multipart

    got = []

    def on_file(temp, name):
        got.append((name, None if temp is None else temp.data))
        if temp is not None:
            temp.discard()
        return []

    FakeTemp.instances = []

    async def go():
        return await multipart.receive_files(FakeRequest(content_type, chunks), new_temp=FakeTemp,
                                             limit_for_head=lambda head: limit, on_file=on_file, max_files=50)

    try:
        asyncio.run(go())
    except BaseException as exc:   # noqa: BLE001  (the property says which exceptions may come)
        return got, exc
    return got, None


def split(body: bytes, cuts: list[int]) -> list[bytes]:
    points = sorted({c % (len(body) + 1) for c in cuts} | {0, len(body)})
    return [body[a:b] for a, b in zip(points, points[1:])]


safe_names = st.text(st.characters(blacklist_characters='"\\\r\n', blacklist_categories=("Cs",)), min_size=1,
                     max_size=30)
parts = st.lists(st.tuples(safe_names, st.binary(max_size=3000)), min_size=1, max_size=5)
boundaries = st.text(st.sampled_from("abcdefghijklmnopqrstuvwxyz0123456789-_"), min_size=1, max_size=40)


def encode(files: list[tuple[str, bytes]], boundary: str, field: str = "files") -> bytes:
    out = b""
    for name, data in files:
        out += (b"--" + boundary.encode() + b"\r\nContent-Disposition: form-data; name=\"" + field.encode()
                + b"\"; filename=\"" + name.encode() + b"\"\r\nContent-Type: application/octet-stream\r\n\r\n"
                + data + b"\r\n")
    return out + b"--" + boundary.encode() + b"--\r\n"


def check_multipart_roundtrip(files, boundary, cuts, extra_field: bytes | None) -> None:
    assume(all(("--" + boundary).encode() not in data for _, data in files))
    body = encode(files, boundary)
    if extra_field is not None:   # a non-file field before the files: ignored
        assume(("--" + boundary).encode() not in extra_field)
        body = (b"--" + boundary.encode() + b"\r\nContent-Disposition: form-data; name=\"note\"\r\n\r\n"
                + extra_field + b"\r\n" + body)
    got, exc = run_reader(b"multipart/form-data; boundary=" + boundary.encode(), split(body, cuts))
    assert exc is None, repr(exc)
    assert got == [(name, data) for name, data in files]
    assert all(t.discarded for t in FakeTemp.instances)


def check_multipart_garbage(content_type: bytes, body: bytes, cuts) -> None:
    from camsensor.store.errors import InvalidInput

    _got, exc = run_reader(content_type, split(body, cuts))
    assert exc is None or isinstance(exc, InvalidInput), repr(exc)
    if exc is not None:
        assert str(exc) and "\n" not in str(exc)
    assert all(t.discarded for t in FakeTemp.instances)   # no temporary file left open


@st.composite
def garbage_multipart(draw):
    boundary = draw(boundaries)
    files = draw(parts)
    body = bytearray(encode(files, boundary))
    for _ in range(draw(st.integers(0, 6))):   # flip, cut or insert bytes anywhere
        op, at = draw(st.integers(0, 2)), draw(st.integers(0, max(0, len(body) - 1)))
        if op == 0 and body:
            body[at] = draw(st.integers(0, 255))
        elif op == 1:
            del body[at:at + draw(st.integers(1, 50))]
        else:
            body[at:at] = draw(st.binary(max_size=20))
    ctype = draw(st.sampled_from([b"multipart/form-data; boundary=" + boundary.encode(),
                                  b"multipart/form-data; boundary=\"" + boundary.encode() + b"\"",
                                  b"multipart/form-data", b"multipart/form-data; boundary=",
                                  b"application/json", b"multipart/form-data; boundary=" + draw(st.binary(max_size=20))]))
    return ctype, bytes(body) if draw(st.integers(0, 3)) else draw(st.binary(max_size=500))


cut_lists = st.lists(st.integers(0, 1 << 16), max_size=8)

# (name, strategies, check): what the CI test and the long run both execute
PROPERTIES = {
    "corners_any_json": ((json_values,), check_corners_reader),
    "corners_mutated": ((mutated_corner_docs(),), check_corners_reader),
    "multipart_roundtrip": ((parts, boundaries, cut_lists, st.none() | st.binary(max_size=200)),
                            check_multipart_roundtrip),
    "multipart_garbage": ((garbage_multipart(), cut_lists), lambda ct_body, cuts: check_multipart_garbage(
        ct_body[0], ct_body[1], cuts)),
}

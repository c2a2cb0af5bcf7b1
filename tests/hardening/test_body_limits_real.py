"""Item 5 on a real `camsensor serve`: an oversized body is answered without being received.

The client declares a huge Content-Length and sends only the first part, then waits: a server
that read bodies to their end would never answer (the socket timeout is a deadline, not a
timing assertion). Memory: the server's RSS (from /proc) with a generous bound."""

from __future__ import annotations

import socket
from pathlib import Path

import httpx
import pytest

import corpus
from realserver import RealServer

pytestmark = pytest.mark.slow
MB = 1024 * 1024
DEADLINE_S = 120


def rss_mb(pid: int) -> float:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024
    raise AssertionError("no VmRSS")


def send_then_read(port: int, head: bytes, body_part: bytes) -> bytes:
    with socket.create_connection(("127.0.0.1", port), timeout=DEADLINE_S) as s:
        s.sendall(head + body_part)
        answer = b""
        while b"\r\n\r\n" not in answer or not answer.rstrip().endswith(b"}"):
            chunk = s.recv(65536)
            if not chunk:
                break
            answer += chunk
        return answer


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    data_dir = tmp_path_factory.mktemp("limits") / "data"
    with RealServer(data_dir, env={"CAMSENSOR_DETECT_ON_UPLOAD": "off", "CAMSENSOR_MAX_UPLOAD_MB": "5"}) as srv:
        client = httpx.Client(base_url=srv.url, timeout=60)
        project = client.post("/api/projects", json={"name": "p"}).json()
        session = client.post(f"/api/projects/{project['id']}/sessions",
                              json={"label": "s", "range_cm": None, "board": corpus.BOARD_DICT}).json()
        yield srv, session["id"]


def test_a_200_mb_json_body_is_refused_unread(server):
    srv, _sid = server
    before = rss_mb(srv.proc.pid)
    head = (b"POST /api/projects HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: application/json\r\n"
            b"Content-Length: " + str(200 * MB).encode() + b"\r\n\r\n")
    answer = send_then_read(srv.port, head, b'{"name": "' + b"x" * MB)
    assert answer.startswith(b"HTTP/1.1 413 "), answer[:200]
    assert b"the request body is 200.0 MB, the limit is 1 MB (CAMSENSOR_MAX_JSON_MB)" in answer
    assert rss_mb(srv.proc.pid) - before < 50            # was +589 MB for a 200 MB body
    assert httpx.get(srv.url + "/api/health").json()["status"] == "ok"


def test_an_oversized_file_ends_the_upload_without_reading_the_rest(server):
    srv, sid = server
    boundary = b"limit"
    part = (b"--limit\r\nContent-Disposition: form-data; name=\"files\"; filename=\"huge.png\"\r\n"
            b"Content-Type: image/png\r\n\r\n\x89PNG\r\n\x1a\n")
    declared = len(part) + 748 * MB                         # what the client says is coming
    head = (f"POST /api/sessions/{sid}/images HTTP/1.1\r\nHost: 127.0.0.1\r\nContent-Type: multipart/form-data; "
            f"boundary={boundary.decode()}\r\nContent-Length: {declared}\r\n\r\n").encode()
    # 5 MB + 64 KB of the 748 MB: past the limit, and all of it read by the server (a clean close)
    answer = send_then_read(srv.port, head, part + b"\x00" * (5 * MB + 65536))
    assert answer.startswith(b"HTTP/1.1 413 "), answer[:300]
    assert b"file 'huge.png' is larger than 5 MB, the limit (CAMSENSOR_MAX_UPLOAD_MB); the upload stopped there" \
        in answer
    images = httpx.get(f"{srv.url}/api/sessions/{sid}/images").json()
    assert images == []
    assert list((srv.data_dir / "tmp").iterdir()) == []

"""The third hardening round (corpus cases after "third round" in corpus.CASES) through the API:
decode bombs refused from bounded reads at upload and again at decode time, the worker's memory
cap, one header parser for upload and decode (OS/2 BMP), and cross-site requests and DNS
rebinding refused. Rejections leave the stored state byte-for-byte as it was (`unchanged`).
The CLI's side of the same cases is in test_bad_input_cli.py."""

from __future__ import annotations

import http.client
import json
import subprocess
import sys
import textwrap

import numpy as np
import pytest

import corpus
import hstate
from camsensor import handmade_images as hm
from camsensor.store import repo

from test_bad_input_api import detect_now, upload_one

SCAN_BOMB = ("rejected: progressive JPEG with more than 100 scans (a normal one has about 10, and each scan decodes "
             "the whole image again): re-save it as a baseline JPEG")
TILE_BOMB = ("rejected: TIFF tile of 16000 x 16000 px in a 1024 x 1024 px image: decoding it would allocate 977 MB "
             "for pixels the image does not have; re-save it with smaller tiles or as strips")
PGM_COMMENT = ("rejected: damaged PGM/PPM file (its header gives no width, height and maximum value within its "
               "first 64 KB)")


# --------------------------------------------------------------------------- decode bombs at upload

@pytest.mark.parametrize("case_id, name, make, message", [
    ("jpeg_scan_bomb", b"scans.jpg", corpus.jpeg_scan_bomb, SCAN_BOMB),
    ("tiff_tile_bomb", b"tile.tif", corpus.tiff_tile_bomb, TILE_BOMB),
    ("pgm_comment_bomb", b"comment.pgm", corpus.pgm_comment_bomb, PGM_COMMENT),
])
def test_decode_bombs_are_refused_at_upload_from_their_headers(client, world, unchanged, case_id, name, make, message):
    (item,) = upload_one(client, world["session"]["id"], name, make())["results"]
    assert (item["status"], item["message"]) == ("rejected", message), case_id


def test_an_os2_bitmap_is_stored_at_its_size_and_its_board_found(client, world):
    gray = corpus.good_grays()[3]
    data = hm.bmp(np.dstack([gray] * 3), 24, header_bytes=12)          # os2_bmp
    (item,) = upload_one(client, world["session"]["id"], b"os2.bmp", data)["results"]
    assert item["status"] == "stored", item
    image = client.get(f"/api/images/{item['image_id']}").json()
    assert (image["format"], image["width_px"], image["height_px"]) == ("bmp", 640, 480)
    detection = detect_now(client, world["session"]["id"])["os2.bmp"]["detection"]
    assert detection["status"] == "found", detection


# --------------------------------------------------------------------------- and again at decode time

@pytest.mark.parametrize("case_id, make, reason", [
    ("decode_time_scan_bomb", corpus.jpeg_scan_bomb, SCAN_BOMB.removeprefix("rejected: ")),
    ("decode_time_tile_bomb", corpus.tiff_tile_bomb, TILE_BOMB.removeprefix("rejected: ")),
])
def test_a_bomb_already_in_the_data_dir_is_refused_when_the_worker_decodes(client, world, case_id, make, reason):
    """A file stored before these checks existed (an older data dir): the worker's decode reads the
    same header first and refuses it; the detection says why."""
    store = client.app.state.store
    data = make()
    temp = store.files.new_temp()
    temp.write(data)
    temp.finish()
    ext = ".jpg" if data[:2] == b"\xff\xd8" else ".tif"
    file_name = store.files.commit(temp, ext)
    with store.connect() as conn:
        status, _image = repo.add_image(conn, world["session"]["id"], name="old" + ext, file_name=file_name,
                                        sha256=hstate.sha256(data), fmt=ext.strip(".").replace("jpg", "jpeg")
                                        .replace("tif", "tiff"), width_px=1, height_px=1, size_bytes=len(data))
    assert status == "stored"
    detection = detect_now(client, world["session"]["id"])["old" + ext]["detection"]
    assert (detection["status"], detection["reason"]) == ("not_found", reason), case_id


def test_pool_workers_run_under_a_memory_cap():
    """worker_memory_cap: the pool's initializer sets RLIMIT_AS (the worker's size at start plus
    CAMSENSOR_WORKER_MEMORY_MB); a decode beyond it is an image's reason, not a dead worker."""
    import resource

    from camsensor.service.jobs.file_detection import DetectionPool

    with DetectionPool(1) as pool:
        soft, _hard = pool.executor.submit(resource.getrlimit, resource.RLIMIT_AS).result(timeout=120)
    assert soft != resource.RLIM_INFINITY
    code = textwrap.dedent("""
        import cv2   # imported before the cap, as the pool's initializer does
        from camsensor import handmade_images as hm
        from camsensor.core.decode import decode_image
        from camsensor.settings import Settings
        from camsensor.worker_limits import apply_worker_limits
        cap = apply_worker_limits(Settings(worker_memory_mb=300, max_decode_mb=2000))
        try:
            decode_image(hm.deep_rgba_png(7000, 7000))     # 392 MB decoded, more than the cap leaves
        except ValueError as exc:
            print(exc)
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == ("decoding it needs more memory than this process may use "
                                  "(CAMSENSOR_WORKER_MEMORY_MB caps a worker); reduce the image (8-bit gray is "
                                  "enough for calibration)")


# --------------------------------------------------------------------------- cross-site requests

EVIL = "http://evil.example"


def _multipart(data: bytes):
    return corpus.multipart_body([(b"new.png", data)])


@pytest.mark.parametrize("case_id, headers", [
    ("cross_site_origin", {"origin": EVIL}),
    ("cross_site_fetch_metadata", {"sec-fetch-site": "cross-site"}),
    ("cross_site_other_local_port", {"origin": "http://127.0.0.1:3000"}),
    ("cross_site_same_site", {"sec-fetch-site": "same-site"}),
    ("cross_site_opaque_origin", {"origin": "null"}),
])
def test_state_changes_from_another_site_are_refused(client, world, unchanged, case_id, headers):
    pid, sid, iid = world["project"]["id"], world["session"]["id"], world["image_ids"][0]
    body, content_type = _multipart(corpus.good_views()[4])
    requests = [
        ("POST", f"/api/sessions/{sid}/images", {"content": body, "headers": {**headers, "content-type": content_type}}),
        ("POST", f"/api/projects/{pid}/analyses", {"json": {}, "headers": headers}),          # a rerun
        ("POST", "/api/analyses/1/cancel", {"headers": headers}),
        ("PATCH", f"/api/images/{iid}", {"json": {"excluded": True}, "headers": headers}),
        ("DELETE", f"/api/projects/{pid}", {"headers": headers}),
    ]
    for method, url, kwargs in requests:
        r = client.request(method, url, **kwargs)
        assert r.status_code == 403, (case_id, method, url, r.text)
        assert r.json()["detail"].startswith("refused: a page of "), r.text
    # reading stays open: a foreign page cannot read the answer without CORS anyway
    assert client.get(f"/api/projects/{pid}", headers=headers).status_code == 200


def test_the_dashboard_itself_and_scripts_may_change_data(client, world):
    pid = world["project"]["id"]
    own = {"origin": "http://127.0.0.1", "sec-fetch-site": "same-origin"}   # what the page's fetch sends
    assert client.patch(f"/api/projects/{pid}", json={"notes": "from the page"}, headers=own).status_code == 200
    assert client.patch(f"/api/projects/{pid}", json={"notes": "from curl"}).status_code == 200   # no browser headers
    assert client.patch(f"/api/projects/{pid}", json={"notes": "typed URL"},
                        headers={"sec-fetch-site": "none"}).status_code == 200


def test_configured_cors_origins_and_names_may_change_data(make_client):
    with make_client(cors_origins=("http://tool.example",), allowed_hosts=("cam.lab.example",)) as client:
        for headers in ({"origin": "http://tool.example"},
                        {"origin": "https://cam.lab.example", "host": "cam.lab.example"},
                        {"origin": "http://cam.lab.example:8000", "host": "127.0.0.1:8000"}):   # behind a proxy
            assert client.post("/api/projects", json={"name": "p"}, headers=headers).status_code == 201, headers
        assert client.post("/api/projects", json={"name": "p"}, headers={"origin": EVIL}).status_code == 403


# --------------------------------------------------------------------------- DNS rebinding

@pytest.mark.parametrize("host, served", [
    ("evil.example", False), ("evil.example:8000", False), ("127.0.0.1.evil.example", False), ("localhost.", True),
    ("127.0.0.1:8000", True), ("localhost:8000", True), ("[::1]:8000", True), ("10.0.0.5:8000", True),
    ("app.localhost", True), ("cam.lab.example", False),
])
def test_only_addresses_localhost_and_configured_names_are_served(client, host, served):
    """dns_rebinding: a page of evil.example, re-resolved to 127.0.0.1, sends Host: evil.example."""
    for url in ("/api/projects", "/", "/api/health"):
        r = client.get(url, headers={"host": host})
        assert (r.status_code != 400) == served, (host, url, r.status_code)
        if not served:
            assert r.json()["detail"].startswith(f"this server does not answer to the host name '{host.split(':')[0]}'")


def test_configured_host_names_and_wildcards(make_client):
    with make_client(allowed_hosts=("cam.lab.example", "*.cluster.example")) as client:
        for host, status in (("cam.lab.example", 200), ("CAM.lab.example:443", 200), ("a.cluster.example", 200),
                             ("cluster.example", 400), ("evil.example", 400)):
            assert client.get("/api/projects", headers={"host": host}).status_code == status, host


def test_a_real_server_refuses_a_rebound_host(tmp_path):
    from realserver import RealServer

    with RealServer(tmp_path / "data") as server:
        connection = http.client.HTTPConnection("127.0.0.1", server.port, timeout=30)
        connection.request("GET", "/api/projects", headers={"Host": "evil.example"})
        response = connection.getresponse()
        assert response.status == 400 and b"does not answer to the host name 'evil.example'" in response.read()
        connection.request("POST", "/api/projects", body=b'{"name": "x"}',
                           headers={"Content-Type": "application/json", "Origin": EVIL})
        response = connection.getresponse()
        assert response.status == 403
        assert json.loads(response.read())["detail"].startswith("refused: a page of http://evil.example may not")


# --------------------------------------------------------------------------- one label rule, known keys only

def test_split_makes_labels_by_the_label_rule_even_from_an_old_label(client, world):
    """A session labelled before the rules (an older data dir) cannot pass its label on through split."""
    sid = world["session"]["id"]
    detect_now(client, sid)
    store = client.app.state.store
    with store.connect() as conn:
        conn.execute("UPDATE sessions SET label = ?, range_lo_m = NULL, range_hi_m = NULL WHERE id = ?",
                     ("old\u202e", sid))
        conn.commit()
    before = hstate.state(client.app.state.settings.data_dir)
    r = client.post(f"/api/sessions/{sid}/split", json={})
    assert r.status_code == 422, r.text
    assert r.json()["detail"].startswith("label 'old\\u202e 6") and "must not contain a bidirectional control: " \
        "U+202E (right-to-left override) at position 4" in r.json()["detail"]
    assert hstate.state(client.app.state.settings.data_dir) == before
    r = client.post(f"/api/sessions/{sid}/split", json={"label_prefix": "near"})
    assert r.status_code == 201, r.text
    assert [s["label"].split(" ")[0] for s in r.json()["sessions"]] == ["near"]


def test_every_json_request_body_refuses_unknown_keys(client):
    """Oracle: the OpenAPI document, where pydantic writes additionalProperties: false for extra="forbid"."""
    spec = client.get("/openapi.json").json()
    bodies = {}
    for path, operations in spec["paths"].items():
        for method, operation in operations.items():
            content = operation.get("requestBody", {}).get("content", {}).get("application/json")
            if content:
                name = content["schema"]["$ref"].rsplit("/", 1)[-1]
                bodies[f"{method.upper()} {path}"] = spec["components"]["schemas"][name].get("additionalProperties")
    assert len(bodies) >= 8 and "POST /api/sessions/{session_id}/split" in bodies
    assert {route: extra for route, extra in bodies.items() if extra is not False} == {}

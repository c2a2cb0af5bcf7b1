"""The second hardening round (corpus cases after "second round" in corpus.CASES), through the
API and, where it applies, the CLI: what a file must be before it is stored, quotas and
budgets, names that show as themselves, a session deleted under its upload, body caps, the
event streams' poller and caps, HEAD. Rejections leave the stored state byte-for-byte as it
was (`unchanged`, or a state compared by hand where a test needs its own settings)."""

from __future__ import annotations

import asyncio
import json
import subprocess
import sys
import textwrap

import pytest

import corpus
import hstate
from camsensor.store import repo

MB = 1024 * 1024


def upload(client, session_id, files: list[tuple[bytes, bytes]]):
    body, content_type = corpus.multipart_body(files)
    return client.post(f"/api/sessions/{session_id}/images", content=body, headers={"content-type": content_type})


def new_session(client, label="s", name="p"):
    project = client.post("/api/projects", json={"name": name}).json()
    session = client.post(f"/api/projects/{project['id']}/sessions",
                          json={"label": label, "range_cm": [60, 90], "board": corpus.BOARD_DICT}).json()
    return project, session


# --------------------------------------------------------------------------- item 2: decode before storing

def test_png_zero_padded_zip_stores_nothing(client, world, unchanged):
    """The reported attack at a tenth of its size: 20 members, a PNG signature and zeros each."""
    archive = corpus.make_zip({f"m{i:02d}.png": corpus.png_zero_padded(2) for i in range(20)})
    assert len(archive) < 0.2 * MB
    answer = upload(client, world["session"]["id"], [(b"zeros.zip", archive)]).json()
    assert answer["stored"] == 0 and answer["rejected"] == 20
    reasons = {i["message"] for i in answer["results"]}
    assert len(reasons) == 1
    assert reasons.pop().startswith("rejected: zip member unpacks to 2.0 MB from ")
    assert "the limit is 100 x (CAMSENSOR_MAX_ZIP_RATIO): image data does not compress like that" in \
        answer["results"][0]["message"]


def test_png_zero_padded_members_fail_the_decode_check_even_without_the_ratio_cap(make_client, data_dir):
    with make_client(max_zip_ratio=1e9) as client:
        _project, session = new_session(client)
        before = hstate.state(data_dir)
        archive = corpus.make_zip({f"m{i}.png": corpus.png_zero_padded(2) for i in range(3)})
        answer = upload(client, session["id"], [(b"zeros.zip", archive)]).json()
        assert [i["message"] for i in answer["results"]] == [
            "rejected: damaged PNG file (cannot read the image size from its header)"] * 3
        assert hstate.state(data_dir) == before


def test_a_bounded_check_passes_every_good_encoding(client, world):
    """No false rejections: 8/16-bit, gray/RGB/RGBA, interlaced PNG, JPEG, TIFF, BMP of a board."""
    import cv2

    gray = corpus.good_grays()[0]
    bgr = cv2.cvtColor(gray, cv2.COLOR_GRAY2BGR)
    files = {"g8.png": corpus.good_views()[5], "g16.png": corpus.png16(), "rgba.png": corpus.rgba_png(),
             "rgb16.png": cv2.imencode(".png", bgr.astype("uint16") * 257)[1].tobytes(),
             "progressive.jpg": cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_PROGRESSIVE, 1])[1].tobytes(),
             "exif.jpg": corpus.exif_rotated_jpeg(), "g.tif": cv2.imencode(".tif", gray)[1].tobytes(),
             "c.bmp": cv2.imencode(".bmp", bgr)[1].tobytes(), "g.bmp": cv2.imencode(".bmp", gray)[1].tobytes(),
             "interlaced.png": _interlaced_png(gray)}
    answer = upload(client, world["session"]["id"], [(n.encode(), d) for n, d in files.items()]).json()
    assert [(i["name"], i["message"]) for i in answer["results"]] == [(n, "stored") for n in files]


def _interlaced_png(gray) -> bytes:
    """An Adam7-interlaced 8-bit gray PNG written by hand (OpenCV writes no interlaced PNGs)."""
    import zlib

    h, w = gray.shape
    raw = b""
    for x0, y0, dx, dy in ((0, 0, 8, 8), (4, 0, 8, 8), (0, 4, 4, 8), (2, 0, 4, 4), (0, 2, 2, 4), (1, 0, 2, 2),
                           (0, 1, 1, 2)):
        sub = gray[y0::dy, x0::dx]
        if sub.size:
            raw += b"".join(b"\x00" + row.tobytes() for row in sub)
    ihdr = corpus.struct.pack(">IIBBBBB", w, h, 8, 0, 0, 0, 1)
    return (b"\x89PNG\r\n\x1a\n" + corpus.png_chunk(b"IHDR", ihdr) + corpus.png_chunk(b"IDAT", zlib.compress(raw))
            + corpus.png_chunk(b"IEND", b""))


def test_a_damaged_png_chunk_is_rejected(client, world, unchanged):
    data = bytearray(corpus.good_views()[0])
    data[-1] ^= 0xFF   # the IEND chunk's CRC
    (item,) = upload(client, world["session"]["id"], [(b"flip.png", bytes(data))]).json()["results"]
    assert item["message"] == "rejected: damaged PNG file (the IEND chunk fails its checksum)"
    data = bytearray(corpus.good_views()[0])
    data[len(data) // 2] ^= 0xFF   # inside the pixel data: a row filter or the CRC, whichever is met first
    (item,) = upload(client, world["session"]["id"], [(b"flip.png", bytes(data))]).json()["results"]
    assert item["message"] in ("rejected: damaged PNG file (the IDAT chunk fails its checksum)",
                               "rejected: damaged PNG file (a row has an unknown filter type)") or \
        item["message"].startswith("rejected: damaged PNG file (its pixel data does not inflate: ")


def test_the_check_inflates_in_pieces_never_the_whole_image(tmp_path):
    """Memory: a valid 7000 x 7000 8-bit PNG (49 MB of pixels) is verified in a subprocess whose
    peak RSS grows by far less than the pixels (bound: 40 MB, generous)."""
    path = tmp_path / "big.png"
    bomb = corpus.png_bomb(7000, 7000)
    path.write_bytes(bomb)
    code = textwrap.dedent(f"""
        import mmap, resource, sys
        from camsensor.core import image_probe
        base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        with open({str(path)!r}, "rb") as f, mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ) as data:
            info = image_probe.verify(data)
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        print(info.decoded_bytes, (peak - base) * 1024)
    """)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout.split()
    decoded, grown = int(out[0]), int(out[1])
    assert decoded == 49_000_000
    assert grown < 40 * MB, grown


# --------------------------------------------------------------------------- item 2: quota

def test_project_quota_rejects_beyond_it_and_every_answer_says_the_usage(make_client, data_dir):
    g = corpus.good_views()
    with make_client(project_quota_mb=0.3) as client:
        project, session = new_session(client)
        first = upload(client, session["id"], [(b"a.png", g[0]), (b"b.png", g[1])]).json()
        assert first["stored"] == 2
        used = len(g[0]) + len(g[1])
        assert (first["used_bytes"], first["quota_bytes"]) == (used, int(0.3 * MB))
        before = hstate.state(data_dir)
        second = upload(client, session["id"], [(b"c.png", g[2])]).json()
        (item,) = second["results"]
        assert item["message"] == (
            f"rejected: project {project['id']} would hold {(used + len(g[2])) / MB:.1f} MB of images, the quota is "
            "0.3 MB (CAMSENSOR_PROJECT_QUOTA_MB); delete images or start another project")
        assert (second["used_bytes"], second["quota_bytes"]) == (used, int(0.3 * MB))
        assert hstate.state(data_dir) == before
        # another project has its own quota
        _p2, s2 = new_session(client, name="other")
        assert upload(client, s2["id"], [(b"c.png", g[2])]).json()["stored"] == 1


# --------------------------------------------------------------------------- item 6: memory per decode

def test_decode_memory_bomb_is_refused_from_its_header(make_client, data_dir):
    with make_client(max_decode_mb=256) as client:
        _project, session = new_session(client)
        before = hstate.state(data_dir)
        bomb = corpus.deep_rgba_png()
        assert len(bomb) < 0.5 * MB
        (item,) = upload(client, session["id"], [(b"deep.png", bomb)]).json()["results"]
        assert item["message"] == (
            "rejected: image is 7000 x 7000 px 16-bit RGBA: 374 MB decoded, the limit is 256 MB "
            "(CAMSENSOR_MAX_DECODE_MB); reduce it (8-bit gray is enough for calibration) or raise the limit")
        assert hstate.state(data_dir) == before


def test_decode_budget_default_accounts_for_the_workers(monkeypatch):
    from camsensor import settings as settings_module
    from camsensor.settings import Settings

    monkeypatch.setattr(settings_module, "total_memory_mb", lambda: 8192.0)
    assert Settings(workers=2).max_decode_mb == 256.0                  # 2 x 4 x 256 MB = 2 GB of 8 GB
    assert Settings(workers=16).max_decode_mb == 64.0                  # 16 x 4 x 64 MB = 4 GB: half of it
    assert Settings(workers=16, max_decode_mb=300).max_decode_mb == 300.0
    assert Settings.from_env({"CAMSENSOR_MAX_DECODE_MB": "100"}).max_decode_mb == 100.0
    with pytest.raises(ValueError, match="CAMSENSOR_MAX_DECODE_MB must be a positive number, got -1"):
        Settings(max_decode_mb=-1)


# --------------------------------------------------------------------------- item 8: file names

def test_file_names_lose_their_control_and_bidi_characters(client, world):
    g = corpus.good_views()
    spoof = "\u202egnp.thgie"                 # shows as "eight.png"
    files = [(spoof.encode(), corpus.variant(g[3], 1)), (b"a\x1b[31mred.png", corpus.variant(g[3], 2)),
             (b"bell\x07.png", corpus.variant(g[3], 3)), ("\u200b\u200d".encode(), corpus.variant(g[3], 4)),
             ("x\u2066y\u2069.png".encode(), corpus.variant(g[3], 5)),
             (b"photos.zip", corpus.make_zip({"shots/\u202egnp.thgie": corpus.variant(g[3], 6),
                                               "\u200f\u200e/one.png": corpus.variant(g[3], 7)}))]
    answer = upload(client, world["session"]["id"], files).json()
    assert [(i["name"], i["status"]) for i in answer["results"]] == [
        ("gnp.thgie", "stored"), ("a[31mred.png", "stored"), ("bell.png", "stored"), ("unnamed", "stored"),
        ("xy.png", "stored"), ("shots/gnp.thgie", "stored"), ("one.png", "stored")]
    listed = {i["name"] for i in client.get(f"/api/sessions/{world['session']['id']}/images").json()}
    assert not any(ch in "".join(listed) for ch in "\u202e\x1b\x07\u200b\u2066\u200f")


def test_notes_keep_their_lines(client, world):
    r = client.patch(f"/api/projects/{world['project']['id']}", json={"notes": "line 1\r\nline 2\r\tindented"})
    assert r.status_code == 200 and r.json()["notes"] == "line 1\nline 2\n\tindented"


def test_cli_applies_the_same_name_rules(tmp_path, capsys):
    import importlib

    from camsensor import cli
    cli_main = importlib.import_module("camsensor.cli.main")

    doc = {"board": corpus.BOARD_DICT, "image_size_px": [640, 480],
           "images": [{"name": "\u202egnp.thgie", "session": "60-90cm", "corners_px": []},
                      {"name": "gnp.thgie", "session": "60-90cm", "corners_px": []},
                      {"name": "a\x1bb.png", "session": "60-90cm", "corners_px": []}]}
    path = tmp_path / "corners.json"
    path.write_text(json.dumps(doc))
    _board, _sessions, images = cli_main._inputs_from_corners(str(path))
    assert [i.name for i in images] == ["gnp.thgie", "gnp (2).thgie", "ab.png"]
    assert [i.detection.name for i in images] == ["gnp.thgie", "gnp (2).thgie", "ab.png"]
    # a session label: refused, exit 2 and one line
    doc["images"][0]["session"] = "near\u202e"
    path.write_text(json.dumps(doc))
    assert cli.main(["analyze", "--corners", str(path), "--out", str(tmp_path / "m.json")]) == 2
    assert capsys.readouterr().err == (
        "camsensor: error: session label 'near\\u202e' must not contain a bidirectional control: U+202E "
        "(right-to-left override) at position 5 (names are one line of plain text)\n")
    folder = tmp_path / "imgs"
    folder.mkdir()
    (folder / "a.png").write_bytes(corpus.good_views()[0])
    for label, reason in [("\udcff60-90cm", "is not valid Unicode text: it holds a lone surrogate U+DCFF at "
                                            "position 1 (check how the text was encoded)"),
                          ("\u200b", "shows nothing: it holds only spaces and invisible (zero-width) characters"),
                          ("near\u200b", "must not contain an invisible character: U+200B (zero-width space) at "
                                          "position 5 (names are one line of plain text)")]:
        assert cli.main(["analyze", "--board", "chessboard:9x6:20", "--session", f"{label}={folder}",
                         "--out", str(tmp_path / "m.json")]) == 2
        assert capsys.readouterr().err == f"camsensor: error: session label {label!r} {reason}\n"
    assert not (tmp_path / "m.json").exists()


# --------------------------------------------------------------------------- item 4: delete during upload

def test_session_deleted_during_its_upload_is_a_404_and_leaves_no_file(client, world, monkeypatch):
    data_dir = client.app.state.settings.data_dir
    store = client.app.state.store
    victim = client.post(f"/api/projects/{world['project']['id']}/sessions",
                         json={"label": "victim", "range_cm": None, "board": corpus.BOARD_DICT}).json()
    before = hstate.state(data_dir)
    real_commit, calls = store.files.commit, []

    def commit_then_delete(temp, extension):   # the race, made deterministic: DELETE lands between file and row
        name = real_commit(temp, extension)
        calls.append(name)
        if len(calls) == 2:
            with store.connect() as conn:
                repo.delete_session(conn, store.files, victim["id"])
        return name

    monkeypatch.setattr(store.files, "commit", commit_then_delete)
    g = corpus.good_views()
    r = upload(client, victim["id"], [(b"one.png", corpus.variant(g[3], 1)), (b"two.png", corpus.variant(g[3], 2)),
                                      (b"three.png", corpus.variant(g[3], 3))])
    assert (r.status_code, r.json()) == (404, {"detail": f"session {victim['id']} not found: it was deleted during "
                                                         "this upload, and nothing of the upload is kept"})
    after = hstate.state(data_dir)
    assert after["files"] == before["files"]                      # both committed files are gone again
    assert after["tmp"] == []
    rows = hstate.stored_images(data_dir)
    assert {f"{r['file_name'][:2]}/{r['file_name']}" for r in rows} == set(after["files"])   # no orphan
    assert [s for s in after["db"]["sessions"] if s[0] == victim["id"]] == []
    assert client.get("/api/health").json()["status"] == "ok"


# --------------------------------------------------------------------------- item 5: body caps

def test_json_body_huge_is_a_413_before_it_is_read(client, world, unchanged):
    big = json.dumps({"name": "x" * (2 * MB)})
    r = client.post("/api/projects", content=big, headers={"content-type": "application/json"})
    assert (r.status_code, r.json()) == (413, {"detail": "the request body is 2.0 MB, the limit is 1 MB "
                                                         "(CAMSENSOR_MAX_JSON_MB); images go to POST "
                                                         "/api/sessions/{id}/images"})

    def chunks():   # no Content-Length: refused as soon as it passes the cap
        yield b'{"name": "'
        for _ in range(40):
            yield b"x" * 65536
        yield b'"}'

    r = client.post("/api/projects", content=chunks(), headers={"content-type": "application/json"})
    assert (r.status_code, r.json()["detail"]) == (
        413, "the request body is more than 1 MB, the limit is 1 MB (CAMSENSOR_MAX_JSON_MB); images go to POST "
             "/api/sessions/{id}/images")
    # multipart to a JSON route is capped the same (FastAPI would read it whole)
    body, ct = corpus.multipart_body([(b"a.png", b"\x00" * (2 * MB))])
    r = client.post("/api/projects", content=body, headers={"content-type": ct})
    assert r.status_code == 413


def test_multipart_header_flood(client, world, unchanged):
    def post(headers: bytes):
        body = (b"--flood\r\nContent-Disposition: form-data; name=\"files\"; filename=\"a.png\"\r\n" + headers
                + b"\r\n" + corpus.good_views()[0] + b"\r\n--flood--\r\n")
        return client.post(f"/api/sessions/{world['session']['id']}/images", content=body,
                           headers={"content-type": "multipart/form-data; boundary=flood"})

    r = post(b"".join(b"X-Pad-%d: " % k + b"p" * 3000 + b"\r\n" for k in range(6)))   # 18 KB in 6 headers
    assert (r.status_code, r.json()["detail"]) == (
        422, "a part of the upload has more than 16 KB of headers; send plain multipart/form-data (one file name "
             "per part)")
    r = post(b"X-Pad: " + b"p" * (100 * 1024) + b"\r\n")   # one long line: python-multipart's own cap
    assert (r.status_code, r.json()["detail"]) == (
        422, "the upload is not valid multipart/form-data (Maximum header size exceeded)")


def test_upload_file_over_limit_stops_the_request_there(make_client, data_dir):
    g = corpus.good_views()
    with make_client(max_upload_mb=1) as client:
        _project, session = new_session(client)
        r = upload(client, session["id"], [(b"a.png", g[0]), (b"huge.png", b"\x89PNG\r\n\x1a\n" + bytes(3 * MB)),
                                           (b"b.png", g[1])])
        assert (r.status_code, r.json()["detail"]) == (
            413, "file 'huge.png' is larger than 1 MB, the limit (CAMSENSOR_MAX_UPLOAD_MB); the upload stopped there "
                 "without reading the rest: files before it in this request are stored (list the session's images), "
                 "send the others in a new request")
        assert [i["name"] for i in client.get(f"/api/sessions/{session['id']}/images").json()] == ["a.png"]
        assert hstate.temp_files(data_dir) == []


# --------------------------------------------------------------------------- item 9: event streams

def test_event_hub_polls_once_per_tick_for_all_streams_and_caps_them():
    from camsensor.api.events import EventHub, TooManyStreams

    reads = []

    def read_many(ids):
        reads.append(list(ids))
        return {i: {"id": i, "state": "running", "progress": len(reads) / 10} for i in ids if i != 4}

    async def scenario():
        hub = EventHub(read_many, max_total=60, max_per_client=50, poll_s=3600)   # ticks driven by hand
        watchers = [hub.open(k % 5, f"10.0.0.{k // 50}", {"id": k % 5, "state": "queued"}) for k in range(55)]
        with pytest.raises(TooManyStreams, match=r"^this client has 50 open event streams, the limit is 50 "
                                                 r"\(CAMSENSOR_MAX_EVENT_STREAMS_PER_CLIENT\); close other"):
            hub.open(1, "10.0.0.0", {})
        for _ in range(3):
            await hub.tick()
        assert reads == [[0, 1, 2, 3, 4]] * 3          # 55 streams, one query per tick
        assert all(w.status["progress"] == 0.3 for w in watchers if w.analysis_id != 4)
        assert all(w.gone for w in watchers if w.analysis_id == 4)
        for k in range(5):
            hub.open(1, f"10.1.0.{k}", {})
        with pytest.raises(TooManyStreams, match=r"^the server has 60 open event streams, the limit is 60 "
                                                 r"\(CAMSENSOR_MAX_EVENT_STREAMS\)"):
            hub.open(1, "10.2.0.1", {})
        for w in list(hub.watchers):
            hub.close(w)
        assert not hub.watchers and not hub.per_client
        await hub.stop()

    asyncio.run(scenario())


def test_event_streams_beyond_the_cap_get_a_429(make_client, data_dir):
    with make_client(max_event_streams=3, max_event_streams_per_client=2) as client:
        project, session = new_session(client)
        assert upload(client, session["id"], [(f"{i}.png".encode(), d) for i, d in
                                              enumerate(corpus.good_views()[:3])]).json()["stored"] == 3
        with client.app.state.store.connect() as conn:   # queued and never submitted: it stays open
            analysis = repo.create_analysis(conn, project["id"], {})
        hub = client.app.state.events

        async def fill(clients):
            return [hub.open(analysis["id"], c, analysis) for c in clients]

        held = client.portal.call(fill, ["testclient", "testclient"])
        r = client.get(f"/api/analyses/{analysis['id']}/events")
        assert (r.status_code, r.headers["retry-after"]) == (429, "5")
        assert r.json()["detail"].startswith("this client has 2 open event streams, the limit is 2 "
                                             "(CAMSENSOR_MAX_EVENT_STREAMS_PER_CLIENT)")
        hub.close(held.pop())
        held += client.portal.call(fill, ["192.0.2.7", "192.0.2.8"])   # testclient 1 + 2 others = 3
        r = client.get(f"/api/analyses/{analysis['id']}/events")
        assert r.status_code == 429 and r.json()["detail"].startswith(
            "the server has 3 open event streams, the limit is 3 (CAMSENSOR_MAX_EVENT_STREAMS)")
        for w in held:
            hub.close(w)
        with client.app.state.store.connect() as conn:
            repo.cancel_analysis(conn, analysis["id"])
        r = client.get(f"/api/analyses/{analysis['id']}/events")   # a finished job: one event, then the end
        assert r.status_code == 200 and r.text.count("event: progress") == 1 and '"state": "cancelled"' in r.text
        assert not hub.watchers


# --------------------------------------------------------------------------- item 10: HEAD

def test_head_works_wherever_get_does(make_client, tiny_frontend):
    frontend = tiny_frontend("export {};")
    with make_client(frontend_dir=frontend) as client:
        _project, session = new_session(client)
        (item,) = upload(client, session["id"], [(b"a.png", corpus.good_views()[0])]).json()["results"]
        paths = ["/", "/projects/1", "/api/projects", f"/api/images/{item['image_id']}/file",
                 f"/api/sessions/{session['id']}/images", "/static/js/app.js", "/api/health",
                 "/static/vendor/plotly.min.js"]
        for path in paths:
            get, head = client.get(path), client.head(path)
            assert head.status_code == get.status_code == 200, (path, head.status_code)
            assert head.content == b""
            same = {k: v for k, v in get.headers.items() if k not in ("date",)}
            assert {k: v for k, v in head.headers.items() if k not in ("date",)} == same, path
        assert client.head(f"/api/images/{item['image_id']}/file").headers["content-length"] == str(
            len(corpus.good_views()[0]))
        assert client.head("/api/projects/999").status_code == 404
        assert client.head("/api/nothing-here").status_code == 404


# --------------------------------------------------------------------------- the corpus index

SECOND_ROUND_TESTS = {
    "png_zero_padded": "test_png_zero_padded_zip_stores_nothing",
    "decode_memory_bomb": "test_decode_memory_bomb_is_refused_from_its_header",
    "project_quota": "test_project_quota_rejects_beyond_it_and_every_answer_says_the_usage",
    "names_spoofing": "test_file_names_lose_their_control_and_bidi_characters",
    "session_deleted_during_upload": "test_session_deleted_during_its_upload_is_a_404_and_leaves_no_file",
    "json_body_huge": "test_json_body_huge_is_a_413_before_it_is_read",
    "upload_file_over_limit": "test_upload_file_over_limit_stops_the_request_there",
    "multipart_header_flood": "test_multipart_header_flood",
    "event_streams_flood": "test_event_streams_beyond_the_cap_get_a_429",
    "head_requests": "test_head_works_wherever_get_does",
}


def test_second_round_cases_are_all_in_the_corpus():
    ids = {c.id for c in corpus.CASES}
    assert set(SECOND_ROUND_TESTS) <= ids
    for test in SECOND_ROUND_TESTS.values():
        assert callable(globals()[test])

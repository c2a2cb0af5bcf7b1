"""Every error case: its status, its exact message, and no side effect (snapshot before == after)."""

from __future__ import annotations

import io
import struct
import zipfile
import zlib

import pytest

from api_helpers import create_project, create_session, project_with_demo_images, snapshot, upload, wait_for

BOARD = {"type": "chessboard", "cols": 9, "rows": 6, "square_mm": 25}
NOT_AN_IMAGE = "not an image (PNG, JPEG, TIFF, BMP or PGM/PPM expected)"


def png_header(width: int, height: int) -> bytes:
    """A PNG signature and IHDR claiming width x height (a "PNG bomb" needs nothing more)."""
    ihdr = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    chunk = struct.pack(">I", len(ihdr)) + b"IHDR" + ihdr + struct.pack(">I", zlib.crc32(b"IHDR" + ihdr))
    return b"\x89PNG\r\n\x1a\n" + chunk + b"\x00" * 64


@pytest.fixture
def client(make_client):
    """Background detection off: these tests need no worker processes (keeps them quick)."""
    with make_client(detect_on_upload=False) as c:
        yield c


@pytest.fixture
def world(client, demo):
    """A project with data, so 'nothing changed' is a real check."""
    project, sessions, ids = project_with_demo_images(client, demo)
    return {"project": project, "session": sessions[0], "ids": ids}


def expect(client, method, url, status, detail, **kwargs):
    before = snapshot(client)
    r = client.request(method, url, **kwargs)
    assert (r.status_code, r.json()) == (status, {"detail": detail})
    assert snapshot(client) == before


@pytest.mark.parametrize("body, detail", [
    ({"name": ""}, "name: must not be empty"),
    ({"name": "   "}, "name: must not be empty"),
    ({}, "name: is required"),
    ({"name": 3}, "name: Input should be a valid string"),
    ({"name": "x", "colour": "red"}, "colour: is not a known field"),
    ({"name": "x" * 201}, "name: 201 characters is too long, the limit is 200"),
    ({"name": "a\x00b"}, "name: must not contain NUL characters"),
])
def test_project_validation(client, world, body, detail):
    expect(client, "POST", "/api/projects", 422, detail, json=body)


def test_invalid_json_body(client, world):
    expect(client, "POST", "/api/projects", 422, "the body is not valid JSON (Expecting value)",
           content=b'{"name": ', headers={"content-type": "application/json"})


@pytest.mark.parametrize("range_cm, detail", [
    ([90, 60], "range_cm: lo must be smaller than hi"),
    ([60, 60], "range_cm: lo must be smaller than hi"),
    ([-10, 60], "range_cm: lo must be greater than 0 cm"),
    ([0, 60], "range_cm: lo must be greater than 0 cm"),
    ([10, 1e9], "range_cm: hi must be at most 100000 cm (1 km)"),
    ([60], "range_cm: must be two numbers [lo, hi] in cm, or null for an untagged session"),
    ("60-90", "range_cm: must be two numbers [lo, hi] in cm, or null for an untagged session"),
    (["a", "b"], "range_cm: must be two numbers [lo, hi] in cm"),
    ([True, 90], "range_cm: must be two numbers [lo, hi] in cm"),
])
def test_session_range_validation(client, world, range_cm, detail):
    pid = world["project"]["id"]
    expect(client, "POST", f"/api/projects/{pid}/sessions", 422, detail,
           json={"label": "new", "range_cm": range_cm, "board": BOARD})


def test_session_range_nan(client, world):
    pid = world["project"]["id"]
    body = '{"label": "new", "range_cm": [NaN, 90], "board": {"type": "chessboard", "cols": 9, "rows": 6, "square_mm": 25}}'
    expect(client, "POST", f"/api/projects/{pid}/sessions", 422, "range_cm: lo and hi must be finite numbers",
           content=body, headers={"content-type": "application/json"})


@pytest.mark.parametrize("board, detail", [
    ({**BOARD, "type": "hex"}, "board: unknown board type 'hex': use one of chessboard, charuco"),
    ({**BOARD, "rows": 1}, "board: a board needs at least 2 x 2 inner corners; got 9 x 1"),
    ({**BOARD, "cols": 9.5}, "board: board cols must be a whole number, got 9.5"),
    ({"type": "chessboard", "cols": 9}, "board: board is missing rows, square_mm"),
    ({"type": "charuco", "squares_x": 5, "square_mm": 30, "marker_mm": 22}, "board: board is missing squares_y"),
    ({**BOARD, "square_mm": -5}, "board: square size must be a positive number of millimetres (<= 10000), got -5"),
    ("chessboard:9x6:25", 'board: board must be an object like {"type": "chessboard", "cols": 9, "rows": 6, "square_mm": 25}'),
])
def test_session_board_validation(client, world, board, detail):
    pid = world["project"]["id"]
    expect(client, "POST", f"/api/projects/{pid}/sessions", 422, detail,
           json={"label": "new", "range_cm": [60, 90], "board": board})


def test_duplicate_session_label(client, world):
    pid = world["project"]["id"]
    label = world["session"]["label"]
    expect(client, "POST", f"/api/projects/{pid}/sessions", 409,
           f"project {pid} already has a session labelled {label!r}; labels must be unique",
           json={"label": label, "range_cm": [60, 90], "board": BOARD})
    other = client.get(f"/api/projects/{pid}/sessions").json()[1]
    expect(client, "PATCH", f"/api/sessions/{other['id']}", 409,
           f"project {pid} already has a session labelled {label!r}; labels must be unique", json={"label": label})


@pytest.mark.parametrize("method, url, detail", [
    ("GET", "/api/projects/999", "project 999 not found"),
    ("PATCH", "/api/projects/999", "project 999 not found"),
    ("DELETE", "/api/projects/999", "project 999 not found"),
    ("GET", "/api/projects/999/sessions", "project 999 not found"),
    ("POST", "/api/projects/999/analyses", "project 999 not found"),
    ("GET", "/api/sessions/999", "session 999 not found"),
    ("DELETE", "/api/sessions/999", "session 999 not found"),
    ("GET", "/api/sessions/999/images", "session 999 not found"),
    ("GET", "/api/images/999", "image 999 not found"),
    ("GET", "/api/images/999/file", "image 999 not found"),
    ("PATCH", "/api/images/999", "image 999 not found"),
    ("GET", "/api/analyses/999", "analysis 999 not found"),
    ("GET", "/api/analyses/999/result", "analysis 999 not found"),
    ("GET", "/api/analyses/999/events", "analysis 999 not found"),
    ("POST", "/api/analyses/999/cancel", "analysis 999 not found"),
    ("POST", "/api/analyses/999/rerun", "analysis 999 not found"),
    ("GET", "/api/analyses/999/model", "analysis 999 not found"),
    ("GET", "/api/nothing-here", "no such endpoint: GET /api/nothing-here"),
    ("GET", "/api/projects/99999999999999999999999", "project 99999999999999999999999 not found"),
])
def test_unknown_ids(client, world, method, url, detail):
    body = {"json": {"excluded": True}} if url.startswith("/api/images") and method == "PATCH" else \
        {"json": {"name": "x"}} if method == "PATCH" else {"json": {}} if url.endswith("analyses") else {}
    expect(client, method, url, 404, detail, **body)


def test_upload_to_unknown_session(client, world):
    expect(client, "POST", "/api/sessions/999/images", 404, "session 999 not found",
           files=[("files", ("a.png", png_header(10, 10), "image/png"))])


def test_upload_not_multipart(client, world):
    sid = world["session"]["id"]
    expect(client, "POST", f"/api/sessions/{sid}/images", 422,
           "send the images as multipart/form-data in the field 'files' (many files or one zip)", json={"files": []})
    expect(client, "POST", f"/api/sessions/{sid}/images", 422,
           "no files in the upload: send the images in the multipart field 'files'",
           files=[("images", ("a.png", png_header(10, 10), "image/png"))])


def test_rejected_files_each_with_the_reason(make_client, demo):
    with make_client(max_upload_mb=1, max_image_megapixels=50, detect_on_upload=False) as client:
        project, sessions, _ids = project_with_demo_images(client, demo)
        sid = sessions[0]["id"]
        existing_name, existing = demo[0][0]["images"][0]
        files = [
            ("notes.png", b"this is text, not a picture"),
            ("empty.jpg", b""),
            ("bomb.png", png_header(100_000, 100_000)),
            ("cut.png", b"\x89PNG\r\n\x1a\n\x00\x00"),
            ("again.png", existing),
            ("../../etc/passwd", b"root:x:0:0"),
        ]
        before = snapshot(client)
        answer = upload(client, sid, files)
        assert snapshot(client) == before
        got = [(item["name"], item["status"], item["message"]) for item in answer["results"]]
        dup_id = _ids[existing_name]
        assert got == [
            ("notes.png", "rejected", f"rejected: {NOT_AN_IMAGE}"),
            ("empty.jpg", "rejected", "rejected: empty file"),
            ("bomb.png", "rejected", "rejected: image is 100000 x 100000 px (10000.0 megapixels), "
                                     "the limit is 50 megapixels (CAMSENSOR_MAX_IMAGE_MEGAPIXELS)"),
            ("cut.png", "rejected", "rejected: damaged PNG file (cannot read the image size from its header)"),
            ("again.png", "duplicate", f"duplicate: same content as {existing_name!r} (image {dup_id}) "
                                       "already in this session"),
            ("passwd", "rejected", f"rejected: {NOT_AN_IMAGE}"),
        ]
        assert answer["results"][4]["image_id"] == dup_id
        assert (answer["stored"], answer["duplicate"], answer["rejected"]) == (0, 1, 5)
        assert list(client.app.state.store.files.tmp_dir.iterdir()) == []   # no temporary file left behind
        # A file over the size limit ends the request there, unread beyond the limit (413).
        r = client.post(f"/api/sessions/{sid}/images",
                        files=[("files", ("big.png", png_header(100, 100) + b"\x00" * int(2.5 * 1024 * 1024)))])
        assert (r.status_code, r.json()["detail"]) == (
            413, "file 'big.png' is larger than 1 MB, the limit (CAMSENSOR_MAX_UPLOAD_MB); the upload stopped there "
                 "without reading the rest: files before it in this request are stored (list the session's images), "
                 "send the others in a new request")
        assert snapshot(client) == before
        assert list(client.app.state.store.files.tmp_dir.iterdir()) == []


def _zip(members: dict[str, bytes], dirs=()) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as z:
        for d in dirs:
            z.writestr(zipfile.ZipInfo(d), b"")
        for name, data in members.items():
            z.writestr(name, data)
    return buf.getvalue()


def test_zip_with_nested_folders(client, demo):
    _sessions, truth = demo
    images = demo[0][0]["images"]
    project = create_project(client)
    session = create_session(client, project["id"], "near", [60, 90], truth.board.to_dict())
    archive = _zip({"shots/a/one.png": images[0][1], "shots/b/two.png": images[1][1], "shots/readme.txt": b"hi",
                    "__MACOSX/shots/._one.png": b"junk", "inner.zip": _zip({"x.png": images[2][1]})},
                   dirs=["shots/", "shots/a/", "shots/b/"])
    answer = upload(client, session["id"], [("photos.zip", archive)])
    got = [(item["name"], item["status"], item["reason"]) for item in answer["results"]]
    assert got == [
        ("shots/a/one.png", "stored", None), ("shots/b/two.png", "stored", None),
        ("shots/readme.txt", "rejected", NOT_AN_IMAGE),
        ("inner.zip", "rejected", "a zip inside a zip is not unpacked; upload it on its own"),
    ]
    names = [img["name"] for img in client.get(f"/api/sessions/{session['id']}/images").json()]
    assert names == ["shots/a/one.png", "shots/b/two.png"]


def test_zip_limits(make_client, demo):
    with make_client(max_zip_members=3, max_zip_unpacked_mb=1, detect_on_upload=False) as client:
        project, sessions, _ids = project_with_demo_images(client, demo)
        sid = sessions[0]["id"]
        too_many = _zip({f"{i}.png": png_header(10, 10) + bytes([i]) for i in range(4)})
        bomb = _zip({"zeros.png": png_header(10, 10) + b"\x00" * (3 * 1024 * 1024)})
        assert len(bomb) < 20_000   # small on the wire, big unpacked
        damaged = b"PK\x03\x04" + b"\x00" * 100
        before = snapshot(client)
        answer = upload(client, sid, [("many.zip", too_many), ("bomb.zip", bomb), ("bad.zip", damaged)])
        assert snapshot(client) == before
        assert [(i["name"], i["message"]) for i in answer["results"]] == [
            ("many.zip", "rejected: zip has 4 files, the limit is 3 (CAMSENSOR_MAX_ZIP_MEMBERS)"),
            ("bomb.zip", "rejected: zip unpacks to 3.0 MB, the limit is 1 MB (CAMSENSOR_MAX_ZIP_UNPACKED_MB)"),
            ("bad.zip", "rejected: damaged zip file (cannot read its table of contents)"),
        ]


def test_same_name_different_content_is_kept_under_a_new_name(client, demo):
    _sessions, truth = demo
    images = demo[0][0]["images"]
    project = create_project(client)
    session = create_session(client, project["id"], "near", [60, 90], truth.board.to_dict())
    answer = upload(client, session["id"], [("shot.png", images[0][1]), ("shot.png", images[1][1])])
    assert [i["name"] for i in answer["results"]] == ["shot.png", "shot (2).png"]


def test_analysis_request_errors(client, demo):
    _sessions, truth = demo
    project = create_project(client)
    pid = project["id"]
    expect(client, "POST", f"/api/projects/{pid}/analyses", 409,
           f"project {pid} has no sessions to analyse: create a session and upload images first", json={})
    session = create_session(client, pid, "near", [60, 90], truth.board.to_dict())
    expect(client, "POST", f"/api/projects/{pid}/analyses", 409,
           f"project {pid} has no images to analyse: upload images to its sessions first", json={})
    upload(client, session["id"], demo[0][0]["images"][:2])
    expect(client, "POST", f"/api/projects/{pid}/analyses", 409,
           "only 2 images are included (need at least 3): upload more images or include excluded ones", json={})
    expect(client, "POST", f"/api/projects/{pid}/analyses", 422,
           "unknown camera model 'pinhole': use one of paper, radtan, opencv5, rational, fisheye", json={"model": "pinhole"})
    expect(client, "POST", f"/api/projects/{pid}/analyses", 422,
           "outlier_k must be a positive number of sigmas, got -1.0", json={"outlier_k": -1})
    expect(client, "POST", f"/api/projects/{pid}/analyses", 422,
           f"session 999 is not in project {pid}: choose among its sessions", json={"session_ids": [999]})
    create_session(client, pid, "far", [120, 150], {**BOARD, "square_mm": 30})
    upload(client, session["id"], demo[0][0]["images"][2:3])
    expect(client, "POST", f"/api/projects/{pid}/analyses", 409,
           "the sessions use different boards (chessboard:9x6:20, chessboard:9x6:30); one analysis needs one "
           "board: fix the sessions' boards, or tick only the sessions of one board", json={})
    r = client.post(f"/api/projects/{pid}/analyses", json={"session_ids": [session["id"]], "model": "paper"})
    assert r.status_code == 202 and r.json()["session_ids"] == [session["id"]]


def test_result_and_download_errors(client, world):
    pid = world["project"]["id"]
    analysis = client.post(f"/api/projects/{pid}/analyses", json={"model": "paper"}).json()
    aid = analysis["id"]
    assert wait_for(client, aid)["state"] == "succeeded"
    expect(client, "GET", f"/api/analyses/{aid}/model?format=matlab", 422,
           "unknown model format 'matlab': use one of json, ros, opencv, orbslam3, kalibr, mrcal, openvins, basalt, "
           "kimera, vins")
    expect(client, "GET", f"/api/analyses/{aid}/residuals?image=nope.png", 404,
           f"image 'nope.png' is not in analysis {aid}")
    n_groups = len(client.get(f"/api/analyses/{aid}/result").json()["groups"])
    expect(client, "GET", f"/api/analyses/{aid}/groups/{n_groups}", 404,
           f"analysis {aid} has no group {n_groups} (it has {n_groups}: 0..{n_groups - 1})")
    expect(client, "POST", f"/api/analyses/{aid}/cancel", 409,
           f"analysis {aid} has already ended (succeeded); nothing to cancel")
    image_id = next(iter(world["ids"].values()))
    expect(client, "PATCH", f"/api/images/{image_id}", 422,
           "excluded: Input should be a valid boolean, unable to interpret input", json={"excluded": "maybe"})
    expect(client, "PATCH", f"/api/images/{image_id}", 422, "excluded: is required", json={})


def test_api_token(make_client):
    with make_client(api_token="s3cret") as client:
        assert client.get("/api/health").status_code == 200
        detail = ("missing or wrong API token: send the header 'Authorization: Bearer <token>' "
                  "(the token is the server's CAMSENSOR_API_TOKEN)")
        r = client.get("/api/projects")
        assert (r.status_code, r.json()) == (401, {"detail": detail})
        r = client.post("/api/projects", json={"name": "x"}, headers={"Authorization": "Bearer wrong"})
        assert (r.status_code, r.json()) == (401, {"detail": detail})
        assert client.get("/api/projects", headers={"Authorization": "Bearer s3cret"}).json() == []
        assert client.get("/api/projects", params={"access_token": "s3cret"}).status_code == 200

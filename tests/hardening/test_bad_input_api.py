"""The bad-input corpus (corpus.CASES) through the web service.

Rejected input: the exact reason, and the stored state (every DB row, every file's sha256,
tmp/) byte-for-byte unchanged, health still ok (`unchanged` fixture). Input that is stored
(unusual but valid files): what was there before is unchanged and only the new rows and
files are added. Per-image outcomes come from the worker's own detection function.
"""

from __future__ import annotations

import json

import pytest

import corpus
import hstate
from camsensor.service.jobs import analysis_task as jobs
from camsensor.store import repo

NOT_AN_IMAGE = corpus.NOT_AN_IMAGE
XSS = "<img src=x onerror=alert(1)>"


def upload_one(client, session_id, name: bytes, data: bytes) -> dict:
    body, content_type = corpus.multipart_body([(name, data)])
    r = client.post(f"/api/sessions/{session_id}/images", content=body, headers={"content-type": content_type})
    assert r.status_code == 200, r.text
    return r.json()


def assert_only_added(before: dict, after: dict) -> None:
    """Every row and file that existed is still there, identical; tmp/ is empty."""
    for table, rows in before["db"].items():
        if table == "sqlite_sequence":
            continue   # AUTOINCREMENT counters move on when rows are added
        assert set(rows) <= set(after["db"][table]), table
    assert before["files"].items() <= after["files"].items()
    assert after["tmp"] == []


def detect_now(client, session_id: int) -> dict[str, dict]:
    """Run the worker's detection (jobs.detect_image) in-process and store it as the runner does;
    {image name: detection status}."""
    store = client.app.state.store
    with store.connect() as conn:
        board = repo.session_board(conn, session_id)
        for image_id, file_name, name in repo.undetected_images(conn, session_id):
            repo.save_detection(conn, image_id, repo.board_key(board),
                                jobs.detect_image(str(store.files.path(file_name)), board, name))
    return {img["name"]: img for img in client.get(f"/api/sessions/{session_id}/images").json()}


# --------------------------------------------------------------------------- rejected at upload

def _dup(world):
    return world["images"][0]


REJECTED = [
    ("zero_byte", b"zero.jpg", lambda w: b"", "rejected: empty file"),
    ("text_as_png", b"notes.png", lambda w: corpus.TEXT_AS_PNG, f"rejected: {NOT_AN_IMAGE}"),
    ("html_as_png", b"cat.png", lambda w: corpus.HTML_AS_PNG, f"rejected: {NOT_AN_IMAGE}"),
    ("truncated_png_header", b"cut.png", lambda w: corpus.TRUNCATED_PNG_HEADER,
     "rejected: damaged PNG file (cannot read the image size from its header)"),
    ("truncated_jpeg", b"cut.jpg", lambda w: corpus.truncated_jpeg(),
     "rejected: truncated JPEG: the file ends before the image data does (re-copy or re-export it)"),
    ("png_bomb", b"bomb.png", lambda w: corpus.png_bomb(),
     "rejected: image is 30000 x 30000 px (900.0 megapixels), the limit is 50 megapixels "
     "(CAMSENSOR_MAX_IMAGE_MEGAPIXELS)"),
    ("zip_bomb_member", b"photos.zip", lambda w: corpus.zip_bomb_member(60),
     "rejected: file is 60 MB, the limit is 50 MB (CAMSENSOR_MAX_UPLOAD_MB)"),
    ("zip_bomb_lying", b"photos.zip", lambda w: corpus.zip_bomb_lying(),
     "rejected: damaged zip member (Bad CRC-32 for file 'liar.png')"),
    ("duplicate", b"again.png", _dup, None),   # message names the existing image: built in the test
    # second round: a file must decode before it is stored
    ("png_zero_padded", b"zeros.png", lambda w: corpus.png_zero_padded(5),
     "rejected: damaged PNG file (cannot read the image size from its header)"),
    ("png_trailing_zeros", b"padded.png", lambda w: corpus.png_trailing_zeros(6),
     "rejected: file is 6.1 MB, more than a 640 x 480 px image needs (4.6 MB at most): it carries padding or other "
     "data; re-export it"),
    ("truncated_png_data", b"cut300.png", lambda w: corpus.truncated_png(300),
     "rejected: truncated PNG file: it ends before its image data does (re-copy or re-export it)"),
    ("empty_zip", b"empty.zip", lambda w: corpus.make_zip({}), "rejected: the zip holds no files (it is empty); put "
                                                               "the images in it"),
    ("empty_zip_folders", b"folders.zip", lambda w: corpus.make_zip({}, dirs=["a/", "a/b/"]),
     "rejected: the zip holds no files (only folders); put the images in it"),
    ("empty_zip_junk", b"mac.zip", lambda w: corpus.make_zip({"__MACOSX/._a.png": b"junk"}, dirs=["a/"]),
     "rejected: the zip holds no files (only folders and macOS __MACOSX metadata); put the images in it"),
    ("zip_bad_utf8_name", b"names.zip", lambda w: corpus.zip_bad_utf8_name(),
     "rejected: damaged zip file (cannot read its table of contents)"),
]


@pytest.mark.parametrize("case_id, name, make, message", REJECTED, ids=[r[0] for r in REJECTED])
def test_rejected_uploads_change_nothing(client, world, unchanged, case_id, name, make, message):
    answer = upload_one(client, world["session"]["id"], name, make(world))
    (item,) = answer["results"]
    if case_id == "duplicate":
        first = world["image_ids"][0]
        assert (item["status"], item["message"], item["image_id"]) == (
            "duplicate", f"duplicate: same content as 'existing0.png' (image {first}) already in this session", first)
        assert (answer["stored"], answer["duplicate"], answer["rejected"]) == (0, 1, 0)
    else:
        assert (item["status"], item["message"], item["image_id"]) == ("rejected", message, None)
        assert (answer["stored"], answer["duplicate"], answer["rejected"]) == (0, 0, 1)


def test_zip_over_the_unpacked_limit(make_client, data_dir):
    with make_client(max_zip_unpacked_mb=2) as client:
        project = client.post("/api/projects", json={"name": "p"}).json()
        session = client.post(f"/api/projects/{project['id']}/sessions",
                              json={"label": "near", "range_cm": [60, 90], "board": corpus.BOARD_DICT}).json()
        before = hstate.state(data_dir)
        archive = corpus.make_zip({f"part{i}.png": b"\x89PNG\r\n\x1a\n" + bytes([i]) * (1024 * 1024) for i in range(3)})
        item, = upload_one(client, session["id"], b"parts.zip", archive)["results"]
        assert item["message"] == "rejected: zip unpacks to 3.0 MB, the limit is 2 MB (CAMSENSOR_MAX_ZIP_UNPACKED_MB)"
        assert hstate.state(data_dir) == before


def test_duplicates_within_one_request(client, world):
    before = hstate.state(client.app.state.settings.data_dir)
    new = corpus.good_views()[3]
    body, ct = corpus.multipart_body([(b"one.png", new), (b"two.png", new)])
    answer = client.post(f"/api/sessions/{world['session']['id']}/images", content=body,
                         headers={"content-type": ct}).json()
    first_id = answer["results"][0]["image_id"]
    assert [(i["name"], i["message"]) for i in answer["results"]] == [
        ("one.png", "stored"),
        ("two.png", f"duplicate: same content as 'one.png' (image {first_id}) already in this session")]
    after = hstate.state(client.app.state.settings.data_dir)
    assert_only_added(before, after)
    assert len(after["files"]) == len(before["files"]) + 1   # one file for the two uploads


def test_upload_that_is_not_multipart_or_has_no_files(client, world, unchanged):
    sid = world["session"]["id"]
    r = client.post(f"/api/sessions/{sid}/images", json={"files": ["a.png"]})
    assert (r.status_code, r.json()["detail"]) == (
        422, "send the images as multipart/form-data in the field 'files' (many files or one zip)")
    r = client.post(f"/api/sessions/{sid}/images", content=b"--x\r\nbroken",
                    headers={"content-type": "multipart/form-data; boundary=x"})
    assert (r.status_code, r.json()["detail"]) == (
        422, "no files in the upload: send the images in the multipart field 'files'")


# --------------------------------------------------------------------------- stored (valid, unusual)

STORED = [
    # case id, uploaded name, content, stored name, format, (w, h), detection status, reason
    ("png16", b"deep.png", corpus.png16, "deep.png", "png", (640, 480), "found", None),
    ("rgba", b"alpha.png", corpus.rgba_png, "alpha.png", "png", (640, 480), "found", None),
    ("exif_rotated", b"portrait.jpg", corpus.exif_rotated_jpeg, "portrait.jpg", "jpeg", (640, 480), "found", None),
    ("jpeg_named_png", b"really-a-jpeg.png", lambda: corpus.jpeg(corpus.good_grays()[3]), "really-a-jpeg.png",
     "jpeg", (640, 480), "found", None),
    ("name_dotdot", b"../../etc/passwd.png", lambda: corpus.good_views()[3], "passwd.png", "png", (640, 480),
     "found", None),
    ("name_nul", b"a\x00b.png", lambda: corpus.good_views()[4], "ab.png", "png", (640, 480), "found", None),
    ("name_300", b"n" * 296 + b".png", lambda: corpus.good_views()[5], "n" * 195 + "~.png", "png", (640, 480),
     "found", None),
    ("name_unicode", "камера_标定_📷.png".encode(), lambda: corpus.good_views()[4], "камера_标定_📷.png", "png",
     (640, 480), "found", None),
    ("name_windows", b"C:\\Users\\lab\\..\\shot.png", lambda: corpus.good_views()[4], "shot.png", "png",
     (640, 480), "found", None),
    ("no_board", b"wall.png", corpus.blank_png, "wall.png", "png", (640, 480), "not_found", corpus.NO_BOARD),
    ("blurred", b"blurred.png", corpus.blurred_png, "blurred.png", "png", (640, 480), "not_found", corpus.NO_BOARD),
]


@pytest.mark.parametrize("case_id, name, make, stored_name, fmt, size, status, reason", STORED,
                         ids=[s[0] for s in STORED])
def test_stored_files_get_a_per_image_outcome(client, world, case_id, name, make, stored_name, fmt, size, status,
                                              reason):
    data_dir = client.app.state.settings.data_dir
    before = hstate.state(data_dir)
    data = make()
    (item,) = upload_one(client, world["session"]["id"], name, data)["results"]
    assert (item["name"], item["status"]) == (stored_name, "stored")
    image = client.get(f"/api/images/{item['image_id']}").json()
    assert (image["format"], image["width_px"], image["height_px"]) == (fmt, *size)
    file = client.get(image["file_url"])
    assert hstate.sha256(file.content) == hstate.sha256(data)
    assert file.headers["content-type"] == {"png": "image/png", "jpeg": "image/jpeg"}[fmt]
    detection = detect_now(client, world["session"]["id"])[stored_name]["detection"]
    assert (detection["status"], detection["reason"]) == (status, reason)
    after = hstate.state(data_dir)
    assert_only_added(before, after)
    (new_file,) = set(after["files"]) - set(before["files"])
    # the generated name: a uuid under a two-letter folder, with the sniffed format's extension
    folder, file_name = new_file.split("/")
    ext = {"png": ".png", "jpeg": ".jpg"}[fmt]
    assert len(file_name) == 32 + len(ext) and file_name.endswith(ext) and folder == file_name[:2]
    assert client.get("/api/health").json()["status"] == "ok"


def test_exif_orientation_is_ignored_corners_are_in_the_stored_pixel_grid(client, world):
    """Policy: the sensor's pixel grid is what gets calibrated, so EXIF Orientation never rotates it."""
    (item,) = upload_one(client, world["session"]["id"], b"rot.jpg", corpus.exif_rotated_jpeg())["results"]
    plain = upload_one(client, world["session"]["id"], b"plain.jpg", corpus.jpeg(corpus.good_grays()[4]))
    detect_now(client, world["session"]["id"])
    with client.app.state.store.connect() as conn:
        cached = repo.cached_detections(conn, [item["image_id"], plain["results"][0]["image_id"]],
                                        repo.board_key(corpus.BOARD))
    rotated, upright = cached[item["image_id"]], cached[plain["results"][0]["image_id"]]
    assert rotated["image_size_px"] == [640, 480]
    assert rotated["corners_px"] == upright["corners_px"]   # same pixels (only the Exif segment differs)


def test_zip_with_nested_folders_and_a_zip_slip_name(client, world):
    data_dir = client.app.state.settings.data_dir
    before = hstate.state(data_dir)
    g = corpus.good_views()
    archive = corpus.make_zip({"shots/a/one.png": g[3], "shots/b/c/two.png": g[4], "../../evil.png": g[5],
                               "shots/readme.txt": b"hello", "__MACOSX/shots/._one.png": b"junk",
                               "inner.zip": corpus.make_zip({"x.png": g[0]})},
                              dirs=["shots/", "shots/a/", "shots/b/", "shots/b/c/"])
    answer = upload_one(client, world["session"]["id"], b"photos.zip", archive)
    assert [(i["name"], i["message"]) for i in answer["results"]] == [
        ("shots/a/one.png", "stored"), ("shots/b/c/two.png", "stored"), ("evil.png", "stored"),
        ("shots/readme.txt", f"rejected: {NOT_AN_IMAGE}"),
        ("inner.zip", "rejected: a zip inside a zip is not unpacked; upload it on its own")]
    after = hstate.state(data_dir)
    assert_only_added(before, after)
    assert len(after["files"]) == len(before["files"]) + 3
    assert not (data_dir.parent / "evil.png").exists() and not (data_dir / "evil.png").exists()


# --------------------------------------------------------------------------- analysis-level cases

@pytest.fixture(scope="module")
def analysed(tmp_path_factory):
    """One app, several projects, one analysis each (one worker pool for all: keeps the run short)."""
    from fastapi.testclient import TestClient

    from camsensor.api.app import create_app
    from camsensor.settings import Settings

    g = corpus.good_views()
    setups = {
        "mixed_resolution": ([("big.png", corpus.resized_png()), (XSS + ".png", g[4])]
                             + [(f"g{i}.png", d) for i, d in enumerate(g[:4])], corpus.BOARD_DICT),
        "too_few_usable": ([("a.png", g[0]), ("b.png", g[1]), ("wall.png", corpus.blank_png())], corpus.BOARD_DICT),
        "one_pose": ([(f"p{i}.png", d) for i, d in enumerate(corpus.one_pose_views())], corpus.BOARD_DICT),
        "wrong_grid": ([(f"g{i}.png", d) for i, d in enumerate(g[:3])], corpus.WRONG_BOARD.to_dict()),
    }
    settings = Settings(data_dir=tmp_path_factory.mktemp("analyses") / "data", demo=False, workers=1,
                        detect_on_upload=False)
    with TestClient(create_app(settings), base_url="http://127.0.0.1") as client:
        started = {}
        for case_id, (files, board) in setups.items():
            name = XSS if case_id == "mixed_resolution" else case_id   # labels are data, shown as text
            project = client.post("/api/projects", json={"name": name}).json()
            session = client.post(f"/api/projects/{project['id']}/sessions",
                                  json={"label": name + " 60-90cm", "range_cm": [60, 90], "board": board}).json()
            answer = client.post(f"/api/sessions/{session['id']}/images",
                                 files=[("files", f) for f in files]).json()
            assert answer["stored"] == len(files), answer
            started[case_id] = client.post(f"/api/projects/{project['id']}/analyses", json={"model": "paper"}).json()
        done = {case_id: hstate.wait_for(lambda i: client.get(f"/api/analyses/{i}").json(), a["id"])
                for case_id, a in started.items()}
        results = {case_id: client.get(f"/api/analyses/{a['id']}/result").json() for case_id, a in done.items()}
        results["report"] = client.get(f"/api/analyses/{done['mixed_resolution']['id']}/report")
        results["projects"] = client.get("/api/projects").json()
        assert client.get("/api/health").json()["status"] == "ok"
    return done, results


def test_html_in_names_comes_back_as_data_and_the_report_escapes_it(analysed):
    """The API returns names verbatim as JSON data (the dashboard must insert them as text: see
    tests/e2e); the downloadable HTML report must never contain them as markup."""
    _done, results = analysed
    assert results["projects"][0]["name"] == XSS
    assert XSS + ".png" in {r["name"] for r in results["mixed_resolution"]["images"]}
    report = results["report"]
    assert report.headers["content-type"] == "text/html; charset=utf-8"
    assert report.headers["content-disposition"].startswith("attachment; ")
    html = report.text
    assert "<img src=x" not in html and "onerror=alert(1)>" not in html
    assert "&lt;img src=x onerror=alert(1)&gt;" in html


def test_mixed_resolutions_leave_the_odd_image_out_with_its_reason(analysed):
    done, results = analysed
    assert done["mixed_resolution"]["state"] == "succeeded"
    rows = {r["name"]: r for r in results["mixed_resolution"]["images"]}
    assert rows["big.png"]["used"] is False
    assert rows["big.png"]["reason"] == ("image size 800x600 differs from the other images' 640x480; one analysis "
                                         "calibrates one camera at one resolution")
    assert all(rows[f"g{i}.png"]["used"] for i in range(4)) and rows[XSS + ".png"]["used"]


def test_fewer_than_three_usable_images_fail_with_the_reason(analysed):
    done, results = analysed
    status = done["too_few_usable"]
    assert status["state"] == "failed"
    assert status["message"] == ("only 2 usable images (need at least 3): 1 x " + corpus.NO_BOARD
                                 + ". Add images that show the whole board from several angles.")
    assert results["too_few_usable"] == {"detail": f"analysis {status['id']} has no result: it failed: "
                                                   f"{status['message']}"}


def test_all_images_at_one_pose_fail_focal_length_unobservable(analysed):
    done, _ = analysed
    assert (done["one_pose"]["state"], done["one_pose"]["message"]) == (
        "failed", "all images show the board at the same pose; move or tilt the board between shots")


def test_wrong_grid_size_fails_and_says_why(analysed):
    done, _ = analysed
    status = done["wrong_grid"]
    assert status["state"] == "failed"
    # the board's size measured in the images (the corpus renders 9x6 boards)
    assert status["message"].startswith("the board has about 9x6 inner corners, not 8x6: "), status["message"]


def test_fewer_than_three_included_images_is_a_409(client, world, unchanged):
    pid = world["project"]["id"]
    store = client.app.state.store
    with store.connect() as conn:   # exclude one of the three directly, then compare from here on
        repo.set_excluded(conn, world["image_ids"][0], True)
    before = hstate.state(client.app.state.settings.data_dir)
    r = client.post(f"/api/projects/{pid}/analyses", json={})
    assert (r.status_code, r.json()["detail"]) == (
        409, "only 2 images are included (need at least 3): upload more images or include excluded ones")
    assert hstate.state(client.app.state.settings.data_dir) == before
    with store.connect() as conn:
        repo.set_excluded(conn, world["image_ids"][0], False)   # back as it was, for `unchanged`


# --------------------------------------------------------------------------- JSON bodies and ranges

BOARD = corpus.BOARD_DICT
JSON_CASES = [
    # (case id, method, url template, raw JSON body, status, detail)
    ("range_negative", "POST", "/api/projects/{pid}/sessions",
     {"label": "new", "range_cm": [-10, 60], "board": BOARD}, 422, "range_cm: lo must be greater than 0 cm"),
    ("range_reversed", "POST", "/api/projects/{pid}/sessions",
     {"label": "new", "range_cm": [90, 60], "board": BOARD}, 422, "range_cm: lo must be smaller than hi"),
    ("range_nan", "POST", "/api/projects/{pid}/sessions",
     '{"label": "new", "range_cm": [NaN, 90], "board": ' + json.dumps(BOARD) + "}", 422,
     "range_cm: lo and hi must be finite numbers"),
    ("range_infinity", "POST", "/api/projects/{pid}/sessions",
     '{"label": "new", "range_cm": [60, Infinity], "board": ' + json.dumps(BOARD) + "}", 422,
     "range_cm: lo and hi must be finite numbers"),
    ("range_absurd_far", "POST", "/api/projects/{pid}/sessions",
     {"label": "new", "range_cm": [10, 1e9], "board": BOARD}, 422, "range_cm: hi must be at most 100000 cm (1 km)"),
    ("range_absurd_integer", "POST", "/api/projects/{pid}/sessions",   # was a 500 (OverflowError)
     '{"label": "new", "range_cm": [60, 1' + "0" * 400 + '], "board": ' + json.dumps(BOARD) + "}", 422,
     "range_cm: lo and hi must be finite numbers"),
    ("range_absurd_near", "POST", "/api/projects/{pid}/sessions",   # was stored and shown as [0.0, 0.0]
     {"label": "new", "range_cm": [1e-300, 1e-299], "board": BOARD}, 422, "range_cm: lo must be at least 0.1 cm (1 mm)"),
    ("range_patch_string", "PATCH", "/api/sessions/{sid}", {"range_cm": "60-90"}, 422,
     "range_cm: must be two numbers [lo, hi] in cm, or null for an untagged session"),
    ("board_one_row", "POST", "/api/projects/{pid}/sessions",
     {"label": "new", "range_cm": [60, 90], "board": {**BOARD, "rows": 1}}, 422,
     "board: a board needs at least 2 x 2 inner corners; got 9 x 1"),
    ("board_huge", "POST", "/api/projects/{pid}/sessions",
     {"label": "new", "range_cm": [60, 90], "board": {**BOARD, "cols": 10 ** 30}}, 422,
     "board: board of 1000000000000000000000000000000 x 6 corners is implausibly large (max 200 x 200)"),
    ("board_string_cols", "POST", "/api/projects/{pid}/sessions",
     {"label": "new", "range_cm": [60, 90], "board": {**BOARD, "cols": "9"}}, 422,
     "board: board cols must be a whole number, got '9'"),
    ("board_as_list", "POST", "/api/projects/{pid}/sessions",
     {"label": "new", "range_cm": [60, 90], "board": [9, 6]}, 422,
     'board: board must be an object like {"type": "chessboard", "cols": 9, "rows": 6, "square_mm": 25}'),
    ("name_number", "POST", "/api/projects", {"name": 3}, 422, "name: Input should be a valid string"),
    ("name_list", "POST", "/api/projects", {"name": ["x"]}, 422, "name: Input should be a valid string"),
    ("body_array", "POST", "/api/projects", ["x"], 422,
     "Input should be a valid dictionary or object to extract fields from"),
    ("body_not_json", "POST", "/api/projects", '{"name": ', 422, "the body is not valid JSON (Expecting value)"),
    ("label_number", "POST", "/api/projects/{pid}/sessions",
     {"label": 5, "range_cm": [60, 90], "board": BOARD}, 422, "label: Input should be a valid string"),
    ("patch_name_null", "PATCH", "/api/projects/{pid}", {"name": None}, 422,
     "name: must be a string (leave it out to keep the current name)"),
    ("excluded_null", "PATCH", "/api/images/{iid}", {"excluded": None}, 422, "excluded: Input should be a valid boolean"),
    ("model_number", "POST", "/api/projects/{pid}/analyses", {"model": 5}, 422, "model: Input should be a valid string"),
    ("outlier_k_string", "POST", "/api/projects/{pid}/analyses", {"outlier_k": "big"}, 422,
     "outlier_k: Input should be a valid number, unable to parse string as a number"),
    ("session_ids_string", "POST", "/api/projects/{pid}/analyses", {"session_ids": "1"}, 422,
     "session_ids: Input should be a valid list"),
    ("alpha_nan", "POST", "/api/projects/{pid}/analyses", '{"alpha": NaN}', 422,
     "alpha must be a significance level between 0 and 0.5, got nan"),
    # these four were accepted (202) and only failed later inside the job
    ("range_bins_negative", "POST", "/api/projects/{pid}/analyses", {"range_bins": -3}, 422,
     "range bin count must be between 1 and 50, got -3"),
    ("range_bins_reversed", "POST", "/api/projects/{pid}/analyses", {"range_bins": [0.9, 0.6]}, 422,
     "range bin edges must be at least two increasing, non-negative numbers in metres"),
    ("range_bins_word", "POST", "/api/projects/{pid}/analyses", {"range_bins": "many"}, 422,
     "range bins must be 'auto', a count, or a list of edges in metres; got 'many'"),
    ("range_form_unknown", "POST", "/api/projects/{pid}/analyses", {"range_form": "cubic"}, 422,
     "unknown range-model form 'cubic'; use one of constant, inverse, linear, quadratic, auto"),
    # second round: text that would not show as itself, and unknown board keys
    ("lone_surrogate", "POST", "/api/projects", '{"name": "a\\ud800"}', 422,
     "name: is not valid Unicode text: it holds a lone surrogate U+D800 at position 2 (check how the text was "
     "encoded)"),
    ("lone_surrogate_notes", "PATCH", "/api/projects/{pid}", '{"notes": "\\udfff"}', 422,
     "notes: is not valid Unicode text: it holds a lone surrogate U+DFFF at position 1 (check how the text was "
     "encoded)"),
    ("lone_surrogate_label", "POST", "/api/projects/{pid}/sessions",
     '{"label": "near\\ud83d", "range_cm": null, "board": ' + json.dumps(BOARD) + "}", 422,
     "label: is not valid Unicode text: it holds a lone surrogate U+D83D at position 5 (check how the text was "
     "encoded)"),
    ("names_spoofing_bidi", "POST", "/api/projects", {"name": "thgie\u202e.png"}, 422,
     "name: must not contain a bidirectional control: U+202E (right-to-left override) at position 6 (names are "
     "one line of plain text)"),
    ("names_spoofing_isolate", "PATCH", "/api/sessions/{sid}", {"label": "\u2067near"}, 422,
     "label: must not contain a bidirectional control: U+2067 (right-to-left isolate) at position 1 (names are "
     "one line of plain text)"),
    ("names_spoofing_esc", "POST", "/api/projects/{pid}/sessions",
     {"label": "near\x1b[2J", "range_cm": None, "board": BOARD}, 422,
     "label: must not contain a control character: U+001B (ESC) at position 5 (names are one line of plain text)"),
    ("names_spoofing_bel", "PATCH", "/api/projects/{pid}", {"name": "ding\x07"}, 422,
     "name: must not contain a control character: U+0007 (BEL) at position 5 (names are one line of plain text)"),
    ("names_spoofing_crlf", "POST", "/api/projects", {"name": "a\r\nb"}, 422,
     "name: must not contain a control character: U+000D (carriage return) at position 2 (names are one line of "
     "plain text)"),
    ("names_spoofing_zero_width", "POST", "/api/projects", {"name": "\u200b\u200d\ufeff"}, 422,
     "name: shows nothing: it holds only spaces and invisible (zero-width) characters"),
    ("names_spoofing_notes", "PATCH", "/api/projects/{pid}", {"notes": "ok\nthen \u202eevil"}, 422,
     "notes: must not contain a bidirectional control: U+202E (right-to-left override) at position 9"),
    ("board_unknown_key", "POST", "/api/projects/{pid}/sessions",
     {"label": "new", "range_cm": [60, 90], "board": {**BOARD, "colls": 9}}, 422,
     "board: unknown key 'colls'; a board has type, cols, rows, square_mm, marker_mm, dictionary, squares_x, "
     "squares_y"),
    ("board_unknown_keys_patch", "PATCH", "/api/sessions/{sid}",
     {"board": {**BOARD, "size": 3, "Rows": 6}}, 422,
     "board: unknown keys 'size', 'Rows'; a board has type, cols, rows, square_mm, marker_mm, dictionary, "
     "squares_x, squares_y"),
    # third round: one label rule on every path (split included), unknown keys refused, look-alike labels
    ("split_prefix_newline", "POST", "/api/sessions/{sid}/split", {"label_prefix": "near\nfar"}, 422,
     "label_prefix: must not contain a control character: U+000A (line feed) at position 5 (names are one line of "
     "plain text)"),
    ("split_prefix_bidi", "POST", "/api/sessions/{sid}/split", {"label_prefix": "near\u202e"}, 422,
     "label_prefix: must not contain a bidirectional control: U+202E (right-to-left override) at position 5 (names "
     "are one line of plain text)"),
    ("split_prefix_nul", "POST", "/api/sessions/{sid}/split", {"label_prefix": "ne\x00ar"}, 422,
     "label_prefix: must not contain NUL characters"),
    ("split_unknown_key", "POST", "/api/sessions/{sid}/split", {"edges": [100]}, 422, "edges: is not a known field"),
    ("body_unknown_key", "PATCH", "/api/images/{iid}", {"excluded": True, "exclude": False}, 422,
     "exclude: is not a known field"),
    ("names_lookalike_invisible", "POST", "/api/projects/{pid}/sessions",
     {"label": "near\u200b", "range_cm": None, "board": BOARD}, 422,
     "label: must not contain an invisible character: U+200B (zero-width space) at position 5 (names are one line of "
     "plain text)"),
    ("names_lookalike_soft_hyphen", "PATCH", "/api/sessions/{sid}", {"label": "ne\u00adar"}, 422,
     "label: must not contain an invisible character: U+00AD (soft hyphen) at position 3 (names are one line of "
     "plain text)"),
    ("names_lookalike_private_use", "PATCH", "/api/projects/{pid}", {"name": "Lab\ue000"}, 422,
     "name: must not contain a private-use character: U+E000 at position 4 (names are one line of plain text)"),
    ("names_lookalike_fullwidth", "POST", "/api/projects/{pid}/sessions",
     {"label": "ｎｅａｒ", "range_cm": None, "board": BOARD}, 409,
     "project {pid} already has a session labelled 'near' ('ｎｅａｒ' looks the same: labels are compared as shown); "
     "labels must be unique"),
    ("id_not_a_number", "GET", "/api/analyses/abc", None, 422,
     "analysis_id: Input should be a valid integer, unable to parse string as an integer"),
    ("id_beyond_64_bits", "GET", "/api/projects/99999999999999999999999", None, 404,
     "project 99999999999999999999999 not found"),
]


@pytest.mark.parametrize("case_id, method, url, body, status, detail", JSON_CASES, ids=[c[0] for c in JSON_CASES])
def test_json_bodies_with_wrong_values_or_types(client, world, unchanged, case_id, method, url, body, status, detail):
    url = url.format(pid=world["project"]["id"], sid=world["session"]["id"], iid=world["image_ids"][0])
    kwargs = {}
    if body is not None:
        kwargs = {"content": body if isinstance(body, str) else json.dumps(body),
                  "headers": {"content-type": "application/json"}}
    r = client.request(method, url, **kwargs)
    assert (r.status_code, r.json()) == (status, {"detail": detail.replace("{pid}", str(world["project"]["id"]))})


# The cases whose id no test names in a string (the others are parametrised by id): the test
# that proves each. With the check below, a case cannot lose its test without a failure.
PROVED_BY_NAME = {
    "too_few_included": "test_bad_input_api.py::test_fewer_than_three_included_images_is_a_409",
    "zip_nested": "test_bad_input_api.py::test_zip_with_nested_folders_and_a_zip_slip_name",
    "zip_slip": "test_bad_input_api.py::test_zip_with_nested_folders_and_a_zip_slip_name",
    "zip_bomb_total": "test_bad_input_api.py::test_zip_over_the_unpacked_limit",
    "json_wrong_types": "test_bad_input_api.py::test_json_bodies_with_wrong_values_or_types",
    "analysis_options": "test_bad_input_api.py::test_json_bodies_with_wrong_values_or_types",
    "svg_or_exe": "test_security.py::test_content_is_sniffed_not_the_extension",
    "disk_full": "test_faults.py::test_disk_full_while_streaming_an_upload_in_process",
    "os2_bmp": "test_third_round.py::test_an_os2_bitmap_is_stored_at_its_size_and_its_board_found",
    "worker_memory_cap": "test_third_round.py::test_pool_workers_run_under_a_memory_cap",
    "dns_rebinding": "test_third_round.py::test_only_addresses_localhost_and_configured_names_are_served",
    "split_label_rules": "test_bad_input_api.py::test_json_bodies_with_wrong_values_or_types",
    "names_lookalike": "test_bad_input_api.py::test_json_bodies_with_wrong_values_or_types",
    "cli_outputs": "test_bad_input_cli.py::test_every_output_problem_is_one_line_before_the_work",
    "cli_corners_deep": "test_bad_input_cli.py::test_a_corners_file_nested_100000_deep_is_one_line",
}
# second-round cases are named in test_second_round.py (or above, by id)


def test_every_corpus_case_has_a_test():
    import re
    from pathlib import Path

    here = Path(__file__).parent
    sources = {f.name: f.read_text() for f in here.glob("test_*.py")}
    for case in corpus.CASES:
        if case.id in PROVED_BY_NAME:
            module, test = PROVED_BY_NAME[case.id].split("::")
            assert re.search(rf"^def {test}\(", sources[module], re.M), f"{case.id}: {module}::{test} is gone"
        else:
            quoted = re.compile(rf"""["']{re.escape(case.id)}["']""")
            assert any(quoted.search(text) for text in sources.values()), f"no test names corpus case {case.id!r}"

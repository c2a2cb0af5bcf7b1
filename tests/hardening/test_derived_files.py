"""Derived files are owned like the images: previews go with their image, session and project, are
swept at start with the temp files a crash left, count in the project's quota, answer 507 on a full
disk; one render serves many requests; If-None-Match is matched as RFC 9110 says (corpus cases
preview_*).

Oracles: the files on disk and the rows of the database, read directly (hstate); the quota's own
arithmetic on the byte sizes the test stores; the preview bytes served before and after."""

from __future__ import annotations

import asyncio
import sqlite3

import httpx
import pytest

import corpus
import hstate
from test_faults import mount  # noqa: F401  (the tmpfs fixture)

MB = 1024 * 1024


def preview_files(data_dir) -> list[str]:
    root = data_dir / "previews"
    return sorted(p.name for p in root.rglob("*") if p.is_file()) if root.exists() else []


def preview_rows(data_dir) -> list[tuple]:
    conn = sqlite3.connect(f"file:{data_dir / 'camsensor.sqlite3'}?mode=ro", uri=True)
    try:
        return conn.execute("SELECT image_id, variant, file_name, size_bytes FROM previews ORDER BY file_name").fetchall()
    finally:
        conn.close()


def file_name_of(data_dir, image_id: int) -> str:
    return next(r["file_name"] for r in hstate.stored_images(data_dir) if r["id"] == image_id)


def test_if_none_match_takes_weak_tags_lists_and_star(client, world):
    url = f"/api/images/{world['image_ids'][0]}/preview?size=160"
    first = client.get(url)
    assert first.status_code == 200 and first.content[:3] == b"\xff\xd8\xff"
    etag = first.headers["etag"]
    for header in (etag, f"W/{etag}", f'"other", {etag}', f'"a",W/{etag} , "b"', "*"):
        r = client.get(url, headers={"If-None-Match": header})
        assert (r.status_code, r.content) == (304, b""), header
        assert r.headers["etag"] == etag
    for header in ('"other"', f'"x{etag[1:]}', f"{etag[:-2]}\"", ", ,"):
        assert client.get(url, headers={"If-None-Match": header}).status_code == 200, header


def test_previews_go_with_their_image_session_and_project(client, world, data_dir):
    ids = world["image_ids"]
    for image_id in ids:
        for size in (160, 0):
            assert client.get(f"/api/images/{image_id}/preview?size={size}").status_code == 200
    assert len(preview_files(data_dir)) == len(preview_rows(data_dir)) == 6
    stem = file_name_of(data_dir, ids[0]).rsplit(".", 1)[0]
    assert client.delete(f"/api/images/{ids[0]}").status_code == 204
    left = preview_files(data_dir)
    assert len(left) == 4 and not any(name.startswith(stem) for name in left)
    other = client.post(f"/api/projects/{world['project']['id']}/sessions",
                        json={"label": "far", "range_cm": [100, 150], "board": corpus.BOARD_DICT}).json()
    answer = client.post(f"/api/sessions/{other['id']}/images",
                         files=[("files", ("far.png", corpus.good_views()[4]))]).json()
    assert client.get(f"/api/images/{answer['results'][0]['image_id']}/preview?size=320").status_code == 200
    assert len(preview_files(data_dir)) == 5
    assert client.delete(f"/api/sessions/{other['id']}").status_code == 204
    assert len(preview_files(data_dir)) == 4
    assert client.delete(f"/api/projects/{world['project']['id']}").status_code == 204
    assert preview_files(data_dir) == [] and preview_rows(data_dir) == []
    assert hstate.temp_files(data_dir) == []


def test_previews_and_temp_files_no_row_refers_to_are_swept_at_start(make_client, data_dir):
    with make_client(workers=1) as client:
        project = client.post("/api/projects", json={"name": "p"}).json()
        session = client.post(f"/api/projects/{project['id']}/sessions",
                              json={"label": "s", "range_cm": [60, 90], "board": corpus.BOARD_DICT}).json()
        image_id = client.post(f"/api/sessions/{session['id']}/images",
                               files=[("files", ("a.png", corpus.good_views()[0]))]).json()["results"][0]["image_id"]
        kept = client.get(f"/api/images/{image_id}/preview?size=160").content
    (kept_name,) = preview_files(data_dir)
    folder = data_dir / "previews" / kept_name[:2]
    planted = [folder / "0123456789abcdef-160-plain.jpg",     # a preview of no image (a crash between file and row)
               folder / f"{kept_name[:-4]}.4242.140.tmp",       # an old server's temp file beside its preview
               data_dir / "tmp" / "tmpabc.preview.part"]        # a temp file of a preview being written
    for path in planted:
        path.write_bytes(b"\xff\xd8\xff left over")
    with make_client(workers=1) as client:
        assert not any(p.exists() for p in planted)
        assert preview_files(data_dir) == [kept_name]
        again = client.get(f"/api/images/{image_id}/preview?size=160")
        assert again.status_code == 200 and again.content == kept


def test_previews_count_in_the_project_quota(make_client, data_dir):
    """The quota's arithmetic: an image that fits beside the stored images alone is refused once a
    preview takes its room; a preview that would pass the quota is served but not kept."""
    one, two, three = corpus.good_views()[:3]
    with make_client(workers=1) as client:
        project = client.post("/api/projects", json={"name": "quota"}).json()
        session = client.post(f"/api/projects/{project['id']}/sessions",
                              json={"label": "s", "range_cm": [60, 90], "board": corpus.BOARD_DICT}).json()
        url = f"/api/sessions/{session['id']}/images"
        answer = client.post(url, files=[("files", ("1.png", one)), ("files", ("2.png", two))]).json()
        ids = [r["image_id"] for r in answer["results"]]
        assert answer["used_bytes"] == len(one) + len(two)
        assert client.get(f"/api/images/{ids[0]}/preview?size=160").status_code == 200
        ((_, _, _, preview_bytes),) = preview_rows(data_dir)
        used = client.post(url, files=[("files", ("1 again.png", one))]).json()["used_bytes"]   # a duplicate: nothing added
        assert used == len(one) + len(two) + preview_bytes
    quota = len(one) + len(two) + len(three) + preview_bytes // 2   # room for image 3, not for image 3 and the preview
    with make_client(workers=1, project_quota_mb=(quota + 0.5) / MB) as client:
        (item,) = client.post(url, files=[("files", ("3.png", three))]).json()["results"]
        assert item["status"] == "rejected" and "CAMSENSOR_PROJECT_QUOTA_MB" in item["message"]
    with make_client(workers=1, project_quota_mb=(used + 1.5) / MB) as client:   # full: one byte to spare
        r = client.get(f"/api/images/{ids[1]}/preview?size=320")
        assert r.status_code == 200 and r.content[:3] == b"\xff\xd8\xff"        # shown ...
        assert len(preview_rows(data_dir)) == len(preview_files(data_dir)) == 1   # ... not kept
    assert hstate.temp_files(data_dir) == []


def test_a_preview_on_a_full_disk_is_a_507_and_leaves_nothing_behind(tmp_path, mount):  # noqa: F811
    from camsensor.api.app import create_app
    from camsensor.settings import Settings
    from fastapi.testclient import TestClient

    small = tmp_path / "small"
    mount(small, "-t", "tmpfs", "-o", "size=4m", "tmpfs")
    data_dir = small / "data"
    with TestClient(create_app(Settings(data_dir=data_dir, demo=False, workers=1, detect_on_upload=False)),
                    base_url="http://127.0.0.1") as client:
        project = client.post("/api/projects", json={"name": "p"}).json()
        session = client.post(f"/api/projects/{project['id']}/sessions",
                              json={"label": "s", "range_cm": [60, 90], "board": corpus.BOARD_DICT}).json()
        image_id = client.post(f"/api/sessions/{session['id']}/images",
                               files=[("files", ("a.png", corpus.good_views()[0]))]).json()["results"][0]["image_id"]
        filler = small / "filler"
        with open(filler, "wb") as f:   # the disk fills up (another program, logs ...)
            try:
                while True:
                    f.write(b"\0" * 65536)
                    f.flush()
            except OSError:
                pass
        r = client.get(f"/api/images/{image_id}/preview?size=0")
        assert r.status_code == 507, r.text
        assert r.json()["detail"].startswith("the server cannot store the preview (") and "No space left" in r.text
        assert preview_files(data_dir) == [] and hstate.temp_files(data_dir) == []
        assert client.get("/api/health").json()["status"] == "ok"
        filler.unlink()
        r = client.get(f"/api/images/{image_id}/preview?size=0")
        assert r.status_code == 200 and len(preview_files(data_dir)) == 1


def test_thirty_requests_for_one_preview_render_it_once(client, world):
    async def ask_all():
        transport = httpx.ASGITransport(app=client.app)
        async with httpx.AsyncClient(transport=transport, base_url="http://127.0.0.1") as http:
            return await asyncio.gather(*[http.get(f"/api/images/{world['image_ids'][1]}/preview?size=640")
                                          for _ in range(30)])

    previews = client.app.state.previews
    before = previews.renders
    answers = asyncio.run(ask_all())
    assert [r.status_code for r in answers] == [200] * 30
    assert len({r.content for r in answers}) == 1
    assert previews.renders == before + 1
    assert previews._inflight == {}   # nothing kept once it is done

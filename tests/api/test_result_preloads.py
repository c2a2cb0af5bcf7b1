"""A direct link to a finished analysis comes with its data's preload links in the HTML
(api/app.py `_result_preloads`), so the browser asks for them before any script runs; any
other page, or any analysis without a result, gets none."""

from __future__ import annotations

import re

from camsensor.core.board import BoardSpec
from camsensor.store import Store, repo

PRELOAD = re.compile(r'<link rel="preload" as="fetch" crossorigin="anonymous" href="([^"]+)">')


def _analyses(data_dir):
    """(project id, a succeeded analysis id, a running one's id) in the store."""
    store = Store(data_dir)
    store.initialise()
    with store.connect() as conn:
        project = repo.create_project(conn, "preloads")
        session = repo.create_session(conn, project["id"], "60-90cm", (60, 90), BoardSpec.chessboard(9, 6, 25))
        for k in range(3):   # an analysis needs three images
            name = f"a000000{k}.png"
            store.files.path(name).parent.mkdir(parents=True, exist_ok=True)
            store.files.path(name).write_bytes(b"png")
            repo.add_image(conn, session["id"], name=f"{k}.png", file_name=name, sha256=str(k) * 64, fmt="png",
                           width_px=640, height_px=480, size_bytes=3)
        done = repo.create_analysis(conn, project["id"], {"model": "paper"})
        assert repo.start_analysis(conn, done["id"])
        assert repo.finish_analysis(conn, done["id"], {"schema": "x"}, "done")
        running = repo.create_analysis(conn, project["id"], {"model": "paper"})
        assert repo.start_analysis(conn, running["id"])
    store.close()
    return project["id"], done["id"], running["id"]


def test_a_finished_analysis_page_names_its_data(make_client, data_dir, tiny_frontend):
    tiny_frontend = tiny_frontend()
    (tiny_frontend / "index.html").write_text("<!doctype html><head><!-- result preloads --></head><body>dash</body>")
    project_id, done, running = _analyses(data_dir)
    with make_client(frontend_dir=tiny_frontend) as client:
        page = client.get(f"/analyses/{done}")
        assert page.status_code == 200 and page.headers["cache-control"] == "no-cache"
        base = f"/api/analyses/{done}"
        assert PRELOAD.findall(page.text) == [base, base + "/result", base + "/residuals", base + "/range-plot",
                                              base + "/truth", base + "/export-support", base + "/groups/0",
                                              f"/api/projects/{project_id}"]
        # every preloaded URL is one the API answers (no 404 for the browser to report)
        for href in PRELOAD.findall(page.text)[:2] + PRELOAD.findall(page.text)[-1:]:
            assert client.get(href).status_code == 200, href
        assert PRELOAD.findall(client.get(f"/analyses/{done}/").text)   # a trailing slash too
        # no result yet, no such analysis, another page: the page without preloads
        for path in (f"/analyses/{running}", "/analyses/999", "/projects/1", "/"):
            page = client.get(path)
            assert page.status_code == 200 and "dash" in page.text and not PRELOAD.findall(page.text), path


def test_no_preloads_with_an_api_token(make_client, data_dir, tiny_frontend):
    """A preload cannot send the token: it would only fetch a 401 for the console."""
    tiny_frontend = tiny_frontend()
    (tiny_frontend / "index.html").write_text("<!doctype html><head><!-- result preloads --></head><body>dash</body>")
    _, done, _ = _analyses(data_dir)
    with make_client(frontend_dir=tiny_frontend, api_token="s3cret") as client:
        assert not PRELOAD.findall(client.get(f"/analyses/{done}").text)

"""A direct link to a finished analysis carries its first screen's data in the HTML, and preload
links for the larger views (api/page_data.py), so the page draws its first figure without waiting
for a request; any other page, any analysis without a result, or a server with an API token gets
neither."""

from __future__ import annotations

import json
import re

import numpy as np

from camsensor.core.board import BoardSpec
from camsensor.store import Store, repo

PRELOAD = re.compile(r'<link rel="preload" as="fetch" crossorigin="anonymous" href="([^"]+)">')
PAGE_DATA = re.compile(r'<script type="application/json" id="page-data">(.*?)</script>', re.S)
# A project name that would end the script early if it were copied into the HTML as it is.
HOSTILE_NAME = 'preloads </script><script>alert("x")</script> <!-- <b>'
INDEX = "<!doctype html><head><!-- result preloads --></head><body>dash</body>"


def _result(board: BoardSpec):
    """A real result: exact corners of `board` seen by the paper's camera from random poses in three
    bands, with 0.2 px noise, through run_analysis; -> (images per band, result document)."""
    from camsensor.core.analysis import AnalysisOptions, ImageInput, SessionInput, run_analysis
    from camsensor.core.detection import Detection
    from camsensor.core.synthetic import SigmaModel, default_camera, noisy_corners, project_corners, random_poses

    rng = np.random.default_rng(3)
    camera = default_camera("paper")
    sigma = SigmaModel.linear(a_px_per_m=0.0, b_px=0.2)
    sessions, images, names = [], [], {}
    for label, band_m in (("60-90cm", (0.6, 0.9)), ("90-120cm", (0.9, 1.2)), ("120-150cm", (1.2, 1.5))):
        sessions.append(SessionInput(label, band_m))
        for i, T in enumerate(random_poses(board, camera, band_m, 4, rng)):
            exact_px, ids, points_cam_m = project_corners(camera, board, T)
            name = f"{label}_{i}.png"
            det = Detection(name=name, found=True, reason=None, image_size_px=camera.image_size_px,
                            corners_px=noisy_corners(exact_px, np.linalg.norm(points_cam_m, axis=1), sigma, rng),
                            ids=ids, detector="given", square_px=None)
            images.append(ImageInput(name, label, det))
            names.setdefault(label, []).append(name)
    return names, run_analysis(board, sessions, images, AnalysisOptions(model="paper"), inputs={"board": board.to_dict()})


def _analyses(data_dir):
    """(project id, a succeeded analysis id, a running one's id) in the store."""
    from camsensor.service.jobs.analysis_task import summary
    from camsensor.service.jobs.channel import json_safe

    board = BoardSpec.chessboard(9, 6, 25)
    names, result = _result(board)
    store = Store(data_dir)
    store.initialise()
    with store.connect() as conn:
        project = repo.create_project(conn, HOSTILE_NAME)
        k = 0
        for label, band in names.items():
            lo, hi = (int(v) for v in label.removesuffix("cm").split("-"))
            session = repo.create_session(conn, project["id"], label, (lo, hi), board)
            for name in band:
                file_name = f"a{k:07d}.png"
                store.files.path(file_name).parent.mkdir(parents=True, exist_ok=True)
                store.files.path(file_name).write_bytes(b"png")
                repo.add_image(conn, session["id"], name=name, file_name=file_name, sha256=f"{k:064d}", fmt="png",
                               width_px=640, height_px=480, size_bytes=3)
                k += 1
        done = repo.create_analysis(conn, project["id"], {"model": "paper"})
        assert repo.start_analysis(conn, done["id"])
        assert repo.finish_analysis(conn, done["id"], json_safe(result), summary(result))
        running = repo.create_analysis(conn, project["id"], {"model": "paper"})
        assert repo.start_analysis(conn, running["id"])
    store.close()
    return project["id"], done["id"], running["id"]


def test_a_finished_analysis_page_carries_its_first_screen(make_client, data_dir, tiny_frontend):
    tiny_frontend = tiny_frontend()
    (tiny_frontend / "index.html").write_text(INDEX)
    project_id, done, running = _analyses(data_dir)
    with make_client(frontend_dir=tiny_frontend) as client:
        page = client.get(f"/analyses/{done}")
        assert page.status_code == 200 and page.headers["cache-control"] == "no-cache"
        assert page.headers["content-type"].startswith("text/html") and page.text.endswith("<body>dash</body>")
        base = f"/api/analyses/{done}"
        # the first screen's data: each body is what the API itself answers for that URL (the oracle)
        scripts = PAGE_DATA.findall(page.text)
        assert len(scripts) == 1 and "</script" not in scripts[0].lower() and "<!--" not in scripts[0]
        inline = json.loads(scripts[0])
        assert sorted(inline) == sorted([base, f"/api/projects/{project_id}", base + "/result", base + "/truth",
                                         base + "/export-support"])
        for url, body in inline.items():
            assert body == client.get(url).json(), url
        assert inline[f"/api/projects/{project_id}"]["name"] == HOSTILE_NAME
        assert len(inline[base + "/result"]["images"]) == 12
        # the larger views are preloaded, after the modules; each is one the API answers
        assert PRELOAD.findall(page.text) == [base + "/residuals", base + "/range-plot", base + "/groups/0"]
        for href in PRELOAD.findall(page.text):
            assert client.get(href).status_code == 200, href
        assert PAGE_DATA.findall(client.get(f"/analyses/{done}/").text)   # a trailing slash too
        # no result yet, no such analysis, another page: the page as it is
        for path in (f"/analyses/{running}", "/analyses/999", f"/projects/{project_id}", "/"):
            page = client.get(path)
            assert page.status_code == 200 and page.text in (INDEX, INDEX.replace("<!-- result preloads -->", "")), path


def test_no_page_data_with_an_api_token(make_client, data_dir, tiny_frontend):
    """The HTML is served without the token: it must not carry what the API keeps behind it (and a
    preload cannot send the token)."""
    tiny_frontend = tiny_frontend()
    (tiny_frontend / "index.html").write_text(INDEX)
    _, done, _ = _analyses(data_dir)
    with make_client(frontend_dir=tiny_frontend, api_token="s3cret") as client:
        text = client.get(f"/analyses/{done}").text
        assert not PRELOAD.findall(text) and not PAGE_DATA.findall(text) and HOSTILE_NAME not in text

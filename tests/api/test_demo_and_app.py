"""The first-start demo, the dashboard routes (SPA fallback, static files, plotly), health, OpenAPI."""

from __future__ import annotations

import time

from api_helpers import wait_for
from camsensor.service.demo import DEMO_PROJECT

WAIT_S = 300


def test_demo_project_is_created_and_analysed_on_a_fresh_data_dir(make_client):
    with make_client(demo=True) as client:
        deadline = time.monotonic() + WAIT_S
        project = None
        while time.monotonic() < deadline:
            creating = client.get("/api/health").json()["demo_creating"]
            projects = client.get("/api/projects").json()
            # no demo project yet, so it was still being created when health answered (just before)
            assert projects or creating, "an empty project list while health says no demo is being created"
            if projects and projects[0]["latest_analysis"]:
                project = projects[0]
                break
            time.sleep(0.3)
        assert project is not None and project["name"] == DEMO_PROJECT
        sessions = client.get(f"/api/projects/{project['id']}/sessions").json()
        assert [(s["label"], s["range_cm"]) for s in sessions] == [
            ("60-90cm", [60.0, 90.0]), ("90-120cm", [90.0, 120.0]), ("120-150cm", [120.0, 150.0])]
        assert all(s["n_images"] == 12 for s in sessions)
        done = wait_for(client, project["latest_analysis"]["id"])
        assert done["state"] == "succeeded", done
        assert done["options"]["model"] == "paper"
        assert client.get("/api/health").json()["demo_creating"] is False   # the seeding thread ended with its analysis queued
        # Deleting the demo is final: a restart on the same data dir does not bring it back.
        assert client.delete(f"/api/projects/{project['id']}").status_code == 204
    with make_client(demo=True) as client:
        assert client.get("/api/projects").json() == []


def test_health_and_openapi(client):
    assert client.get("/api/health").json() == {   # workers: the suite's client_settings (tests/api/conftest.py)
        "status": "ok", "version": "0.1.0", "db": "ok", "demo_creating": False,
        "executor": {"kind": "local", "workers": 2, "scheduler": None, "message": None}}
    paths = client.get("/openapi.json").json()["paths"]
    for path in ("/api/projects", "/api/projects/{project_id}/sessions", "/api/sessions/{session_id}/images",
                 "/api/projects/{project_id}/analyses", "/api/analyses/{analysis_id}/result",
                 "/api/analyses/{analysis_id}/residuals", "/api/analyses/{analysis_id}/range-plot",
                 "/api/analyses/{analysis_id}/model", "/api/analyses/{analysis_id}/report",
                 "/api/analyses/{analysis_id}/events"):
        assert path in paths
    upload = paths["/api/sessions/{session_id}/images"]["post"]["requestBody"]["content"]
    assert "multipart/form-data" in upload
    assert client.get("/docs").status_code == 200


def test_spa_routes_serve_index_html(make_client, tiny_frontend):
    frontend = tiny_frontend("export const x = 1;")
    with make_client(frontend_dir=frontend) as client:
        for path in ("/", "/projects/3", "/analyses/7", "/analyses/7/groups/2"):
            r = client.get(path)
            assert r.status_code == 200 and r.text == "<!doctype html><title>dash</title>", path
        assert client.get("/static/js/app.js").text == "export const x = 1;"
        assert client.get("/static/missing.js").status_code == 404
        js = client.get("/static/vendor/plotly.min.js")
        assert js.status_code == 200 and "plotly" in js.text[:2000].lower()


def test_plotly_js_is_served_precompressed_and_byte_identical(make_client):
    with make_client() as client:
        original = client.app.state.plotly_js.path.read_bytes()
        gz = client.get("/static/vendor/plotly.min.js", headers={"Accept-Encoding": "gzip"})
        # oracle: the wheel's file itself; httpx decodes the gzip body
        assert gz.headers["content-encoding"] == "gzip" and gz.content == original
        assert int(gz.headers["content-length"]) < len(original) / 2
        assert "max-age" in gz.headers["cache-control"] and gz.headers["vary"] == "Accept-Encoding"
        again = client.get("/static/vendor/plotly.min.js", headers={"Accept-Encoding": "gzip",
                                                                     "If-None-Match": gz.headers["etag"]})
        assert again.status_code == 304 and not again.content
        plain = client.get("/static/vendor/plotly.min.js", headers={"Accept-Encoding": "identity"})
        assert "content-encoding" not in plain.headers and plain.content == original


def test_placeholder_without_a_frontend(make_client, tmp_path):
    with make_client(frontend_dir=tmp_path / "none") as client:
        r = client.get("/analyses/1")
        assert r.status_code == 200 and "/docs" in r.text


def test_one_server_per_data_dir(make_client, data_dir):
    from fastapi.testclient import TestClient

    from camsensor.api.app import create_app
    from camsensor.settings import Settings

    with make_client():
        second = TestClient(create_app(Settings(data_dir=data_dir, demo=False)),
                            base_url="http://127.0.0.1")
        try:
            second.__enter__()
            raise AssertionError("a second server started on the same data dir")
        except RuntimeError as exc:
            assert str(exc).startswith(f"the data dir {data_dir} is in use by another camsensor server (pid ")

"""Security: loopback by default, CORS off unless configured, the optional API token on
every read and write of project data (not /api/health, not the dashboard's static files),
uploaded names never used as paths, content sniffed (never the extension), limits as
settings with safe defaults, and the token kept out of the access log."""

from __future__ import annotations

import http.client
import logging
import re
from pathlib import Path

import httpx
import pytest

import corpus
from camsensor.settings import Settings
from realserver import RealServer

TOKEN = "s3cret-token"
UNAUTHORIZED = ("missing or wrong API token: send the header 'Authorization: Bearer <token>' "
                "(the token is the server's CAMSENSOR_API_TOKEN)")


# --------------------------------------------------------------------------- binding

def test_settings_default_to_loopback_and_safe_limits():
    s = Settings.from_env({})
    assert (s.host, s.api_token, s.cors_origins) == ("127.0.0.1", None, ())
    assert (s.max_upload_mb, s.max_image_megapixels, s.max_zip_mb, s.max_zip_unpacked_mb, s.max_zip_members,
            s.max_files_per_request) == (50.0, 50.0, 2000.0, 4000.0, 5000, 2000)
    assert (s.max_zip_ratio, s.project_quota_mb, s.max_json_mb, s.max_event_streams,
            s.max_event_streams_per_client) == (100.0, 20000.0, 1.0, 100, 10)
    assert 16 <= s.max_decode_mb <= 256   # 256 MB unless the workers' peaks would take half the memory
    env = {"CAMSENSOR_MAX_UPLOAD_MB": "5", "CAMSENSOR_MAX_IMAGE_MEGAPIXELS": "12", "CAMSENSOR_HOST": "0.0.0.0",
           "CAMSENSOR_API_TOKEN": TOKEN, "CAMSENSOR_CORS_ORIGINS": "http://a.example, http://b.example"}
    s = Settings.from_env(env)
    assert (s.max_upload_mb, s.max_image_megapixels, s.host, s.api_token, s.cors_origins) == (
        5.0, 12.0, "0.0.0.0", TOKEN, ("http://a.example", "http://b.example"))
    with pytest.raises(ValueError, match="CAMSENSOR_MAX_IMAGE_MEGAPIXELS must be a positive number, got 0.0"):
        Settings.from_env({"CAMSENSOR_MAX_IMAGE_MEGAPIXELS": "0"})


@pytest.mark.parametrize("cli_host, expected", [(None, "127.0.0.1"), ("0.0.0.0", "0.0.0.0")])
def test_serve_binds_loopback_unless_told(monkeypatch, tmp_path, cli_host, expected):
    import uvicorn

    from camsensor import cli
    from camsensor.service.jobs import JobRunner

    seen = {}
    monkeypatch.delenv("CAMSENSOR_HOST", raising=False)
    monkeypatch.setattr(JobRunner, "warm_up", lambda self: None)
    monkeypatch.setattr(uvicorn.Server, "run", lambda self: seen.update(host=self.config.host))
    argv = ["serve", "--data-dir", str(tmp_path / "d"), "--no-demo", "--port", "8123"]
    assert cli.main(argv + (["--host", cli_host] if cli_host else [])) == 0
    assert seen == {"host": expected}


def _listening_addresses(port: int) -> set[str]:
    """Local addresses LISTENing on `port` (Linux /proc/net/tcp{,6}), as hex."""
    found = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        try:
            lines = Path(table).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            local, state = line.split()[1], line.split()[3]
            address, hex_port = local.split(":")
            if int(hex_port, 16) == port and state == "0A":
                found.add(address)
    return found


# --------------------------------------------------------------------------- a real server with a token

@pytest.fixture(scope="module")
def token_server(tmp_path_factory):
    data_dir = tmp_path_factory.mktemp("token") / "data"
    with RealServer(data_dir, env={"CAMSENSOR_API_TOKEN": TOKEN, "CAMSENSOR_DETECT_ON_UPLOAD": "off",
                                   "CAMSENSOR_LOG_LEVEL": "info"}) as server:
        auth = {"Authorization": f"Bearer {TOKEN}"}
        project = httpx.post(f"{server.url}/api/projects", json={"name": "Secret project"}, headers=auth).json()
        yield server, project


@pytest.mark.slow
def test_real_server_listens_on_loopback_only(token_server):
    server, _ = token_server
    if not Path("/proc/net/tcp").exists():
        pytest.skip("needs Linux /proc/net/tcp")
    assert _listening_addresses(server.port) == {"0100007F"}   # 127.0.0.1, nothing else


@pytest.mark.slow
@pytest.mark.parametrize("raw_path", [
    "/api/projects", "//api/projects", "/api//projects", "/api/./projects", "/api/health/../projects",
    "/API/projects", "/api/%70rojects", "/api/projects/", "/api/projects?access_token=wrong",
    "/api/projects/1", "/api/projects/1/sessions",
])
def test_no_path_trick_reads_project_data_without_the_token(token_server, raw_path):
    server, _ = token_server
    conn = http.client.HTTPConnection("127.0.0.1", server.port, timeout=30)
    conn.request("GET", raw_path)   # sent as written: no client-side normalisation
    response = conn.getresponse()
    body = response.read().decode(errors="replace")
    conn.close()
    assert "Secret project" not in body
    assert response.status in (401, 404, 307, 200), (response.status, body[:200])
    if response.status == 200:   # only the dashboard's HTML may answer, never JSON data
        assert response.getheader("content-type", "").startswith("text/html"), body[:200]


@pytest.mark.slow
def test_token_never_reaches_the_access_log(token_server):
    server, project = token_server
    r = httpx.get(f"{server.url}/api/projects/{project['id']}", params={"access_token": TOKEN})
    assert r.status_code == 200
    httpx.get(f"{server.url}/api/health")   # the access line above is written before this answers
    log = server.log()
    assert f"/api/projects/{project['id']}?access_token=***" in log
    assert TOKEN not in log


def test_redaction_filter_keeps_other_parameters():
    from camsensor.api.serve import RedactToken

    record = logging.LogRecord("uvicorn.access", logging.INFO, __file__, 1, '%s - "%s %s HTTP/%s" %d',
                               ("127.0.0.1:5", "GET", "/api/x?format=ros&access_token=abc&y=1", "1.1", 200), None)
    RedactToken().filter(record)
    assert record.getMessage() == '127.0.0.1:5 - "GET /api/x?format=ros&access_token=***&y=1 HTTP/1.1" 200'


# --------------------------------------------------------------------------- the token on every route

def _every_api_operation(app) -> list[tuple[str, str]]:
    ops = []
    for path, methods in app.openapi()["paths"].items():
        for method in methods:
            ops.append((method.upper(), re.sub(r"\{[^}]+\}", "1", path)))
    return ops


def test_every_api_read_and_write_needs_the_token(make_client, tiny_frontend):
    frontend = tiny_frontend("export {};")
    with make_client(api_token=TOKEN, frontend_dir=frontend) as client:
        auth = {"Authorization": f"Bearer {TOKEN}"}
        project = client.post("/api/projects", json={"name": "p"}, headers=auth).json()
        assert project["id"] == 1
        ops = _every_api_operation(client.app)
        assert len(ops) >= 25
        for method, path in ops:
            if path == "/api/health":
                continue
            for headers in ({}, {"Authorization": "Bearer wrong"}, {"Authorization": f"Basic {TOKEN}"},
                            {"Authorization": TOKEN}):
                r = client.request(method, path, headers=headers)
                assert (r.status_code, r.json()) == (401, {"detail": UNAUTHORIZED}), (method, path, headers)
                assert r.headers["www-authenticate"] == "Bearer"
            r = client.request(method, path, headers=auth)
            assert r.status_code != 401, (method, path)
        assert client.get("/api/projects", params={"access_token": TOKEN}).status_code == 200
        assert client.get("/api/projects", headers={"Authorization": f"bearer {TOKEN}"}).status_code == 200
        # not project data: health, the dashboard and its static files
        assert client.get("/api/health").json()["status"] == "ok"
        assert client.get("/").text == "<!doctype html><title>dash</title>"
        assert client.get("/projects/1").status_code == 200
        assert client.get("/static/js/app.js").text == "export {};"
        assert client.get("/static/vendor/plotly.min.js").status_code == 200


# --------------------------------------------------------------------------- CORS

def test_cors_is_off_by_default(client):
    origin = {"Origin": "http://evil.example"}
    r = client.get("/api/projects", headers=origin)
    assert r.status_code == 200 and "access-control-allow-origin" not in r.headers
    r = client.options("/api/projects", headers={**origin, "Access-Control-Request-Method": "POST"})
    assert "access-control-allow-origin" not in r.headers
    assert r.status_code == 405 and r.headers["allow"] == "GET, POST"


def test_cors_when_configured_only_for_those_origins(make_client):
    with make_client(cors_origins="http://lab.example", api_token=TOKEN) as client:
        good, evil = {"Origin": "http://lab.example"}, {"Origin": "http://evil.example"}
        r = client.get("/api/projects", headers={**good, "Authorization": f"Bearer {TOKEN}"})
        assert r.headers["access-control-allow-origin"] == "http://lab.example"
        r = client.options("/api/projects", headers={**good, "Access-Control-Request-Method": "POST",
                                                     "Access-Control-Request-Headers": "authorization"})
        assert r.status_code == 200 and r.headers["access-control-allow-origin"] == "http://lab.example"
        r = client.get("/api/projects", headers=good)   # a 401 the dashboard can read, to ask for the token
        assert r.status_code == 401 and r.headers["access-control-allow-origin"] == "http://lab.example"
        r = client.get("/api/projects", headers={**evil, "Authorization": f"Bearer {TOKEN}"})
        assert "access-control-allow-origin" not in r.headers


# --------------------------------------------------------------------------- names, content, limits

def test_uploaded_names_are_never_paths(client, world, tmp_path):
    data_dir = client.app.state.settings.data_dir
    everything_before = set(tmp_path.rglob("*"))
    names = [b"../../etc/passwd.png", b"/etc/passwd.png", b"..\\..\\boot.ini.png", b"images/../../x.png",
             b"%2e%2e%2fy.png", b"\x00\x00.png"]
    payload = [(n, corpus.variant(corpus.good_views()[3], k)) for k, n in enumerate(names)]
    body, ct = corpus.multipart_body(payload)
    answer = client.post(f"/api/sessions/{world['session']['id']}/images", content=body,
                         headers={"content-type": ct}).json()
    assert [i["name"] for i in answer["results"]] == ["passwd.png", "passwd (2).png", "boot.ini.png", "x.png",
                                                      "%2e%2e%2fy.png", ".png"]
    created = set(tmp_path.rglob("*")) - everything_before
    new_files = sorted(p.relative_to(data_dir) for p in created if p.is_file() and "-wal" not in p.name
                       and "-shm" not in p.name)
    assert len(new_files) == len(names)
    for rel in new_files:
        assert re.fullmatch(r"images/([0-9a-f]{2})/\1[0-9a-f]{30}\.png", str(rel)), rel


def test_content_is_sniffed_not_the_extension(client, world):
    png_as_jpg = corpus.variant(corpus.good_views()[5], 1)
    svg = b'<svg xmlns="http://www.w3.org/2000/svg" onload="alert(1)"/>'
    files = [("files", ("photo.jpg", png_as_jpg)), ("files", ("pic.png", svg)),
             ("files", ("cat.png", corpus.HTML_AS_PNG)), ("files", ("run.exe", png_as_jpg[::-1]))]
    answer = client.post(f"/api/sessions/{world['session']['id']}/images", files=files).json()
    assert [(i["name"], i["message"]) for i in answer["results"]] == [
        ("photo.jpg", "stored"), ("pic.png", f"rejected: {corpus.NOT_AN_IMAGE}"),
        ("cat.png", f"rejected: {corpus.NOT_AN_IMAGE}"), ("run.exe", f"rejected: {corpus.NOT_AN_IMAGE}")]
    image = client.get(f"/api/images/{answer['results'][0]['image_id']}").json()
    assert image["format"] == "png"
    served = client.get(image["file_url"])
    assert served.headers["content-type"] == "image/png"
    assert served.headers["x-content-type-options"] == "nosniff"


def test_pixel_and_size_limits_are_settings(make_client):
    with make_client(max_image_megapixels=0.2, max_upload_mb=0.1) as client:
        project = client.post("/api/projects", json={"name": "p"}).json()
        session = client.post(f"/api/projects/{project['id']}/sessions",
                              json={"label": "a", "range_cm": None, "board": corpus.BOARD_DICT}).json()
        r = client.post(f"/api/sessions/{session['id']}/images", files=[("files", ("vga.png", corpus.good_views()[0]))])
        assert (r.status_code, r.json()["detail"].split(";")[0]) == (
            413, "file 'vga.png' is larger than 0.1 MB, the limit (CAMSENSOR_MAX_UPLOAD_MB)")
    with make_client(max_image_megapixels=0.2) as client:
        answer = client.post("/api/sessions/1/images", files=[("files", ("vga.png", corpus.good_views()[0]))]).json()
        assert answer["results"][0]["message"] == (
            "rejected: image is 640 x 480 px (0.3 megapixels), the limit is 0.2 megapixels "
            "(CAMSENSOR_MAX_IMAGE_MEGAPIXELS)")

"""The dashboard's modules and stylesheet come from memory (api/precompressed.py FrontendFiles),
byte for byte the files on disk, and follow an edit of a file."""

from __future__ import annotations

import os
import time


def _frontend(tmp_path):
    frontend = tmp_path / "frontend"
    (frontend / "js" / "views").mkdir(parents=True)
    (frontend / "index.html").write_text("<!doctype html><title>dash</title>")
    (frontend / "app.css").write_text("body { margin: 0; }\n" * 100)
    (frontend / "js" / "views" / "a.js").write_text("export const a = 1;\n" * 200)
    (frontend / "notes.txt").write_text("not a module")
    (tmp_path / "secret.js").write_text("export const secret = 1;")
    return frontend


def test_modules_are_the_files_gzip_or_plain_with_etag(make_client, tmp_path):
    frontend = _frontend(tmp_path)
    module = frontend / "js" / "views" / "a.js"
    with make_client(frontend_dir=frontend) as client:
        gz = client.get("/static/js/views/a.js", headers={"Accept-Encoding": "gzip"})
        # oracle: the file itself (httpx undoes the gzip)
        assert gz.status_code == 200 and gz.content == module.read_bytes()
        assert gz.headers["content-encoding"] == "gzip" and int(gz.headers["content-length"]) < len(module.read_bytes()) / 4
        assert gz.headers["content-type"].startswith("text/javascript") and gz.headers["x-content-type-options"] == "nosniff"
        st = module.stat()
        assert gz.headers["etag"] == f'"{st.st_mtime_ns:x}-{st.st_size:x}"'   # from memory, not StaticFiles
        plain = client.get("/static/js/views/a.js", headers={"Accept-Encoding": "identity"})
        assert "content-encoding" not in plain.headers and plain.content == module.read_bytes()
        again = client.get("/static/js/views/a.js", headers={"If-None-Match": gz.headers["etag"]})
        assert again.status_code == 304 and not again.content
        head = client.head("/static/app.css", headers={"Accept-Encoding": "identity"})
        assert head.status_code == 200 and not head.content and int(head.headers["content-length"]) == len((frontend / "app.css").read_bytes())
        assert head.headers["content-type"].startswith("text/css")
        # an edited module is served as edited
        module.write_text("export const a = 2;")
        os.utime(module, ns=(time.time_ns(), time.time_ns() + 10**9))
        edited = client.get("/static/js/views/a.js")
        assert edited.text == "export const a = 2;" and edited.headers["etag"] != gz.headers["etag"]


def test_anything_else_goes_on_to_the_app(make_client, tmp_path):
    frontend = _frontend(tmp_path)
    with make_client(frontend_dir=frontend) as client:
        assert client.get("/static/js/missing.js").status_code == 404            # StaticFiles' own 404
        assert client.get("/static/notes.txt").text == "not a module"            # not a module: StaticFiles
        for path in ("/static/../secret.js", "/static/js/../../secret.js", "/static//" + str(tmp_path / "secret.js"),
                     "/static/%2e%2e/secret.js"):
            r = client.get(path)
            assert "secret" not in r.text, path
        assert client.get("/static/vendor/plotly.min.js").headers.get("x-plotly-bundle")   # its own route

"""PGM and PPM photos through the web upload, as docs/corners.md promises: stored, their board found,
previewable; a truncated one is rejected in the upload answer.

Oracle: the same rendered board as PNG (corpus of known-good views) and OpenCV's own decoder."""

from __future__ import annotations

import sys
from pathlib import Path

import cv2
import numpy as np

sys.path.insert(0, str(Path(__file__).parents[1] / "hardening"))
import corpus  # noqa: E402

from api_helpers import create_project, create_session, upload, wait_for  # noqa: E402


def _encoded(kind: str) -> bytes:
    gray = cv2.imdecode(np.frombuffer(corpus.good_views()[0], np.uint8), cv2.IMREAD_GRAYSCALE)
    if kind == "pgm16":
        ok, data = cv2.imencode(".pgm", gray.astype(np.uint16) * 257)
    elif kind == "ppm":
        ok, data = cv2.imencode(".ppm", cv2.cvtColor(gray, cv2.COLOR_GRAY2BGR))
    else:
        ok, data = cv2.imencode(".pgm", gray)
    assert ok
    return data.tobytes()


def test_pgm_and_ppm_are_stored_detected_and_previewed(client):
    project = create_project(client, "pnm")
    session = create_session(client, project["id"], "near", [60, 90], corpus.BOARD_DICT)
    files = [("a.pgm", _encoded("pgm")), ("b.ppm", _encoded("ppm")), ("c16.pgm", _encoded("pgm16")),
             ("cut.pgm", _encoded("pgm")[:5000])]
    answer = upload(client, session["id"], files)
    status = {item["name"]: item["status"] for item in answer["results"]}
    assert status == {"a.pgm": "stored", "b.ppm": "stored", "c16.pgm": "stored", "cut.pgm": "rejected"}
    cut = next(item for item in answer["results"] if item["name"] == "cut.pgm")
    assert cut["reason"].startswith("truncated PNM file: it ends before its image data does")
    images = {img["name"]: img for img in client.get(f"/api/sessions/{session['id']}/images").json()}
    gray = cv2.imdecode(np.frombuffer(corpus.good_views()[0], np.uint8), cv2.IMREAD_GRAYSCALE)
    for name in ("a.pgm", "b.ppm", "c16.pgm"):
        assert (images[name]["width_px"], images[name]["height_px"]) == (gray.shape[1], gray.shape[0])
        r = client.get(f"/api/images/{images[name]['id']}/preview")
        assert r.status_code == 200 and r.headers["content-type"] in ("image/jpeg", "image/png"), r.text[:200]
    # the board is found in every one of them, as in the PNG they were made from
    analysis = client.post(f"/api/projects/{project['id']}/analyses", json={"model": "paper", "validation_folds": 0})
    wait_for(client, analysis.json()["id"])
    found = {img["name"]: img["detection"]["status"] for img in client.get(f"/api/sessions/{session['id']}/images").json()}
    assert found == {"a.pgm": "found", "b.ppm": "found", "c16.pgm": "found"}

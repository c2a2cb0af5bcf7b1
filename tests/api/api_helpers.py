"""Helpers for the API tests (imported by the test modules)."""

from __future__ import annotations

import time

WAIT_S = 300   # generous: a shared 2-core machine; this is a deadline, not a timing assertion
TERMINAL = ("succeeded", "failed", "interrupted", "cancelled")


def board_dict(truth) -> dict:
    return truth.board.to_dict()


def create_project(client, name="Lab camera") -> dict:
    r = client.post("/api/projects", json={"name": name})
    assert r.status_code == 201, r.text
    return r.json()


def create_session(client, project_id, label, range_cm, board) -> dict:
    r = client.post(f"/api/projects/{project_id}/sessions", json={"label": label, "range_cm": range_cm, "board": board})
    assert r.status_code == 201, r.text
    return r.json()


def upload(client, session_id, named_bytes) -> dict:
    files = [("files", (name, data, "application/octet-stream")) for name, data in named_bytes]
    r = client.post(f"/api/sessions/{session_id}/images", files=files)
    assert r.status_code == 200, r.text
    return r.json()


def wait_for(client, job_id, kind: str = "analyses") -> dict:
    """Poll /api/{kind}/{id} (analyses or simulations) until the job ends or WAIT_S passes."""
    deadline = time.monotonic() + WAIT_S
    while True:
        status = client.get(f"/api/{kind}/{job_id}").json()
        if status["state"] in TERMINAL or time.monotonic() > deadline:
            return status
        time.sleep(0.2)


def project_with_demo_images(client, demo, name="Lab camera") -> tuple[dict, list[dict], dict[str, int]]:
    """A project with the three demo sessions uploaded; returns (project, sessions, image id by name)."""
    sessions, truth = demo
    project = create_project(client, name)
    made, ids = [], {}
    for s in sessions:
        session = create_session(client, project["id"], s["label"], list(s["range_cm"]), board_dict(truth))
        answer = upload(client, session["id"], s["images"])
        assert answer["stored"] == len(s["images"]), answer
        ids.update({item["name"]: item["image_id"] for item in answer["results"]})
        made.append(session)
    return project, made, ids


def snapshot(client) -> dict:
    """Everything a rejected request must leave unchanged, as seen through the API and on disk."""
    app = client.app
    store = app.state.store
    out = {"projects": client.get("/api/projects").json(), "sessions": {}, "images": {}, "analyses": {}}
    for p in out["projects"]:
        out["sessions"][p["id"]] = client.get(f"/api/projects/{p['id']}/sessions").json()
        out["analyses"][p["id"]] = [
            {k: a[k] for k in ("id", "state", "message")} for a in client.get(f"/api/projects/{p['id']}/analyses").json()]
        for s in out["sessions"][p["id"]]:
            out["images"][s["id"]] = [{k: i[k] for k in ("id", "name", "sha256", "excluded")}
                                      for i in client.get(f"/api/sessions/{s['id']}/images").json()]
    out["files"] = sorted(p.name for p in store.files.root.rglob("*") if p.is_file())
    return out

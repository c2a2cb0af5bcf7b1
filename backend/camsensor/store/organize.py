"""What the coverage, duplicate and split views read and change: detections across a project,
the latest calibrated camera, copies of one photo in several sessions, and moving images into
new range sessions. (The rest of the store is in repo.py.)"""

from __future__ import annotations

import json

from ..core.board import BoardSpec
from ..core.text_policy import name_key
from .db import transaction, utc_now
from .errors import Conflict, InvalidInput
from .repo import _check_label_free, board_key, get_project, get_session, list_sessions

TRUTH_KEY = "truth:project:{}"   # meta key: the known truth of a rendered project (the demo)


def project_detections(conn, project_id: int, session_id: int | None = None) -> list[dict]:
    """Every image of the project (or one session) with its session and cached detection (or None):
    [{"session": {id, label, range_cm, board}, "image_id", "name", "excluded", "size_px", "detection"}]."""
    sessions = [s for s in list_sessions(conn, project_id) if session_id is None or s["id"] == session_id]
    out = []
    for s in sessions:
        key = board_key(BoardSpec.from_dict(s["board"]))
        for r in conn.execute(
                "SELECT i.id, i.name, i.excluded, i.width_px, i.height_px, d.detection_json FROM images i "
                "LEFT JOIN detections d ON d.image_id = i.id AND d.board_key = ? WHERE i.session_id = ? "
                "ORDER BY i.name", (key, s["id"])):
            out.append({"session": s, "image_id": r["id"], "name": r["name"], "excluded": bool(r["excluded"]),
                        "size_px": [r["width_px"], r["height_px"]],
                        "detection": json.loads(r["detection_json"]) if r["detection_json"] else None})
    return out


def latest_camera(conn, project_id: int) -> dict | None:
    """The camera of the project's latest succeeded analysis: {analysis_id, model, fx, fy, cx, cy,
    image_size_px, distortion} (Camera.to_dict's fields)."""
    row = conn.execute(
        "SELECT a.id, json_extract(r.result_json, '$.sensor_model.camera') AS cam FROM analyses a "
        "JOIN analysis_results r ON r.analysis_id = a.id WHERE a.project_id = ? AND a.state = 'succeeded' "
        "ORDER BY a.id DESC LIMIT 1", (project_id,)).fetchone()
    if row is None or row["cam"] is None:
        return None
    cam = json.loads(row["cam"])
    return {"analysis_id": row["id"], **{k: cam[k] for k in ("fx", "fy", "cx", "cy")},
            "model": cam.get("model"), "image_size_px": cam.get("image_size_px"), "distortion": cam.get("distortion") or {}}


def duplicate_copies(conn, project_id: int) -> dict[int, list[dict]]:
    """{image id: every copy of that photo in the project's sessions (itself included)} for photos stored
    in more than one session. Each copy: image_id, session_id, session, name, excluded, counts: whether
    the next analysis uses this copy (the first included one, by session then upload order, as the
    analysis snapshot picks it)."""
    rows = conn.execute(
        "SELECT i.id, i.name, i.excluded, i.sha256, s.id AS sid, s.label FROM images i "
        "JOIN sessions s ON s.id = i.session_id WHERE s.project_id = ? AND i.sha256 IN ("
        "  SELECT i2.sha256 FROM images i2 JOIN sessions s2 ON s2.id = i2.session_id WHERE s2.project_id = ? "
        "  GROUP BY i2.sha256 HAVING COUNT(DISTINCT i2.session_id) > 1) ORDER BY s.id, i.id",
        (project_id, project_id)).fetchall()
    by_sha: dict[str, list[dict]] = {}
    for r in rows:
        by_sha.setdefault(r["sha256"], []).append(
            {"image_id": r["id"], "session_id": r["sid"], "session": r["label"], "name": r["name"],
             "excluded": bool(r["excluded"]), "counts": False})
    out = {}
    for copies in by_sha.values():
        first = next((c for c in copies if not c["excluded"]), None)
        if first:
            first["counts"] = True
        for c in copies:
            out[c["image_id"]] = copies
    return out


def copies_elsewhere(conn, image_ids: list[int]) -> dict[int, list[dict]]:
    """{image id: the other sessions' copies of its photo (same project)}, as in duplicate_copies;
    one project scan per project, however many images (an upload answers for every file)."""
    if not image_ids:
        return {}
    marks = ",".join("?" * len(image_ids))
    projects = conn.execute(f"SELECT i.id, s.project_id FROM images i JOIN sessions s ON s.id = i.session_id "
                            f"WHERE i.id IN ({marks})", list(image_ids)).fetchall()
    copies_of = {}
    for project_id in {r["project_id"] for r in projects}:
        copies_of.update(duplicate_copies(conn, project_id))
    out = {}
    for image_id in image_ids:
        copies = copies_of.get(image_id, [])
        mine = next((c for c in copies if c["image_id"] == image_id), None)
        out[image_id] = [c for c in copies if mine and c["session_id"] != mine["session_id"]]
    return out


def split_session(conn, session_id: int, groups: list[dict]) -> list[dict]:
    """Move a session's images into new sessions, one per group {label, range_cm, image_ids}; the
    source session keeps the images no group takes. One transaction: all or nothing."""
    source = get_session(conn, session_id)
    project_id = source["project_id"]
    labels = [name_key(g["label"]) for g in groups]
    if len(set(labels)) != len(labels):
        raise InvalidInput("the new sessions need distinct labels")
    mine = {r[0] for r in conn.execute("SELECT id FROM images WHERE session_id = ?", (session_id,))}
    taken = [i for g in groups for i in g["image_ids"]]
    if len(set(taken)) != len(taken):
        raise InvalidInput("an image can move to one new session only")
    stray = sorted(set(taken) - mine)
    if stray:
        raise InvalidInput(f"image {stray[0]} is not in session {session_id}")
    created = []
    with transaction(conn):
        for g in groups:
            _check_label_free(conn, project_id, g["label"])
            lo, hi = g["range_cm"]
            if not 0 < lo < hi:
                raise InvalidInput(f"range of {g['label']!r}: {lo}-{hi} cm is not a band (0 < from < to)")
            cur = conn.execute(
                "INSERT INTO sessions (project_id, label, range_lo_m, range_hi_m, board_json, created_utc) "
                "VALUES (?, ?, ?, ?, ?, ?)",
                (project_id, g["label"], lo / 100, hi / 100, json.dumps(source["board"]), utc_now()))
            new_id = cur.lastrowid
            conn.executemany("UPDATE images SET session_id = ? WHERE id = ?", [(new_id, i) for i in g["image_ids"]])
            created.append(new_id)
    return [get_session(conn, i) for i in created]


def set_project_truth(conn, project_id: int, truth: dict) -> None:
    get_project(conn, project_id)
    with transaction(conn):
        conn.execute("INSERT OR REPLACE INTO meta (key, value) VALUES (?, ?)",
                     (TRUTH_KEY.format(project_id), json.dumps(truth)))


def project_truth(conn, project_id: int) -> dict | None:
    row = conn.execute("SELECT value FROM meta WHERE key = ?", (TRUTH_KEY.format(project_id),)).fetchone()
    return json.loads(row[0]) if row else None


def check_untagged(session: dict) -> None:
    if session["range_cm"] is not None:
        raise Conflict(f"session {session['label']!r} already has the range tag "
                       f"{session['range_cm'][0]:g}-{session['range_cm'][1]:g} cm; only an untagged session is split")

"""Rig sessions: a session whose images come from several cameras at once.

A rig session is an ordinary session (label, range tag, board) with its cameras and the rig's
options (pairing rule, datasheet baseline, rectification alpha, fixed intrinsics) in
`rig_sessions`, and each of its images' camera in `image_cameras`. An analysis of rig sessions
snapshots every image's camera and the rig (`annotate_snapshot`, called inside the snapshot's
transaction), and the worker runs the rig pipeline on it.
"""

from __future__ import annotations

import json

from ..core.rig_options import RigOptions
from .db import transaction
from .errors import Conflict, InvalidInput

# migration v4 (store/migrations.py)
SCHEMA_RIGS = """
CREATE TABLE rig_sessions (
    session_id   INTEGER PRIMARY KEY REFERENCES sessions(id) ON DELETE CASCADE,
    options_json TEXT NOT NULL          -- RigOptions.to_dict(): cameras (the first is the reference), pairing ...
);
CREATE TABLE image_cameras (
    image_id INTEGER PRIMARY KEY REFERENCES images(id) ON DELETE CASCADE,
    camera   TEXT NOT NULL
);
"""


def make_rig(conn, session_id: int, options: RigOptions) -> None:
    with transaction(conn):
        conn.execute("INSERT INTO rig_sessions (session_id, options_json) VALUES (?, ?)",
                     (session_id, json.dumps(options.to_dict())))


def rig_options(conn, session_id: int) -> RigOptions | None:
    row = conn.execute("SELECT options_json FROM rig_sessions WHERE session_id = ?", (session_id,)).fetchone()
    return None if row is None else RigOptions.from_dict(json.loads(row[0]))


def update_rig(conn, session_id: int, changes: dict) -> RigOptions:
    """Change a rig session's options (not its cameras once it has images of them)."""
    current = rig_options(conn, session_id)
    if current is None:
        raise Conflict(f"session {session_id} is not a rig session")
    merged = RigOptions.from_dict({**current.to_dict(), **changes})
    if merged.cameras != current.cameras:
        taken = sorted(set(cameras_in_session(conn, session_id)) - set(merged.cameras))
        if taken:
            raise Conflict(f"the session has images of camera(s) {', '.join(taken)}: delete them before "
                           "removing or renaming that camera")
    with transaction(conn):
        conn.execute("UPDATE rig_sessions SET options_json = ? WHERE session_id = ?",
                     (json.dumps(merged.to_dict()), session_id))
    return merged


def set_camera(conn, image_id: int, camera: str) -> None:
    with transaction(conn):
        conn.execute("INSERT INTO image_cameras (image_id, camera) VALUES (?, ?) "
                     "ON CONFLICT(image_id) DO UPDATE SET camera = excluded.camera", (image_id, camera))


def cameras_of(conn, image_ids: list[int]) -> dict[int, str]:
    return dict(conn.execute("SELECT image_id, camera FROM image_cameras WHERE image_id IN "
                             "(SELECT value FROM json_each(?))", (json.dumps(list(image_ids)),)).fetchall())


def cameras_in_session(conn, session_id: int) -> dict[str, int]:
    """{camera: number of its images} of a session."""
    return dict(conn.execute("SELECT c.camera, COUNT(*) FROM image_cameras c JOIN images i ON i.id = c.image_id "
                             "WHERE i.session_id = ? GROUP BY c.camera", (session_id,)).fetchall())


def camera_from_name(name: str, cameras: list[str]) -> str | None:
    """The camera an uploaded name says: the first folder of it that is one of the rig's cameras
    (cam0/001.png, stereo/left/001.png); None if no folder names one."""
    parts = name.replace("\\", "/").split("/")[:-1]
    return next((p for p in parts if p in cameras), None)


def annotate_snapshot(conn, inputs: dict) -> None:
    """Add each image's camera and the rig ({"cameras", "options"}) to an analysis snapshot when its
    sessions are rig sessions. Conflict when rig and single-camera sessions are mixed or the rigs differ."""
    rigs = {s["id"]: rig_options(conn, s["id"]) for s in inputs["sessions"]}
    kinds = {s["label"]: rigs[s["id"]] is not None for s in inputs["sessions"]}
    if not any(kinds.values()):
        return
    if not all(kinds.values()):
        mono = sorted(label for label, is_rig in kinds.items() if not is_rig)
        raise Conflict("an analysis takes rig sessions or single-camera sessions, not both: choose the sessions "
                       f"with session_ids (single-camera here: {', '.join(mono)})")
    options = [r for r in rigs.values() if r is not None]
    if any(o.cameras != options[0].cameras for o in options):
        raise Conflict("the rig sessions have different cameras (" + "; ".join(
            sorted({", ".join(o.cameras) for o in options})) + "): analyse one rig at a time")
    cameras = options[0].cameras
    known = cameras_of(conn, [img["image_id"] for img in inputs["images"]])
    for img in inputs["images"]:
        camera = known.get(img["image_id"]) or camera_from_name(img["name"], cameras)
        if camera is None:
            raise InvalidInput(f"image {img['name']!r} of a rig session has no camera: upload rig images with "
                               "their camera folder (POST /api/sessions/{id}/rig-images), or delete it")
        img["camera"] = camera
    counts = {c: sum(1 for img in inputs["images"] if img.get("camera") == c and not img["excluded"]) for c in cameras}
    short = [f"{c} ({n})" for c, n in counts.items() if n < 3]
    if short:
        raise Conflict(f"each camera of the rig needs at least 3 included images; too few: {', '.join(short)}")
    inputs["rig"] = {"cameras": cameras, "options": options[0].to_dict()}

"""Repository functions: every read and write of the database goes through here.

Functions take an open connection (see db.connect) and return plain dicts shaped
like the API's resources. Unknown ids raise NotFound("project 42 not found").
Ranges are stored in metres (SI) and shown in cm, as users tag them.
"""

from __future__ import annotations

import json
import sqlite3
from collections import Counter
from pathlib import PurePosixPath

from ..core.board import BoardSpec
from ..core.detection_format import DETECTOR_VERSION
from ..core.failure_kinds import PHRASES, failure_kind
from ..core.text_policy import name_key
from . import job_state, rigs
from .db import transaction, utc_now
from .job_state import TERMINAL_STATES  # noqa: F401  (repo.TERMINAL_STATES: used by the API)
from .errors import Conflict, InvalidInput, NotFound
from .files import ImageFiles

DETECTION_METHOD = "auto"
INTERRUPTED_REASON = "the server stopped while this analysis was running; re-run it"
MIN_IMAGES = 3


def board_key(board: BoardSpec, method: str = DETECTION_METHOD) -> str:
    """Which detections can be reused: same board spec, same detector choice, same detector
    version (an older detector's corners are found again, not reused)."""
    return f"{board}|{method}|{DETECTOR_VERSION}"


def _one(conn, sql: str, args, what: str, ident) -> sqlite3.Row:
    try:
        row = conn.execute(sql, args).fetchone()
    except OverflowError:   # an id beyond SQLite's 64 bits cannot exist
        row = None
    if row is None:
        raise NotFound(f"{what} {ident} not found")
    return row


# --- meta ------------------------------------------------------------------------------

def get_meta(conn, key: str) -> str | None:
    row = conn.execute("SELECT value FROM meta WHERE key = ?", (key,)).fetchone()
    return row[0] if row else None


def set_meta(conn, key: str, value: str) -> None:
    with transaction(conn):
        conn.execute("INSERT INTO meta (key, value) VALUES (?, ?) ON CONFLICT(key) DO UPDATE SET value = ?",
                     (key, value, value))


# --- projects --------------------------------------------------------------------------

def _project_dict(conn, row) -> dict:
    counts = conn.execute(
        "SELECT COUNT(DISTINCT s.id), COUNT(i.id) FROM sessions s LEFT JOIN images i ON i.session_id = s.id "
        "WHERE s.project_id = ?", (row["id"],)).fetchone()
    latest = conn.execute("SELECT id, state FROM analyses WHERE project_id = ? ORDER BY id DESC LIMIT 1",
                          (row["id"],)).fetchone()
    return {"id": row["id"], "name": row["name"], "notes": row["notes"],
            "created_utc": row["created_utc"], "updated_utc": row["updated_utc"],
            "n_sessions": counts[0], "n_images": counts[1],
            "latest_analysis": dict(latest) if latest else None}


def create_project(conn, name: str, notes: str = "") -> dict:
    now = utc_now()
    with transaction(conn):
        cur = conn.execute("INSERT INTO projects (name, notes, created_utc, updated_utc) VALUES (?, ?, ?, ?)",
                           (name, notes, now, now))
    return get_project(conn, cur.lastrowid)


def list_projects(conn) -> list[dict]:
    return [_project_dict(conn, r) for r in conn.execute("SELECT * FROM projects ORDER BY id")]


def get_project(conn, project_id: int) -> dict:
    return _project_dict(conn, _one(conn, "SELECT * FROM projects WHERE id = ?", (project_id,),
                                    "project", project_id))


def update_project(conn, project_id: int, changes: dict) -> dict:
    get_project(conn, project_id)
    fields = {k: v for k, v in changes.items() if k in ("name", "notes")}
    if fields:
        with transaction(conn):
            sets = ", ".join(f"{k} = ?" for k in fields)
            conn.execute(f"UPDATE projects SET {sets}, updated_utc = ? WHERE id = ?",
                         (*fields.values(), utc_now(), project_id))
    return get_project(conn, project_id)


def delete_project(conn, files: ImageFiles, project_id: int) -> None:
    get_project(conn, project_id)
    with transaction(conn):
        names = [r[0] for r in conn.execute(
            "SELECT i.file_name FROM images i JOIN sessions s ON s.id = i.session_id WHERE s.project_id = ?",
            (project_id,))]
        conn.execute("DELETE FROM projects WHERE id = ?", (project_id,))   # cascades to everything below
    files.delete(names)   # after the commit: at worst an orphan file, never a row without its file


# --- sessions --------------------------------------------------------------------------

def _session_dict(conn, row) -> dict:
    counts = conn.execute("SELECT COUNT(*), COALESCE(SUM(excluded), 0) FROM images WHERE session_id = ?",
                          (row["id"],)).fetchone()
    board = BoardSpec.from_dict(json.loads(row["board_json"]))
    range_cm = None
    if row["range_lo_m"] is not None:
        range_cm = [round(row["range_lo_m"] * 100, 9), round(row["range_hi_m"] * 100, 9)]
    return {"id": row["id"], "project_id": row["project_id"], "label": row["label"], "range_cm": range_cm,
            "board": board.to_dict(), "board_text": str(board), "n_images": counts[0],
            "n_excluded": counts[1], "created_utc": row["created_utc"]}


def _check_label_free(conn, project_id: int, label: str, except_id: int | None = None) -> None:
    """Labels must differ as shown: compared by text_policy.name_key (NFKC, invisible characters dropped)."""
    key = name_key(label)
    for (other,) in conn.execute("SELECT label FROM sessions WHERE project_id = ? AND id IS NOT ?",
                                 (project_id, except_id)):
        if name_key(other) == key:
            alike = "" if other == label else f" ({label!r} looks the same: labels are compared as shown)"
            raise Conflict(f"project {project_id} already has a session labelled {other!r}{alike}; labels must be "
                           "unique")


def create_session(conn, project_id: int, label: str, range_cm: tuple[float, float] | None,
                   board: BoardSpec) -> dict:
    get_project(conn, project_id)
    lo_m, hi_m = (None, None) if range_cm is None else (range_cm[0] / 100, range_cm[1] / 100)
    with transaction(conn):
        _check_label_free(conn, project_id, label)
        cur = conn.execute(
            "INSERT INTO sessions (project_id, label, range_lo_m, range_hi_m, board_json, created_utc) "
            "VALUES (?, ?, ?, ?, ?, ?)", (project_id, label, lo_m, hi_m, json.dumps(board.to_dict()), utc_now()))
    return get_session(conn, cur.lastrowid)


def list_sessions(conn, project_id: int) -> list[dict]:
    get_project(conn, project_id)
    return [_session_dict(conn, r) for r in
            conn.execute("SELECT * FROM sessions WHERE project_id = ? ORDER BY id", (project_id,))]


def get_session(conn, session_id: int) -> dict:
    return _session_dict(conn, _session_row(conn, session_id))


def _session_row(conn, session_id: int) -> sqlite3.Row:
    return _one(conn, "SELECT * FROM sessions WHERE id = ?", (session_id,), "session", session_id)


def session_board(conn, session_id: int) -> BoardSpec:
    return BoardSpec.from_dict(json.loads(_session_row(conn, session_id)["board_json"]))


def update_session(conn, session_id: int, changes: dict) -> dict:
    """changes: any of label, range_cm ([lo, hi] or None), board (BoardSpec)."""
    row = _session_row(conn, session_id)
    with transaction(conn):
        if "label" in changes:
            _check_label_free(conn, row["project_id"], changes["label"], except_id=session_id)
            conn.execute("UPDATE sessions SET label = ? WHERE id = ?", (changes["label"], session_id))
        if "range_cm" in changes:
            r = changes["range_cm"]
            lo_m, hi_m = (None, None) if r is None else (r[0] / 100, r[1] / 100)
            conn.execute("UPDATE sessions SET range_lo_m = ?, range_hi_m = ? WHERE id = ?", (lo_m, hi_m, session_id))
        if "board" in changes:
            # Cached detections are keyed by board, so the old ones simply stop matching.
            conn.execute("UPDATE sessions SET board_json = ? WHERE id = ?",
                         (json.dumps(changes["board"].to_dict()), session_id))
    return get_session(conn, session_id)


def delete_session(conn, files: ImageFiles, session_id: int) -> None:
    _session_row(conn, session_id)
    with transaction(conn):
        names = [r[0] for r in conn.execute("SELECT file_name FROM images WHERE session_id = ?", (session_id,))]
        conn.execute("DELETE FROM sessions WHERE id = ?", (session_id,))
    files.delete(names)


# --- images ----------------------------------------------------------------------------

def _image_dict(row, detection_row=None) -> dict:
    if detection_row is None:
        detection = {"status": "pending", "reason": None, "n_corners": 0, "detector": None}
    else:
        detection = {"status": "found" if detection_row["found"] else "not_found",
                     "reason": detection_row["reason"], "n_corners": detection_row["n_corners"],
                     "detector": detection_row["detector"]}
        if not detection_row["found"]:
            kind = failure_kind(detection_row["reason"])
            detection |= {"kind": kind, "phrase": PHRASES[kind]}
    return {"id": row["id"], "session_id": row["session_id"], "name": row["name"], "format": row["format"],
            "width_px": row["width_px"], "height_px": row["height_px"], "size_bytes": row["size_bytes"],
            "sha256": row["sha256"], "excluded": bool(row["excluded"]), "created_utc": row["created_utc"],
            "file_url": f"/api/images/{row['id']}/file", "detection": detection}


def _unique_name(conn, session_id: int, name: str) -> str:
    """`name`, or `stem (2).ext` etc. if another image of the session already has it."""
    if conn.execute("SELECT 1 FROM images WHERE session_id = ? AND name = ?", (session_id, name)).fetchone() is None:
        return name   # the usual case: no need to load every name of a big session
    taken = {r[0] for r in conn.execute("SELECT name FROM images WHERE session_id = ?", (session_id,))}
    path = PurePosixPath(name)
    stem, suffix = name[:len(name) - len(path.suffix)], path.suffix
    n = 2
    while f"{stem} ({n}){suffix}" in taken:
        n += 1
    return f"{stem} ({n}){suffix}"


def project_usage_bytes(conn, project_id: int) -> int:
    """Bytes of the image files stored in the project's sessions and of the previews made from them."""
    return conn.execute(
        "SELECT COALESCE(SUM(i.size_bytes), 0) + COALESCE((SELECT SUM(p.size_bytes) FROM previews p JOIN images j "
        "ON j.id = p.image_id JOIN sessions t ON t.id = j.session_id WHERE t.project_id = ?), 0) "
        "FROM images i JOIN sessions s ON s.id = i.session_id WHERE s.project_id = ?",
        (project_id, project_id)).fetchone()[0]


def image_project_usage(conn, image_id: int) -> int:
    """project_usage_bytes of the project an image belongs to."""
    row = conn.execute("SELECT s.project_id FROM images i JOIN sessions s ON s.id = i.session_id WHERE i.id = ?",
                       (image_id,)).fetchone()
    return 0 if row is None else project_usage_bytes(conn, row[0])


def session_usage(conn, session_id: int) -> tuple[int, int]:
    """(project id, bytes its images take) of the session's project."""
    project_id = _session_row(conn, session_id)["project_id"]
    return project_id, project_usage_bytes(conn, project_id)


def add_image(conn, session_id: int, *, name: str, file_name: str, sha256: str, fmt: str,
              width_px: int, height_px: int, size_bytes: int, quota_bytes: int | None = None) -> tuple[str, dict]:
    """('stored', image), ('duplicate', the existing image with this content in the session), or
    ('over_quota', {"reason"}) when the project would exceed `quota_bytes`. NotFound if the session
    is gone (deleted during the upload): checked in the write transaction, so never a row without it."""
    with transaction(conn):
        session = conn.execute("SELECT project_id FROM sessions WHERE id = ?", (session_id,)).fetchone()
        if session is None:
            raise NotFound(f"session {session_id} not found: it was deleted during this upload, and nothing of "
                           "the upload is kept")
        existing = conn.execute("SELECT * FROM images WHERE session_id = ? AND sha256 = ?",
                                (session_id, sha256)).fetchone()
        if existing:
            return "duplicate", _image_dict(existing)
        if quota_bytes is not None:   # in the transaction: two uploads at once cannot both slip under it
            used = project_usage_bytes(conn, session["project_id"])
            if used + size_bytes > quota_bytes:
                mb = 1024 * 1024
                return "over_quota", {"reason": (
                    f"project {session['project_id']} would hold {(used + size_bytes) / mb:.1f} MB of images, "
                    f"the quota is {round(quota_bytes / mb, 3):g} MB (CAMSENSOR_PROJECT_QUOTA_MB); delete images or "
                    "start another project")}
        cur = conn.execute(
            "INSERT INTO images (session_id, name, file_name, sha256, format, width_px, height_px, size_bytes, "
            "created_utc) VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)",
            (session_id, _unique_name(conn, session_id, name), file_name, sha256, fmt, width_px, height_px,
             size_bytes, utc_now()))
    return "stored", get_image(conn, cur.lastrowid)


def find_image_by_hash(conn, session_id: int, sha256: str) -> dict | None:
    row = conn.execute("SELECT * FROM images WHERE session_id = ? AND sha256 = ?", (session_id, sha256)).fetchone()
    return _image_dict(row) if row else None


def list_images(conn, session_id: int) -> list[dict]:
    key = board_key(session_board(conn, session_id))
    rows = conn.execute(
        "SELECT i.*, d.found, d.reason, d.n_corners, d.detector, d.image_id AS det_image FROM images i "
        "LEFT JOIN detections d ON d.image_id = i.id AND d.board_key = ? WHERE i.session_id = ? ORDER BY i.id",
        (key, session_id))
    return [_image_dict(r, r if r["det_image"] is not None else None) for r in rows]


def _image_row(conn, image_id: int) -> sqlite3.Row:
    return _one(conn, "SELECT * FROM images WHERE id = ?", (image_id,), "image", image_id)


def get_image(conn, image_id: int) -> dict:
    row = _image_row(conn, image_id)
    key = board_key(session_board(conn, row["session_id"]))
    det = conn.execute("SELECT * FROM detections WHERE image_id = ? AND board_key = ?", (image_id, key)).fetchone()
    return _image_dict(row, det)


def image_file_name(conn, image_id: int) -> tuple[str, str]:
    """(generated file name, format) of an image."""
    row = _image_row(conn, image_id)
    return row["file_name"], row["format"]


def set_excluded(conn, image_id: int, excluded: bool) -> dict:
    _image_row(conn, image_id)
    with transaction(conn):
        conn.execute("UPDATE images SET excluded = ? WHERE id = ?", (int(excluded), image_id))
    return get_image(conn, image_id)


def set_excluded_many(conn, project_id: int, image_ids: list[int], excluded: bool) -> list[dict]:
    """Exclude (or include) several images of a project in one transaction: all or none. NotFound for
    an unknown project; InvalidInput naming the first id that is not an image of this project."""
    get_project(conn, project_id)
    ids = list(dict.fromkeys(image_ids))
    with transaction(conn):
        mine = {r[0] for r in conn.execute(
            "SELECT i.id FROM images i JOIN sessions s ON s.id = i.session_id WHERE s.project_id = ? "
            "AND i.id IN (SELECT value FROM json_each(?))", (project_id, json.dumps(ids)))}
        stray = [i for i in ids if i not in mine]
        if stray:
            raise InvalidInput(f"image_ids: image {stray[0]} is not an image of project {project_id}; nothing was "
                               "changed")
        conn.execute("UPDATE images SET excluded = ? WHERE id IN (SELECT value FROM json_each(?))",
                     (int(excluded), json.dumps(ids)))
    return [get_image(conn, image_id) for image_id in ids]


def delete_image(conn, files: ImageFiles, image_id: int) -> None:
    row = _image_row(conn, image_id)
    with transaction(conn):
        conn.execute("DELETE FROM images WHERE id = ?", (image_id,))
    files.delete([row["file_name"]])


def image_hashes(conn, image_ids: list[int]) -> dict[int, str]:
    """{image id: sha256 of its content} for those of `image_ids` that still exist."""
    return dict(conn.execute("SELECT id, sha256 FROM images WHERE id IN (SELECT value FROM json_each(?))",
                             (json.dumps(list(image_ids)),)).fetchall())


def all_file_names(conn) -> set[str]:
    return {r[0] for r in conn.execute("SELECT file_name FROM images")}


def undetected_images(conn, session_id: int) -> list[tuple[int, str, str]]:
    """[(image id, file name, display name)] of a session's images without a cached detection."""
    key = board_key(session_board(conn, session_id))
    return [tuple(r) for r in conn.execute(
        "SELECT i.id, i.file_name, i.name FROM images i LEFT JOIN detections d "
        "ON d.image_id = i.id AND d.board_key = ? WHERE i.session_id = ? AND d.image_id IS NULL ORDER BY i.id",
        (key, session_id))]


# --- detection cache -------------------------------------------------------------------

def cached_detections(conn, image_ids: list[int], key: str) -> dict[int, dict]:
    """{image id: Detection.to_dict()} for the images that have one for this board key."""
    found = dict(conn.execute(
        "SELECT image_id, detection_json FROM detections WHERE board_key = ? "
        "AND image_id IN (SELECT value FROM json_each(?))", (key, json.dumps(list(image_ids)))).fetchall())
    return {image_id: json.loads(found[image_id]) for image_id in dict.fromkeys(image_ids) if image_id in found}


def detected_ids(conn, image_ids: list[int], key: str) -> set[int]:
    """The ids among `image_ids` that have a cached detection for this board key (nothing decoded)."""
    return {r[0] for r in conn.execute(
        "SELECT image_id FROM detections WHERE board_key = ? AND image_id IN (SELECT value FROM json_each(?))",
        (key, json.dumps(list(image_ids))))}


def detection_times(conn, image_ids: list[int]) -> dict[int, str]:
    return {r[0]: r[1] for r in conn.execute(
        f"SELECT image_id, created_utc FROM detections WHERE image_id IN ({','.join('?' * len(image_ids))})",
        image_ids)}


def save_detection(conn, image_id: int, key: str, detection: dict) -> None:
    save_detections(conn, key, [(image_id, detection)])


def save_detections(conn, key: str, detections: list[tuple[int, dict]]) -> None:
    """Cache these (image id, Detection.to_dict()) for a board key, in one transaction; an image
    deleted meanwhile is skipped."""
    with transaction(conn):
        for image_id, detection in detections:
            if conn.execute("SELECT 1 FROM images WHERE id = ?", (image_id,)).fetchone() is None:
                continue
            conn.execute(
                "INSERT OR REPLACE INTO detections (image_id, board_key, found, reason, n_corners, detector, "
                "detection_json, created_utc) VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
                (image_id, key, int(bool(detection.get("found"))), detection.get("reason"),
                 len(detection.get("ids") or []) if detection.get("found") else 0, detection.get("detector"),
                 json.dumps(detection, allow_nan=False), utc_now()))


# --- analyses --------------------------------------------------------------------------

def _analysis_dict(row) -> dict:
    return {"id": row["id"], "project_id": row["project_id"], "state": row["state"],
            "progress": row["progress"], "stage": row["stage"], "message": row["message"],
            "options": json.loads(row["options_json"]),
            "session_ids": json.loads(row["session_ids_json"]) if row["session_ids_json"] else None,
            "n_images": row["n_images"],
            "rerun_of": row["rerun_of"],
            "detections": {"computed": row["detections_computed"], "cached": row["detections_cached"]},
            "created_utc": row["created_utc"], "started_utc": row["started_utc"],
            "finished_utc": row["finished_utc"]}


# What _analysis_dict reads: every column but the (large) inputs snapshot, of which only its length.
_ANALYSIS_DICT_COLUMNS = ("id, project_id, state, progress, stage, message, options_json, session_ids_json, "
                          "rerun_of, detections_computed, detections_cached, created_utc, started_utc, "
                          "finished_utc, json_array_length(inputs_json, '$.images') AS n_images")


def _analysis_row(conn, analysis_id: int) -> sqlite3.Row:
    return _one(conn, "SELECT * FROM analyses WHERE id = ?", (analysis_id,), "analysis", analysis_id)


def get_analysis(conn, analysis_id: int) -> dict:
    return _analysis_dict(_one(conn, f"SELECT {_ANALYSIS_DICT_COLUMNS} FROM analyses WHERE id = ?", (analysis_id,),
                               "analysis", analysis_id))


def get_analyses(conn, analysis_ids: list[int]) -> dict[int, dict]:
    """{id: analysis} for those of `analysis_ids` that exist, in one query (the event streams' poll)."""
    rows = conn.execute(f"SELECT {_ANALYSIS_DICT_COLUMNS} FROM analyses WHERE id IN (SELECT value FROM json_each(?))",
                        (json.dumps(list(analysis_ids)),))
    return {r["id"]: _analysis_dict(r) for r in rows}


def analysis_state(conn, analysis_id: int) -> str:
    """The state of an analysis (NotFound for unknown ids), without reading the rest of its row."""
    return _one(conn, "SELECT state FROM analyses WHERE id = ?", (analysis_id,), "analysis", analysis_id)[0]


def list_analyses(conn, project_id: int) -> list[dict]:
    get_project(conn, project_id)
    return [_analysis_dict(r) for r in
            conn.execute(f"SELECT {_ANALYSIS_DICT_COLUMNS} FROM analyses WHERE project_id = ? ORDER BY id DESC",
                         (project_id,))]


def analysis_inputs(conn, analysis_id: int) -> dict:
    """The snapshot the job analyses: {"board", "sessions": [{id, label, range_m}],
    "images": [{image_id, file_name, name, session, excluded, sha256}]}, plus project name and options
    (snapshots from before sha256 was kept have none)."""
    row = _analysis_row(conn, analysis_id)
    inputs = json.loads(row["inputs_json"])
    inputs["options"] = json.loads(row["options_json"])
    return inputs


def _snapshot_inputs(conn, project_id: int, session_ids: list[int] | None) -> dict:
    """Board, sessions and images as they are now, with names unique within the analysis."""
    sessions = [dict(r) for r in conn.execute("SELECT * FROM sessions WHERE project_id = ? ORDER BY id",
                                              (project_id,))]
    if session_ids is not None:
        unknown = sorted(set(session_ids) - {s["id"] for s in sessions})
        if unknown:
            raise InvalidInput(f"session {unknown[0]} is not in project {project_id}: choose among its sessions")
        sessions = [s for s in sessions if s["id"] in set(session_ids)]
    if not sessions:
        raise Conflict(f"project {project_id} has no sessions to analyse: create a session and upload images first")
    boards = {s["label"]: BoardSpec.from_dict(json.loads(s["board_json"])) for s in sessions}
    distinct = sorted({str(b) for b in boards.values()})
    if len(distinct) > 1:
        raise Conflict("the sessions use different boards (" + ", ".join(distinct) + "); one analysis needs one "
                       "board: fix the sessions' boards, or tick only the sessions of one board")
    images = []
    for s in sessions:
        for r in conn.execute("SELECT id, file_name, name, excluded, sha256 FROM images WHERE session_id = ? "
                              "ORDER BY id", (s["id"],)):
            images.append({"image_id": r["id"], "file_name": r["file_name"], "name": r["name"],
                           "session": s["label"], "excluded": bool(r["excluded"]), "sha256": r["sha256"]})
    # The same file name in two sessions (cameras restart their numbering): prefix the label.
    counts = Counter(img["name"] for img in images)
    for img in images:
        if counts[img["name"]] > 1:
            img["name"] = f"{img['session']}/{img['name']}"
    # The same photo in two sessions (a session holds each content once): the first included copy
    # counts, the others are listed with "duplicate_of" and left out (core.detection.duplicate_detection).
    first_with: dict[str, str] = {}
    for img in sorted(images, key=lambda i: i["excluded"]):       # stable: included copies first
        sha = img["sha256"]   # kept: a comparison pairs two analyses' photos by content
        if sha in first_with:
            img["duplicate_of"] = first_with[sha]
        else:
            first_with[sha] = img["name"]
    included = sum(not img["excluded"] and "duplicate_of" not in img for img in images)
    if not images:
        raise Conflict(f"project {project_id} has no images to analyse: upload images to its sessions first")
    if included < MIN_IMAGES:
        raise Conflict(f"only {included} image{' is' if included == 1 else 's are'} included (need at least {MIN_IMAGES}): "
                       "upload more images or include excluded ones")
    project = conn.execute("SELECT name FROM projects WHERE id = ?", (project_id,)).fetchone()
    inputs = {"project_name": project["name"], "board": next(iter(boards.values())).to_dict(),
              "sessions": [{"id": s["id"], "label": s["label"],
                            "range_m": None if s["range_lo_m"] is None else [s["range_lo_m"], s["range_hi_m"]]}
                           for s in sessions],
              "images": images}
    rigs.annotate_snapshot(conn, inputs)   # rig sessions: each image's camera and the rig's options
    return inputs


def create_analysis(conn, project_id: int, options: dict, session_ids: list[int] | None = None,
                    rerun_of: int | None = None) -> dict:
    """A queued analysis of the project's current images (exclusions as they are now)."""
    get_project(conn, project_id)
    with transaction(conn):
        inputs = _snapshot_inputs(conn, project_id, session_ids)
        cur = conn.execute(
            "INSERT INTO analyses (project_id, state, options_json, session_ids_json, inputs_json, rerun_of, "
            "created_utc) VALUES (?, 'queued', ?, ?, ?, ?, ?)",
            (project_id, json.dumps(options), json.dumps(session_ids) if session_ids is not None else None,
             json.dumps(inputs), rerun_of, utc_now()))
    return get_analysis(conn, cur.lastrowid)


def start_analysis(conn, analysis_id: int) -> bool:
    """queued -> running; False if it is no longer queued (cancelled, deleted)."""
    return job_state.start(conn, "analysis", analysis_id)


def set_progress(conn, analysis_id: int, stage: str, progress: float) -> bool:
    """Record progress of a running analysis; False if it is no longer running (e.g. cancelled)."""
    return job_state.set_progress(conn, "analysis", analysis_id, stage, progress)


def count_detections(conn, analysis_id: int, computed: int, cached: int) -> None:
    with transaction(conn):
        conn.execute("UPDATE analyses SET detections_computed = ?, detections_cached = ? WHERE id = ?",
                     (computed, cached, analysis_id))


def finish_analysis(conn, analysis_id: int, result: dict, message: str = "") -> bool:
    """Store the result and mark it succeeded in one transaction, if the job is still running."""
    return job_state.finish(conn, "analysis", analysis_id, result, message)


def end_analysis(conn, analysis_id: int, state: str, message: str) -> bool:
    """Move an unfinished analysis to failed / interrupted / cancelled with its reason."""
    return job_state.end(conn, "analysis", analysis_id, state, message)


def cancel_analysis(conn, analysis_id: int) -> dict:
    job_state.cancel(conn, "analysis", analysis_id, analysis_state(conn, analysis_id))
    return get_analysis(conn, analysis_id)


def interrupt_unfinished(conn) -> list[int]:
    """On startup and shutdown: analyses left queued or running can never finish; say so."""
    return job_state.interrupt_unfinished(conn, "analysis", INTERRUPTED_REASON)


def get_result(conn, analysis_id: int) -> dict:
    """The result document of a succeeded analysis; Conflict (409) with the reason otherwise."""
    job_state.check_has_result("analysis", analysis_id, _analysis_row(conn, analysis_id))
    res = conn.execute("SELECT result_json FROM analysis_results WHERE analysis_id = ?", (analysis_id,)).fetchone()
    return json.loads(res[0])

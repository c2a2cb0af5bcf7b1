"""Rigs: rig sessions (create, read, change options), their upload as one, and a rig analysis'
views and exports. An analysis of rig sessions is started like any other
(POST /api/projects/{id}/analyses with their session_ids): store/rigs.py makes it a rig analysis."""

from __future__ import annotations

from fastapi import APIRouter, Query, Request
from pydantic import BaseModel, Field, model_validator

from ..core.rig_exports import DEFAULT_TH_DEPTH_BASELINES, RIG_FORMATS, rig_export_files, rig_export_support
from ..core.rig_options import RigOptions
from ..store import Conflict, InvalidInput, NotFound, repo, rigs
from ..store.ingest import ingest, upload_item
from . import result_cache, result_slices
from .bodies import Board, RangeCm, Session, SessionLabel, UploadItem, UploadResult, _Strict
from .deps import Conn, RunnerDep, SettingsDep, StoreDep
from .errors import RESPONSES
from .images import _UPLOAD_BODY, store_upload
from .result_routes import _attachment, _file_stem, _project_name, _view

router = APIRouter(prefix="/api", tags=["rigs"], responses=RESPONSES)


class _RigFields(_Strict):
    pair_by: str | None = Field(None, description="auto | name | digits | timestamp (default auto)")
    max_skew_ms: float | None = Field(None, description="the timestamp rule's largest difference of a pair, ms")
    expected_baseline_mm: float | None = Field(None, description="the datasheet's baseline of the first two cameras")
    rectify_alpha: float | None = Field(None, description="cv2.stereoRectify's alpha: -1 (default), or 0 to 1")
    fix_intrinsics: bool | None = Field(None, description="hold each camera at its own calibration")

    def changes(self) -> dict:
        """The rig options this request sets (an explicit null clears the datasheet baseline)."""
        return {k: getattr(self, k) for k in _RigFields.model_fields if k in self.model_fields_set
                and (getattr(self, k) is not None or k == "expected_baseline_mm")}


class RigSessionCreate(_RigFields):
    label: SessionLabel = Field(examples=["60-90cm"])
    range_cm: RangeCm = Field(default=None, examples=[[60, 90]])
    board: Board
    cameras: list[str] = Field(examples=[["cam0", "cam1"]],
                               description="the cameras in rig order (the first is the reference frame)")

    @model_validator(mode="after")
    def _valid(self):
        RigOptions.from_dict({"cameras": self.cameras, **self.changes()})   # its ValueError: a 422
        return self


class RigPatch(_RigFields):
    cameras: list[str] | None = None

    @model_validator(mode="after")
    def _valid(self):
        if self.cameras is not None:
            RigOptions.from_dict({"cameras": self.cameras})
        return self


class RigSession(BaseModel):
    session: Session
    rig: dict = Field(description="RigOptions: cameras, pair_by, max_skew_ms, expected_baseline_mm, rectify_alpha, "
                                  "fix_intrinsics")
    images_per_camera: dict[str, int]


class RigUploadItem(UploadItem):
    camera: str | None = Field(None, description="the rig camera the stored image belongs to")


class RigUploadResult(UploadResult):
    results: list[RigUploadItem]


def _rig_session(conn, session_id: int) -> dict:
    session = repo.get_session(conn, session_id)
    options = rigs.rig_options(conn, session_id)
    if options is None:
        raise NotFound(f"session {session_id} is not a rig session (create one with POST /api/projects/"
                       f"{session['project_id']}/rig-sessions)")
    counts = rigs.cameras_in_session(conn, session_id)
    return {"session": session, "rig": options.to_dict(), "images_per_camera": {c: counts.get(c, 0) for c in options.cameras}}


@router.post("/projects/{project_id}/rig-sessions", status_code=201, response_model=RigSession)
def create_rig_session(project_id: int, body: RigSessionCreate, conn: Conn, store: StoreDep):
    """A session of a rig's images: its cameras (in rig order) and how their images pair into frames."""
    options = RigOptions.from_dict({"cameras": body.cameras, **body.changes()})
    session = repo.create_session(conn, project_id, body.label, body.range_cm, body.board)
    try:
        rigs.make_rig(conn, session["id"], options)
    except BaseException:   # no half-made rig session: the plain session goes again
        repo.delete_session(conn, store.files, session["id"])
        raise
    return _rig_session(conn, session["id"])


@router.get("/sessions/{session_id}/rig", response_model=RigSession)
def get_rig_session(session_id: int, conn: Conn):
    return _rig_session(conn, session_id)


@router.patch("/sessions/{session_id}/rig", response_model=RigSession)
def update_rig_session(session_id: int, body: RigPatch, conn: Conn):
    """Change the rig's options (the next analysis uses them); cameras with images stay."""
    changes = body.changes()
    if body.cameras is not None:
        changes["cameras"] = body.cameras
    rigs.update_rig(conn, session_id, changes)
    return _rig_session(conn, session_id)


@router.post("/sessions/{session_id}/rig-images", response_model=RigUploadResult, openapi_extra=_UPLOAD_BODY)
async def upload_rig_images(session_id: int, request: Request, store: StoreDep, settings: SettingsDep,
                            runner: RunnerDep):
    """A rig session's images in one upload: each file named CAMERA/name (its camera folder, e.g.
    cam0/left01.jpg), or a zip with one folder per camera. Each stored image is that camera's;
    a file whose folders name no camera of the rig is rejected with the reason."""
    with store.connect() as conn:
        cameras = _rig_session(conn, session_id)["rig"]["cameras"]

    def ingest_file(conn, temp, name, limits):
        results = ingest(conn, store.files, session_id, temp, name, limits, keep_folders=True)
        return [_assign_camera(conn, store, r, cameras) for r in results]

    return await store_upload(session_id, request, store, settings, runner, ingest_file)


def _assign_camera(conn, store, result: dict, cameras: list[str]) -> dict:
    """Record the camera of a stored image (its folder), or undo the store with the reason."""
    if result["status"] not in ("stored", "duplicate") or result.get("image_id") is None:
        return result
    camera = rigs.camera_from_name(result["name"], cameras)
    had = rigs.cameras_of(conn, [result["image_id"]]).get(result["image_id"])
    if camera is None or (result["status"] == "duplicate" and had not in (None, camera)):
        reason = (f"its folder names no camera of this rig: put each camera's images in a folder named after it "
                  f"({', '.join(cameras)}), e.g. {cameras[0]}/{result['name'].rsplit('/', 1)[-1]}" if camera is None
                  else f"the same photo is already this session's image of camera {had}")
        if result["status"] == "stored":
            repo.delete_image(conn, store.files, result["image_id"])
        return upload_item(result["name"], "rejected", reason)
    rigs.set_camera(conn, result["image_id"], camera)
    return {**result, "camera": camera}


# ---------------------------------------------------------------- a rig analysis' views and exports

def _rig_doc(conn, store, analysis_id: int) -> dict:
    doc = result_cache.load(conn, store.db_path, analysis_id)
    if "rig" not in doc:
        raise Conflict(f"analysis {analysis_id} is of single-camera sessions, not a rig")
    return doc


def _camera_doc(conn, store, analysis_id: int, camera: str) -> dict:
    """One camera's analysis in a rig result (camera 0's is the document itself), its images with ids."""
    doc = _rig_doc(conn, store, analysis_id)
    names = [c["name"] for c in doc["rig"]["cameras"]]
    if camera not in names:
        raise NotFound(f"analysis {analysis_id}'s rig has no camera {camera!r}: it has {', '.join(names)}")
    if camera == names[0]:
        return doc
    sub = doc["rig_cameras"][camera]
    ids = {img["name"]: img["image_id"] for img in repo.analysis_inputs(conn, analysis_id)["images"]}
    return {**sub, "images": [{**row, "image_id": ids.get(row["name"])} for row in sub.get("images", [])]}


@router.get("/analyses/{analysis_id}/rig")
def rig_result(analysis_id: int, request: Request, conn: Conn, store: StoreDep):
    """The rig section (cameras, transforms, baselines with std, pair noise per range group, rectification,
    checks, pairing) and what the rig view draws (board poses, rectified corners, depth-noise curves).
    409 for a single-camera analysis."""
    _rig_doc(conn, store, analysis_id)
    return _view(request, conn, store, analysis_id, "rig",
                 lambda doc: {"rig": doc["rig"], "plots": doc.get("rig_plots", {}),
                              "export_support": rig_export_support(doc["sensor_model"]),
                              "files": _files(doc["sensor_model"])})


@router.get("/analyses/{analysis_id}/rig/cameras/{camera}/result")
def rig_camera_result(analysis_id: int, camera: str, conn: Conn, store: StoreDep):
    """One camera's analysis as /result gives a single camera's (no per-corner arrays)."""
    return result_slices.summary(_camera_doc(conn, store, analysis_id, camera))


@router.get("/analyses/{analysis_id}/rig/cameras/{camera}/residuals")
def rig_camera_residuals(analysis_id: int, camera: str, conn: Conn, store: StoreDep,
                         image: str | None = Query(None, description="an image name in this analysis, or an image id")):
    """One camera's per-corner residuals, as /residuals gives a single camera's."""
    return result_slices.residuals(_camera_doc(conn, store, analysis_id, camera), analysis_id, image)


@router.get("/analyses/{analysis_id}/rig/cameras/{camera}/range-plot")
def rig_camera_range_plot(analysis_id: int, camera: str, conn: Conn, store: StoreDep):
    return result_slices.range_plot(_camera_doc(conn, store, analysis_id, camera))


def _files(model: dict) -> dict:
    """{format: [file key, ...]} of the formats that can express the rig."""
    out = {}
    for fmt in RIG_FORMATS:
        try:
            out[fmt] = [key for key, _suffix, _text in rig_export_files(model, fmt)[0]]
        except ValueError:
            out[fmt] = []
    return out


@router.get("/analyses/{analysis_id}/rig/model",
            responses={200: {"content": {"application/json": {}, "application/x-yaml": {}, "text/plain": {}},
                             "description": "one file of the rig in a consumer's format"}})
def download_rig_model(analysis_id: int, conn: Conn, store: StoreDep,
                       format: str = Query("kalibr", description=" | ".join(RIG_FORMATS)),
                       file: str | None = Query(None, description="which file, for formats of one file per camera "
                                                                  "(ros, mrcal): the camera's name"),
                       fps: int = Query(30, ge=1, le=1000, description="ORB-SLAM3's Camera.fps"),
                       th_depth: float = Query(DEFAULT_TH_DEPTH_BASELINES, gt=0, le=1e4,
                                               description="ORB-SLAM3's Stereo.ThDepth, in baselines")):
    """The rig as Kalibr's camchain, ROS camera_info (per camera), ORB-SLAM3 stereo settings, OpenCV's
    stereo YAML, mrcal .cameramodel (per camera) or camsensor JSON."""
    if format not in RIG_FORMATS:
        raise InvalidInput(f"unknown rig format {format!r}: use one of {', '.join(RIG_FORMATS)}")
    doc = _rig_doc(conn, store, analysis_id)
    try:
        files, warnings = rig_export_files(doc["sensor_model"], format, fps=fps, th_depth_baselines=th_depth)
    except ValueError as exc:
        raise InvalidInput(str(exc)) from None
    if file is None and len(files) > 1:
        raise InvalidInput(f"{format} writes one file per camera: ask for one with file= "
                           f"({', '.join(k for k, _s, _t in files)})")
    chosen = next(((k, s, t) for k, s, t in files if file is None or k == file), None)
    if chosen is None:
        raise NotFound(f"{format} has no file {file!r}: it writes {', '.join(k for k, _s, _t in files)}")
    _key, suffix, text = chosen
    media = "application/json" if suffix.endswith(".json") else (
        "application/x-yaml" if suffix.endswith(".yaml") else "text/plain")
    response = _attachment(text, _file_stem(_project_name(conn, analysis_id), analysis_id) + suffix, media)
    if warnings:
        response.headers["X-Camsensor-Warnings"] = " | ".join(w.encode("ascii", "replace").decode() for w in warnings)[:2000]
    return response

"""The routes of a finished analysis' views and downloads, each its own request: /api/analyses/{id}/...

The views are slices of the result document (result_slices.py), parsed and compressed once
(result_cache.py)."""

from __future__ import annotations

import gzip
import re

from fastapi import APIRouter, Query, Request
from fastapi.responses import Response

from ..core.export_formats import DEFAULT_CAMERA_NAME, DEFAULT_FPS
from ..core.exports.estimator_formats import FOLDER_FORMATS, FORMATS
from ..core.sensor_model import export_model, export_support
from ..store import InvalidInput, repo
from . import result_cache, result_slices
from .deps import Conn, StoreDep
from .errors import RESPONSES

router = APIRouter(prefix="/api/analyses", tags=["results"], responses=RESPONSES)


def _doc(conn, store, analysis_id: int) -> dict:
    return result_cache.load(conn, store.db_path, analysis_id)


def _json(value) -> Response:
    return Response(result_cache.dumps(value), media_type="application/json")


def _view(request: Request, conn, store, analysis_id: int, view: str, make) -> Response:
    """A view of the result, compressed once (result_cache.encoded); plain for a client without gzip."""
    packed = result_cache.encoded(conn, store.db_path, analysis_id, view, make)
    if "gzip" in request.headers.get("accept-encoding", "").lower():
        return Response(packed, media_type="application/json", headers={"Content-Encoding": "gzip", "Vary": "Accept-Encoding"})
    return Response(gzip.decompress(packed), media_type="application/json", headers={"Vary": "Accept-Encoding"})


@router.get("/{analysis_id}/result")
def result_summary(analysis_id: int, request: Request, conn: Conn, store: StoreDep):
    """The result without the per-corner arrays: options, board, sessions, sensor_model (intrinsics
    with std, groups with tests, the range model), images table (with image_id), groups (with
    `index`, without histogram/Q-Q data), warnings. 409 with the reason if the analysis has no result."""
    return _view(request, conn, store, analysis_id, "summary", result_slices.summary)


@router.get("/{analysis_id}/residuals")
def residuals(analysis_id: int, request: Request, conn: Conn, store: StoreDep,
              image: str | None = Query(None, description="an image name in this analysis, or an image id")):
    """Columnar per-corner residuals (id, u_px, v_px observed; du_px, dv_px residual; range_m; outlier).
    Without `image`: every corner, with an `image` column indexing `images`."""
    if image is None:
        return _view(request, conn, store, analysis_id, "residuals", lambda doc: result_slices.residuals(doc, analysis_id))
    return _json(result_slices.residuals(_doc(conn, store, analysis_id), analysis_id, image))


@router.get("/{analysis_id}/groups/{index}")
def group(analysis_id: int, index: int, request: Request, conn: Conn, store: StoreDep):
    """One range group with its tests and plot data: hist {u, v: {edges, counts}}, qq {u, v}."""
    return _view(request, conn, store, analysis_id, f"group {index}", lambda doc: result_slices.group(doc, analysis_id, index))


@router.get("/{analysis_id}/range-plot")
def range_plot(analysis_id: int, request: Request, conn: Conn, store: StoreDep):
    """sigma(range): points with 95% error bars, the fitted line with its band, the alternatives."""
    return _view(request, conn, store, analysis_id, "range plot", result_slices.range_plot)


def _project_name(conn, analysis_id: int) -> str:
    return repo.analysis_inputs(conn, analysis_id)["project_name"]


def _file_stem(project_name: str, analysis_id: int) -> str:
    slug = re.sub(r"[^a-z0-9]+", "-", project_name.lower()).strip("-")[:40].strip("-") or "project"
    return f"camsensor-{slug}-{analysis_id}"


def _attachment(content: str | bytes, filename: str, media_type: str) -> Response:
    return Response(content, media_type=media_type,
                    headers={"Content-Disposition": f'attachment; filename="{filename}"'})


@router.get("/{analysis_id}/model", responses={200: {"content": {"application/json": {}, "application/x-yaml": {},
                                                                   "application/zip": {}},
                                                       "description": "the model file (JSON, YAML, or a zip of an "
                                                                      "estimator's files, by format)"}})
def download_model(analysis_id: int, conn: Conn, store: StoreDep,
                   format: str = Query("json", description=" | ".join(FORMATS)),
                   camera_name: str = Query(DEFAULT_CAMERA_NAME, max_length=100, description="the ROS camera_name"),
                   fps: int = Query(DEFAULT_FPS, ge=1, le=1000, description="ORB-SLAM3's Camera.fps, Kimera's rate_hz"),
                   working_range_m: float | None = Query(None, gt=0, le=1e4, description=(
                       "the range (m) an estimator's constant noise key is evaluated at (default: the largest "
                       "sigma over the measured ranges)"))):
    """The sensor model as a file (camsensor JSON, loadable with camsensor.load_model, or a SLAM
    system's YAML), e.g. camsensor-<project>-<id>.json or ...-orbslam3.yaml; for openvins, basalt,
    kimera and vins a zip of the estimator's files (...-openvins.zip)."""
    if format not in FORMATS:
        raise InvalidInput(f"unknown model format {format!r}: use one of {', '.join(FORMATS)}")
    doc = _doc(conn, store, analysis_id)
    try:
        suffix, content = export_model(doc["sensor_model"], format, camera_name=camera_name, fps=fps,
                                       working_range_m=working_range_m)
    except ValueError as exc:   # e.g. a camera model the format cannot express
        raise InvalidInput(str(exc)) from None
    media_type = ("application/zip" if format in FOLDER_FORMATS else
                  "application/json" if suffix.endswith(".json") else "application/x-yaml")
    return _attachment(content, _file_stem(_project_name(conn, analysis_id), analysis_id) + suffix, media_type)


@router.get("/{analysis_id}/export-support")
def model_export_support(analysis_id: int, request: Request, conn: Conn, store: StoreDep):
    """{format: null | reason}: which model formats can express this analysis' camera, and why not."""
    return _view(request, conn, store, analysis_id, "export support", export_support_view)


def export_support_view(doc: dict) -> dict:
    return export_support(doc["sensor_model"])


@router.get("/{analysis_id}/truth")
def known_truth(analysis_id: int, conn: Conn, store: StoreDep):
    """The known truth of a rendered project (the demo): its sigma(range) sampled over this analysis'
    plotted ranges, or {"truth": null} for real photos."""
    return truth_body(conn, store, analysis_id)


def truth_body(conn, store, analysis_id: int) -> dict:
    from ..store import organize

    project_id = repo.get_analysis(conn, analysis_id)["project_id"]
    return result_slices.truth_view(organize.project_truth(conn, project_id), _doc(conn, store, analysis_id))


@router.get("/{analysis_id}/report", responses={200: {"content": {"text/html": {}},
                                                        "description": "a self-contained HTML report"}})
def download_report(analysis_id: int, conn: Conn, store: StoreDep):
    """One self-contained HTML file with the main plots and tables (opens offline)."""
    from ..report import render_report_html

    doc = _doc(conn, store, analysis_id)
    project = _project_name(conn, analysis_id)
    html = render_report_html(doc, f"camsensor: {project}, analysis {analysis_id}")
    return _attachment(html, _file_stem(project, analysis_id) + "-report.html", "text/html; charset=utf-8")

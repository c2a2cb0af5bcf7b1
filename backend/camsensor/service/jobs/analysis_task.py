"""The analysis worker tasks: detect the corners of stored images, run the pipeline on a snapshot.

Each detection is saved to SQLite as soon as it is found; the pipeline writes progress as it
goes and the result, with the state `succeeded`, in one transaction at the end.

The compute parts, `detect_image` and `analysis_result`, are pure (no SQLite): the Dask
executor (executors/dask_tasks.py) runs them on other machines and the web process stores
what they return, so the store keeps a single writer.
"""

from __future__ import annotations

from pathlib import Path

from ...core.board import BoardSpec
from ...store import repo
from ...store.db import connect
from .worker import ProgressWriter, json_safe, run_job_body


def detect_image(image: str | bytes, board: BoardSpec, name: str, method: str = "auto") -> dict:
    """Detection.to_dict() of one stored image, given its path or its bytes (pure: no SQLite)."""
    from ...core.detection import Detection, detect_bytes

    try:
        data = image if isinstance(image, bytes) else Path(image).read_bytes()
        det = detect_bytes(data, board, name=name, method=method)
    except OSError as exc:
        det = Detection(name, False, f"cannot read the stored file ({exc.strerror or exc})", None)
    return det.to_dict()


def detect_task(db_path: str, image_path: str, image_id: int, board_dict: dict, key: str, name: str) -> bool:
    """Find the corners of one stored image and cache them; returns whether a board was found."""
    det = detect_image(image_path, BoardSpec.from_dict(board_dict), name)
    conn = connect(Path(db_path))
    try:
        repo.save_detection(conn, image_id, key, det)
    finally:
        conn.close()
    return bool(det["found"])


def detect_chunk_task(db_path: str, board_dict: dict, key: str, items: list[tuple[str, int, str]]) -> list[bool]:
    """detect_task for a few images, (image_path, image_id, name) each, one after the other:
    each is saved as soon as it is found, so a failure later in the chunk loses none."""
    return [detect_task(db_path, image_path, image_id, board_dict, key, name) for image_path, image_id, name in items]


def analyse_task(db_path: str, analysis_id: int, progress_start: float = 0.0) -> str:
    """Run the pipeline on the analysis' snapshot of inputs; returns the final state."""
    conn = connect(Path(db_path))
    try:
        return run_job_body("analysis", analysis_id, lambda: _analyse(conn, analysis_id, progress_start),
                            lambda state, message: repo.end_analysis(conn, analysis_id, state, message))
    finally:
        conn.close()


def _analyse(conn, analysis_id: int, progress_start: float) -> str:
    inputs = repo.analysis_inputs(conn, analysis_id)
    cached = repo.cached_detections(conn, [img["image_id"] for img in inputs["images"]],
                                    repo.board_key(BoardSpec.from_dict(inputs["board"])))
    progress = ProgressWriter(conn, analysis_id, progress_start, 1.0 - progress_start)
    result = analysis_result(inputs, cached, analysis_id, progress, executor={"kind": "local"})
    return "succeeded" if repo.finish_analysis(conn, analysis_id, json_safe(result), summary(result)) else "dropped"


def analysis_result(inputs: dict, cached: dict[int, dict], analysis_id: int, progress, executor: dict) -> dict:
    """The result document of an analysis from its snapshot (repo.analysis_inputs) and the cached
    detections of its images (repo.cached_detections), with `executor` (where it ran) in its
    provenance. Pure: progress(stage, fraction) is the only way out before the return."""
    from ...core.analysis import AnalysisOptions, ImageInput, SessionInput, run_analysis
    from ...core.detection import Detection, duplicate_detection

    if inputs.get("rig"):   # rig sessions (store/rigs.py): the cameras solved jointly
        from .rig_analysis_task import rig_analysis_result
        return rig_analysis_result(inputs, cached, analysis_id, progress, executor)
    board = BoardSpec.from_dict(inputs["board"])
    cached = {int(k): v for k, v in cached.items()}   # JSON (a Dask hop) may have made the keys strings
    sessions = [SessionInput(s["label"], tuple(s["range_m"]) if s["range_m"] else None)
                for s in inputs["sessions"]]
    images, missing = [], []
    for img in inputs["images"]:
        if "duplicate_of" in img:
            images.append(ImageInput(img["name"], img["session"], duplicate_detection(img["name"], img["duplicate_of"])))
            continue
        if img["image_id"] not in cached:
            missing.append(img["name"])   # deleted meanwhile, or its detection failed to save
            continue
        images.append(ImageInput(img["name"], img["session"], Detection.from_dict(cached[img["image_id"]])))
    options = AnalysisOptions.from_dict(
        {**inputs["options"], "exclude": [img["name"] for img in inputs["images"]
                                          if img["excluded"] and img["image_id"] in cached]})
    provenance = {"project": inputs["project_name"], "analysis_id": analysis_id, "board": inputs["board"],
                  "sessions": [{"label": s["label"], "range_m": s["range_m"]} for s in inputs["sessions"]],
                  "executor": executor}
    result = run_analysis(board, sessions, images, options, progress=progress, inputs=provenance)
    if missing:
        result.setdefault("warnings", []).append(
            f"{len(missing)} image(s) had no detection and were left out: {', '.join(missing[:5])}")
    return result


def summary(result: dict) -> str:
    images = result.get("images", [])
    used = sum(1 for r in images if r.get("used"))
    rms = (result.get("sensor_model", {}).get("calibration", {}) or {}).get("rms_px")
    text = f"{used} of {len(images)} images used"
    if isinstance(rms, (int, float)):
        text += f", RMS {rms:.3f} px"
    return text



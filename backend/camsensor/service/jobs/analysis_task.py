"""The analysis tasks a worker runs: detect the corners of stored images, run the pipeline on a snapshot.

Pure (no SQLite): they take what the web process read from the store and return JSON bytes
(outcome.py), which the web process checks and stores; it is the store's single writer. The
same functions run in the local pool and on Dask workers.
"""

from __future__ import annotations

import os
from pathlib import Path

from ...core.board import BoardSpec
from . import outcome
from .channel import Channel


def detect_image(image: str | bytes, board: BoardSpec, name: str, method: str = "auto") -> dict:
    """Detection.to_dict() of one stored image, given its path or its bytes."""
    from ...core.detection import Detection, detect_bytes

    try:
        data = image if isinstance(image, bytes) else Path(image).read_bytes()
        det = detect_bytes(data, board, name=name, method=method)
    except OSError as exc:
        det = Detection(name, False, f"cannot read the stored file ({exc.strerror or exc})", None)
    return det.to_dict()


def failed_detection(name: str, reason: str) -> dict:
    """Detection.to_dict() of an image that could not be read (without importing numpy or OpenCV)."""
    return {"name": name, "found": False, "reason": reason, "image_size_px": None, "corners_px": [], "ids": [],
            "detector": None, "square_px": None}


DASK_DATA_HELP = ("mount the server's data dir there (CAMSENSOR_DASK_DATA_DIR) or let the server send the images "
                  "(CAMSENSOR_DASK_DATA=send)")


def detect_images(channel: Channel, board_dict: dict, items: list[tuple[str, str | None, bytes | None]],
                  if_unseen: str = "read", method: str = "auto") -> bytes:
    """The detections of a few images, (name, path, bytes or None) each, as JSON bytes: a list in
    their order. Each is also handed over as it is found (channel.item), so a task stopped by the
    watchdog loses none of those before it.

    An image without bytes whose path this worker cannot see: if_unseen "read" tries anyway (the
    reason says why it failed), "skip" puts None in the list (the server then sends the bytes),
    "fail" gives a failed detection saying how to share the data dir (a Dask worker)."""
    board = BoardSpec.from_dict(board_dict)
    out: list[dict | None] = []
    for index, (name, path, data) in enumerate(items):
        if data is None and if_unseen != "read" and not os.path.isfile(path or ""):
            det = None if if_unseen == "skip" else failed_detection(
                name, f"the Dask worker cannot read {path}: {DASK_DATA_HELP}")
        else:
            det = detect_image(data if data is not None else path, board, name, method)
        channel.item(index, det)
        out.append(det)
    return outcome.encode(out)


def analyse(channel: Channel, inputs: dict, cached: dict, analysis_id: int, progress_start: float,
            executor: dict, image_paths: dict[str, str] | None = None) -> bytes:
    """The pipeline on an analysis' snapshot (repo.analysis_inputs) and its images' cached
    detections; the result document as JSON bytes. Progress runs from progress_start to 1.
    image_paths (name -> stored file), given when the options ask for the detector noise: its
    stage reads the pixels again (an image this worker cannot read is listed as not read)."""
    progress = channel.scaled(progress_start, 1.0 - progress_start).progress
    return outcome.encode(analysis_result(inputs, cached, analysis_id, progress, {**executor, **channel.where},
                                          pixels=_file_pixels(image_paths) if image_paths else None))


def _file_pixels(image_paths: dict[str, str]):
    """name -> the stored image's gray pixels (what --detector-noise measures on), read on demand."""
    from ...core.detection import decode_image

    return lambda name: decode_image(Path(image_paths[name]).read_bytes())


def analysis_result(inputs: dict, cached: dict[int, dict], analysis_id: int, progress, executor: dict,
                    pixels=None) -> dict:
    """The result document of an analysis from its snapshot (repo.analysis_inputs) and the cached
    detections of its images (repo.cached_detections), with `executor` (where it ran) in its
    provenance. Pure: progress(stage, fraction) is the only way out before the return (`pixels`,
    name -> gray image, reads the stored images for the detector-noise stage)."""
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
    result = run_analysis(board, sessions, images, options, progress=progress, inputs=provenance, pixels=pixels)
    if missing:
        result.setdefault("warnings", []).append(
            f"{len(missing)} image{'' if len(missing) == 1 else 's'} had no detection and {'was' if len(missing) == 1 else 'were'} left out: {', '.join(missing[:5])}")
    return result


def summary(result: dict) -> str:
    """One line for the job list: images used and the RMS."""
    images = result.get("images", [])
    used = sum(1 for r in images if isinstance(r, dict) and r.get("used"))
    rms = ((result.get("sensor_model") or {}).get("calibration") or {}).get("rms_px")
    text = f"{used} of {len(images)} images used"
    if isinstance(rms, (int, float)):
        text += f", RMS {rms:.3f} px"
    return text

"""The rig analysis in a worker: the pipeline of core/rig_analysis.py on an analysis' snapshot of
rig sessions (store/rigs.py added each image's camera and the rig's options to it).

Pure like analysis_task.analysis_result, which hands rig snapshots to `rig_analysis_result`."""

from __future__ import annotations

from ...core.board import BoardSpec


def rig_analysis_result(inputs: dict, cached: dict[int, dict], analysis_id: int, progress, executor: dict) -> dict:
    """The result document of a rig analysis from its snapshot and its images' cached detections."""
    from ...core.analysis import AnalysisOptions, SessionInput
    from ...core.detection import Detection, duplicate_detection
    from ...core.rig_analysis import RigImageInput, run_rig_analysis
    from ...core.rig_options import RigOptions

    board = BoardSpec.from_dict(inputs["board"])
    cached = {int(k): v for k, v in cached.items()}
    sessions = [SessionInput(s["label"], tuple(s["range_m"]) if s["range_m"] else None) for s in inputs["sessions"]]
    images, missing = [], []
    for img in inputs["images"]:
        if "duplicate_of" in img:
            det = duplicate_detection(img["name"], img["duplicate_of"])
        elif img["image_id"] in cached:
            det = Detection.from_dict(cached[img["image_id"]])
        else:
            missing.append(img["name"])
            continue
        det.name = img["name"]
        images.append(RigImageInput(img["name"], img["session"], img["camera"], det))
    options = AnalysisOptions.from_dict(
        {**inputs["options"], "exclude": [img["name"] for img in inputs["images"]
                                          if img["excluded"] and any(i.name == img["name"] for i in images)]})
    rig_options = RigOptions.from_dict(inputs["rig"]["options"])
    provenance = {"project": inputs["project_name"], "analysis_id": analysis_id, "board": inputs["board"],
                  "sessions": [{"label": s["label"], "range_m": s["range_m"]} for s in inputs["sessions"]],
                  "cameras": rig_options.cameras, "executor": executor}
    result = run_rig_analysis(board, sessions, images, options, rig_options, progress=progress, inputs=provenance)
    if missing:
        result.setdefault("warnings", []).append(
            f"{len(missing)} image(s) had no detection and were left out: {', '.join(missing[:5])}")
    return result

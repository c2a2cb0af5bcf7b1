"""The camera check task: a session's fresh photos judged against a stored sensor model
(core/health_check.check_camera, which recalibrates the intrinsics from the photos).

The recalibration is CPU work that loads OpenCV, so it runs in a worker, not in the web process;
the web process sends the model, the board and the photos' cached detections as plain data.
"""

from __future__ import annotations

from . import outcome
from .channel import Channel


def check(_channel: Channel, model_doc: dict, board_dict: dict, detections: list[dict]) -> bytes:
    """check_camera of the detections (Detection.to_dict() each, with the image's "name") against
    the sensor model document, for the board BoardSpec.to_dict() describes. JSON bytes; a
    ValueError (no usable photo) is the task's answer in words."""
    from ...core.board import BoardSpec
    from ...core.detection import Detection
    from ...core.health_check import check_camera

    return outcome.encode(check_camera(model_doc, BoardSpec.from_dict(board_dict),
                                       [Detection.from_dict(d) for d in detections]))

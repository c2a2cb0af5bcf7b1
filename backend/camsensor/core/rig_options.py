"""The options of a rig analysis (beside AnalysisOptions, which apply to every camera), validated
without loading OpenCV: the web process checks them before it queues the job."""

from __future__ import annotations

import math
import re
from collections.abc import Iterable
from dataclasses import asdict, dataclass, field
from typing import Any

from .rig_pairing import DEFAULT_MAX_SKEW_S, PAIR_RULES

__all__ = ["RigOptions", "check_camera_names"]

CAMERA_NAME = re.compile(r"^[A-Za-z][A-Za-z0-9_-]{0,31}$")
MAX_CAMERAS = 8


def check_camera_names(names: Iterable[str]) -> list[str]:
    """2..MAX_CAMERAS distinct names like cam0, left, cam_front (letters, digits, _ and -, at most 32)."""
    names = list(names)
    if not 2 <= len(names) <= MAX_CAMERAS:
        raise ValueError(f"a rig has 2 to {MAX_CAMERAS} cameras, got {len(names)}")
    for n in names:
        if not isinstance(n, str) or not CAMERA_NAME.match(n):
            raise ValueError(f"camera name {n!r}: use a letter, then letters, digits, _ or - (at most 32), e.g. cam0")
    if len(set(names)) < len(names):
        raise ValueError(f"camera names must differ: {', '.join(names)}")
    return names


@dataclass
class RigOptions:
    cameras: list[str] = field(default_factory=lambda: ["cam0", "cam1"])   # camera 0 first: the reference
    pair_by: str = "auto"                    # rig_pairing.PAIR_RULES
    max_skew_ms: float = 1e3 * DEFAULT_MAX_SKEW_S
    expected_baseline_mm: float | None = None   # the datasheet's cam0-cam1 baseline
    rectify_alpha: float = -1.0              # cv2.stereoRectify's alpha (-1: OpenCV's default scaling)
    fix_intrinsics: bool = False             # hold each camera at its own calibration (cv2.stereoCalibrate's
                                             # CALIB_FIX_INTRINSIC); default: all solved jointly

    def __post_init__(self) -> None:
        self.cameras = check_camera_names(self.cameras)
        if self.pair_by not in PAIR_RULES:
            raise ValueError(f"unknown pairing rule {self.pair_by!r}: use one of {', '.join(PAIR_RULES)}")
        if not (isinstance(self.max_skew_ms, (int, float)) and math.isfinite(self.max_skew_ms)
                and 0 < self.max_skew_ms <= 1e4):
            raise ValueError(f"max_skew_ms must be a positive number of milliseconds (at most 10000), "
                             f"got {self.max_skew_ms!r}")
        if self.expected_baseline_mm is not None and not (
                isinstance(self.expected_baseline_mm, (int, float)) and math.isfinite(self.expected_baseline_mm)
                and self.expected_baseline_mm > 0):
            raise ValueError(f"expected_baseline_mm must be a positive number of millimetres, "
                             f"got {self.expected_baseline_mm!r}")
        if not (isinstance(self.rectify_alpha, (int, float)) and (self.rectify_alpha == -1
                                                                  or 0 <= self.rectify_alpha <= 1)):
            raise ValueError(f"rectify_alpha must be -1 (OpenCV's default scaling) or from 0 (valid pixels only) "
                             f"to 1 (every pixel kept), got {self.rectify_alpha!r}")
        if not isinstance(self.fix_intrinsics, bool):
            raise ValueError(f"fix_intrinsics must be true or false, got {self.fix_intrinsics!r}")

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> RigOptions:
        unknown = set(data) - set(cls.__dataclass_fields__)
        if unknown:
            raise ValueError(f"unknown rig option(s): {', '.join(sorted(unknown))}")
        return cls(**data)

"""The camera models camsensor knows, as data: each model's distortion coefficients and OpenCV's
distortion vector for it. The one table that camera.py (projection), synthetic.py (the known-truth
cameras), sensor_model_schema.py (the model file's contract) and the exports read.

No numpy here: the schema module and the CLI's `schema` command load this cheaply.
"""

from __future__ import annotations

__all__ = ["MODELS", "OPENCV_DISTORTION_ORDER", "check_model"]

# Distortion coefficient names per model, in OpenCV's order (camera.py documents each model).
MODELS: dict[str, tuple[str, ...]] = {
    "paper": ("k1",),
    "radtan": ("k1", "k2", "p1", "p2"),
    "opencv5": ("k1", "k2", "p1", "p2", "k3"),
    "rational": ("k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6"),
    "fisheye": ("k1", "k2", "k3", "k4"),
}

# OpenCV's distortion vector per model: the coefficients cv2 takes, in its order (a name the
# model does not have is 0; "paper" is OpenCV's 5-vector with k1 alone).
OPENCV_DISTORTION_ORDER: dict[str, tuple[str, ...]] = {
    "paper": ("k1", "k2", "p1", "p2", "k3"),
    "opencv5": ("k1", "k2", "p1", "p2", "k3"),
    "radtan": ("k1", "k2", "p1", "p2"),
    "rational": ("k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6"),
    "fisheye": ("k1", "k2", "k3", "k4"),
}


def check_model(model: str) -> None:
    """Raise ValueError naming the known models unless `model` is one."""
    if model not in MODELS:
        raise ValueError(f"unknown camera model {model!r}: use one of {', '.join(MODELS)}")

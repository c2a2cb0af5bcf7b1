"""The camera sensor model as the visual experiment needs it: intrinsics and sigma(range).

A small adapter over the sensor-model JSON dict (keys camera{fx, fy, cx, cy,
image_size_px} and range_model, read with RangeModel.from_dict) or a built-in model.
`sigma_px(range_m)` has the meaning of RangeModel.sigma_px (clamped to the valid range,
floored above 0): a model read from a sensor-model dict hands off to its RangeModel
(every fitted form, its own floor_px); the built-ins evaluate their line here.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

from ..range_model import RangeModel

__all__ = ["CameraNoiseModel", "builtin_noise_model", "noise_model_from_sensor_dict"]

SIGMA_FLOOR_PX = 0.01
# The paper's printed per-band sigmas (sec. 4.3, R1..R3; u and v) at band centres 0.75, 1.05, 1.35 m
PAPER_BAND_CENTRES_M = (0.75, 1.05, 1.35)
PAPER_BAND_SIGMAS_PX = ((0.4240, 0.4214), (0.2938, 0.2990), (0.1319, 0.1591))


@dataclass(frozen=True)
class CameraNoiseModel:
    fx: float
    fy: float
    cx: float
    cy: float
    width_px: int
    height_px: int
    form: str                       # "linear" (sigma = a * range + b) or "constant" (sigma = b)
    a_px_per_m: float
    b_px: float
    valid_range_m: tuple[float, float]
    source: str = "built-in"
    range_model: RangeModel | None = field(default=None, compare=False, repr=False)

    def sigma_px(self, range_m: npt.ArrayLike) -> np.ndarray:
        """Pixel noise sd at a range, clamped to the valid range's edges; floored at the
        range model's floor_px when there is one, else at SIGMA_FLOOR_PX (0.01 px)."""
        if self.range_model is not None:       # a calibrated model: every fitted form, its own floor
            return np.asarray(self.range_model.sigma_px(range_m), dtype=float)
        r = np.clip(np.asarray(range_m, dtype=float), *self.valid_range_m)
        a = self.a_px_per_m if self.form == "linear" else 0.0
        sigma: np.ndarray = np.maximum(a * r + self.b_px, SIGMA_FLOOR_PX)
        return sigma

    def to_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["valid_range_m"] = list(self.valid_range_m)
        d.pop("range_model", None)
        return d


def builtin_noise_model(name: str = "paper-bands") -> CameraNoiseModel:
    """'paper-bands': the line through the paper's printed per-band sigmas (mean of u and v),
    decreasing from 0.50 px at 0.6 m to 0.08 px at 1.5 m; 'increasing': a made-up far-blur
    model, 0.2 px at 1 m rising to 1.0 px at 30 m. Camera: fx = fy = 500 px, 640 x 480."""
    if name == "paper-bands":
        x = np.array(PAPER_BAND_CENTRES_M)
        y = np.array([np.mean(s) for s in PAPER_BAND_SIGMAS_PX])
        a, b = np.polyfit(x, y, 1)
        lo_hi = (0.6, 1.5)
    elif name == "increasing":
        a, b = 0.8 / 29.0, 0.2 - 0.8 / 29.0
        lo_hi = (1.0, 30.0)
    else:
        raise ValueError(f"unknown built-in sensor model {name!r}; use 'paper-bands' or 'increasing'")
    return CameraNoiseModel(500.0, 500.0, 319.5, 239.5, 640, 480, "linear", float(a), float(b), lo_hi,
                            source=f"built-in:{name}")


def noise_model_from_sensor_dict(doc: dict[str, Any]) -> CameraNoiseModel:
    """Read a camsensor sensor-model JSON dict; ValueError naming the missing or bad field."""
    if not isinstance(doc, dict):
        raise ValueError("sensor model must be a JSON object with 'camera' and 'range_model'")
    cam, rm = doc.get("camera"), doc.get("range_model")
    if not isinstance(cam, dict) or not isinstance(rm, dict):
        raise ValueError("sensor model needs 'camera' and 'range_model' objects")
    try:
        fx, fy, cx, cy = (float(cam[k]) for k in ("fx", "fy", "cx", "cy"))
        w, h = (int(v) for v in cam["image_size_px"])
        range_model = RangeModel.from_dict(rm)
        lo, hi = (float(v) for v in range_model.valid_range_m)
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"sensor model field missing or not a number: {exc}") from None
    form = range_model.form
    a = float(range_model.a_px_per_m or 0.0) if form == "linear" else 0.0
    b = float(range_model.b_px or 0.0)
    if not (fx > 0 and fy > 0 and w > 0 and h > 0):
        raise ValueError("camera fx, fy and image_size_px must be positive")
    if not 0 < lo < hi:
        raise ValueError("range_model valid_range_m must be [lo, hi] with 0 < lo < hi")
    model = CameraNoiseModel(fx, fy, cx, cy, w, h, form, a, b, (lo, hi), source="sensor-model",
                             range_model=range_model)
    if np.any(model.sigma_px(np.linspace(lo, hi, 5)) < SIGMA_FLOOR_PX):
        raise ValueError("the range model gives sigma <= 0.01 px inside its valid range")
    return model

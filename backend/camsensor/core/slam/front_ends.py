"""The pixel noise of real front ends for the `front-ends` experiment: each system's default R
(what its code or settings assume) and the measured noise of the feature it tracks.

SYSTEM_DEFAULTS is the table of where each system keeps its pixel noise (the estimator exports'
sources): ORB-SLAM3 sigma = 1.2^level px (ORBextractor.cc); VINS-Fusion sqrt_info =
FOCAL_LENGTH / 1.5 on the normalised plane, 1.5 f / 460 px for a focal length f (estimator.cpp);
OpenVINS up_msckf_sigma_px = up_slam_sigma_px = 1 px; Basalt vio_obs_std_dev = 0.5 px; Kimera-VIO
smartNoiseSigma = 3 px (params/EurocMono). Kalibr (camera-IMU calibration) and mrcal
(triangulation) are no SLAM filters and are not simulated.

`MeasuredNoise` evaluates a model file's detector_noise section (DetectorNoise's rule) as
arrays, and draws an ORB observation's pyramid level from the levels measured in its range band.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from camsensor.core.detector_noise_model import ORB_SCALE_FACTOR, DetectorNoise

__all__ = ["MeasuredNoise", "SYSTEM_DEFAULTS"]

FOCAL_LENGTH_VINS = 460.0

# system -> (detector its front end tracks, where the default lives, sigma_px(fx_px, level (n,)) -> (n,))
SYSTEM_DEFAULTS: dict[str, tuple[str, str, Callable[[float, np.ndarray], np.ndarray]]] = {
    "orbslam3": ("orb", "sigma = 1.2^level px (ORBextractor.cc mvLevelSigma2)",
                 lambda fx, level: ORB_SCALE_FACTOR ** np.asarray(level, float)),
    "vins": ("klt", "sqrt_info = FOCAL_LENGTH / 1.5: 1.5 px at f = 460 px, 1.5 f / 460 px here",
             lambda fx, level: np.full(np.shape(level), 1.5 * fx / FOCAL_LENGTH_VINS)),
    "openvins": ("klt", "up_msckf_sigma_px = up_slam_sigma_px = 1 px", lambda fx, level: np.full(np.shape(level), 1.0)),
    "basalt": ("klt", "vio_obs_std_dev = 0.5 px", lambda fx, level: np.full(np.shape(level), 0.5)),
    "kimera": ("klt", "smartNoiseSigma = 3 px", lambda fx, level: np.full(np.shape(level), 3.0)),
}


@dataclass
class MeasuredNoise:
    """A detector_noise section as lookup tables: sigma[level index, band] per detector."""

    section: dict[str, Any]

    def __post_init__(self) -> None:
        self.model = DetectorNoise.from_dict(self.section)
        self.edges = np.asarray(self.section["band_edges_m"], float)

    def band(self, range_m: np.ndarray) -> np.ndarray:
        """The band of each range: [lo, hi) bands, the outer ones holding what lies beyond."""
        return np.clip(np.searchsorted(self.edges, np.asarray(range_m, float), side="right") - 1,
                       0, len(self.edges) - 2)

    def levels(self, detector: str) -> list[int]:
        entry = self.section["detectors"][detector]
        return [int(r["level"]) for r in entry.get("levels", []) if r.get("sigma_px") is not None]

    def sigma_px(self, detector: str, range_m: np.ndarray, level: np.ndarray | None = None) -> np.ndarray:
        """sigma per observation, as DetectorNoise.sigma_px evaluates it (at each band's middle)."""
        mids = 0.5 * (self.edges[:-1] + self.edges[1:])
        b = self.band(range_m)
        if level is None or detector != "orb":
            table = np.array([self.model.sigma_px(detector, m) for m in mids])
            sigma: np.ndarray = table[b]
            return sigma
        levels = self.levels(detector)
        table = np.array([[self.model.sigma_px(detector, m, lv) for m in mids] for lv in levels])
        sigma_of_level: np.ndarray = table[np.searchsorted(levels, np.asarray(level)), b]
        return sigma_of_level

    def draw_levels(self, detector: str, range_m: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """ORB: each observation's pyramid level, drawn with the frequencies the levels were
        measured with in its range band; other detectors: level 0."""
        n = len(np.atleast_1d(range_m))
        if detector != "orb":
            return np.zeros(n, int)
        levels = self.levels(detector)
        cells = self.section["detectors"][detector].get("level_bands", {})
        counts = np.array([[(c or {}).get("n", 0) for c in cells.get(str(lv), [])] for lv in levels], float)
        b = self.band(range_m)
        out = np.empty(n, int)
        for band in np.unique(b):
            p = counts[:, band] if counts.size else np.ones(len(levels))
            p = p / p.sum() if p.sum() > 0 else np.full(len(levels), 1 / len(levels))
            sel = b == band
            out[sel] = rng.choice(levels, size=int(sel.sum()), p=p)
        return out

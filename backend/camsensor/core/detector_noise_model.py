"""The noise of the features a SLAM front end tracks, as a model-file section of its own.

The section ("detector_noise" in the sensor-model document, written by detector_noise.py,
described by sensor_model_schema.py) holds, per detector (orb, fast, klt, sift), the measured
pixel error of its keypoints against the board's exactly known points: overall, per range band,
per ORB pyramid level, and per (level, band) cell. `DetectorNoise.sigma_px` evaluates it the
way the schema's `evaluation` text says, so a filter can ask for R(detector, range, level).

No numpy, no OpenCV: the exports, the web process and `load_model` read it cheaply.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

__all__ = [
    "DETECTORS", "DetectorNoise", "EVALUATION", "GATE_NOTE", "MIN_CELL_KEYPOINTS", "ORB_LEVELS", "ORB_SCALE_FACTOR",
    "parse_detectors", "sigma_text", "summary_table",
]

DETECTORS = ("orb", "fast", "klt", "sift")
ORB_SCALE_FACTOR = 1.2       # ORB-SLAM3's ORBextractor.scaleFactor (its EuRoC settings), OpenCV's ORB default
ORB_LEVELS = 8               # ORBextractor.nLevels
MIN_CELL_KEYPOINTS = 20      # a (level, band) cell with fewer keypoints falls back to its level's sigma

EVALUATION = ("sigma_px(detector, range_m, level): take the band whose range_m [lo, hi) holds range_m "
              "(below the first band: the first; beyond the last: the last); for orb with a level, the "
              "level_bands cell of that level and band when it has at least min_cell_keypoints keypoints, "
              "else the level's sigma_px; without a level, the band's sigma_px. R_px2 = [[sigma_px^2, 0], "
              "[0, sigma_px^2]]; sigma_px is the spread about the mean offset mean_px, which a user may "
              "subtract (ORB's level offset) or add in quadrature (rms_px)")


def parse_detectors(text: str | Iterable[object] | None) -> tuple[str, ...]:
    """"orb,klt" (or a list) -> ("orb", "klt") in DETECTORS order; ValueError naming a bad one."""
    items = text.split(",") if isinstance(text, str) else list(text or ())
    names = [str(s).strip().lower() for s in items if str(s).strip()]
    bad = [n for n in names if n not in DETECTORS]
    if bad:
        raise ValueError(f"unknown detector {bad[0]!r}: use one or more of {', '.join(DETECTORS)} (comma-separated)")
    return tuple(d for d in DETECTORS if d in names)


@dataclass(frozen=True)
class DetectorNoise:
    """A loaded detector_noise section (see the module docstring)."""

    section: dict[str, Any]

    @classmethod
    def from_dict(cls, section: dict[str, Any]) -> DetectorNoise:
        if not isinstance(section, dict) or not isinstance(section.get("detectors"), dict):
            raise ValueError("detector_noise must be an object with a 'detectors' object")
        return cls(section)

    @property
    def detectors(self) -> tuple[str, ...]:
        return tuple(d for d, v in self.section["detectors"].items() if v.get("bands"))

    def _entry(self, detector: str) -> dict[str, Any]:
        entry: dict[str, Any] = self.section["detectors"].get(detector)
        if not entry or not entry.get("bands"):
            raise ValueError(f"detector {detector!r} was not measured in this model (measured: "
                             f"{', '.join(self.detectors) or 'none'})")
        return entry

    def sigma_px(self, detector: str, range_m: float, level: int | None = None) -> float:
        """Per-axis sigma (px) of `detector`'s keypoints at `range_m` (m), for ORB optionally at a
        pyramid `level` (0 = full resolution); see EVALUATION."""
        entry = self._entry(detector)
        r = float(range_m)
        if not math.isfinite(r):
            raise ValueError("range_m must be a finite number of metres")
        bands = entry["bands"]
        b = next((i for i, band in enumerate(bands) if band["range_m"][0] <= r < band["range_m"][1]),
                 0 if r < bands[0]["range_m"][0] else len(bands) - 1)
        if level is None:
            return float(bands[b]["sigma_px"] if bands[b]["sigma_px"] is not None else entry["sigma_px"])
        rows = {int(row["level"]): row for row in entry.get("levels", [])}
        if int(level) not in rows or rows[int(level)]["sigma_px"] is None:
            raise ValueError(f"level {level} of {detector} was not measured (levels: {', '.join(map(str, sorted(rows)))})")
        cell = (entry.get("level_bands") or {}).get(str(int(level)), [None] * len(bands))[b]
        min_n = int(self.section.get("min_cell_keypoints", MIN_CELL_KEYPOINTS))
        if cell and cell.get("sigma_px") is not None and cell.get("n", 0) >= min_n:
            return float(cell["sigma_px"])
        return float(rows[int(level)]["sigma_px"])

    def R_px2(self, detector: str, range_m: float, level: int | None = None) -> list[list[float]]:
        s = self.sigma_px(detector, range_m, level)
        return [[s * s, 0.0], [0.0, s * s]]


def summary_table(section: dict[str, Any]) -> tuple[list[str], list[list[str]]]:
    """(header, rows) of the section as text: per-axis sigma (px) per range band, the
    checkerboard corners first (for comparison), then each detector; for the CLI and the report."""
    edges = section.get("band_edges_m") or []
    header = ["feature"] + [f"{edges[b]:.2f}-{edges[b + 1]:.2f} m" for b in range(len(edges) - 1)] + ["all", "n"]
    rows = []
    corners = section.get("corner_sigma_px")
    if corners:
        rows.append(["checkerboard corners", *(sigma_text({"sigma_px": s}) for s in corners), "", ""])
    for name, entry in section.get("detectors", {}).items():
        rows.append([name.upper(), *(sigma_text(b) for b in entry.get("bands", [])), sigma_text(entry),
                     str(entry.get("n", 0))])
    return header, rows


def sigma_text(row: dict[str, Any]) -> str:
    """A row's sigma_px as text; ">=" when the association gate limits it (a lower bound)."""
    value = row.get("sigma_px")
    if value is None:
        return "-"
    return (">=" if row.get("gate_limited") else "") + f"{value:.3f}"


GATE_NOTE = (">= : the errors reach the association gate (3 robust sigmas beyond it), so the value is a "
             "lower bound: the board's features are too close together at that scale")

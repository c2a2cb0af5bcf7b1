"""Checks that catch a rig's usual hand-off traps, each a finding with its numbers and, when it
matters, a warning a user can act on:

- the measured baseline against a datasheet's (`expected_baseline_mm`), in mm and in standard
  deviations; a datasheet value that looks like metres or inches where mm are asked;
- a baseline so short or so long that a unit is likely wrong (the board's square size in metres
  where mm are asked scales every length by 1/1000), or zero (two folders of the same camera);
- the direction: which side of camera 0 each camera sits on, and whether that fits names like
  left/right (a swapped pair gives ROS a positive P[0, 3] and ORB-SLAM3 a T_c1_c2 the wrong way);
- rectification quality: the disparity across the epipolar lines of the board corners after
  rectification, px, against what the corners' own noise explains.
"""

from __future__ import annotations

import math
import re
from typing import Any

__all__ = [
    "check_baseline_units", "check_direction", "check_expected_baseline", "check_rectification", "side_of",
]

MIN_BASELINE_M = 0.002      # two lenses closer than 2 mm: the same camera twice, or a unit slip
MAX_BASELINE_M = 20.0       # a rig wider than 20 m calibrated with one board: a unit slip
SIGNIFICANT_SIGMAS = 3.0    # a datasheet difference beyond 3 std is real
RECTIFICATION_FACTOR = 3.0  # across-epipolar RMS above 3x what the corner noise gives: the extrinsics are off

_LEFT = ("left", "l", "links", "gauche", "izq", "izquierda")
_RIGHT = ("right", "r", "rechts", "droite", "der", "derecha")


def check_expected_baseline(baseline: dict[str, Any], expected_mm: float | None) -> tuple[dict[str, Any] | None, list[str]]:
    """(finding, warnings) for a datasheet baseline in mm against the measured one."""
    if expected_mm is None:
        return None, []
    if not (isinstance(expected_mm, (int, float)) and math.isfinite(expected_mm) and expected_mm > 0):
        raise ValueError(f"the expected baseline must be a positive number of millimetres, got {expected_mm!r}")
    measured_mm = 1e3 * baseline["baseline_m"]
    std_mm = 1e3 * baseline["baseline_std_m"]
    diff_mm = measured_mm - expected_mm
    sigmas = abs(diff_mm) / std_mm if std_mm > 0 else math.inf
    finding = {"pair": baseline["pair"], "expected_mm": float(expected_mm), "measured_mm": measured_mm,
               "std_mm": std_mm, "difference_mm": diff_mm, "difference_sigmas": sigmas,
               "difference_percent": 100.0 * diff_mm / expected_mm}
    warnings = []
    pair = " - ".join(baseline["pair"])
    for factor, unit in ((1000.0, "metres"), (25.4, "inches"), (10.0, "centimetres")):
        if abs(expected_mm * factor - measured_mm) < 0.1 * measured_mm and abs(diff_mm) > 0.5 * measured_mm:
            warnings.append(f"expected baseline {expected_mm:g} mm looks like {unit} ({expected_mm * factor:.4g} mm is "
                            f"close to the measured {measured_mm:.2f} mm): give it in millimetres")
            finding["unit_hint"] = unit
            return finding, warnings
    if sigmas > SIGNIFICANT_SIGMAS:
        cause = (" A wrong board square size scales every length: check --board's square size (mm)."
                 if abs(finding["difference_percent"]) > 5 else "")
        warnings.append(f"baseline {pair}: measured {measured_mm:.2f} +- {std_mm:.2f} mm, the datasheet says "
                        f"{expected_mm:g} mm: {diff_mm:+.2f} mm ({sigmas:.0f} sigma, {finding['difference_percent']:+.1f}%); "
                        f"use the measured one, or find why they differ.{cause}")
    return finding, warnings


def check_baseline_units(baseline: dict[str, Any], square_m: float) -> list[str]:
    """Warnings for a zero, tiny or huge baseline (a unit slip or the same camera twice)."""
    b = baseline["baseline_m"]
    pair = " - ".join(baseline["pair"])
    if b < MIN_BASELINE_M:
        hint = (" The board's square size looks like metres: --board takes it in mm (25, not 0.025)."
                if square_m < 1e-3 else " Are both folders the same camera's images?")
        return [f"baseline {pair} is {b * 1e3:.3g} mm: stereo needs the cameras apart (ROS stereo nodes and "
                f"ORB-SLAM3 break on a zero baseline).{hint}"]
    if b > MAX_BASELINE_M:
        return [f"baseline {pair} is {b:.3g} m: check the board's square size (mm) in --board"]
    return []


def side_of(baseline: dict[str, Any]) -> str:
    """Where the camera sits relative to camera 0, by its centre in camera 0's frame."""
    x, y, z = baseline["centre_in_reference_m"]
    axis = max(range(3), key=lambda k: abs((x, y, z)[k]))
    return [("right" if x > 0 else "left"), ("below" if y > 0 else "above"), ("in front" if z > 0 else "behind")][axis]


def check_direction(baseline: dict[str, Any], names: tuple[str, str]) -> tuple[dict[str, Any], list[str]]:
    """(finding, warnings): the side camera b is on, and a warning when names say the opposite."""
    side = side_of(baseline)
    finding = {"pair": baseline["pair"], "side": side, "centre_m": baseline["centre_in_reference_m"]}

    def says(name: str, words: tuple[str, ...]) -> bool:
        return any(token in words for token in re.split(r"[^a-z]+", name.lower()))

    a, b = names
    warnings = []
    if side == "left" and (says(a, _LEFT) or says(b, _RIGHT)):
        warnings.append(f"{b} is to the LEFT of {a} (its centre at x = {1e3 * baseline['centre_in_reference_m'][0]:+.1f} mm "
                        f"in {a}'s frame) although the names say left/right: the folders look swapped. For a "
                        "left/right pair give the left camera first (cam0): ROS stereo nodes need the right camera's "
                        "P[0,3] = -fx*B negative, and ORB-SLAM3's T_c1_c2 maps camera 2 into camera 1")
    elif side == "left":
        warnings.append(f"{b} is to the left of {a}: ROS and ORB-SLAM3 expect camera 0 on the left; the ROS export "
                        "then has a positive P[0,3]. Give the left camera first if it is a horizontal stereo pair")
    return finding, warnings


def check_rectification(summary: dict[str, Any], sigma_across_px: float | None, pair: tuple[str, str]) -> list[str]:
    """A warning when the corners' disparity across the epipolar lines after rectification is more
    than RECTIFICATION_FACTOR times what their own noise gives (sigma_across_px: the predicted RMS)."""
    rms = summary.get("rms_px")
    if rms is None or sigma_across_px is None or not sigma_across_px > 0:
        return []
    if rms > RECTIFICATION_FACTOR * sigma_across_px:
        return [f"{' - '.join(pair)} rectified: the board corners are {rms:.2f} px RMS off their epipolar lines, "
                f"{rms / sigma_across_px:.1f}x what their noise explains ({sigma_across_px:.2f} px): the rig moved "
                "between shots, or images of one frame were not taken at the same instant (check the pairing)"]
    return []

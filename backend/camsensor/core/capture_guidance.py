"""Guided capture: where the next shot should go and when R(range) is known well enough (pure numpy/scipy).

A capture collects shots (detected board views) into range bands. After each kept shot `plan`

1. calibrates the camera from all shots (calibration.calibrate) and takes each shot's per-axis
   RMS of the standardized residuals: that shot's sigma_px;
2. per band: a line sigma(range) is fitted to all shots' sigmas against their distances, and the
   band's sigma is that line at the band's centre plus the mean of its shots' departures from the
   line (shots, not corners, are the independent units: corners of one shot share its pose error
   and its blur; the line takes out the change of sigma across the band, which is not uncertainty).
   Its 95% interval is the Student-t interval of that mean departure with the spread of a shot's
   sigma pooled over the bands, relative to the line (a shot's sigma scatters by the same share at
   every range: it is set by the shot's corner count, ~7% for 54 corners), so four shots in a band
   are judged with the degrees of freedom of every band's shots rather than three;
   `half_width_rel` = half-width / sigma;
3. the held-out check: each band's shots split in two halves (alternating); R (2x2) estimated
   from one half predicts the 95% ellipses of the other's residuals and the other way round;
   `coverage` is the share of corners inside (0.95 when R is right);
4. the next shot: the band whose interval is widest relative to the target (fewest shots first
   while a band has fewer than MIN_SHOTS_PER_BAND): a shot elsewhere leaves that interval as it is,
   one there shrinks it by sqrt(n / (n + 1)) and more as the pooled spread firms up. Within the
   band, the distance whose shot most shrinks the uncertainty of the sigma(range) line over all the
   bands (its predicted variance from the shots' distances, each shot's sigma scattering by the
   pooled share of the line: `line_uncertainty`), kept 30% of the band inside its edges so a
   shot held a little off still lands in it; once every band is within the target (the held-out
   check still failing), the band and distance that most shrink that uncertainty. Then the imager
   cell of that band with the fewest corners and the tilt direction it lacks (spread over the imager
   and in tilt constrain the intrinsics, hence the projection uncertainty in the working region);
5. stop: every band's half_width_rel <= target (default 10%) and the coverage within 0.93-0.97.

Shots here are plain data: corners, ids and the measured geometry from `view_geometry`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
import numpy.typing as npt
from scipy import stats

from .board import BoardSpec
from .coverage import board_pose, camera_matrix, homography, mean_corner_range_m

if TYPE_CHECKING:
    from .calibration import CalibrationResult

__all__ = [
    "Line", "MIN_SHOTS_PER_BAND", "Shot", "TARGET_HALF_WIDTH", "band_of", "cell_of", "check_bands",
    "guess_camera_matrix", "held_out_coverage", "keep_reason", "line_uncertainty", "next_pose", "plan",
    "pooled_spread", "shot_sigmas", "sigma_interval", "still", "suggested_bands", "trend", "view_geometry",
]

# sigma(range) px at the ranges (m) given, `trend`'s line
Line = Callable[[npt.ArrayLike], np.ndarray]

TARGET_HALF_WIDTH = 0.10        # the stop rule's relative half-width of every band's sigma interval
COVERAGE_OK = (0.93, 0.97)      # the held-out coverage of the predicted 95% ellipses must fall here
MIN_SHOTS_PER_BAND = 4          # two per half for the held-out check
STILL_PX = 1.5                  # consecutive detections agree within this (max corner move, px at 640 wide)
TILT_DEG = 30.0                 # the tilt a prompt asks for
TILTED_DEG = 15.0               # a shot counts as tilted that way beyond this
CELLS = 3                       # the imager is cut into CELLS x CELLS cells for "cover the top-left corner"
CHI2_95_2DOF = float(stats.chi2.ppf(0.95, 2))
CELL_NAMES = (("top-left corner", "top edge", "top-right corner"),
              ("left edge", "centre", "right edge"),
              ("bottom-left corner", "bottom edge", "bottom-right corner"))
TILT_WORDS = {"left": "tilt the board {deg:.0f} deg to the left (left edge away from you)",
              "right": "tilt the board {deg:.0f} deg to the right (right edge away from you)",
              "up": "tilt the board {deg:.0f} deg back (top edge away from you)",
              "down": "tilt the board {deg:.0f} deg forward (bottom edge away from you)"}


@dataclass
class Shot:
    """One kept view: corners (N, 2) px, board ids (N,), and `view_geometry`'s numbers."""
    corners_px: np.ndarray
    ids: np.ndarray
    distance_m: float
    tilt_x_deg: float      # about the image's horizontal axis: + = the board's bottom edge farther away
    tilt_y_deg: float      # about the vertical axis: + = the board's left edge farther away
    name: str = ""


def suggested_bands(lo_m: float = 0.6, hi_m: float = 1.5, n: int = 3) -> list[tuple[float, float]]:
    """n equal bands over [lo_m, hi_m] (the demo's 60-90-120-150 cm by default)."""
    if not (0 < lo_m < hi_m) or n < 1:
        raise ValueError(f"bands need 0 < lo < hi metres and n >= 1, got {lo_m}, {hi_m}, {n}")
    edges = np.linspace(lo_m, hi_m, n + 1)
    return [(float(a), float(b)) for a, b in zip(edges[:-1], edges[1:])]


def check_bands(bands: Iterable[Sequence[float]]) -> list[tuple[float, float]]:
    out = sorted((float(lo), float(hi)) for lo, hi in bands)
    if not out:
        raise ValueError("give at least one range band")
    for lo, hi in out:
        if not (0.05 <= lo < hi <= 100):
            raise ValueError(f"range band {lo:g}-{hi:g} m: need 0.05 <= lo < hi <= 100 metres")
    for (_, hi), (lo, _) in zip(out[:-1], out[1:]):
        if lo < hi - 1e-9:
            raise ValueError(f"range bands overlap at {lo:g}-{hi:g} m")
    return out


def band_of(distance_m: float | None, bands: Sequence[tuple[float, float]]) -> int | None:
    """The index of the band holding distance_m, or None."""
    if distance_m is None:
        return None
    for i, (lo, hi) in enumerate(bands):
        if lo <= distance_m < hi:
            return i
    return None


def view_geometry(corners_px: npt.ArrayLike, ids: npt.ArrayLike, board: BoardSpec,
                  K: np.ndarray) -> dict[str, Any] | None:
    """The board's distance (mean camera-corner range, m), tilts (deg) and pose from its homography
    and a pinhole K (distortion ignored: a few percent), or None with fewer than 4 corners."""
    corners = np.asarray(corners_px, float).reshape(-1, 2)
    ids = np.asarray(ids, int).reshape(-1)
    pts = board.object_points_m(ids)
    H = homography(pts[:, :2], corners)
    if H is None:
        return None
    T = board_pose(H, K)
    normal = T[:3, 2]   # the board's +z (away from the camera when it faces it)
    return {"distance_m": mean_corner_range_m(T, pts),
            "tilt_x_deg": math.degrees(math.atan2(-normal[1], normal[2])),
            "tilt_y_deg": math.degrees(math.atan2(normal[0], normal[2])),
            "T_cam_board": T}


def guess_camera_matrix(image_size_px: Sequence[int], hfov_deg: float = 60.0) -> np.ndarray:
    """A pinhole K for a camera of horizontal field of view hfov_deg (a webcam's is 55-70 deg),
    used for distances before any calibration exists."""
    w, h = image_size_px
    f = (w / 2) / math.tan(math.radians(hfov_deg) / 2)
    return camera_matrix(f, f, (w - 1) / 2, (h - 1) / 2)


def still(prev_corners: npt.ArrayLike | None, corners: npt.ArrayLike | None, tol_px: float = STILL_PX) -> bool:
    """Two consecutive detections of the same corners agree within tol_px (the board is held still)."""
    if prev_corners is None or corners is None:
        return False
    a, b = np.asarray(prev_corners, float).reshape(-1, 2), np.asarray(corners, float).reshape(-1, 2)
    return a.shape == b.shape and len(a) > 0 and float(np.max(np.linalg.norm(a - b, axis=1))) <= tol_px


SAME_SHOT_SHARE = 0.04          # a view within this share of the image width of a kept shot (mean corner move) ...
SAME_TILT_DEG = 8.0             # ... and within this tilt of it adds nothing new


def keep_reason(shot: Shot, kept: list[Shot], bands: Sequence[tuple[float, float]], rows: list[dict[str, Any]] | None,
                image_width_px: float) -> str | None:
    """None when a still, sharp view adds information and is kept; else why not. It must lie in a
    band, a band whose interval is not yet within the target (unless every band's is: then the
    held-out check wants more shots anywhere), and not repeat a kept shot of that band (the same
    corners within SAME_SHOT_SHARE of the width and the same tilts within SAME_TILT_DEG). The
    capture page applies the same rule (frontend/js/views/capture.js, shouldKeep)."""
    b = band_of(shot.distance_m, bands)
    if b is None:
        return "outside every range band"
    if rows and rows[b]["done"] and not all(r["done"] for r in rows):
        return f"{rows[b]['label']} is known already"
    for k in kept:
        if (band_of(k.distance_m, bands) == b and len(k.corners_px) == len(shot.corners_px)
                and float(np.mean(np.linalg.norm(np.asarray(k.corners_px) - shot.corners_px, axis=1)))
                < SAME_SHOT_SHARE * image_width_px
                and abs(k.tilt_x_deg - shot.tilt_x_deg) < SAME_TILT_DEG and abs(k.tilt_y_deg - shot.tilt_y_deg) < SAME_TILT_DEG):
            return "the same view as a kept shot"
    return None


def cell_of(point_px: Sequence[float] | np.ndarray, image_size_px: Sequence[int]) -> tuple[int, int]:
    w, h = image_size_px
    return (min(CELLS - 1, max(0, int(point_px[1] / h * CELLS))), min(CELLS - 1, max(0, int(point_px[0] / w * CELLS))))


def _cell_counts(shots: list[Shot], image_size_px: Sequence[int]) -> np.ndarray:
    counts = np.zeros((CELLS, CELLS), int)
    for s in shots:
        for p in s.corners_px:
            counts[cell_of(p, image_size_px)] += 1
    return counts


def _tilts(shots: list[Shot]) -> dict[str, int]:
    return {"left": sum(s.tilt_y_deg > TILTED_DEG for s in shots), "right": sum(s.tilt_y_deg < -TILTED_DEG for s in shots),
            "up": sum(s.tilt_x_deg < -TILTED_DEG for s in shots), "down": sum(s.tilt_x_deg > TILTED_DEG for s in shots)}


def shot_sigmas(shots: list[Shot], board: BoardSpec, image_size_px: Sequence[int], model: str = "opencv5"
                ) -> tuple[np.ndarray, list[np.ndarray], CalibrationResult] | tuple[None, None, None]:
    """(per-shot sigma_px (S,), standardized residuals per shot [(N_s, 2)], calibration) from one
    calibration of all shots; (None, None, None) when it cannot be calibrated yet."""
    from .calibration import View, calibrate

    if len(shots) < 3:
        return None, None, None
    views = [View(s.name or f"shot{i}", board.object_points_m(s.ids), np.asarray(s.corners_px, float), s.ids)
             for i, s in enumerate(shots)]
    try:
        cal = calibrate(views, tuple(image_size_px), model=model)
    except (ValueError, np.linalg.LinAlgError):
        return None, None, None
    assert cal.jacobians is not None and cal.corners_per_view is not None   # calibrate keeps both
    r, _, _ = cal.jacobians
    h = cal.leverage if cal.leverage is not None else np.zeros_like(r)
    z = r / np.sqrt(np.clip(1.0 - h, 1e-6, None))
    ends = np.cumsum(cal.corners_per_view)
    parts = np.split(z, ends[:-1])
    sigmas = np.array([math.sqrt(float(np.mean(p ** 2))) for p in parts])
    return sigmas, parts, cal


def trend(sigmas: np.ndarray, distances_m: np.ndarray) -> Line:
    """sigma(range) as a least-squares line through the shots (a constant while the distances do not spread)."""
    if len(sigmas) >= 3 and np.ptp(distances_m) > 0.05:
        a, b = np.polyfit(distances_m, sigmas, 1)
        return lambda r: a * np.asarray(r, float) + b
    mean = float(np.mean(sigmas)) if len(sigmas) else 0.0
    return lambda r: np.full_like(np.asarray(r, float), mean)


def pooled_spread(relative_departures: list[np.ndarray]) -> tuple[float | None, int]:
    """(sd, degrees of freedom) of a shot's relative departure from the trend, pooled over the bands:
    each band's departures about their own mean (a band's offset from the line is its sigma's
    estimate, not scatter). (None, 0) while no band has two shots."""
    groups = [np.asarray(g, float) for g in relative_departures if len(g) >= 2]
    dof = sum(len(g) - 1 for g in groups)
    if dof == 0:
        return None, 0
    return math.sqrt(sum(float(np.sum((g - g.mean()) ** 2)) for g in groups) / dof), dof


def sigma_interval(departures: np.ndarray, at_centre_px: float, spread_rel: float | None = None,
                   dof: int = 0) -> dict[str, Any]:
    """The band's sigma (the trend at its centre plus its shots' mean departure from the trend) with its
    95% Student-t half-width (absolute and relative to that sigma): from the pooled relative spread
    and its dof when given, else from the band's own departures."""
    n = len(departures)
    if n == 0:
        return {"n": 0, "sigma_px": None, "half_width_px": None, "half_width_rel": None}
    sigma = float(at_centre_px + np.mean(departures))
    if n < 2:
        return {"n": n, "sigma_px": sigma, "half_width_px": None, "half_width_rel": None}
    if spread_rel is not None and dof >= 1:
        hw = float(stats.t.ppf(0.975, dof) * spread_rel * abs(sigma) / math.sqrt(n))
    else:
        hw = float(stats.t.ppf(0.975, n - 1) * np.std(departures, ddof=1) / math.sqrt(n))
    return {"n": n, "sigma_px": sigma, "half_width_px": hw, "half_width_rel": hw / sigma if sigma > 0 else None}


def line_uncertainty(distances_m: npt.ArrayLike, line: Line, spread_rel: float, span_m: tuple[float, float]) -> float:
    """RMS over span_m of the predicted relative sd of the least-squares line sigma(range) fitted to
    shots at distances_m, each shot's sigma scattering by spread_rel of the line there (inf while
    the distances cannot fix a line)."""
    r = np.asarray(distances_m, float)
    if len(r) < 2 or np.ptp(r) < 1e-6:
        return math.inf
    X = np.c_[r, np.ones_like(r)]
    A = np.linalg.inv(X.T @ X)
    scatter = (spread_rel * np.clip(line(r), 1e-9, None)) ** 2
    cov = A @ (X.T * scatter) @ X @ A
    grid = np.linspace(span_m[0], span_m[1], 25)
    G = np.c_[grid, np.ones_like(grid)]
    var = np.einsum("ni,ij,nj->n", G, cov, G)
    return float(np.sqrt(np.mean(var / np.clip(line(grid), 1e-9, None) ** 2)))


def held_out_coverage(residuals: list[np.ndarray], corner_ranges_m: list[np.ndarray], sigmas: np.ndarray,
                      distances_m: np.ndarray, member: list[int | None], n_bands: int) -> dict[str, Any]:
    """Share of corners inside the 95% ellipse that R(range) fitted to the other half of the shots
    predicts at the corner's range. Halves alternate by shot within each band; R(range) =
    sigma(range)^2 C with sigma(range) the half's trend line and C the 2x2 shape of its residuals
    over that line. None until every band has MIN_SHOTS_PER_BAND shots."""
    by_band = [[i for i, m in enumerate(member) if m == b] for b in range(n_bands)]
    if any(len(idx) < MIN_SHOTS_PER_BAND for idx in by_band):
        return {"coverage": None, "n_corners": 0}
    halves = [[i for idx in by_band for i in idx[k::2]] for k in (0, 1)]
    inside = total = 0
    for fit, test in ((halves[0], halves[1]), (halves[1], halves[0])):
        line = trend(sigmas[fit], distances_m[fit])
        z = np.concatenate([residuals[i] / line(corner_ranges_m[i])[:, None] for i in fit])
        C = z.T @ z / len(z)
        for i in test:
            R_inv = np.linalg.inv(C)
            d2 = np.einsum("ni,ij,nj->n", residuals[i], R_inv, residuals[i]) / line(corner_ranges_m[i]) ** 2
            inside += int(np.sum(d2 <= CHI2_95_2DOF))
            total += len(d2)
    return {"coverage": inside / total if total else None, "n_corners": total}


def _distance_words(band: tuple[float, float], aim_m: float, distance_m: float | None) -> tuple[str, str | None]:
    lo, hi = band
    text = f"move to {lo:.2g}-{hi:.2g} m (about {aim_m:.2f} m)"
    if distance_m is None:
        return text, None
    if distance_m < lo:
        return f"{text} (step back {lo - distance_m + 0.05 * (hi - lo):.2f} m)", "back"
    if distance_m >= hi:
        return f"{text} (come {distance_m - hi + 0.05 * (hi - lo):.2f} m closer)", "closer"
    return f"stay at {lo:.2g}-{hi:.2g} m (about {aim_m:.2f} m)", None


def plan(shots: list[Shot], bands: Iterable[Sequence[float]], board: BoardSpec, image_size_px: Sequence[int], *,
         target: float = TARGET_HALF_WIDTH, model: str = "opencv5",
         distance_now_m: float | None = None) -> dict[str, Any]:
    """Per band: shots, imager occupancy, tilt spread and its sigma interval; the held-out coverage;
    the next pose (band, imager cell, tilt) with the reason; and whether the stop rule holds.
    See the module doc for the method."""
    bands_m = check_bands(bands)
    member = [band_of(s.distance_m, bands_m) for s in shots]
    sigmas, parts, cal = shot_sigmas(shots, board, image_size_px, model)
    distances = np.array([s.distance_m for s in shots])
    line = trend(sigmas, distances) if sigmas is not None else None
    members = [[i for i, m in enumerate(member) if m == b] for b in range(len(bands_m))]
    spread_rel, dof = (pooled_spread([(sigmas[idx] - line(distances[idx])) / np.clip(line(distances[idx]), 1e-9, None)
                                      for idx in members]) if sigmas is not None and line is not None else (None, 0))
    rows = []
    for b, band in enumerate(bands_m):
        idx = members[b]
        in_band = [shots[i] for i in idx]
        counts = _cell_counts(in_band, image_size_px)
        tilt_y = [s.tilt_y_deg for s in in_band]
        tilt_x = [s.tilt_x_deg for s in in_band]
        interval: dict[str, Any] = (
            sigma_interval(sigmas[idx] - line(distances[idx]), float(line(sum(band) / 2)), spread_rel, dof)
            if sigmas is not None and line is not None
            else {"sigma_px": None, "half_width_px": None, "half_width_rel": None})
        interval["n"] = len(idx)
        rows.append({"lo_m": band[0], "hi_m": band[1], "label": f"{band[0] * 100:g}-{band[1] * 100:g}cm",
                     "shots": len(idx), "occupancy": float(np.mean(counts > 0)), "cells": counts.tolist(),
                     "tilt_spread_deg": float(max(np.ptp(tilt_y), np.ptp(tilt_x))) if in_band else 0.0,
                     "tilts": _tilts(in_band), "distances_m": [s.distance_m for s in in_band], **interval,
                     "done": (len(idx) >= MIN_SHOTS_PER_BAND and interval["half_width_rel"] is not None
                              and interval["half_width_rel"] <= target)})
    held: dict[str, Any] = {"coverage": None, "n_corners": 0}
    if parts is not None:
        assert cal is not None and sigmas is not None   # shot_sigmas gives all three or none
        ranges = [np.linalg.norm(board.object_points_m(s.ids) @ T[:3, :3].T + T[:3, 3], axis=1)
                  for s, T in zip(shots, cal.T_cam_board)]
        held = held_out_coverage(parts, ranges, sigmas, distances, member, len(bands_m))
    coverage_ok = held["coverage"] is not None and COVERAGE_OK[0] <= held["coverage"] <= COVERAGE_OK[1]
    stop = all(r["done"] for r in rows) and coverage_ok
    spread = {"spread_rel": spread_rel, "dof": dof}
    return {"bands": rows, "held_out": {**held, "ok": coverage_ok, "range": list(COVERAGE_OK)},
            "target_half_width": target, "stop": stop, "n_shots": len(shots),
            "outside_bands": sum(m is None for m in member), "shot_spread": spread,
            "camera": None if cal is None else {**cal.camera.to_dict(), "rms_px": cal.rms_px},
            "next": None if stop else next_pose(rows, image_size_px, target, distance_now_m, held,
                                                distances_m=distances, line=line, spread_rel=spread_rel)}


def _need(row: dict[str, Any], target: float) -> float:
    """How far a band is from done: its interval over the target, infinite while it cannot be computed."""
    if row["shots"] < MIN_SHOTS_PER_BAND or row["half_width_rel"] is None:
        return math.inf
    return float(row["half_width_rel"] / target)


AIM_INSIDE = 0.3                # the aimed distance stays this share of the band's width inside its edges
SPREAD_GUESS = 0.07             # a shot's relative sigma scatter before the shots measure it (54 corners)


def _aim(row: dict[str, Any], distances_m: np.ndarray, line: Line | None, spread_rel: float | None,
         span_m: tuple[float, float]) -> tuple[float, float]:
    """(distance, the line's relative uncertainty with a shot there): of candidate distances across
    the band (AIM_INSIDE from its edges), the one whose shot most shrinks `line_uncertainty`."""
    lo, hi = row["lo_m"], row["hi_m"]
    # a shot held a few cm off lands in no band past the span's ends, and in a band that may be known
    # already past an edge between two (the keep rule refuses both): the same margin at every edge
    candidates = np.linspace(lo + AIM_INSIDE * (hi - lo), hi - AIM_INSIDE * (hi - lo), 7)
    line = line or (lambda r: np.ones_like(np.asarray(r, float)))
    spread = spread_rel or SPREAD_GUESS
    scores = [line_uncertainty(np.append(distances_m, c), line, spread, span_m) for c in candidates]
    k = int(np.argmin(scores))
    return float(candidates[k]), scores[k]


def next_pose(rows: list[dict[str, Any]], image_size_px: Sequence[int], target: float, distance_now_m: float | None,
              held: dict[str, Any], distances_m: npt.ArrayLike = (), line: Line | None = None,
              spread_rel: float | None = None) -> dict[str, Any]:
    """The prompt for the next shot (the module doc, item 4): the band with the widest interval
    relative to the target (fewest shots first while some band cannot be judged), there the distance
    that most shrinks the sigma(range) line's uncertainty, the emptiest imager cell and the missing
    tilt; with every band within the target, the band and distance that most shrink the line's."""
    needs = [_need(r, target) for r in rows]
    span = (rows[0]["lo_m"], rows[-1]["hi_m"])
    distances_m = np.asarray(distances_m, float)
    if all(n <= 1 for n in needs):   # the held-out check fails: more shots where they fix sigma(range) most
        aims = [_aim(r, distances_m, line, spread_rel, span) for r in rows]
        b = int(np.argmin([a[1] for a in aims]))
        aim_m = aims[b][0]
    else:
        b = max(range(len(rows)), key=lambda i: (needs[i], -rows[i]["shots"]))
        aim_m = _aim(rows[b], distances_m, line, spread_rel, span)[0]
    row = rows[b]
    if math.isinf(needs[b]):
        why = f"{row['label']} has {row['shots']} of the {MIN_SHOTS_PER_BAND} shots its sigma interval needs"
    elif all(n <= 1 for n in needs):
        why = (f"every band's interval is within ±{target:.0%} but the held-out coverage is "
               f"{held['coverage']:.3f} (needs {COVERAGE_OK[0]}-{COVERAGE_OK[1]}): more shots where they fix "
               "sigma(range) most")
    else:
        why = (f"{row['label']} has the widest sigma interval (±{row['half_width_rel']:.0%}, target ±{target:.0%}); "
               "one more shot there shrinks it most")
    why += f"; at {aim_m:.2f} m a shot narrows the sigma(range) line most"
    counts = np.asarray(row["cells"])
    cell = tuple(int(v) for v in np.unravel_index(int(np.argmin(counts)), counts.shape))
    tilt = min(row["tilts"], key=lambda k: (row["tilts"][k], ("left", "right", "up", "down").index(k)))
    distance_text, arrow = _distance_words((row["lo_m"], row["hi_m"]), aim_m, distance_now_m)
    words = [distance_text, TILT_WORDS[tilt].format(deg=TILT_DEG), f"cover the {CELL_NAMES[cell[0]][cell[1]]}"]
    w, h = image_size_px
    return {"band": b, "range_m": [row["lo_m"], row["hi_m"]], "distance_m": aim_m, "cell": list(cell),
            "cell_centre_px": [(cell[1] + 0.5) * w / CELLS, (cell[0] + 0.5) * h / CELLS],
            "tilt": tilt, "tilt_deg": TILT_DEG, "arrow": arrow, "words": words, "why": why}

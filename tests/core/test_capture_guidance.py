"""core/capture_guidance.py against known truth: shots of the demo camera with corner noise of the
demo's known sigma(range) (core.synthetic); the y4m clip encoder against the format's layout."""

from __future__ import annotations

import math

import numpy as np
import pytest

from camsensor.core import capture_guidance as cg
from camsensor.core.synthetic import (DEMO_BOARD, DEMO_SIGMA, default_camera, noisy_corners, project_corners,
                                      random_poses)
from camsensor.core.synthetic_clip import encode_y4m

CAMERA = default_camera("paper")
BANDS = [(0.6, 0.9), (0.9, 1.2), (1.2, 1.5)]


def _shots(n_per_band: int, seed: int = 0, sigma=DEMO_SIGMA) -> list[cg.Shot]:
    rng = np.random.default_rng(seed)
    out = []
    for band in BANDS:
        for T in random_poses(DEMO_BOARD, CAMERA, band, n_per_band, rng):
            exact, ids, pts = project_corners(CAMERA, DEMO_BOARD, T)
            corners = noisy_corners(exact, np.linalg.norm(pts, axis=1), sigma, rng)
            g = cg.view_geometry(corners, ids, DEMO_BOARD, CAMERA.camera_matrix())
            out.append(cg.Shot(corners, ids, g["distance_m"], g["tilt_x_deg"], g["tilt_y_deg"]))
    return out


def test_view_geometry_distance_and_tilt_signs():
    """Oracle: poses built with a known tilt. + tilt_y = the board's left edge farther away; + tilt_x = its
    bottom edge farther away; distance = the mean corner range (within 1%: pinhole K, paper k1 ignored)."""
    import cv2

    centre_b = np.array([4 * 0.02, 2.5 * 0.02, 0.0])
    for axis, key, sign_far in (([0, 1, 0], "tilt_y_deg", "left"), ([1, 0, 0], "tilt_x_deg", "bottom")):
        R = cv2.Rodrigues(np.array(axis, float) * math.radians(25))[0]
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R, np.array([0, 0, 1.0]) - R @ centre_b
        exact, ids, pts = project_corners(CAMERA, DEMO_BOARD, T)
        g = cg.view_geometry(exact, ids, DEMO_BOARD, CAMERA.camera_matrix())
        assert g[key] == pytest.approx(25, abs=1.5)
        z = pts[:, 2].reshape(DEMO_BOARD.rows, DEMO_BOARD.cols)
        far = z[:, 0].mean() > z[:, -1].mean() if sign_far == "left" else z[-1].mean() > z[0].mean()
        assert far, f"+{key} must put the board's {sign_far} edge farther away"
        assert g["distance_m"] == pytest.approx(np.linalg.norm(pts, axis=1).mean(), rel=0.01)


def test_band_intervals_cover_the_known_sigma_and_shrink():
    """Oracle: the demo's sigma(range) at each band's centre lies in the band's 95% interval (checked
    over 6 seeds: at most 2 of the 18 intervals may miss, P(>2 misses | 95%) ~ 0.06); the interval is
    narrower with 4x the shots (by about half: t sd / sqrt(n))."""
    misses, widths = 0, {6: [], 24: []}
    for seed in range(6):
        for n in (6, 24):
            if n == 24 and seed >= 1:
                continue
            plan = cg.plan(_shots(n, seed), BANDS, DEMO_BOARD, CAMERA.image_size_px, model="paper")
            for row in plan["bands"]:
                widths[n].append(row["half_width_rel"])
                if n == 6:
                    truth = float(DEMO_SIGMA.sigma_px((row["lo_m"] + row["hi_m"]) / 2))
                    misses += abs(row["sigma_px"] - truth) > row["half_width_px"]
    assert misses <= 2
    assert np.mean(widths[24]) < 0.65 * np.mean(widths[6])


def test_held_out_coverage_is_95_percent_when_noise_is_gaussian():
    """Oracle: with Gaussian corner noise of a known sigma(range), R(range) from one half predicts the
    other half's 95% ellipses: coverage 0.95 within 0.015 (binomial sd at ~2900 corners ~0.004, plus
    the estimate's own error)."""
    plan = cg.plan(_shots(9, seed=4), BANDS, DEMO_BOARD, CAMERA.image_size_px, model="paper")
    assert plan["held_out"]["coverage"] == pytest.approx(0.95, abs=0.015)


def test_stop_rule_needs_every_band_and_the_held_out_check():
    few = cg.plan(_shots(3), BANDS, DEMO_BOARD, CAMERA.image_size_px, model="paper")
    assert not few["stop"] and few["held_out"]["coverage"] is None
    assert "shots its sigma interval needs" in few["next"]["why"]
    shots = _shots(24, seed=2)
    many = cg.plan(shots, BANDS, DEMO_BOARD, CAMERA.image_size_px, model="paper")
    assert all(r["half_width_rel"] <= 0.10 for r in many["bands"])
    assert many["stop"] is True and many["next"] is None
    # the same shots with a 2% target: not known yet; the widest band is the one prompted
    strict = cg.plan(shots, BANDS, DEMO_BOARD, CAMERA.image_size_px, model="paper", target=0.02)
    widest = max(range(3), key=lambda b: strict["bands"][b]["half_width_rel"])
    assert not strict["stop"] and strict["next"]["band"] == widest


def test_next_pose_asks_for_the_missing_band_tilt_and_cell():
    shots = [s for s in _shots(6, seed=3) if cg.band_of(s.distance_m, BANDS) != 2]
    plan = cg.plan(shots, BANDS, DEMO_BOARD, CAMERA.image_size_px, model="paper", distance_now_m=0.7)
    nxt = plan["next"]
    assert nxt["band"] == 2 and nxt["arrow"] == "back" and nxt["words"][0].startswith("move to 1.2-1.5 m")
    assert 1.2 <= nxt["distance_m"] <= 1.5
    assert nxt["words"][1].startswith("tilt the board 30 deg")
    assert nxt["words"][2].startswith("cover the ")


def test_still_and_bands():
    a = np.zeros((4, 2))
    assert cg.still(a, a + 1.0) and not cg.still(a, a + 2.0) and not cg.still(None, a)
    assert not cg.still(a, np.zeros((3, 2)))
    assert cg.band_of(0.95, BANDS) == 1 and cg.band_of(1.6, BANDS) is None
    with pytest.raises(ValueError, match="overlap"):
        cg.check_bands([(0.6, 1.0), (0.9, 1.2)])
    assert np.allclose(cg.suggested_bands(0.6, 1.5, 3), BANDS)


def test_y4m_layout():
    """Oracle: the YUV4MPEG2 layout: a header line, then per frame 'FRAME\\n', w*h luma bytes and two
    (w/2)*(h/2) chroma planes."""
    f = np.arange(16 * 8, dtype=np.uint8).reshape(8, 16)
    data = encode_y4m([f, f], fps=10)
    header, rest = data.split(b"\n", 1)
    assert header == b"YUV4MPEG2 W16 H8 F10:1 Ip A1:1 C420jpeg"
    frame = 6 + 16 * 8 + 2 * 8 * 4
    assert len(rest) == 2 * frame and rest[:6] == b"FRAME\n" and rest[6:6 + 128] == f.tobytes()
    with pytest.raises(ValueError, match="even"):
        encode_y4m([np.zeros((7, 16), np.uint8)], 10)

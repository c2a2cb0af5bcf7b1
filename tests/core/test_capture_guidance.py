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


def test_pooled_intervals_of_four_shots_cover_the_known_sigma():
    """Oracle: the demo's sigma(range) at each band's centre. With four shots a band, the interval from
    the spread pooled over the bands must still be a 95% interval: of 15 seeds x 3 bands at most 5 miss
    (P(> 5 misses | 95%, 45 intervals) ~ 0.04); and it is narrower than the band-alone interval's
    t(3) would allow (pooled dof 9: t 2.26 instead of 3.18)."""
    misses = 0
    for seed in range(15):
        plan = cg.plan(_shots(4, seed + 100), BANDS, DEMO_BOARD, CAMERA.image_size_px, model="paper")
        assert plan["shot_spread"]["dof"] == 9
        for row in plan["bands"]:
            truth = float(DEMO_SIGMA.sigma_px((row["lo_m"] + row["hi_m"]) / 2))
            misses += abs(row["sigma_px"] - truth) > row["half_width_px"]
    assert misses <= 5
    spread = plan["shot_spread"]["spread_rel"]
    assert 0.03 < spread < 0.15   # a shot's sigma from 54 corners scatters by ~1/sqrt(2 x 108) = 7%


def test_pooled_spread_takes_each_band_about_its_own_mean():
    """Oracle: hand-computed: bands offset from each other add no spread."""
    sd, dof = cg.pooled_spread([np.array([1.0, 3.0]), np.array([10.0, 12.0, 14.0]), np.array([5.0])])
    assert dof == 3 and sd == pytest.approx(math.sqrt((2 + 8) / 3))
    assert cg.pooled_spread([np.array([1.0])]) == (None, 0)


def test_next_distance_is_where_the_sigma_line_is_least_fixed():
    """Oracle: a least-squares line is fixed by the spread of its distances, so with every shot at
    0.6-1.2 m the far band's shot goes to its far side, and the near band's to its near side when
    every shot is at 0.9-1.5 m."""
    near = [s for s in _shots(6, seed=5) if s.distance_m < 1.2]
    nxt = cg.plan(near, BANDS, DEMO_BOARD, CAMERA.image_size_px, model="paper")["next"]
    assert nxt["band"] == 2 and nxt["distance_m"] > 1.35
    assert "narrows the sigma(range) line most" in nxt["why"]


def test_line_uncertainty_of_two_shots():
    """Oracle: a line through two shots at 0 and 1 m, each sigma scattering by s: the prediction at x
    is (1 - x) y0 + x y1, variance s^2 ((1 - x)^2 + x^2), its RMS over 0-1 m sqrt(mean) (grid of 25)."""
    x = np.linspace(0, 1, 25)
    got = cg.line_uncertainty([0.0, 1.0], lambda r: np.ones_like(np.asarray(r, float)), 0.1, (0.0, 1.0))
    assert got == pytest.approx(0.1 * math.sqrt(np.mean((1 - x) ** 2 + x ** 2)), rel=1e-9)
    assert cg.line_uncertainty([0.5, 0.5], lambda r: np.ones_like(r), 0.1, (0.0, 1.0)) == math.inf


def test_keep_rule_keeps_what_adds_information():
    shots = _shots(4, seed=6)
    plan = cg.plan(shots, BANDS, DEMO_BOARD, CAMERA.image_size_px, model="paper")
    w = CAMERA.image_size_px[0]
    first = shots[0]
    assert cg.keep_reason(first, shots, BANDS, plan["bands"], w) == "the same view as a kept shot"
    moved = cg.Shot(first.corners_px + 0.1 * w, first.ids, first.distance_m, first.tilt_x_deg, first.tilt_y_deg)
    assert cg.keep_reason(moved, shots, BANDS, plan["bands"], w) in (None, f"{plan['bands'][0]['label']} is known already")
    outside = cg.Shot(first.corners_px, first.ids, 1.7, 0.0, 0.0)
    assert cg.keep_reason(outside, shots, BANDS, plan["bands"], w) == "outside every range band"
    rows = [dict(r, done=(i == 0)) for i, r in enumerate(plan["bands"])]
    assert cg.keep_reason(moved, shots, BANDS, rows, w) == f"{rows[0]['label']} is known already"
    every = [dict(r, done=True) for r in plan["bands"]]   # the held-out check wants more: any band will do
    assert cg.keep_reason(moved, shots, BANDS, every, w) is None

"""R per observation (core/observation_model.py): the tilt and image-radius terms of sigma.

Oracles: known truth from the synthetic generator. Corner offsets are drawn with
sigma(r, tilt, radius) = sigma_r(r) * (b + a x) of a known law, over tilts of 0-60 degrees and
the whole image, either added to the exact projections or drawn into rendered images that the
detector then finds (its own error on a clean rendering, ~0.01 px, is small beside the offsets):
the fitted multiplier's a and b hold the law's (normalised to mean-square 1 over the corners, as
the fit to range-normalised residuals is) inside their 95% intervals in at least 8 of 10 seeds;
with a purely range-dependent truth both terms stay out in at least 90% of 20 seeds.
"""

import json

import cv2
import numpy as np
import pytest

from camsensor import load_model
from camsensor.core.analysis import AnalysisOptions, ImageInput, SessionInput, run_analysis
from camsensor.core.board import BoardSpec
from camsensor.core.detection import Detection, detect
from camsensor.core.observation_model import multiplier, radius_x, terms_multiplier, tilt_x
from camsensor.core.exports.constant_sigma import constant_sigma, corner_sigma_px
from camsensor.core.sensor_model_schema import validate_sensor_model
from camsensor.core.synthetic import DEMO_BOARD, default_camera, project_corners, random_poses, render_board_image

BANDS = (("60-90cm", (0.6, 0.9)), ("90-120cm", (0.9, 1.2)), ("120-150cm", (1.2, 1.5)))
OPTIONS = AnalysisOptions(model="opencv5", validation_folds=0, bootstrap_resamples=299)
# a radius sweep needs the board anywhere in the image, so smaller than DEMO_BOARD, yet large and
# tilted enough for a well-posed calibration: with 6x4 corners of 20 mm tilted up to 30 degrees f
# came out 15% off and cx 30 px, the radius variable with them, and the slope a third low
SPREAD_BOARD = BoardSpec.chessboard(8, 5, 30.0)
SPREAD_TILT_DEG = 45.0
RENDER_BOARD = BoardSpec.chessboard(9, 6, 30.0)   # larger squares: room for the drawn offsets at a slant


def sigma_range(r):
    return 0.76 - 0.45 * r


def spread_poses(board, cam, band, n, rng, max_tilt_deg=30.0):
    """Poses that put the board anywhere in the image (random_poses keeps it central): its centre
    at a pixel uniform over 8-92% of the image, every corner inside, for a radius sweep."""
    w, h = cam.image_size_px
    centre_b = np.array([(board.cols - 1) / 2, (board.rows - 1) / 2, 0.0]) * board.square_m
    out = []
    while len(out) < n:
        a = np.radians(rng.uniform(-max_tilt_deg, max_tilt_deg, 2))
        R = cv2.Rodrigues(np.array([a[0], 0, 0]))[0] @ cv2.Rodrigues(np.array([0, a[1], 0]))[0]
        ray = np.append(cam.normalized_rays(np.array([[rng.uniform(0.08, 0.92) * w, rng.uniform(0.08, 0.92) * h]]))[0], 1)
        T = np.eye(4)
        T[:3, :3], T[:3, 3] = R, ray / np.linalg.norm(ray) * rng.uniform(*band) - R @ centre_b
        uv, _ids, _p = project_corners(cam, board, T)
        if np.all(np.isfinite(uv)) and uv.min() > 2 and (uv[:, 0] < w - 3).all() and (uv[:, 1] < h - 3).all():
            out.append(T)
    return out


def rendered_sigma_range(r):
    """Smaller than sigma_range: a rendered corner's offset must stay below a quarter of its square."""
    return 0.15 - 0.05 * r


def simulate(seed: int, law=None, n_per_band: int = 8, max_tilt_deg: float = 60.0, board=DEMO_BOARD, spread=False,
             render: bool = False):
    """Sessions and detections of corners with sigma = sigma_range(r) * law(x_tilt, x_radius);
    also the law's value at every corner (for the normalisation). render: the offsets are drawn
    into rendered images (clipped at 3 sigma; rendered_sigma_range) and the detector finds them."""
    cam = default_camera("opencv5")
    rng = np.random.default_rng(seed)
    sessions, images, m_all = [], [], []
    f = float(np.sqrt(cam.fx * cam.fy))
    for label, band in BANDS:
        sessions.append(SessionInput(label, band))
        poses = (spread_poses(board, cam, band, n_per_band, rng, SPREAD_TILT_DEG) if spread else
                 random_poses(board, cam, band, n_per_band, rng, max_tilt_deg=max_tilt_deg))
        for i, T in enumerate(poses):
            uv, ids, p = project_corners(cam, board, T)
            xt = tilt_x(p, np.tile(T[:3, 2], (len(p), 1)))
            xr = radius_x(uv, cam.cx, cam.cy, f)
            m = law(xt, xr) if law else np.ones(len(p))
            name = f"{label}-{i}"
            if render:
                sig = rendered_sigma_range(np.linalg.norm(p, axis=1)) * m
                offsets = np.clip(rng.normal(0, 1, uv.shape), -3.0, 3.0) * sig[:, None]
                det = detect(render_board_image(cam, board, T, rng, corner_noise_px=offsets), board, name=name)
            else:
                sig = sigma_range(np.linalg.norm(p, axis=1)) * m
                det = Detection(name, True, None, cam.image_size_px, uv + rng.normal(0, 1, uv.shape) * sig[:, None], ids)
            images.append(ImageInput(det.name, label, det))
            m_all.append(m)
    result = run_analysis(board, sessions, images, OPTIONS, plot_data=False)
    return result, np.concatenate(m_all)


def _inside(term, a_true, b_true):
    if not term.get("ci95"):             # a term left out has no interval to hold the law
        return False
    (a_lo, a_hi), (b_lo, b_hi) = term["ci95"]["a"], term["ci95"]["b"]
    return a_lo <= a_true <= a_hi and b_lo <= b_true <= b_hi


def _sweep(name, a, b):
    """(kept, inside, slope ratios) over 10 seeds of a known law b + a x of the tilt or radius."""
    law = (lambda xt, xr: b + a * xt) if name == "tilt" else (lambda xt, xr: b + a * xr)
    kept, inside, ratios = 0, 0, []
    for seed in range(10):
        # a tilt sweep: tilts up to 60 degrees; a radius sweep: a small board anywhere in the image
        result, m = (simulate(seed, law) if name == "tilt" else
                     simulate(seed, law, n_per_band=14, board=SPREAD_BOARD, spread=True))
        term = result["sensor_model"]["range_model"]["terms"][name]
        rms = float(np.sqrt(np.mean(m ** 2)))      # the fit sees sigma relative to sigma(range)
        kept += term["kept"]
        inside += _inside(term, a / rms, b / rms)
        ratios.append(term["params"]["a"] / (a / rms) if "params" in term else 0.0)
    print(f"{name}: kept in {kept}/10 seeds, the law inside the 95% intervals in {inside}/10, "
          f"fitted / true slope {np.mean(ratios):.2f} (mean over seeds; {np.round(ratios, 2).tolist()})")
    return kept, inside, ratios


@pytest.mark.slow
@pytest.mark.parametrize("name,a,b", [("tilt", 0.6, 0.4), ("radius", 1.5, -0.5)])
def test_a_known_tilt_or_radius_law_is_recovered_within_its_intervals(name, a, b):
    kept, inside, _ = _sweep(name, a, b)
    assert kept >= 9 and inside >= 8


@pytest.mark.slow
@pytest.mark.parametrize("name,a,b", [("tilt", 0.6, 0.4), ("radius", 1.5, -0.5)])
def test_rendered_sweeps_recover_the_law_within_its_intervals(name, a, b):
    """The same laws drawn into rendered images (tilts up to 45 degrees about each board axis,
    about 60 combined; for radius the board anywhere in the image) and found by the detector, whose
    own error on a clean rendering (~0.01 px) is small beside the 0.04-0.2 px drawn."""
    law = (lambda xt, xr: b + a * xt) if name == "tilt" else (lambda xt, xr: b + a * xr)
    kept, inside = 0, 0
    for seed in range(10):
        result, m = (simulate(seed, law, n_per_band=6, max_tilt_deg=45.0, board=RENDER_BOARD, render=True)
                     if name == "tilt" else
                     simulate(seed, law, n_per_band=10, board=SPREAD_BOARD, spread=True, render=True))
        term = result["sensor_model"]["range_model"]["terms"][name]
        rms = float(np.sqrt(np.mean(m ** 2)))
        kept += term["kept"]
        inside += _inside(term, a / rms, b / rms)
    print(f"rendered {name}: kept in {kept}/10 seeds, the law inside the 95% intervals in {inside}/10")
    assert kept >= 9 and inside >= 8


@pytest.mark.slow
def test_a_purely_range_dependent_truth_keeps_the_terms_out():
    with_terms = []
    for seed in range(20):
        result, _ = simulate(100 + seed, n_per_band=6)
        terms = result["sensor_model"]["range_model"]["terms"]
        with_terms.append([t for t in ("tilt", "radius") if terms[t]["kept"]])
    out = sum(1 for t in with_terms if not t)
    print(f"range-only truth: no extra term in {out}/20 seeds ({with_terms})")
    assert out >= 18


def test_the_model_file_carries_the_terms_and_R_evaluates_them():
    law = lambda xt, xr: 0.4 + 0.6 * xt   # noqa: E731
    result, _ = simulate(3, law)
    doc = json.loads(json.dumps(result["sensor_model"]))
    validate_sensor_model(doc)
    term = doc["range_model"]["terms"]["tilt"]
    assert term["kept"] and term["qaic_gain"] > 2
    model = load_model(doc)
    cam = model.camera
    r, tilt, radius = 1.0, np.radians(45.0), 150.0
    # oracle: the file's evaluation rule written out here (sigma(r) * m_tilt * m_radius, each m
    # clamped and floored as the schema says)
    x = 1.0 / np.cos(tilt)
    lo, hi = term["valid_x"]
    m = max(term["params"]["a"] * min(max(x, lo), hi) + term["params"]["b"], term["floor"])
    rad = doc["range_model"]["terms"]["radius"]
    if rad["kept"]:
        xr = 1 + (radius / np.sqrt(cam.fx * cam.fy)) ** 2
        m *= max(rad["params"]["a"] * min(max(xr, rad["valid_x"][0]), rad["valid_x"][1]) + rad["params"]["b"],
                 rad["floor"])
    joint = doc["range_model"]["terms"]["range_model"]      # sigma_c(r): the range law fitted with the terms
    want = max(corner_sigma_px(joint, r) * m, joint["floor_px"])
    assert float(model.sigma_px(r, tilt_rad=tilt, radius_px=radius)) == pytest.approx(want, rel=1e-12)
    assert model.R(r, tilt_rad=tilt, radius_px=radius)[0, 0] == pytest.approx(want ** 2, rel=1e-12)
    # without tilt and radius: R(range) as before
    assert np.array_equal(model.R(r), model.range_model.R_px2(r))
    # arrays broadcast
    assert model.R(np.array([0.8, 1.2]), tilt_rad=np.array([0.0, 1.0])).shape == (2, 2, 2)
    with pytest.raises(ValueError, match="radius_px must be a finite distance"):
        model.sigma_px(1.0, radius_px=-3.0)
    # a constant key's largest sigma includes the worst kept term
    c = constant_sigma(doc)
    assert "largest tilt and radius terms" in c.lines[0]
    assert c.sigma_px > constant_sigma({**doc, "range_model": {**doc["range_model"], "terms": None}}).sigma_px


def test_multiplier_rules():
    term = {"kept": True, "params": {"a": 0.5, "b": 0.5}, "valid_x": [1.0, 2.0], "floor": 0.2}
    assert multiplier(term, [0.5, 1.0, 1.5, 3.0]).tolist() == [1.0, 1.0, 1.25, 1.5]   # clamped into valid_x
    assert multiplier({**term, "kept": False}, [3.0]).tolist() == [1.0]
    assert multiplier({**term, "params": {"a": -2.0, "b": 1.0}}, [2.0]).tolist() == [0.2]   # floored
    assert terms_multiplier({"tilt": term}, tilt_rad=np.radians(60.0)) == pytest.approx(1.5)
    assert terms_multiplier({"tilt": term}) == 1.0                  # tilt not known: left out

"""The offset between the two colour classes of corners (core/colour_offset.py): its cause
reproduced on rendered boards, removed by the detector, below 0.02 px on rendered boards and on
every real set in tests/data, and reported per analysis.

Oracles: the renderer's exact corners (core/synthetic); on real images cv2.calibrateCamera's
residuals (independent of camsensor), whose colour-class means a smooth camera model cannot
create; planted offsets in synthetic residuals."""

import cv2
import numpy as np
import pytest

from camsensor.core import synthetic as syn
from camsensor.core.analysis import AnalysisOptions, ImageInput, SessionInput, run_analysis
from camsensor.core.board import BoardSpec
from camsensor.core.colour_offset import colour_offset_figure, colour_sign, remove_colour_offset
from camsensor.core.corner_grid import spacing_linf
from camsensor.core.corner_refinement import saddle_refine
from camsensor.core.detection import Detection, detect

from bench_corner_accuracy import calibration_residuals, class_offset, real_sets   # bench/bench_corner_accuracy.py

GOAL_PX = 0.02
BOARD = BoardSpec.chessboard(9, 6, 25)


def _rendered(psf, gamma, n=4):
    cam = syn.default_camera("opencv5")
    poses = syn.random_poses(BOARD, cam, (0.35, 0.8), n, np.random.default_rng(5))
    images = [syn.render_board_image(cam, BOARD, T, np.random.default_rng(k), blur_px=0.8, image_noise_gray=1.5,
                                     gamma=gamma, psf=psf) for k, T in enumerate(poses)]
    return images, [syn.project_corners(cam, BOARD, T)[0] for T in poses]


def _bare_saddle(image, truth, fraction):
    """The saddle fit alone from the true corners (no colour-offset removal)."""
    half = max(2, int(fraction * spacing_linf(truth.reshape(6, 9, 2)).min()))
    return saddle_refine(image, truth, half)[0]


@pytest.mark.parametrize("label,psf,gamma", [
    ("symmetric blur, gamma 2.2", None, 2.2),
    ("one-sided 2 px smear along v, gamma 1", syn.one_sided_smear(2.0, 1), 1.0),
    ("one-sided 2 px smear along v, gamma 2.2", syn.one_sided_smear(2.0, 1), 2.2),
])
def test_rendered_boards_have_no_colour_offset(label, psf, gamma):
    images, truth = _rendered(psf, gamma)
    ids = [np.arange(54)] * len(images)
    ours = class_offset([detect(im, BOARD).corners_px - t for im, t in zip(images, truth)], ids, 9)
    assert np.all(np.abs(ours) < GOAL_PX), (label, ours)
    bare = class_offset([_bare_saddle(im, t, 0.3) - t for im, t in zip(images, truth)], ids, 9)
    if psf is not None and gamma != 1.0:
        # The cause: a point spread function that is not point-symmetric, seen through a tone
        # curve that is not linear. Either alone leaves the classes together (the other cases),
        # both offset them, the more the wider the window (bench_corner_accuracy.py's table).
        assert np.abs(bare).max() > 0.1, bare
    else:
        assert np.all(np.abs(bare) < 0.01), (label, bare)


@pytest.fixture(scope="module")
def real_offsets():
    """{set label: class offset (2,) px of cv2.calibrateCamera's residuals on camsensor's corners}."""
    out = {}
    for label, paths, board, flags in real_sets():
        images = [cv2.imread(str(p), cv2.IMREAD_GRAYSCALE) for p in paths]
        dets = [detect(im, board) for im in images]
        views = [(d.corners_px, d.ids) for d in dets if d.found]
        _, _, res = calibration_residuals(views, board, images[0].shape[::-1], flags)
        out[label] = class_offset(res, [i for _, i in views], board.cols)
    return out


@pytest.mark.parametrize("label", [s[0] for s in real_sets()])
def test_real_sets_have_no_colour_offset(real_offsets, label):
    assert np.all(np.abs(real_offsets[label]) < GOAL_PX), (label, real_offsets[label])


def test_removal_leaves_a_smooth_grid_alone_and_takes_the_alternating_part():
    # A strongly distorted (fisheye) view: its corners are smooth in (i, j) but far from any
    # homography; a planted +-delta/2 by colour class comes back to 1e-3 px and nothing else moves.
    cam = syn.default_camera("fisheye")
    T = syn.random_poses(BOARD, cam, (0.25, 0.4), 1, np.random.default_rng(2))[0]
    smooth = syn.project_corners(cam, BOARD, T)[0]
    ids = np.arange(54)
    unchanged, found = remove_colour_offset(smooth, ids, BOARD)
    assert np.abs(unchanged - smooth).max() < 2e-3 and np.abs(found).max() < 4e-3
    delta = np.array([0.12, -0.05])
    planted = smooth + 0.5 * colour_sign(ids, 9)[:, None] * delta
    corrected, found = remove_colour_offset(planted, ids, BOARD)
    assert np.allclose(found, delta, atol=4e-3) and np.abs(corrected - smooth).max() < 4e-3
    # a partial view (ids missing) too, and too few corners give no estimate
    part = ids[(ids % 9 < 6)]
    assert np.allclose(remove_colour_offset(planted[part], part, BOARD)[1], delta, atol=6e-3)
    assert remove_colour_offset(planted[:5], ids[:5], BOARD)[1] is None


def test_figure_reports_the_offset_left_in_residuals():
    rng = np.random.default_rng(0)
    ids = np.tile(np.arange(54), 10)
    view = np.repeat(np.arange(10), 54)
    residual = rng.normal(0, 0.1, (540, 2)) + 0.5 * colour_sign(ids, 9)[:, None] * np.array([0.06, 0.0])
    doc = colour_offset_figure(residual, ids, view, BOARD, [(0.01, 0.02)] * 10)
    assert doc["n_images"] == 10 and doc["removed_px"] == [0.01, 0.02]
    # oracle: the planted 0.06 px in u, within 3 of the reported standard errors
    assert abs(doc["offset_px"][0] - 0.06) < 3 * doc["se_px"][0] and abs(doc["offset_px"][1]) < 3 * doc["se_px"][1]
    # identity: the share of the variance such an offset explains, (offset / 2)^2 / variance
    assert doc["variance_share"][0] == pytest.approx((doc["offset_px"][0] / 2) ** 2 / residual[:, 0].var(), rel=1e-3)




def test_figure_per_image_means_of_partial_views():
    # oracle: each image's class means taken one image at a time with boolean masks (the
    # definition); partial views of different sizes, one image with a single class-1 corner
    # (left out: under 2 of a class) and views not in order; tolerance 1e-12 px (summation order)
    rng = np.random.default_rng(4)
    ids_list = [np.sort(rng.choice(54, size=int(rng.integers(20, 55)), replace=False)) for _ in range(7)]
    ids_list[3] = np.array([0, 2, 4, 6, 1])                   # one class-1 corner (id 1)
    ids = np.concatenate(ids_list)
    view = np.concatenate([np.full(len(x), v) for v, x in enumerate(ids_list)])
    order = rng.permutation(ids.size)
    ids, view = ids[order], view[order]
    residual = rng.normal(0, 0.2, (ids.size, 2))
    signs = colour_sign(ids, 9)
    expected = [residual[(view == v) & (signs > 0)].mean(axis=0) - residual[(view == v) & (signs < 0)].mean(axis=0)
                for v in range(7) if v != 3]
    doc = colour_offset_figure(residual, ids, view, BOARD)
    assert doc["n_images"] == 6
    assert np.allclose(doc["offset_px"], np.round(np.mean(expected, axis=0), 5), atol=1e-12)
    assert np.allclose(doc["se_px"], np.round(np.std(expected, axis=0, ddof=1) / np.sqrt(6), 5), atol=1e-12)
def test_analysis_reports_the_offset_in_the_result_and_the_model():
    cam, rng = syn.default_camera("paper"), np.random.default_rng(3)
    board = BoardSpec.chessboard(9, 6, 20)
    sessions = [SessionInput("a", (0.6, 0.9)), SessionInput("b", (0.9, 1.2))]
    images = []
    for s in sessions:
        for k, T in enumerate(syn.random_poses(board, cam, s.range_m, 3, rng)):
            uv, ids, _ = syn.project_corners(cam, board, T)
            uv = uv + rng.normal(0, 0.05, uv.shape) + 0.5 * colour_sign(ids, 9)[:, None] * np.array([0.0, 0.04])
            images.append(ImageInput(f"{s.label}{k}", s.label,
                                     Detection(f"{s.label}{k}", True, None, (640, 480), uv, ids, "given")))
    result = run_analysis(board, sessions, images, AnalysisOptions(model="paper", validation_folds=0))
    figure = result["colour_offset"]
    assert figure == result["sensor_model"]["calibration"]["colour_offset"]
    assert figure["n_images"] == 6 and figure["removed_px"] is None        # given corners: nothing removed
    assert abs(figure["offset_px"][1] - 0.04) < 3 * figure["se_px"][1] + 0.005   # oracle: the planted 0.04 px

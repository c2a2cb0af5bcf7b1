"""Tests of the known-truth generator: cameras, poses, exact and noisy corners, rendered images.

Oracles: OpenCV's own projection (identity), the paper's eq. 4-5 written out by hand
(independent implementation), analytic pixel coverage (exact area integrals), the sigma
model itself (chi-square bounds), and OpenCV's chessboard detector + cornerSubPix
(independent detector; its own error on ideal corners is ~0.02-0.03 px, measured below).
"""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from scipy import stats

from camsensor.core import synthetic as syn
from camsensor.core.camera_models import MODELS as MODELS_TABLE
from camsensor.core.board import BoardSpec

MODELS = ("paper", "opencv5", "rational", "fisheye")


def _rng(seed: int = 0) -> np.random.Generator:
    return np.random.default_rng(seed)


def _detect(img: np.ndarray, board: BoardSpec, truth_px: np.ndarray, win: int = 5) -> np.ndarray | None:
    """OpenCV classic detector + cornerSubPix, corners ordered like `truth_px` (ids row-major).

    OpenCV may start its ordering at any outer corner: of the 4 flips of the grid, keep the
    one closest to the truth (the flips differ by >= 1 square, so this cannot pick wrongly).
    """
    ok, found = cv2.findChessboardCorners(img, (board.cols, board.rows),
                                          flags=cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE)
    if not ok:
        return None
    grid = found.reshape(board.rows, board.cols, 2)
    candidates = [grid, grid[::-1], grid[:, ::-1], grid[::-1, ::-1]]
    best = min(candidates, key=lambda g: np.abs(g.reshape(-1, 2) - truth_px).max())
    refined = cv2.cornerSubPix(img, np.ascontiguousarray(best.reshape(-1, 1, 2), dtype=np.float32),
                               (win, win), (-1, -1),
                               (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 100, 1e-6))
    return refined.reshape(-1, 2).astype(float)


# --------------------------------------------------------------------------- cameras

def test_default_cameras_have_the_contract_distortion_names():
    for model in MODELS:
        cam = syn.default_camera(model)
        assert tuple(cam.distortion) == MODELS_TABLE[model]
        assert cam.image_size_px == (640, 480)
        assert cam.param_names == ("fx", "fy", "cx", "cy", *MODELS_TABLE[model])


def test_paper_camera_is_table_3():
    # Oracle: published values, Wu and Zhang, Table 3.
    cam = syn.default_camera("paper")
    assert (cam.fx, cam.fy, cam.cx, cam.cy, cam.distortion["k1"]) == (1211.7870, 1255.5207, 341.5307, 259.2321, -0.3664)


def test_bad_cameras_are_refused():
    with pytest.raises(ValueError, match="unknown camera model"):
        syn.default_camera("pinhole9")
    with pytest.raises(ValueError, match="takes distortion"):
        syn.SyntheticCamera("opencv5", (640, 480), 500, 500, 320, 240, {"k1": 0.1})
    # A lens that folds back inside the image cannot be rendered: refused, not drawn wrongly.
    folding = syn.SyntheticCamera("paper", (640, 480), 300, 300, 320, 240, {"k1": -1.5})
    with pytest.raises(ValueError, match="cannot be inverted"):
        syn.render_board_image(folding, syn.DEMO_BOARD, np.eye(4))


# --------------------------------------------------------------------------- exact corners

@pytest.mark.parametrize("model", MODELS)
def test_project_corners_equals_opencv(model):
    # Oracle: identity with cv2.projectPoints / cv2.fisheye.projectPoints on board points + pose.
    cam, board = syn.default_camera(model), BoardSpec.chessboard(7, 5, 30)
    T = syn.random_poses(board, cam, (0.5, 0.8), 1, _rng(1))[0]
    corners_px, ids, points_cam_m = syn.project_corners(cam, board, T)
    obj = board.object_points_m(ids).reshape(-1, 1, 3)
    rvec = cv2.Rodrigues(T[:3, :3])[0]
    if model == "fisheye":
        ref, _ = cv2.fisheye.projectPoints(obj, rvec, T[:3, 3], cam.camera_matrix(), cam.opencv_distortion())
    else:
        ref, _ = cv2.projectPoints(obj, rvec, T[:3, 3], cam.camera_matrix(), cam.opencv_distortion())
    np.testing.assert_allclose(corners_px, ref.reshape(-1, 2), atol=1e-9)      # float64 round-off
    np.testing.assert_array_equal(ids, np.arange(board.n_corners))
    np.testing.assert_allclose(points_cam_m, board.object_points_m() @ T[:3, :3].T + T[:3, 3], atol=1e-15)


def test_paper_projection_matches_eq_4_5_by_hand():
    # Oracle: independent implementation of eq. 4-5: u = cx + fx (1 + k1 r^2) x/z, r^2 = (x/z)^2 + (y/z)^2.
    cam = syn.default_camera("paper")
    T = syn.random_poses(syn.DEMO_BOARD, cam, (0.6, 0.9), 1, _rng(2))[0]
    corners_px, _, p = syn.project_corners(cam, syn.DEMO_BOARD, T)
    xn, yn = p[:, 0] / p[:, 2], p[:, 1] / p[:, 2]
    radial = 1 + cam.distortion["k1"] * (xn ** 2 + yn ** 2)
    np.testing.assert_allclose(corners_px, np.column_stack([cam.cx + cam.fx * radial * xn,
                                                            cam.cy + cam.fy * radial * yn]), atol=1e-9)


@pytest.mark.parametrize("label,band", syn.DEMO_BANDS)
def test_random_poses_keep_board_in_image_and_ranges_in_band(label, band):
    cam, board = syn.default_camera("paper"), syn.DEMO_BOARD
    poses = syn.random_poses(board, cam, band, 40, _rng(3))
    w, h = cam.image_size_px
    normals_deg = []
    for T in poses:
        corners_px, _, points_cam_m = syn.project_corners(cam, board, T)
        assert corners_px.min() >= 8 and corners_px[:, 0].max() <= w - 9 and corners_px[:, 1].max() <= h - 9
        range_m = np.linalg.norm(points_cam_m, axis=1)
        assert np.mean((range_m >= band[0]) & (range_m <= band[1])) >= 0.9       # the documented guarantee
        normals_deg.append(np.degrees(np.arccos(T[2, 2])))
    # Tilts vary (focal length observable): board normals spread over tens of degrees.
    assert np.ptp(normals_deg) > 20


def test_random_poses_refuse_an_impossible_request():
    big = BoardSpec.chessboard(9, 6, 60)         # 0.6 x 0.42 m: cannot fit a 30-degree view at 60 cm
    with pytest.raises(ValueError, match="could not place"):
        syn.random_poses(big, syn.default_camera("paper"), (0.6, 0.65), 2, _rng(0))


def test_exact_views_for_benchmarks():
    cam, board = syn.default_camera("opencv5"), BoardSpec.chessboard(7, 5, 30)
    poses = syn.random_poses(board, cam, (0.4, 1.0), 640, _rng(4))
    views = syn.exact_views(cam, board, poses)
    assert len(views) == 640
    obj, corners_px, ids = views[17]
    assert obj.shape == (35, 3) and corners_px.shape == (35, 2) and ids.shape == (35,)
    np.testing.assert_array_equal(corners_px, syn.project_corners(cam, board, poses[17])[0])   # identity
    np.testing.assert_array_equal(obj, board.object_points_m(ids))


# --------------------------------------------------------------------------- noise of known sigma(range)

def test_sigma_model_forms_and_floor():
    lin = syn.SigmaModel.linear(-0.45, 0.76, floor_px=0.02)
    np.testing.assert_allclose(lin.sigma_px([0.75, 1.05, 1.35]), [0.4225, 0.2875, 0.1525])  # by hand
    assert lin.sigma_px(5.0) == 0.02                       # never <= 0: clamped to the floor
    inv = syn.SigmaModel.inverse(0.05, 0.25)
    np.testing.assert_allclose(inv.sigma_px([0.5, 1.0]), [0.55, 0.30])
    assert syn.SigmaModel.constant(0.3).sigma_px(2.0) == 0.3
    with pytest.raises(ValueError):
        syn.SigmaModel("cubic", 1.0)


def test_noisy_corners_have_the_model_sigma_per_range_bin():
    # Oracle: the sigma model. Per bin, sum((e / sigma)^2) over both axes ~ chi2(2m) exactly
    # (independent Gaussian draws); accept inside the central 99.9% interval.
    rng = _rng(5)
    model = syn.DEMO_SIGMA
    range_m = rng.uniform(0.6, 1.5, 60_000)
    exact = rng.uniform(0, 640, (range_m.size, 2))
    e = syn.noisy_corners(exact, range_m, model, rng) - exact
    edges = np.array([0.6, 0.9, 1.2, 1.5])
    for lo, hi in zip(edges[:-1], edges[1:]):
        sel = (range_m >= lo) & (range_m < hi)
        dof = 2 * sel.sum()
        q = np.sum((e[sel] / model.sigma_px(range_m[sel])[:, None]) ** 2)
        assert stats.chi2.ppf(0.0005, dof) < q < stats.chi2.ppf(0.9995, dof)
        # and the empirical sigma is the model's RMS sigma in the bin within 2% (~4 standard errors at n ~ 40000)
        rms_model = np.sqrt(np.mean(model.sigma_px(range_m[sel]) ** 2))
        assert abs(e[sel].std() / rms_model - 1) < 0.02
    # u and v independent: correlation within 4 / sqrt(n)
    assert abs(np.corrcoef(e[:, 0], e[:, 1])[0, 1]) < 4 / np.sqrt(range_m.size)


def test_noisy_corners_accepts_any_callable_and_checks_shapes():
    rng = _rng(6)
    out = syn.noisy_corners(np.zeros((3, 2)), np.ones(3), lambda r: 0.0 * r, rng)
    np.testing.assert_array_equal(out, np.zeros((3, 2)))
    with pytest.raises(ValueError):
        syn.noisy_corners(np.zeros((3, 2)), np.ones(4), syn.DEMO_SIGMA, rng)
    with pytest.raises(ValueError):
        syn.noisy_corners(np.zeros((3, 2)), np.ones(3), lambda r: -r, rng)


# --------------------------------------------------------------------------- rendering

def _analytic_fronto_parallel(cam, board, z_m, x0_m, y0_m, background):
    """Exact pixel gray values of a fronto-parallel board (R = I) seen by a distortion-free camera.

    Every edge is an axis-aligned line u = cx + fx (x0 + X) / z, so each pixel's gray is the
    area integral of a piecewise-constant function: outer product of 1-D interval overlaps.
    """
    s, q = board.square_m, syn.QUIET_ZONE_SQUARES
    w, h = cam.image_size_px

    def bounds(n, f, c, o):
        xs = np.concatenate([[-1 - q], np.arange(-1, n + 1), [n + q]]) * s
        return np.concatenate([[-np.inf], c + f * (o + xs) / z_m, [np.inf]])

    def overlaps(b, n_px):
        lo, hi = np.arange(n_px)[:, None] - 0.5, np.arange(n_px)[:, None] + 0.5
        return np.clip(np.minimum(hi, b[None, 1:]) - np.maximum(lo, b[None, :-1]), 0, None)

    ox = overlaps(bounds(board.cols, cam.fx, cam.cx, x0_m), w)      # (w, n_x_cells)
    oy = overlaps(bounds(board.rows, cam.fy, cam.cy, y0_m), h)
    nx, ny = ox.shape[1], oy.shape[1]
    gray = np.full((ny, nx), syn.WHITE_GRAY)
    gray[[0, -1], :] = gray[:, [0, -1]] = background
    ix, iy = np.meshgrid(np.arange(nx) - 3, np.arange(ny) - 3)     # square index of each x/y cell
    in_pattern = (ix >= -1) & (ix < board.cols) & (iy >= -1) & (iy < board.rows)
    gray[in_pattern & ((ix + iy) % 2 == 0)] = syn.BLACK_GRAY
    return oy @ gray @ ox.T


def test_render_matches_analytic_area_coverage():
    # Oracle: exact area integrals. A 55-sample lattice resolves an edge's coverage to
    # 0.5/55 of a pixel, i.e. 195 * 0.5 / 55 = 1.8 gray, plus 0.5 of rounding to 8 bits; the
    # pixels holding a junction use 233 samples (measured worst 2.4 gray over three
    # distances). Tolerance 3 gray; a half-pixel convention slip would show ~100 gray.
    cam0 = syn.default_camera("paper")
    cam = syn.SyntheticCamera("paper", cam0.image_size_px, cam0.fx, cam0.fy, cam0.cx, cam0.cy, {"k1": 0.0})
    board = syn.DEMO_BOARD
    T = np.eye(4)
    T[:3, 3] = (-0.093, -0.061, 1.1)
    img = syn.render_board_image(cam, board, T, background=100.0).astype(float)
    ref = _analytic_fronto_parallel(cam, board, 1.1, -0.093, -0.061, 100.0)
    err = np.abs(img - ref)
    edge = np.min(np.abs(ref[..., None] - [syn.BLACK_GRAY, syn.WHITE_GRAY, 100.0]), axis=-1) > 1e-9
    assert err.max() <= 3.0
    assert err[edge].mean() < 1.0
    assert edge.sum() > 1000                           # the comparison really covers many edge pixels


def _render_and_detect(cam, board, band, n, seed, offset_sigma_px, blur_px, win):
    rng = _rng(seed)
    errors = []
    for T in syn.random_poses(board, cam, band, n, rng):
        exact_px, _, _ = syn.project_corners(cam, board, T)
        offsets = rng.normal(0, offset_sigma_px, exact_px.shape)
        img = syn.render_board_image(cam, board, T, corner_noise_px=offsets, blur_px=blur_px)
        found = _detect(img, board, exact_px + offsets, win)
        assert found is not None
        errors.append(found - (exact_px + offsets))
    return np.concatenate(errors)


@pytest.mark.parametrize("k1", [0.0, -0.3664])
def test_rendered_corners_are_where_the_truth_says(k1):
    # Oracle: OpenCV's detector + cornerSubPix (independent). Measured on these renders:
    # RMS 0.02-0.03 px with blur 1 px, unchanged when the render uses 89 or 233 samples per
    # pixel instead of 55, so it is cornerSubPix's own error, not the render's. Tolerances:
    # RMS < 0.045 px, any corner < 0.12 px, bias |mean| < 0.01 px (a convention slip is >= 0.5).
    cam0 = syn.default_camera("paper")
    cam = syn.SyntheticCamera("paper", cam0.image_size_px, cam0.fx, cam0.fy, cam0.cx, cam0.cy, {"k1": k1})
    e = _render_and_detect(cam, syn.DEMO_BOARD, (0.6, 0.9), 6, seed=7, offset_sigma_px=0.4, blur_px=1.0, win=7)
    assert np.sqrt(np.mean(np.sum(e ** 2, axis=1))) < 0.045
    assert np.abs(e).max() < 0.12
    assert np.all(np.abs(e.mean(axis=0)) < 0.01)


@pytest.mark.parametrize("model,board,band", [
    ("opencv5", BoardSpec.chessboard(9, 6, 30), (0.4, 0.7)),
    ("fisheye", BoardSpec.chessboard(7, 5, 40), (0.3, 0.5)),
])
def test_rendered_corners_with_strong_distortion(model, board, band):
    # Same oracle and tolerances as above (measured RMS ~0.025-0.03 px); the squares' edges
    # curve here, which the gradient-based refinement tolerates at these window sizes.
    e = _render_and_detect(syn.default_camera(model), board, band, 4, seed=8, offset_sigma_px=0.3,
                           blur_px=1.0, win=7)
    assert np.sqrt(np.mean(np.sum(e ** 2, axis=1))) < 0.045
    # worst corner measured 0.129 px on the fisheye (edges bend between the rigid corner plateaus)
    assert np.abs(e).max() < 0.15


def test_clean_sharp_render_is_detected_within_a_tenth_of_a_pixel():
    # No blur: cornerSubPix locks to pixels on hard edges (measured RMS 0.05-0.08 px).
    e = _render_and_detect(syn.default_camera("paper"), syn.DEMO_BOARD, (0.9, 1.2), 4, seed=9,
                           offset_sigma_px=0.0, blur_px=0.0, win=5)
    assert np.sqrt(np.mean(np.sum(e ** 2, axis=1))) < 0.1


def test_offset_moves_exactly_one_corner():
    # Oracle: the warp's definition. The texture point shown at exact + offset is corner k itself.
    cam, board = syn.default_camera("paper"), syn.DEMO_BOARD
    T = syn.random_poses(board, cam, (0.6, 0.9), 1, _rng(10))[0]
    exact_px, _, _ = syn.project_corners(cam, board, T)
    offsets = np.zeros_like(exact_px)
    k = 22                                            # an inner corner: (4, 2) on the 9x6 grid
    offsets[k] = (0.5, 0.0)
    offsets[40] = (-0.3, 0.7)
    Hinv = syn._board_homography_inv(board, T)
    rays = cam.normalized_rays(exact_px + offsets)
    X, Y, _ = syn._rays_to_board(Hinv, rays[:, 0], rays[:, 1])
    nodes = syn._solve_node_displacements(board, np.column_stack([X, Y]))
    dX, dY = syn._displacement(nodes, X, Y)
    ids = np.arange(board.n_corners)
    np.testing.assert_allclose(np.column_stack([X - dX, Y - dY]),
                               np.column_stack([ids % board.cols, ids // board.cols]), atol=1e-9)

    # Oracle: the detector. Rendered with and without the offset, the corner moves by it.
    # The two detections err independently (~0.02 px per axis each, measured over seeds:
    # differential errors up to 0.04 px); tolerance 0.075 px = 3 x 0.025. The other corners
    # see nearly the same pixels in both images: they stay put within 0.02 px (measured 0.007).
    base = _detect(syn.render_board_image(cam, board, T, blur_px=1.0), board, exact_px, 7)
    moved = _detect(syn.render_board_image(cam, board, T, corner_noise_px=offsets, blur_px=1.0),
                    board, exact_px + offsets, 7)
    shift = moved - base
    np.testing.assert_allclose(shift[k], (0.5, 0.0), atol=0.075)
    np.testing.assert_allclose(shift[40], (-0.3, 0.7), atol=0.075)
    others = np.delete(np.arange(board.n_corners), [k, 40])
    assert np.abs(shift[others]).max() < 0.02


def test_render_refuses_bad_input():
    cam, board = syn.default_camera("paper"), syn.DEMO_BOARD
    T = syn.random_poses(board, cam, (0.9, 1.2), 1, _rng(11))[0]
    with pytest.raises(ValueError, match="corner_noise_px must be"):
        syn.render_board_image(cam, board, T, corner_noise_px=np.zeros((3, 2)))
    with pytest.raises(ValueError, match="quarter"):
        syn.render_board_image(cam, board, T, corner_noise_px=np.full((board.n_corners, 2), 6.0))
    with pytest.raises(ValueError, match="rng"):
        syn.render_board_image(cam, board, T, image_noise_gray=2.0)


def test_charuco_render_is_detected_by_cv2_aruco_with_our_ids():
    # Oracle: cv2.aruco.CharucoDetector (independent). Its ids are OpenCV's ChArUco ids, which
    # equal ours (board.py); a wrong id or orientation would be off by >= 1 square (~25 px).
    # With a 3 px refinement half-window (the markers start 3.5 px from each corner) measured
    # RMS 0.04-0.055 px, worst corner 0.10 px; tolerances 0.07 and 0.15 px.
    cam, board = syn.default_camera("opencv5"), BoardSpec.charuco(8, 6, 30, 22, "DICT_4X4_250")
    cb = cv2.aruco.CharucoBoard((8, 6), 0.030, 0.022, cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_4X4_250))
    detector = cv2.aruco.CharucoDetector(cb)
    rng = _rng(13)
    errors = []
    for T in syn.random_poses(board, cam, (0.4, 0.7), 3, rng):
        exact_px, _, _ = syn.project_corners(cam, board, T)
        offsets = rng.normal(0, 0.3, exact_px.shape)
        img = syn.render_board_image(cam, board, T, corner_noise_px=offsets, blur_px=1.0)
        corners, ids, _, _ = detector.detectBoard(img)
        assert ids is not None and len(ids) >= board.n_corners // 2
        corners = cv2.cornerSubPix(img, corners.astype(np.float32), (3, 3), (-1, -1),
                                   (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 100, 1e-6))
        errors.append(corners.reshape(-1, 2) - (exact_px + offsets)[ids.ravel()])
    e = np.concatenate(errors)
    assert np.sqrt(np.mean(np.sum(e ** 2, axis=1))) < 0.07
    assert np.abs(e).max() < 0.15


def test_render_has_a_quiet_zone_and_background():
    cam, board = syn.default_camera("paper"), syn.DEMO_BOARD
    T = syn.random_poses(board, cam, (0.9, 1.2), 1, _rng(12))[0]
    img = syn.render_board_image(cam, board, T, background=90.0)
    # The board never fills the image: its border rows/columns show the background.
    assert np.all(img[0] == 90) and np.all(img[-1] == 90) and np.all(img[:, 0] == 90) and np.all(img[:, -1] == 90)
    # Half a square outside the outer corners (inside the quiet zone): white.
    s = board.square_m
    probe_b = np.array([[-1.5 * s, -1.5 * s, 0], [(board.cols + 0.5) * s, (board.rows + 0.5) * s, 0]])
    u, v = np.rint(cam.project(probe_b @ T[:3, :3].T + T[:3, 3])).astype(int).T
    assert np.all(img[v, u] == round(syn.WHITE_GRAY))


def test_png_round_trip():
    img = (np.arange(48 * 64) % 251).astype(np.uint8).reshape(48, 64)
    png = syn.encode_png(img)
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    np.testing.assert_array_equal(cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_UNCHANGED), img)


# --------------------------------------------------------------------------- the demo

@pytest.fixture(scope="module")
def demo():
    return syn.demo_sessions(_rng(2024))


def test_demo_structure_and_truth(demo):
    sessions, truth = demo
    assert [s["label"] for s in sessions] == ["60-90cm", "90-120cm", "120-150cm"]
    assert [s["range_cm"] for s in sessions] == [(60, 90), (90, 120), (120, 150)]
    assert truth.camera == syn.default_camera("paper") and truth.board == syn.DEMO_BOARD
    assert len(truth.images) == 36
    for s in sessions:
        assert len(s["images"]) == 12
        for name, png in s["images"]:
            t = truth.images[name]
            assert t.session == s["label"] and png[:4] == b"\x89PNG"
            np.testing.assert_allclose(t.sigma_px, syn.DEMO_SIGMA.sigma_px(t.range_m))
            np.testing.assert_allclose(t.corners_exact_px, syn.project_corners(truth.camera, truth.board, t.T_cam_board)[0])
    # sigma decreases with range like the paper's data (~0.42, ~0.29, ~0.15 px)
    rms = [s["truth"]["rms_sigma_px"] for s in sessions]
    assert rms[0] > rms[1] > rms[2] > 0.1
    np.testing.assert_allclose(rms, [0.42, 0.29, 0.16], atol=0.03)


def test_demo_is_detectable_at_all_ranges_and_corners_sit_at_the_truth(demo):
    # Oracle: OpenCV's detector on the decoded PNGs vs the drawn corners (exact + offset).
    # Blur 0.5 px and gray noise 1.5 make the detector add its own error: measured ~0.035 px
    # per axis; tolerance 0.06 px per axis, far below the 0.13-0.49 px of the known sigma.
    sessions, truth = demo
    board = truth.board
    for s in sessions:
        errors, n_found = [], 0
        for name, png in s["images"]:
            img = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_GRAYSCALE)
            t = truth.images[name]
            sq = np.linalg.norm(np.diff(t.corners_exact_px.reshape(board.rows, board.cols, 2), axis=1), axis=2)
            assert sq.min() >= 12                   # detectable squares even at 150 cm
            found = _detect(img, board, t.corners_px, win=int(np.clip(0.3 * sq.min(), 3, 9)))
            if found is not None:
                n_found += 1
                errors.append(found - t.corners_px)
        assert n_found >= 11, s["label"]
        assert np.all(np.concatenate(errors).std(axis=0) < 0.06), s["label"]


def test_demo_is_deterministic():
    a, _ = syn.demo_sessions(_rng(99), n_per_session=2)
    b, _ = syn.demo_sessions(_rng(99), n_per_session=2)
    c, _ = syn.demo_sessions(_rng(100), n_per_session=2)
    def pngs(sessions):
        return [png for s in sessions for _, png in s["images"]]
    assert pngs(a) == pngs(b)
    assert pngs(a) != pngs(c)


# --------------------------------------------------------------------------- bent boards

def test_bent_board_corners_follow_the_formula_and_a_render_shows_them():
    cam, board = syn.default_camera("radtan"), BoardSpec.chessboard(9, 6, 30.0)
    ids = np.arange(board.n_corners)
    flat = board.object_points_m(ids)
    bent = syn.bent_board_points_m(board, ids, (3.0, 1.5))
    # oracle: the formula by hand: 0 at the grid's corners, bx at the middle of the top row
    # (u = 0, v = -1), bx + by (1 - v^2) at column 4, row 2
    np.testing.assert_array_equal(bent[:, :2], flat[:, :2])
    assert bent[0, 2] == 0.0 and bent[-1, 2] == 0.0
    u = 2 * 4 / 8 - 1                  # column 4 of 0..8: u = 0
    assert bent[4, 2] == pytest.approx(0.003 * (1 - u * u))            # top row: v = -1
    v = 2 * 2 / 5 - 1                  # row 2 of 0..5
    assert bent[4 + 9 * 2, 2] == pytest.approx(0.003 + 0.0015 * (1 - v * v))
    np.testing.assert_array_equal(syn.bent_board_points_m(board, ids), flat)   # default: flat

    T = syn.random_poses(board, cam, (0.5, 0.7), 1, _rng(21), max_tilt_deg=25)[0]
    bent_px = syn.project_corners(cam, board, T, bend_mm=(3.0, 1.5))[0]
    flat_px = syn.project_corners(cam, board, T)[0]
    # oracle: cv2.projectPoints of the bent points (project_corners' own projection)
    ref = cv2.projectPoints(bent, cv2.Rodrigues(T[:3, :3])[0], T[:3, 3], cam.camera_matrix(),
                            cam.opencv_distortion())[0][:, 0]
    np.testing.assert_allclose(bent_px, ref, atol=1e-9)
    assert np.abs(bent_px - flat_px).max() > 0.2          # the bow is visible in the image
    # oracle: OpenCV's detector on the render: corners where the bent board puts them, within
    # the renderer's measured accuracy (0.03 px rms; bound 0.06 px), not where the flat one would
    img = syn.render_board_image(cam, board, T, blur_px=1.0, bend_mm=(3.0, 1.5))
    found = _detect(img, board, bent_px)
    assert found is not None
    assert np.sqrt(np.mean(np.sum((found - bent_px) ** 2, axis=1))) < 0.06
    assert np.sqrt(np.mean(np.sum((found - flat_px) ** 2, axis=1))) > 0.1

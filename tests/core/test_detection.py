"""Tests of core/detection.py on real photographs (tests/data) and rendered boards.

Every numeric assertion names its oracle and tolerance.
"""

import json
import zlib
from pathlib import Path

import cv2
import numpy as np
import pytest

import camsensor.core.detection as detection
from camsensor.core.board import BoardSpec
from camsensor.core.colour_offset import remove_colour_offset
from camsensor.core.corner_refinement import refine
from camsensor.core.corners_file import detections_from_corners_json
from camsensor.core.detection import Detection, decode_image, detect, detect_bytes

DATA = Path(__file__).resolve().parents[1] / "data"
LEFT = sorted((DATA / "opencv_left_right").glob("left*.jpg"))
GOPRO = sorted((DATA / "pycalib_charuco_gopro_720p").glob("*.jpg"))
STUDIO = sorted((DATA / "pycalib_chessboard_1080p").glob("*.jpg"))
BOARD_9x6 = BoardSpec.chessboard(9, 6, 25)
CHARUCO = BoardSpec.parse("charuco:18x9:20:15:DICT_4X4_250")
PUBLISHED_LEFT_FX = 535.91573      # tests/data/opencv_left_right/reference/left_intrinsics.yml
PUBLISHED_GOPRO = {"fx": 586.82909, "rms": 0.30110}   # tests/data/README.md (pycalib notebook)


def gray(path):
    return cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)


def calibrate(corners, ids, board, size, flags=cv2.CALIB_FIX_ASPECT_RATIO):
    """cv2.calibrateCamera as an independent oracle: (rms, fx, residual sigma per axis (2,))."""
    objs = [board.object_points_m(i).astype(np.float32) for i in ids]
    imgs = [c.astype(np.float32).reshape(-1, 1, 2) for c in corners]
    rms, K, dist, rvecs, tvecs = cv2.calibrateCamera(objs, imgs, size, None, None, flags=flags)
    res = np.concatenate([im.reshape(-1, 2) - cv2.projectPoints(o, r, t, K, dist)[0].reshape(-1, 2)
                          for o, im, r, t in zip(objs, imgs, rvecs, tvecs)])
    return rms, K[0, 0], res.std(axis=0)


@pytest.fixture(scope="module")
def left_images():
    return [gray(p) for p in LEFT]


@pytest.fixture(scope="module")
def left_detections(left_images):
    return [detect(im, BOARD_9x6, name=p.name) for im, p in zip(left_images, LEFT)]


# ------------------------------------------------------------------ chessboards

def test_left_images_all_found(left_detections):
    assert len(left_detections) == 13
    for det in left_detections:
        assert det.found and det.reason is None, det.reason
        assert det.corners_px.shape == (54, 2)
        assert np.array_equal(det.ids, np.arange(54))
        assert det.image_size_px == (640, 480)
        assert det.detector == "classic"
        assert 15 < det.square_px < 60


def test_left_corner_accuracy_against_calibration_oracle(left_detections):
    rms, fx, sigma = calibrate([d.corners_px for d in left_detections], [d.ids for d in left_detections],
                               BOARD_9x6, (640, 480))
    # Oracle: cv2.calibrateCamera(FIX_ASPECT_RATIO) residuals. Measured 0.116 / 0.117 px per
    # axis; the best toolboxes reach ~0.12 px, bare cornerSubPix(11x11) gives 0.21 / 0.35.
    assert np.all(sigma <= 0.125), sigma
    # The published fx (535.92) comes from OpenCV's sample, whose 23x23-pixel window makes two
    # corners (left02, left13) jump several pixels; that pipeline reproduced here gives ~536.1,
    # and ~533.6 once those two images are left out. Our corners give ~533.4 on all 13.
    # Oracle: the sample's own pipeline on the 11 clean images; tolerance 0.5 px (about
    # 1.3 standard deviations of fx, which calibrateCameraExtended puts at ~0.38 px).
    clean = [i for i, p in enumerate(LEFT) if p.name not in ("left02.jpg", "left13.jpg")]
    sample = [_opencv_sample_corners(gray(LEFT[i])) for i in clean]
    _, fx_sample_clean, _ = calibrate(sample, [np.arange(54)] * len(clean), BOARD_9x6, (640, 480))
    _, fx_ours_clean, _ = calibrate([left_detections[i].corners_px for i in clean], [np.arange(54)] * len(clean),
                                    BOARD_9x6, (640, 480))
    assert abs(fx_ours_clean - fx_sample_clean) < 0.5, (fx_ours_clean, fx_sample_clean)
    assert abs(fx - fx_ours_clean) < 0.5, (fx, fx_ours_clean)


def _opencv_sample_corners(image):
    """What OpenCV's calibration sample does: classic detector + cornerSubPix (11, 11)."""
    ok, c = cv2.findChessboardCorners(image, (9, 6), flags=cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE)
    assert ok
    c = cv2.cornerSubPix(image, c, (11, 11), (-1, -1), (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 30, 1e-4))
    return c.reshape(-1, 2)


def test_published_left_fx_is_reproduced_by_the_sample_pipeline(left_images):
    # Harness check: the published number is what OpenCV's sample pipeline gives on these
    # files. Oracle: left_intrinsics.yml; tolerance 0.5 px (the brief's; measured 0.19 px).
    corners = [_opencv_sample_corners(im) for im in left_images]
    _, fx, _ = calibrate(corners, [np.arange(54)] * 13, BOARD_9x6, (640, 480))
    assert abs(fx - PUBLISHED_LEFT_FX) < 0.5


def test_canonical_order_matches_opencv_classic_and_sb(left_images, left_detections):
    for im, det in zip(left_images, left_detections):
        # OpenCV's classic detector orders a 9x6 board with the dark inner square at corner 0:
        # same ids as ours, within the refinement shift (oracle: OpenCV; tolerance 1.5 px).
        ok, raw = cv2.findChessboardCorners(im, (9, 6), flags=cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE)
        assert np.abs(raw.reshape(-1, 2) - det.corners_px).max() < 1.5
    for i in (0, 3, 8):
        sb = detect(left_images[i], BOARD_9x6, method="sb")
        # SB returns the board rotated by 180 degrees; after canonical ordering and the same
        # refinement both agree (oracle: the classic path; tolerance 0.01 px, the fit's
        # start-independence is ~1e-4 px).
        assert sb.detector == "sb"
        assert np.abs(sb.corners_px - left_detections[i].corners_px).max() < 0.01


def test_canonical_order_is_physical_under_180_degree_rotation(left_images, left_detections):
    # Rotating the photo by 180 degrees must not change which physical corner gets which id.
    # Oracle: the exact pixel map (u, v) -> (w - 1 - u, h - 1 - v); tolerance 0.01 px.
    for i in (0, 5, 11):
        rotated = np.ascontiguousarray(left_images[i][::-1, ::-1])
        det = detect(rotated, BOARD_9x6)
        expected = np.array([639.0, 479.0]) - left_detections[i].corners_px
        assert np.abs(det.corners_px - expected).max() < 0.01


def test_board_frame_is_right_handed_and_faces_the_camera(left_detections):
    # Oracle: cv2.solvePnP with the published intrinsics; the board's z axis (its normal)
    # must point away from the camera in every image (positive z component of R[:, 2]).
    fs = cv2.FileStorage(str(DATA / "opencv_left_right/reference/left_intrinsics.yml"), cv2.FILE_STORAGE_READ)
    K, dist = fs.getNode("camera_matrix").mat(), fs.getNode("distortion_coefficients").mat()
    obj = BOARD_9x6.object_points_m()
    for det in left_detections:
        ok, rvec, tvec = cv2.solvePnP(obj, det.corners_px, K, dist)
        R, _ = cv2.Rodrigues(rvec)
        assert ok and R[2, 2] > 0.3 and tvec[2, 0] > 0


def test_auto_falls_back_to_sb(monkeypatch, left_images):
    # left05: SB finds nothing, classic does; auto therefore uses classic.
    left05 = left_images[[p.name for p in LEFT].index("left05.jpg")]
    sb = detect(left05, BOARD_9x6, method="sb")
    assert not sb.found and "no chessboard of 9x6" in sb.reason
    assert detect(left05, BOARD_9x6, method="auto").detector == "classic"
    # And when classic fails, auto goes on to SB (classic disabled here).
    monkeypatch.setattr(detection.cv2, "findChessboardCorners", lambda *a, **k: (False, None))
    det = detect(left_images[0], BOARD_9x6, method="auto")
    assert det.found and det.detector == "sb"
    assert not detect(left_images[0], BOARD_9x6, method="classic").found


@pytest.mark.parametrize("cols,rows", [(8, 6), (9, 5)])
def test_wrong_grid_size_is_reported(left_images, cols, rows):
    det = detect(left_images[0], BoardSpec.chessboard(cols, rows, 25))
    assert not det.found
    assert "check the board size" in det.reason


def render_board(cols, rows, square_px, H_extra, size=(640, 480), rng=None):
    """A rendered chessboard with cols x rows inner corners; returns (image, true corners (N, 2)).

    Squares are drawn 8x supersampled, warped by H_extra (board px -> image px), then
    reduced with INTER_AREA (anti-aliasing); the dark square is at the top-left, so
    for cols + rows odd the canonical corner 0 is the top-left inner corner.
    """
    ss = 8
    w_b, h_b = (cols + 3) * square_px, (rows + 3) * square_px
    board = np.full((h_b * ss, w_b * ss), 235, np.uint8)
    for j in range(rows + 1):
        for i in range(cols + 1):
            if (i + j) % 2 == 0:
                x0, y0 = (i + 1) * square_px * ss, (j + 1) * square_px * ss
                board[y0:y0 + square_px * ss, x0:x0 + square_px * ss] = 20
    S = np.diag([1.0 / ss, 1.0 / ss, 1.0])
    # Pixel-centre convention: supersampled pixel centre (k + 0.5) / ss - 0.5 in the final image.
    T = np.array([[1, 0, (1 / ss - 1) / 2], [0, 1, (1 / ss - 1) / 2], [0, 0, 1]])
    H_big = np.linalg.inv(S) @ H_extra @ T @ S                     # supersampled board -> supersampled image
    big = cv2.warpPerspective(board, H_big, (size[0] * ss, size[1] * ss), flags=cv2.INTER_LINEAR,
                              borderValue=128)
    image = cv2.resize(big, size, interpolation=cv2.INTER_AREA)
    if rng is not None:
        image = np.clip(image + rng.normal(0, 2.0, image.shape), 0, 255).astype(np.uint8)
    i, j = np.meshgrid(np.arange(cols), np.arange(rows))
    # A corner at board pixel edge (x, y) is at supersampled pixel-centre coordinate x * ss - 0.5;
    # warpPerspective maps pixel centres by H_big; INTER_AREA by ss maps D -> (D + 0.5) / ss - 0.5.
    board_pts = np.stack([(i.ravel() + 2) * square_px * ss - 0.5, (j.ravel() + 2) * square_px * ss - 0.5], 1)
    D = cv2.perspectiveTransform(board_pts.reshape(-1, 1, 2).astype(np.float64), H_big).reshape(-1, 2)
    true = (D + 0.5) / ss - 0.5
    return image, true


def _homography(angle_deg, shift, tilt=0.0):
    a = np.deg2rad(angle_deg)
    return np.array([[np.cos(a), -np.sin(a), shift[0]], [np.sin(a), np.cos(a), shift[1]], [tilt, 0, 1.0]])


def test_rendered_board_truth_and_order():
    rng = np.random.default_rng(7)
    image, true = render_board(9, 6, 36, _homography(8, (150, 40), 1e-4), rng=rng)
    det = detect(image, BOARD_9x6)
    assert det.found, det.reason
    # Oracle: the rendering's exact corners (dark square at the top-left -> corner 0 there);
    # tolerance 0.05 px (anti-aliased rendering + noise sigma 2 grey levels; measured 0.022).
    assert np.abs(det.corners_px - true).max() < 0.05


@pytest.mark.parametrize("cols,rows,angle", [(7, 5, 0), (7, 5, 180), (6, 6, 90), (6, 6, 270)])
def test_symmetric_board_ordered_by_the_image(cols, rows, angle):
    # 7x5 (cols + rows even) is 180-degree symmetric, 6x6 also 90-degree symmetric: the ids
    # follow the image, rows running left-to-right. Oracle: the rendering; corner 0 must be the
    # rendered corner nearest the image's top-left, corner cols - 1 the one to its right.
    centre = np.array([320.0, 240.0])
    H = _homography(angle + 5, (0, 0))
    square = 40
    offset = centre - cv2.perspectiveTransform(np.array([[[(cols + 3) * square / 2, (rows + 3) * square / 2]]]),
                                               H).reshape(2)
    H[:2, 2] = offset
    image, true = render_board(cols, rows, square, H)
    det = detect(image, BoardSpec.chessboard(cols, rows, 25))
    assert det.found, det.reason
    top_left = true[np.argmin(true.sum(axis=1))]
    assert np.linalg.norm(det.corners_px[0] - top_left) < 0.1
    row = det.corners_px[cols - 1] - det.corners_px[0]
    assert row[0] > 0 and abs(row[1]) < abs(row[0])


# ------------------------------------------------------------------ ChArUco

@pytest.fixture(scope="module")
def gopro_detections():
    return [detect(gray(p), CHARUCO, name=p.name) for p in GOPRO]


def test_charuco_gopro_counts_ids_and_calibration(gopro_detections):
    for det in gopro_detections:
        assert det.found and det.detector == "charuco"
        assert 132 <= det.n_corners <= 136          # oracle: the brief / OpenCV's own detector (132-136)
        assert np.all(np.diff(det.ids) > 0) and det.ids.min() >= 0 and det.ids.max() < CHARUCO.n_corners
    rms, fx, _ = calibrate([d.corners_px for d in gopro_detections], [d.ids for d in gopro_detections],
                           CHARUCO, (1280, 720), flags=cv2.CALIB_FIX_ASPECT_RATIO | cv2.CALIB_RATIONAL_MODEL)
    # Oracle: the published pycalib calibration (OpenCV's ChArUco corners): fx within 0.5 px,
    # and our refinement no worse than its rms (measured 0.292 vs 0.301).
    assert abs(fx - PUBLISHED_GOPRO["fx"]) < 0.5
    assert rms <= PUBLISHED_GOPRO["rms"]


def test_charuco_partial_view(gopro_detections):
    image = gray(GOPRO[0])
    x0, y0 = 300, 0
    crop = np.ascontiguousarray(image[y0:, x0:x0 + 500])
    det = detect(crop, CHARUCO)
    assert det.found and 6 <= det.n_corners < gopro_detections[0].n_corners
    # Same physical corners, same ids: oracle the full image's detection; tolerance 0.05 px
    # (same refinement on the same pixels, away from the crop border).
    full = gopro_detections[0]
    common, i_full, i_crop = np.intersect1d(full.ids, det.ids, return_indices=True)
    assert common.size == det.n_corners
    moved = full.corners_px[i_full] - [x0, y0] - det.corners_px[i_crop]
    assert np.median(np.abs(moved)) < 0.05
    tiny = np.ascontiguousarray(image[300:360, 600:660])
    det = detect(tiny, CHARUCO)
    assert not det.found and "at least 6" in det.reason


# ------------------------------------------------------------------ large images

def test_large_image_path_matches_full_resolution_refinement():
    board = BoardSpec.chessboard(10, 7, 160)
    image = gray(STUDIO[0])
    scale = 2.4                                   # 1920x1080 -> 4608x2592 (11.9 MP)
    big = cv2.resize(image, None, fx=scale, fy=scale, interpolation=cv2.INTER_CUBIC)
    assert big.size > detection.LARGE_IMAGE_PX
    det = detect(big, board)
    assert det.found and det.image_size_px == (4608, 2592)
    # Oracle: full-resolution refinement started from the 1080p detection mapped to 12 MP
    # (an independent start, no reduced image involved); tolerance 0.05 px (issue 6).
    small = detect(image, board)
    start = ((small.corners_px + 0.5) * scale - 0.5).reshape(7, 10, 2)
    reference, _, _ = refine(big, start)
    reference, _ = remove_colour_offset(reference, np.arange(70), board)   # as detect does
    assert np.abs(det.corners_px - reference).max() < 0.05
    assert np.abs(det.corners_px - start.reshape(-1, 2)).max() < 1.0   # and it is the same board


# ------------------------------------------------------------------ bad inputs and formats

def _png(array):
    ok, buf = cv2.imencode(".png", array)
    assert ok
    return buf.tobytes()


def test_unreadable_inputs_give_reasons():
    data = LEFT[0].read_bytes()
    cases = {
        b"": "not a readable image",
        b"hello, this is text": "not a readable image (PNG/JPEG/TIFF/BMP expected)",
        data[: len(data) // 2]: "truncated JPEG",
        b"\x89PNG\r\n\x1a\n" + b"\x00" * 40: "damaged PNG file (cannot read the image size from its header)",
    }
    for blob, reason in cases.items():
        det = detect_bytes(blob, BOARD_9x6, name="x")
        assert not det.found and reason in det.reason, (blob[:10], det.reason)
        with pytest.raises(ValueError):
            decode_image(blob)


def test_decompression_bomb_refused_before_decoding():
    # A PNG header claiming 20000 x 20000 px followed by no pixel data: refused from the header.
    ihdr = b"IHDR" + (20000).to_bytes(4, "big") * 2 + b"\x08\x00\x00\x00\x00"
    header = b"\x89PNG\r\n\x1a\n\x00\x00\x00\x0d" + ihdr + zlib.crc32(ihdr).to_bytes(4, "big")
    det = detect_bytes(header + b"\x00" * 100, BOARD_9x6)
    assert not det.found and "(400.0 megapixels), the limit is 50 megapixels" in det.reason
    assert det.image_size_px == (20000, 20000)
    with pytest.raises(ValueError, match="the limit is 0.005 megapixels"):
        decode_image(_png(np.zeros((100, 100), np.uint8)), max_pixels=5000)


def test_no_board_and_wrong_grid_through_bytes():
    blank = _png(np.full((480, 640), 128, np.uint8))
    det = detect_bytes(blank, BOARD_9x6)
    assert not det.found and det.reason.startswith("no chessboard of 9x6 inner corners found")
    det = detect_bytes(LEFT[0].read_bytes(), BoardSpec.chessboard(8, 6, 25))
    assert not det.found and "check the board size" in det.reason


def test_16bit_and_rgba_png_detect_like_8bit(left_images, left_detections):
    im = left_images[0]
    deep = _png(im.astype(np.uint16) * 257)                       # full 16-bit range
    twelve = _png(im.astype(np.uint16) * 16)                      # 12-bit data in a 16-bit file
    bgra = _png(np.dstack([im, im, im, np.full_like(im, 255)]))
    for blob in (deep, twelve, bgra):
        det = detect_bytes(blob, BOARD_9x6)
        # Oracle: the 8-bit detection; tolerance 0.02 px (rounding of the 8-bit conversion).
        assert det.found and np.abs(det.corners_px - left_detections[0].corners_px).max() < 0.02
    assert decode_image(deep).dtype == np.uint8


def test_transparent_background_composited_over_white():
    image, _ = render_board(9, 6, 36, _homography(0, (150, 60)))
    alpha = np.where(image > 200, 0, 255).astype(np.uint8)          # light squares and margin transparent
    bgra = np.dstack([np.where(alpha == 0, 0, image)] * 3 + [alpha])  # their colour stored as black
    assert detect_bytes(_png(bgra), BOARD_9x6).found


# ------------------------------------------------------------------ caching and pre-detected corners

def test_detection_dict_round_trip(left_detections):
    for det in (left_detections[0], Detection("bad.jpg", False, "no chessboard", (640, 480))):
        back = Detection.from_dict(json.loads(json.dumps(det.to_dict())))
        assert back.found == det.found and back.reason == det.reason and back.name == det.name
        assert back.image_size_px == det.image_size_px and back.detector == det.detector
        assert np.array_equal(back.corners_px, det.corners_px) and np.array_equal(back.ids, det.ids)
        assert back.square_px == det.square_px


def _doc(images, board=None):
    return {"image_size_px": [640, 480],
            "board": board or {"type": "chessboard", "cols": 9, "rows": 6, "square_mm": 25},
            "images": images}


def test_corners_json_valid_and_omitted_ids(left_detections):
    full = left_detections[0].corners_px
    doc = _doc([
        {"name": "a.jpg", "session": "60-90cm", "corners_px": full.tolist()},
        {"name": "b.jpg", "corners_px": full[[5, 2, 9, 40]].tolist(), "ids": [5, 2, 9, 40]},
        {"name": "c.jpg", "session": "90-120cm", "corners_px": full[:3].tolist(), "ids": [0, 1, 2]},
    ])
    board, size, items = detections_from_corners_json(json.loads(json.dumps(doc)))
    assert board == BOARD_9x6 and size == (640, 480)
    (na, sa, a), (nb, sb, b), (nc, sc, c) = items
    assert (na, sa, nb, sb, sc) == ("a.jpg", "60-90cm", "b.jpg", None, "90-120cm")
    assert a.found and a.detector == "given" and np.array_equal(a.ids, np.arange(54))
    assert np.array_equal(a.corners_px, full)
    assert b.found and list(b.ids) == [2, 5, 9, 40]                      # sorted, corners follow
    assert np.array_equal(b.corners_px, full[[2, 5, 9, 40]])
    assert not c.found and "at least 4" in c.reason


@pytest.mark.parametrize("mutate,message", [
    (lambda d: d.pop("board"), "missing board"),
    (lambda d: d.update(image_size_px=[640]), "image_size_px must be"),
    (lambda d: d.update(image_size_px=[640.5, 480]), "image_size_px must be"),
    (lambda d: d.update(images=[]), "non-empty list"),
    (lambda d: d["images"][0].update(corners_px="nope"), "corners_px must be a list"),
    (lambda d: d["images"][0].update(corners_px=[[1, 2, 3]] * 54), r"corners_px\[0\] must be \[u, v\]"),
    (lambda d: d["images"][0].update(corners_px=[["1", 2]] * 54), r"corners_px\[0\] must be \[u, v\]"),
    (lambda d: d["images"][0].update(ids=list(range(53)) + [54]), "id 54 is out of range"),
    (lambda d: d["images"][0].update(ids=list(range(53)) + [3]), "id 3 appears more than once"),
    (lambda d: d["images"][0].update(ids=list(range(50))), "54 corners_px but 50 ids"),
    (lambda d: d["images"][0].update(ids=[float(i) for i in range(54)]), "ids must be a list of whole numbers"),
    (lambda d: d["images"][0]["corners_px"].__setitem__(7, [700.0, 10.0]), "corner 7 at \\(700, 10\\) px lies outside"),
    (lambda d: d["images"][0].update(corners_px=d["images"][0]["corners_px"][:20]), "20 corners without ids"),
    (lambda d: d["images"].append(dict(d["images"][0])), "appears twice"),
    (lambda d: d["images"][0].pop("name"), "name must be a non-empty string"),
    (lambda d: d["images"][0].update(session=5), "session must be a string"),
    (lambda d: d.update(board={"type": "chessboard", "cols": 9, "rows": 1, "square_mm": 25}), "at least 2 x 2"),
])
def test_corners_json_malformed(left_detections, mutate, message):
    doc = _doc([{"name": "a.jpg", "corners_px": left_detections[0].corners_px.tolist()}])
    mutate(doc)
    with pytest.raises(ValueError, match=message):
        detections_from_corners_json(doc)


def test_bad_arguments_raise():
    with pytest.raises(ValueError, match="unknown detection method"):
        detect(np.zeros((100, 100), np.uint8), BOARD_9x6, method="fast")
    with pytest.raises(ValueError, match="BoardSpec"):
        detect(np.zeros((100, 100), np.uint8), "chessboard:9x6:25")

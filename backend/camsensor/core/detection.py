"""Image -> board corners: chessboards (OpenCV classic and SB detectors) and ChArUco boards.

Pure: takes bytes or numpy arrays, never touches the file system.

Pipeline for a chessboard image:
1. Find the grid (OpenCV). Images larger than `LARGE_IMAGE_PX` are searched on a
   copy reduced to about `FIND_IMAGE_PX`; the corners are then refined at full
   resolution (issue 6: ~10x faster on 12 MP photos, same corners).
2. Reject a grid that is part of a larger board (the classic detector happily
   returns an 8x6 sub-grid of a 9x6 board): the squares beyond the grid are sampled.
3. Canonical ordering (see `_canonical_grid`).
4. Sub-pixel refinement by a saddle-point fit (see `_saddle_refine`) in a window
   chosen from the apparent square size. Measured on OpenCV's 13 left images with
   cv2.calibrateCamera(FIX_ASPECT_RATIO) as the oracle, residual sigma per axis (u, v):
   classic corners unrefined 0.247/0.233 px, cornerSubPix with the tutorials' fixed
   (11, 11) half-window 0.210/0.351 (two corners jump to a neighbouring edge),
   cornerSubPix with a half-window of 0.3 x square 0.124/0.126, this saddle fit 0.116/0.117.
   On every real set in tests/data the result is at most 1% above the best of cornerSubPix
   over full windows 3x3..31x31 (winSize (1, 1)..(15, 15)) and of the bare saddle fit over
   window fractions 0.1..0.4 (bench/bench_detection.py prints the table;
   tests/core/test_detection_accuracy.py checks it). A corner whose start is further off
   than the window (classic's corner 50 of right12.jpg starts 4.3 px away) is restarted
   from cornerSubPix in a larger window, see `_refine`.
5. Boards cut by the image border: see `detect`.

method "auto": classic first (fast, and its corners refine as well as SB's), SB
when classic finds nothing or finds a grid that fails the checks. "Better" is thus
decided by success and the grid checks, not by a race: the refinement step is the
same for both, so their accuracy after refinement is the same within noise.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numpy as np

from camsensor.core.board import BoardSpec
from camsensor.core.decode import MAX_PIXELS, decode_image, image_size_px, to_gray8
from camsensor.core.opencv import cv2

__all__ = [
    "Detection", "decode_image", "to_gray8", "detect", "detect_bytes",
    "detections_from_corners_json", "MAX_PIXELS", "LARGE_IMAGE_PX", "FIND_IMAGE_PX", "METHODS",
]

LARGE_IMAGE_PX = 2_500_000     # above this, find the board on a reduced image
FIND_IMAGE_PX = 1_200_000      # size of that reduced image
MIN_CHARUCO_CORNERS = 6
MIN_GIVEN_CORNERS = 4
METHODS = ("auto", "classic", "sb")
MAX_IRREGULARITY = 0.3         # see _irregularity

# Window half-size as a fraction of the image's smallest corner spacing (Chebyshev distance
# to the nearest grid neighbour; one axis-aligned square window per image, see _refine).
# Measured on the left images (residual sigma u/v, px): 0.1 -> 0.126/0.125, 0.15 -> 0.118/0.119,
# 0.2 -> 0.116/0.117, 0.25 -> 0.115/0.116, 0.3 -> 0.116/0.116, 0.35 -> 0.117/0.117;
# 0.2 keeps a margin from the neighbouring corners.
SADDLE_WINDOW_FRACTION = 0.2
SUBPIX_WINDOW_FRACTION = 0.3   # the cornerSubPix restart for corners the saddle fit rejects
REFINE_AGREE_PX = 1.0          # saddle fit vs that cornerSubPix restart: further apart, keep cornerSubPix


def _classic_flags() -> int:   # functions, not constants: cv2 is imported on first use
    return cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE


def _sb_flags() -> int:
    return cv2.CALIB_CB_EXHAUSTIVE | cv2.CALIB_CB_ACCURACY


@dataclass
class Detection:
    name: str
    found: bool
    reason: str | None                       # None when found; else a user-facing sentence
    image_size_px: tuple[int, int] | None    # (w, h)
    corners_px: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))  # (N, 2), 0,0 = centre of top-left pixel
    ids: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))   # (N,) board corner ids, ascending
    detector: str | None = None              # "classic" | "sb" | "charuco" | "given"
    square_px: float | None = None           # smallest neighbouring-corner distance (px)

    def __post_init__(self):
        self.corners_px = np.asarray(self.corners_px, dtype=np.float64).reshape(-1, 2)
        self.ids = np.asarray(self.ids, dtype=int).reshape(-1)
        if self.image_size_px is not None:
            self.image_size_px = (int(self.image_size_px[0]), int(self.image_size_px[1]))

    @property
    def n_corners(self) -> int:
        return int(self.ids.size)

    def to_dict(self) -> dict:
        return {
            "name": self.name,
            "found": bool(self.found),
            "reason": self.reason,
            "image_size_px": None if self.image_size_px is None else list(self.image_size_px),
            "corners_px": self.corners_px.tolist(),
            "ids": [int(i) for i in self.ids],
            "detector": self.detector,
            "square_px": None if self.square_px is None else float(self.square_px),
        }

    @classmethod
    def from_dict(cls, d: dict) -> "Detection":
        if not isinstance(d, dict) or "found" not in d:
            raise ValueError("a cached detection must be an object with at least 'found'")
        corners = np.asarray(d.get("corners_px") or [], dtype=np.float64).reshape(-1, 2)
        ids = np.asarray(d.get("ids") or [], dtype=int)
        if ids.size != len(corners):
            raise ValueError(f"cached detection has {len(corners)} corners but {ids.size} ids")
        size = d.get("image_size_px")
        square = d.get("square_px")
        return cls(str(d.get("name", "")), bool(d["found"]), d.get("reason"),
                   None if size is None else (int(size[0]), int(size[1])), corners, ids,
                   d.get("detector"), None if square is None else float(square))


def _failed(name, reason, size=None, detector=None) -> Detection:
    return Detection(name, False, reason, size, detector=detector)


def duplicate_detection(name: str, first_name: str) -> Detection:
    """The not-found Detection of an image whose content is the same as `first_name`'s: one
    photo counted twice would double its corners' weight and shrink every standard error."""
    return _failed(name, f"same content as {first_name} (duplicate file)")


# ---------------------------------------------------------------- detection

def detect_bytes(data: bytes, board: BoardSpec, name: str = "", method: str = "auto",
                 max_pixels: int | None = None) -> Detection:
    """Find the corners of `board` in an encoded image (PNG, JPEG, TIFF, BMP or PGM/PPM bytes).

    Like `detect`, after decoding; see `detect` for the methods and the corner ordering.

    Parameters
    ----------
    data : bytes
        The encoded image file.
    board : BoardSpec
        The board to look for, e.g. ``BoardSpec.parse("chessboard:9x6:25")`` (inner
        corners cols x rows, square size in mm).
    name : str, optional
        Carried into the result (the file name).
    method : {"auto", "classic", "sb"}, optional
        Chessboard detector; "auto" tries classic, then SB. Ignored for ChArUco boards.
    max_pixels : int, optional
        Larger images are refused (found=False), to bound memory.

    Returns
    -------
    Detection
        found=True with `corners_px` (N, 2) (0, 0 = centre of the top-left pixel) and
        `ids` (N,); or found=False with a `reason` a user can act on. Unreadable bytes are
        a result, not an exception.

    Raises
    ------
    ValueError
        If `board` is not a BoardSpec or `method` is unknown (checked once the data decode).

    Examples
    --------
    A flat, sharp 10 x 7-square board (9 x 6 inner corners), 30 px squares:

    >>> import numpy as np
    >>> from camsensor.core.board import BoardSpec
    >>> from camsensor.core.detection import detect_bytes
    >>> from camsensor.core.synthetic import encode_png
    >>> squares = (np.indices((7, 10)).sum(axis=0) % 2 * 255).astype(np.uint8)
    >>> img = np.pad(np.kron(squares, np.ones((30, 30), np.uint8)), 30, constant_values=255)
    >>> d = detect_bytes(encode_png(img), BoardSpec.parse("chessboard:9x6:25"), name="flat.png")
    >>> d.found, d.n_corners, d.image_size_px
    (True, 54, (360, 270))
    >>> d.corners_px[0].round(1).tolist()          # between pixels 59 and 60
    [59.5, 59.5]
    >>> bad = detect_bytes(b"not an image", BoardSpec.parse("chessboard:9x6:25"))
    >>> bad.found, bad.reason
    (False, 'not a readable image (PNG/JPEG/TIFF/BMP expected)')
    """
    try:
        image = decode_image(data, max_pixels=max_pixels)
    except ValueError as exc:
        return _failed(name, str(exc), image_size_px(data))
    return detect(image, board, name=name, method=method)


def detect(image: np.ndarray, board: BoardSpec, name: str = "", method: str = "auto") -> Detection:
    """Find and refine the corners of `board` in one image ((h, w) uint8 gray; other
    layouts are converted with `to_gray8`).

    Chessboards: method "auto" (classic, then SB if classic fails), "classic" or "sb".
    ChArUco boards always use cv2.aruco (the method is ignored).

    Board size convention: `board.cols` x `board.rows` inner corners, as OpenCV counts them;
    cols is the number of corners along a row (ids 0..cols-1 form the first row and run
    along the board frame's x axis). Swapping the two (a 12x13 board given as 13x12) finds
    the same corners: OpenCV matches the grid in either orientation and the board frame
    is then turned by 90 degrees, a rigid change of the board frame, so calibration and
    residuals are identical; only the ids (and x/y in the board frame) follow the order
    given. Nothing warns about it because nothing is wrong.

    Boards at the image border: when the normal search finds nothing, the search is
    repeated on a copy padded with the board's light colour (outer squares cut by the
    border close again), and then by findChessboardCornersSB(CALIB_CB_LARGER) for a board
    partly out of frame, whose visible grid is given ids only when exactly one placement
    on the board fits (see `_place_partial_grid`; detector "sb-partial"). Corners closer
    to the border than the refinement window are left out, so such a detection may hold
    fewer than cols x rows corners. When the placement is ambiguous (e.g. any partial view
    of a board with cols + rows even, which is 180-degree symmetric) the reason says that
    the board leaves the image border and how many corners are visible.

    Canonical ordering (chessboards): ids are row-major over the inner corners and the
    board frame is right-handed with z pointing into the board (away from the camera).
    When cols + rows is odd (e.g. 9x6) the colours break the 180-degree symmetry:
    corner 0 is the corner whose adjacent inner square (between corners 0, 1, cols,
    cols + 1) is the dark one, which is the same physical corner in every image
    (OpenCV's classic detector uses this convention; SB's output is rotated to it).
    When cols + rows is even (e.g. 7x5) the board is 180-degree symmetric, and when
    cols == rows also 90-degree symmetric: nothing on the board tells its corners
    apart, so the ordering is chosen from the image: rows run as close to
    left-to-right as possible (corner 0 is then the top-left one when the board is
    roughly upright). Such boards must not be rotated past 90 degrees between images.
    """
    if not isinstance(board, BoardSpec):
        raise ValueError("board must be a BoardSpec (e.g. BoardSpec.parse('chessboard:9x6:25'))")
    if method not in METHODS:
        raise ValueError(f"unknown detection method {method!r}: use one of {', '.join(METHODS)}")
    image = np.asarray(image)
    if image.ndim != 2 or image.dtype != np.uint8:
        image = to_gray8(image)
    image = np.ascontiguousarray(image)
    h, w = image.shape
    size = (int(w), int(h))
    if min(h, w) < 16:
        return _failed(name, f"image of {w}x{h} px is too small to hold a board", size)

    # Search on a reduced copy of large images; corners go back to full resolution
    # with OpenCV's pixel-centre convention: x_full = (x_small + 0.5) / scale - 0.5.
    scale = 1.0
    search = image
    if w * h > LARGE_IMAGE_PX:
        scale = math.sqrt(FIND_IMAGE_PX / (w * h))
        search = cv2.resize(image, (max(1, round(w * scale)), max(1, round(h * scale))),
                            interpolation=cv2.INTER_AREA)
        scale = search.shape[1] / w

    if board.type == "charuco":
        return _detect_charuco(image, search, scale, board, name, size)
    return _detect_chessboard(image, search, scale, board, name, size, method)


def _detect_chessboard(image, search, scale, board, name, size, method) -> Detection:
    problems = []
    for grid, detector in _find_chessboards(search, scale, board, method, problems):
        corners_px, square_px = _refine(image, grid)
        if corners_px is None:
            problems.append(f"board found but its corners could not be refined ({detector} detector)")
            continue
        return Detection(name, True, None, size, corners_px, np.arange(board.n_corners), detector, square_px)
    if problems:
        return _failed(name, problems[0], size)
    # Not found: perhaps the board's outer squares are cut by the image border (OpenCV's
    # detectors need the outer squares closed). Search again on a copy padded with the
    # board's light colour; the corners come back to the image's own pixel frame.
    pad = max(8, round(0.04 * max(search.shape)))
    light = int(np.percentile(search[::4, ::4], 99))
    padded = cv2.copyMakeBorder(search, pad, pad, pad, pad, cv2.BORDER_CONSTANT, value=light)
    offset = pad / scale                                        # padding in full-resolution pixels
    for grid, detector in _find_chessboards(padded, scale, board, method, problems):
        grid = grid - offset
        corners_px, ids, square_px = _refine_near_border(image, grid.reshape(-1, 2), np.arange(board.n_corners), board)
        if corners_px is None:
            break
        # All corners located, with canonical ids; those too close to the border for a
        # refinement window are left out (the detection is then partial, like a ChArUco one).
        return Detection(name, True, None, size, corners_px, ids, detector, square_px)
    # Still not found: a board partly out of frame.
    return _partial_chessboard(image, padded, scale, offset, board, name, size)


def _refine_near_border(image, corners_px, ids, board):
    """`_refine` for corners of `board` (`ids`), keeping only those whose refinement window
    (at least 2 px half-size) fits inside the image. Returns (corners, ids, square_px) or
    (None, None, None)."""
    h, w = image.shape
    grid = _id_grid(corners_px, ids, board)
    spacing = _spacing_linf(grid)
    finite = np.isfinite(spacing)
    if not finite.any():
        return None, None, None
    half = max(2, int(SADDLE_WINDOW_FRACTION * spacing[finite].min()))
    margin = np.minimum(np.minimum(grid[..., 0], w - 1 - grid[..., 0]), np.minimum(grid[..., 1], h - 1 - grid[..., 1]))
    with np.errstate(invalid="ignore"):
        grid[~(margin >= half + 1)] = np.nan                    # the window must not reach past the border
    keep = np.isfinite(grid).all(axis=2).ravel()
    if keep.sum() < MIN_GIVEN_CORNERS:
        return None, None, None
    refined, square_px = _refine(image, grid)
    if refined is None:
        return None, None, None
    return refined, np.flatnonzero(keep), square_px


def _cut_sides(image_shape, grid: np.ndarray, margin_px: float) -> dict:
    """{side: bool} for a (rows, cols, 2) grid in image order: True where the next row or
    column of corners beyond that side (extrapolated) would lie outside the image or
    within `margin_px` of its border (for most of that row), i.e. the board may continue
    out of view there."""
    h, w = image_shape
    ext = _extend_grid(grid, 1)
    rings = {"top": ext[0, 1:-1], "bottom": ext[-1, 1:-1], "left": ext[1:-1, 0], "right": ext[1:-1, -1]}
    # Most of the ring, not any point of it: the ends of the ring beside a cut side are out
    # of view too when the board is turned.
    return {side: bool(((p[:, 0] < margin_px) | (p[:, 0] > w - 1 - margin_px) | (p[:, 1] < margin_px)
                        | (p[:, 1] > h - 1 - margin_px)).mean() > 0.5) for side, p in rings.items()}


def _image_border_sides(image_shape, corners_px: np.ndarray, square_px: float) -> list[str]:
    """Which image borders ("top", "bottom", "left", "right") the board reaches: a corner
    within one square of that border."""
    h, w = image_shape
    c = corners_px[np.isfinite(corners_px).all(axis=1)]
    out = []
    for side, near in (("top", c[:, 1] < square_px), ("bottom", c[:, 1] > h - 1 - square_px),
                       ("left", c[:, 0] < square_px), ("right", c[:, 0] > w - 1 - square_px)):
        if near.any():
            out.append(side)
    return out


def _border_message(image, corners_px, board, n_visible) -> str:
    corners_px = np.asarray(corners_px, np.float64).reshape(-1, 2)
    square = _square_px(_id_grid(corners_px[:board.n_corners], np.arange(len(corners_px[:board.n_corners])), board)) \
        if len(corners_px) == board.n_corners else float("nan")
    if not math.isfinite(square):
        d = np.linalg.norm(corners_px[:, None] - corners_px[None], axis=2)
        d[d == 0] = np.inf
        square = float(np.median(d.min(axis=1)))
    sides = _image_border_sides(image.shape, corners_px, square) or ["edge"]
    verb = "leaves" if n_visible < board.n_corners else "touches"
    return (f"board {verb} the image border at the {' and '.join(sides)}; {n_visible} of {board.n_corners} "
            f"corners visible")


def _partial_chessboard(image, padded, scale, offset, board, name, size) -> Detection:
    """A chessboard partly out of frame: findChessboardCornersSB(CALIB_CB_LARGER) returns the
    visible grid; it is placed on the board when exactly one placement fits (see
    `_place_partial_grid`), else the reason says why not."""
    cols, rows = board.cols, board.rows
    try:
        ok, corners, meta = cv2.findChessboardCornersSBWithMeta(
            padded, (3, 3), flags=cv2.CALIB_CB_LARGER | _sb_flags())
    except cv2.error:
        ok, meta = False, None
    if not ok or meta is None or corners is None:
        return _failed(name, _why_not_found(padded, cols, rows), size)
    r, c = meta.shape
    grid = corners.reshape(r, c, 2).astype(np.float64)
    grid = (grid + 0.5) / scale - 0.5 - offset
    if not (max(r, c) <= max(rows, cols) and min(r, c) <= min(rows, cols)):
        return _failed(name, _wrong_size_message(cols, rows), size)
    square_px = _square_px(grid)
    n_visible = r * c
    where = _border_message(image, grid.reshape(-1, 2), board, n_visible)
    if (r, c) in ((rows, cols), (cols, rows)):
        return _failed(name, f"board of {cols}x{rows} found by the partial-board search only; its corners are "
                             f"too close to the image border to refine", size)
    placed = _place_partial_grid(image, grid, square_px, board)
    if placed == 0:   # no cut of this board by the border looks like that: not a partial view at all
        return _failed(name, _why_not_found(padded, cols, rows), size)
    if isinstance(placed, int):
        return _failed(name, f"{where}; which corners these are cannot be told from the visible part"
                             f"{' (a board with columns + rows even looks the same turned by 180 degrees)' if (cols + rows) % 2 == 0 else ''}"
                             f": keep the whole board in view", size)
    flat, ids = placed
    order = np.argsort(ids)
    corners_px, ids_kept, square_px = _refine_near_border(image, flat[order], ids[order], board)
    if corners_px is None:
        return _failed(name, f"{where}; its corners could not be refined", size)
    return Detection(name, True, None, size, corners_px, ids_kept, "sb-partial", square_px)


def _place_partial_grid(image, grid, square_px, board):
    """(corners (r * c, 2), board ids (r * c,)) of a visible (r, c, 2) grid (image order) of a
    board partly out of frame when exactly one placement fits, else the number that fit
    (0: the grid is no border-cut view of this board; 2 or more: ambiguous).

    A placement is an orientation (turns that keep the board frame right-handed) and an
    offset of the grid on the board. It fits when (1) every grid side that is inside the
    image, with room for another row of corners, is an edge of the board, and every grid
    side the board continues beyond is cut by the image border; and (2) the colours agree
    with the board's: canonically the inner square next to corner 0 is dark, so square
    (i, j) (between corners (i, j) and (i + 1, j + 1)) is dark when i + j is even. (2) is
    only meaningful when cols + rows is odd; even boards are 180-degree symmetric and a
    partial view of one is accepted only when (1) alone leaves one placement.
    """
    cols, rows = board.cols, board.rows
    x = grid[0, -1] - grid[0, 0]
    y = grid[-1, 0] - grid[0, 0]
    if x[0] * y[1] - x[1] * y[0] < 0:
        grid = grid[:, ::-1]
    t = grid.transpose(1, 0, 2)
    r0, c0 = grid.shape[:2]
    ids_img = np.arange(r0 * c0).reshape(r0, c0)                  # ids in the (right-handed) image grid
    orientations = [(grid, ids_img), (grid[::-1, ::-1], ids_img[::-1, ::-1]),
                    (t[:, ::-1], ids_img.T[:, ::-1]), (t[::-1, :], ids_img.T[::-1, :])]
    dark_square = None
    if (cols + rows) % 2 == 1 and r0 >= 2 and c0 >= 2:
        centres = 0.25 * (grid[:-1, :-1] + grid[1:, :-1] + grid[:-1, 1:] + grid[1:, 1:])
        vals = _sample(image, centres.reshape(-1, 2), 0.15 * square_px).reshape(r0 - 1, c0 - 1)
        parity = (np.add.outer(np.arange(r0 - 1), np.arange(c0 - 1)) % 2) == 0
        a, b = np.nanmean(vals[parity]), np.nanmean(vals[~parity])
        if np.isfinite(a) and np.isfinite(b) and abs(a - b) > 10:
            dark_square = bool(a < b)                              # is the image grid's square (0, 0) dark?
    fits = []
    for g, ids in orientations:
        r, c = g.shape[:2]
        if r > rows or c > cols:
            continue
        cut = _cut_sides(image.shape, g, 0.3 * square_px)
        for oj in range(rows - r + 1):
            for oi in range(cols - c + 1):
                more = {"top": oj > 0, "bottom": oj + r < rows, "left": oi > 0, "right": oi + c < cols}
                if any(more[s] != cut[s] for s in more):
                    continue
                if dark_square is not None:
                    # g's square (0, 0) is the image grid square between image ids g[0, 0] and g[1, 1]
                    (ja, ia), (jb, ib) = divmod(int(ids[0, 0]), c0), divmod(int(ids[1, 1]), c0)
                    same_colour = (min(ja, jb) + min(ia, ib)) % 2 == 0       # as image square (0, 0)
                    if (dark_square == same_colour) != ((oi + oj) % 2 == 0):
                        continue
                board_ids = (oj + np.arange(r))[:, None] * cols + (oi + np.arange(c))[None, :]
                out = np.empty(r0 * c0, int)
                out[ids.ravel()] = board_ids.ravel()
                fits.append(out)
    if len(fits) != 1:
        return len(fits)
    return grid.reshape(-1, 2), fits[0]


def _find_chessboards(search, scale, board, method, problems):
    """Yield (grid (rows, cols, 2) at full resolution in canonical order, unrefined; detector name)
    for each detector of `method` that finds a grid passing the checks; append a sentence to
    `problems` for each grid that fails them."""
    cols, rows = board.cols, board.rows
    order = {"auto": ("classic", "sb"), "classic": ("classic",), "sb": ("sb",)}[method]
    for detector in order:
        if detector == "classic":
            ok, corners = cv2.findChessboardCorners(search, (cols, rows), flags=_classic_flags())
        else:
            ok, corners = cv2.findChessboardCornersSB(search, (cols, rows), flags=_sb_flags())
        if not ok or corners is None:
            continue
        grid = corners.reshape(rows, cols, 2).astype(np.float64)
        if _irregularity(grid) > MAX_IRREGULARITY:
            problems.append(f"board found but its {cols}x{rows} grid is irregular ({detector} detector): check "
                            f"the board size (inner corners, as OpenCV counts them: columns x rows)")
            continue
        square_px = _square_px(grid)
        extra = _grid_extension(search, grid, square_px)
        if extra is not None:
            problems.append(
                f"board found but with a different grid: it has about {cols + extra[0]}x{rows + extra[1]} "
                f"inner corners, not {cols}x{rows}; check the board size (inner corners, as OpenCV counts them: columns x rows)")
            continue
        grid = _canonical_grid(search, grid, square_px)
        yield (grid + 0.5) / scale - 0.5, detector


def _irregularity(grid: np.ndarray) -> float:
    """Largest second difference along rows and columns, relative to the local spacing.

    Lens distortion and perspective bend a true grid only a little (<= 0.22 on the
    strongly distorted OpenCV left/right images); a wrong-size SB result that skips
    squares scores 0.3 and more.
    """
    worst = 0.0
    for g in (grid, grid.transpose(1, 0, 2)):
        if g.shape[1] >= 3:
            second = np.linalg.norm(g[:, :-2] + g[:, 2:] - 2 * g[:, 1:-1], axis=2)
            spacing = 0.5 * (np.linalg.norm(g[:, 1:-1] - g[:, :-2], axis=2) + np.linalg.norm(g[:, 2:] - g[:, 1:-1], axis=2))
            worst = max(worst, float((second / np.maximum(spacing, 1e-9)).max()))
    return worst


def _wrong_size_message(cols, rows) -> str:
    # One wording, without the size SB guesses (it is often off by a row): a session's images
    # then share one reason, which the summary counts ("12 x no chessboard ...")
    return (f"no chessboard of {cols}x{rows} inner corners found, though chessboard squares are visible: "
            f"check the board size (inner corners, as OpenCV counts them: columns x rows) and that the whole "
            f"board is in view")


def _why_not_found(search, cols, rows) -> str:
    # Is there a chessboard of another size? SB with CALIB_CB_LARGER reports what it sees.
    try:
        ok, _, meta = cv2.findChessboardCornersSBWithMeta(search, (3, 3), flags=cv2.CALIB_CB_LARGER)
    except cv2.error:
        ok, meta = False, None
    if ok and meta is not None and sorted(meta.shape) != sorted((cols, rows)):
        return _wrong_size_message(cols, rows)
    return (f"no chessboard of {cols}x{rows} inner corners found (board not fully in view, "
            f"blurred, too small or too oblique?)")


# ---------------------------------------------------------------- grid geometry

def _spacing_linf(grid: np.ndarray) -> np.ndarray:
    """(rows, cols) Chebyshev distance from each corner to its nearest grid neighbour
    (4- and 8-neighbours); NaN corners are missing (ChArUco partial views) and give inf."""
    rows, cols = grid.shape[:2]
    padded = np.full((rows + 2, cols + 2, 2), np.nan)
    padded[1:-1, 1:-1] = grid
    best = np.full((rows, cols), np.inf)
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            if dy or dx:
                other = padded[1 + dy: rows + 1 + dy, 1 + dx: cols + 1 + dx]
                d = np.abs(grid - other).max(axis=2)
                best = np.fmin(best, np.where(np.isnan(d), np.inf, d))
    return best


def _id_grid(corners: np.ndarray, ids: np.ndarray, board: BoardSpec) -> np.ndarray:
    """The (rows, cols, 2) grid with each corner at its board id, NaN where none."""
    grid = np.full((board.rows, board.cols, 2), np.nan)
    grid.reshape(-1, 2)[ids] = corners
    return grid


def _square_px(grid: np.ndarray) -> float:
    """Smallest Euclidean distance between row/column neighbours."""
    return float(_squares_px(grid[None])[0])


def _squares_px(grids: np.ndarray) -> np.ndarray:
    """_square_px of each grid (V, rows, cols, 2) -> (V,), NaN where no two neighbours are found."""
    V = grids.shape[0]
    d = [np.linalg.norm(np.diff(grids, axis=2), axis=3), np.linalg.norm(np.diff(grids, axis=1), axis=3)]
    values = np.concatenate([x.reshape(V, -1) for x in d], axis=1)
    smallest = np.where(np.isfinite(values), values, np.inf).min(axis=1, initial=np.inf)
    return np.where(np.isfinite(smallest), smallest, np.nan)


_SAMPLE_OFFSETS = np.array([(dx, dy) for dy in (-1, 0, 1) for dx in (-1, 0, 1)], np.float64)   # 3x3, centre at 4


def _sample(image: np.ndarray, points_px: np.ndarray, radius_px: float) -> np.ndarray:
    """Mean intensity of up to 3x3 bilinear samples within radius_px of each point (those
    inside the image); NaN where the point itself is outside the image."""
    pts = points_px[:, None, :] + radius_px * _SAMPLE_OFFSETS[None]
    h, w = image.shape
    inside = (pts[..., 0] >= 0) & (pts[..., 0] <= w - 1) & (pts[..., 1] >= 0) & (pts[..., 1] <= h - 1)
    inside &= np.isfinite(pts).all(axis=2)
    safe = np.where(inside[..., None], pts, 0.0).astype(np.float32)
    vals = cv2.remap(image, safe[..., 0], safe[..., 1], cv2.INTER_LINEAR).astype(np.float64)
    with np.errstate(invalid="ignore"):
        out = np.where(inside, vals, 0.0).sum(axis=1) / inside.sum(axis=1)
    out[~inside[:, 4]] = np.nan                      # offset 4 is the centre
    return out


def _canonical_grid(image: np.ndarray, grid: np.ndarray, square_px: float) -> np.ndarray:
    """Reorder a (rows, cols, 2) chessboard grid (`square_px`: its _square_px) to the canonical
    ordering (see `detect`)."""
    rows, cols = grid.shape[:2]
    # Right-handed board frame seen from the front: the image of +x (along a row) turned
    # towards the image of +y (down the columns) is clockwise on screen (y points down).
    x = grid[0, -1] - grid[0, 0]
    y = grid[-1, 0] - grid[0, 0]
    if x[0] * y[1] - x[1] * y[0] < 0:
        grid = grid[:, ::-1]
    candidates = [grid, grid[::-1, ::-1]]                   # identity and 180 degrees
    if (cols + rows) % 2 == 1:
        # The inner squares next to corner 0 and next to the last corner have opposite
        # colours; pick the candidate whose first square is the dark one.
        first = grid[:2, :2].reshape(-1, 2).mean(axis=0)
        last = grid[-2:, -2:].reshape(-1, 2).mean(axis=0)
        radius = 0.15 * square_px
        i_first, i_last = _sample(image, np.stack([first, last]), radius)
        if np.isfinite(i_first) and np.isfinite(i_last):
            return np.ascontiguousarray(candidates[0] if i_first <= i_last else candidates[1])
    elif cols == rows:
        t = grid.transpose(1, 0, 2)                          # 90-degree turns keep handedness
        candidates += [t[:, ::-1], t[::-1, :]]
    # Symmetric board: rows closest to running left-to-right in the image.
    def row_angle(g):
        v = g[:, -1].mean(axis=0) - g[:, 0].mean(axis=0)
        return abs(math.atan2(v[1], v[0]))
    return np.ascontiguousarray(min(candidates, key=row_angle))


def _extend_grid(grid: np.ndarray, n: int) -> np.ndarray:
    """Add n rings of virtual corners around a (rows, cols, 2) grid, one ring at a time
    by quadratic extrapolation from the outermost three rows/columns (linear with two),
    which follows lens distortion better than one homography for the whole board."""
    def grow(g):                                   # one new row above and below
        if len(g) >= 3:
            top, bottom = 3 * g[0] - 3 * g[1] + g[2], 3 * g[-1] - 3 * g[-2] + g[-3]
        else:
            top, bottom = 2 * g[0] - g[1], 2 * g[-1] - g[-2]
        return np.concatenate([top[None], g, bottom[None]])
    for _ in range(n):
        grid = grow(grow(grid).transpose(1, 0, 2)).transpose(1, 0, 2)
    return grid


def _grid_extension(image: np.ndarray, grid: np.ndarray, square_px: float,
                    max_rings: int = 6) -> tuple[int, int] | None:
    """If the found grid (`square_px`: its _square_px) is part of a larger chessboard,
    (extra cols, extra rows); else None.

    Beyond the grid's outermost corners lies one ring of border squares, then the
    board's margin. A second ring of squares that alternate in colour, in opposite
    phase to the border squares, means the board has more corners than asked for.
    """
    rows, cols = grid.shape[:2]
    radius = 0.15 * square_px

    def rings(n):
        """Square centres of rings 1..n on each side: {side: [(rows or cols) + 1 points] * n}."""
        ext = _extend_grid(grid, n)                 # grid corner (i, j) at ext[j + n, i + n]
        centres = 0.25 * (ext[:-1, :-1] + ext[1:, :-1] + ext[:-1, 1:] + ext[1:, 1:])  # square (i, j) at [j + n, i + n]
        ys, xs = slice(n - 1, n + rows), slice(n - 1, n + cols)
        return {"left": [centres[ys, n - k] for k in range(1, n + 1)],
                "right": [centres[ys, n + cols - 2 + k] for k in range(1, n + 1)],
                "top": [centres[n - k, xs] for k in range(1, n + 1)],
                "bottom": [centres[n + rows - 2 + k, xs] for k in range(1, n + 1)]}

    def continues(inner, outer):
        # The board goes on: squares alternate with comparable contrast, colours opposite to the ring inside.
        good = np.isfinite(inner) & np.isfinite(outer)
        if good.sum() < 3:
            return False
        a, b = outer[good] - outer[good].mean(), inner[good] - inner[good].mean()
        contrast_outer = np.abs(np.diff(outer[good])).mean()
        contrast_inner = np.abs(np.diff(inner[good])).mean()
        return bool(contrast_inner > 0 and contrast_outer >= 0.4 * contrast_inner
                    and np.dot(a, b) <= -0.5 * np.linalg.norm(a) * np.linalg.norm(b))

    # Rings 1 and 2 of all four sides in one sampling call (the common, cheap case).
    first = rings(2)
    sides = list(first)
    pts = np.concatenate([np.concatenate(first[side]) for side in sides])
    values = _sample(image, pts, radius)
    extra, offset, deeper = {}, 0, []
    for side in sides:
        n = len(first[side][0])
        inner, outer = values[offset:offset + n], values[offset + n:offset + 2 * n]
        offset += 2 * n
        extra[side] = int(continues(inner, outer))
        if extra[side]:
            deeper.append(side)
    if deeper:                                      # rare: follow the board outwards
        far = rings(max_rings + 1)
        for side in deeper:
            inner = _sample(image, far[side][1], radius)
            for k in range(2, max_rings + 1):
                outer = _sample(image, far[side][k], radius)
                if not continues(inner, outer):
                    break
                extra[side] += 1
                inner = outer
    dx, dy = extra["left"] + extra["right"], extra["top"] + extra["bottom"]
    return (dx, dy) if dx or dy else None


# ---------------------------------------------------------------- refinement

_FIT_CACHE: dict[int, np.ndarray] = {}


def _saddle_operator(half: int) -> np.ndarray:
    """B ((2 half + 2)^2, 4 * 5): the weighted least-squares fit of
    z = a x^2 + b xy + c y^2 + d x + e y + f over a (2 half + 1)^2 window of offsets
    (Gaussian weights, sigma = half / 1.5), with the window sampled bilinearly at a
    fractional position (gx, gy) inside a (2 half + 2)^2 integer patch. Sampling and fit
    are both linear, so patch @ B gives, for each of the four bilinear weights
    [(1-gx)(1-gy), gx(1-gy), (1-gx)gy, gx gy], the (a, b, c, d, e) of the patch shifted
    by (0,0), (0,1), (1,0), (1,1); the weighted sum of the four is the fit."""
    if half not in _FIT_CACHE:
        n = 2 * half + 1
        yy, xx = np.mgrid[-half:half + 1, -half:half + 1]
        x, y = xx.ravel().astype(np.float64), yy.ravel().astype(np.float64)
        w = np.exp(-(x * x + y * y) / (2 * (half / 1.5) ** 2))
        A = np.stack([x * x, x * y, y * y, x, y, np.ones_like(x)], 1)
        P = (np.linalg.pinv(A * w[:, None]) * w[None, :])[:5]           # (5, n^2): window -> coefficients
        B = np.zeros((4, n + 1, n + 1, 5))
        for k, (dy, dx) in enumerate(((0, 0), (0, 1), (1, 0), (1, 1))):
            B[k, dy:dy + n, dx:dx + n] = P.T.reshape(n, n, 5)
        _FIT_CACHE[half] = np.ascontiguousarray(B.transpose(1, 2, 0, 3).reshape((n + 1) ** 2, 20))
    return _FIT_CACHE[half]


def _saddle_refine(image: np.ndarray, corners_px: np.ndarray, half: int, iterations: int = 10):
    """Move each corner to the saddle point of a quadratic fitted to the image around it.

    A chessboard corner is a saddle of the intensity surface, and the surface is even
    about it (opposite quadrants share a colour), so a fit over a window centred on the
    true corner has no linear term. The window is sampled (bilinearly) centred on the
    current estimate, which makes that the unique fixed point: the result does not
    depend on where the iteration started (issue 6: the reduced-image path lands on
    the same corners). Returns (corners (N, 2), ok (N,)); a corner is not ok when the
    fit is not a saddle or its saddle leaves the window.
    """
    B = _saddle_operator(half)
    h, w = image.shape
    span = np.arange(-half, half + 2)                                   # the patch's rows/columns around floor(p)
    flat_offsets = (span[:, None] * w + span[None, :]).ravel()
    pixels = image.ravel()
    p = corners_px.astype(np.float64).copy()
    ok = np.ones(len(p), bool)
    active = np.arange(len(p))            # corners still moving; the others are done
    for _ in range(iterations):
        if active.size == 0:
            break
        q = p[active]
        base = np.floor(q).astype(np.int64)
        g = q - base                                                    # (gx, gy), the same for the whole window
        if (base.min() >= half and (base[:, 0] + half + 1).max() < w and (base[:, 1] + half + 1).max() < h):
            patch = pixels[(base[:, 1] * w + base[:, 0])[:, None] + flat_offsets[None]]
        else:   # near the border: clamp (the fit then rejects or ignores the repeated pixels)
            ys = np.clip(base[:, 1:] + span[None], 0, h - 1)[:, :, None]
            xs = np.clip(base[:, :1] + span[None], 0, w - 1)[:, None, :]
            patch = image[ys, xs].reshape(len(q), -1)
        weights = np.stack([(1 - g[:, 0]) * (1 - g[:, 1]), g[:, 0] * (1 - g[:, 1]),
                            (1 - g[:, 0]) * g[:, 1], g[:, 0] * g[:, 1]], 1)
        coef = np.einsum("nk,nkc->nc", weights, (patch.astype(np.float64) @ B).reshape(len(q), 4, 5))
        a, b, c, d, e = coef.T
        det = 4 * a * c - b * b
        with np.errstate(divide="ignore", invalid="ignore"):
            sx = (b * e - 2 * c * d) / det               # solves [[2a, b], [b, 2c]] s = -[d, e]
            sy = (b * d - 2 * a * e) / det
        bad = ~(det < 0) | ~(np.abs(sx) <= half) | ~(np.abs(sy) <= half)
        ok[active[bad]] = False                          # not a saddle here: stays where it is, not ok
        step = np.stack([sx, sy], 1)[~bad]
        moving = active[~bad]
        p[moving] += step
        active = moving[np.abs(step).max(axis=1) >= 1e-3]
    inside = (p[:, 0] >= 0) & (p[:, 0] <= w - 1) & (p[:, 1] >= 0) & (p[:, 1] <= h - 1)
    return p, ok & inside


def _saddle_refine_windows(image: np.ndarray, corners_px: np.ndarray, halves: np.ndarray):
    """`_saddle_refine` with one window half-size per corner (`halves` (N,) ints): one call
    per distinct size (a few per image)."""
    out, ok = corners_px.astype(np.float64).copy(), np.zeros(len(corners_px), bool)
    for half in np.unique(halves):
        m = halves == half
        out[m], ok[m] = _saddle_refine(image, corners_px[m], int(half))
    return out, ok


def _subpix_windows(image: np.ndarray, corners_px: np.ndarray, halves: np.ndarray) -> np.ndarray:
    """cv2.cornerSubPix with winSize (half, half), i.e. a (2 half + 1)^2 window, per corner."""
    out = corners_px.astype(np.float64).copy()
    for half in np.unique(halves):
        m = halves == half
        sub = cv2.cornerSubPix(image, corners_px[m].astype(np.float32).reshape(-1, 1, 2), (int(half), int(half)),
                               (-1, -1), (cv2.TERM_CRITERIA_EPS + cv2.TERM_CRITERIA_COUNT, 50, 1e-3))
        out[m] = sub.reshape(-1, 2)
    return out


def _refine(image: np.ndarray, grid: np.ndarray):
    """Refine a (rows, cols, 2) grid (NaN = missing) at full resolution.

    Each corner gets a saddle-point fit (`_saddle_refine`) in a window whose half-size is
    `SADDLE_WINDOW_FRACTION` of the image's smallest spacing (Chebyshev distance from a
    corner to its nearest grid neighbour), so no window reaches a neighbouring corner.
    A corner the fit rejects, or moves by more than its half-window (the start lay
    outside the window around the true corner, so the fit may have walked to another
    point), is started again from cv2.cornerSubPix in a larger window
    (`SUBPIX_WINDOW_FRACTION` of the spacing) and fitted again; if the two still
    disagree by more than `REFINE_AGREE_PX` the cornerSubPix value is kept.

    Returns (corners (N, 2) of the present corners in row-major order, square_px), or
    (None, None) when fewer than half of the corners refine.
    """
    present = np.isfinite(grid).all(axis=2).ravel()
    spacing = _spacing_linf(grid).ravel()[present]
    finite = np.isfinite(spacing)
    if not finite.any():
        return None, None
    # One window per image from its smallest spacing (a window that reaches a neighbouring
    # corner or a ChArUco marker biases the fit, a smaller one only averages less noise).
    # Measured against per-corner windows (0.2 x each corner's own spacing): left 0.115/0.116
    # vs 0.115/0.116, studio 0.297/0.198 vs 0.297/0.197, GoPro 0.238/0.169 vs 0.242/0.174 px.
    spacing = np.full(len(spacing), spacing[finite].min())
    halves = np.maximum(2, (SADDLE_WINDOW_FRACTION * spacing).astype(int))
    start = grid.reshape(-1, 2)[present]
    corners, ok = _saddle_refine_windows(image, start, halves)
    redo = ~ok | (np.abs(corners - start).max(axis=1) > halves)
    if redo.any():
        if redo.sum() > 0.5 * len(redo):
            return None, None
        sub_halves = np.maximum(2, (SUBPIX_WINDOW_FRACTION * spacing[redo]).astype(int))
        coarse = _subpix_windows(image, start[redo], sub_halves)
        fine, ok_fine = _saddle_refine_windows(image, coarse, halves[redo])
        agree = ok_fine & (np.abs(fine - coarse).max(axis=1) <= REFINE_AGREE_PX)
        corners[redo] = np.where(agree[:, None], fine, coarse)
    return corners, _square_px(grid)


# ---------------------------------------------------------------- ChArUco

def _charuco_detector(board: BoardSpec, legacy: bool):
    dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, board.dictionary))
    cv_board = cv2.aruco.CharucoBoard((board.squares_x, board.squares_y), board.square_m,
                                      board.marker_mm / 1000.0, dictionary)
    cv_board.setLegacyPattern(legacy)
    return cv2.aruco.CharucoDetector(cv_board)


def _detect_charuco(image, search, scale, board, name, size) -> Detection:
    # OpenCV >= 4.6 prints boards with a black square at the top-left; older versions
    # (the "legacy pattern") differ only when squares_y is even. Try both then.
    best = (None, None, 0)
    for legacy in ((False, True) if board.squares_y % 2 == 0 else (False,)):
        corners, ids, _, marker_ids = _charuco_detector(board, legacy).detectBoard(search)
        n = 0 if ids is None else len(ids)
        if n > best[2]:
            best = (corners, ids, n)
        if marker_ids is not None and n >= 0.9 * board.n_corners:
            break
    corners, ids, n = best
    if n < MIN_CHARUCO_CORNERS:
        return _failed(name, f"ChArUco board {board} not found: {n} corners identified, at least "
                             f"{MIN_CHARUCO_CORNERS} needed (check the dictionary, sizes and that the board is in view)",
                       size)
    ids = ids.reshape(-1).astype(int)
    corners = (corners.reshape(-1, 2).astype(np.float64) + 0.5) / scale - 0.5
    grid = _id_grid(corners, ids, board)
    # Same window rule as chessboards, although it reaches past the white margin around
    # the markers: measured on the GoPro set (calibrateCamera, rational model), sigma
    # u/v is 0.238/0.169 px with it, 0.260/0.194 capped inside the margin, and
    # 0.244/0.177 with OpenCV's own ChArUco corners (the Gaussian weights keep the
    # marker edges' pull small).
    refined, square_px = _refine(image, grid)
    if refined is None:
        return _failed(name, "ChArUco board found but its corners could not be refined", size, "charuco")
    order = np.sort(ids)
    return Detection(name, True, None, size, refined, order, "charuco", square_px)


# ---------------------------------------------------------------- pre-detected corners

MAX_SIDE_PX = 1_000_000   # a corners file's image side: far beyond any sensor, well inside float range


def detections_from_corners_json(doc: dict) -> tuple[BoardSpec, tuple[int, int], list[tuple[str, str | None, Detection]]]:
    """Read the pre-detected corner file.

    Schema: {"image_size_px": [w, h],
             "board": {"type": "chessboard", "cols": C, "rows": R, "square_mm": S},
             "images": [{"name": str, "session": str (optional), "corners_px": [[u, v], ...],
                         "ids": [int, ...] (optional when all corners are given row-major)}]}
    Returns (board, image size, [(name, session label or None, Detection)]). A malformed
    file raises ValueError naming the image and field; an image with fewer than
    `MIN_GIVEN_CORNERS` corners becomes found=False with a reason.
    """
    if not isinstance(doc, dict):
        raise ValueError("corners file must be a JSON object with image_size_px, board and images")
    missing = [k for k in ("image_size_px", "board", "images") if k not in doc]
    if missing:
        raise ValueError(f"corners file is missing {', '.join(missing)}")
    size = doc["image_size_px"]
    if (not isinstance(size, (list, tuple)) or len(size) != 2
            or not all(isinstance(v, int) and not isinstance(v, bool) and 0 < v <= MAX_SIDE_PX for v in size)):
        raise ValueError(f"image_size_px must be [width, height] in whole pixels from 1 to {MAX_SIDE_PX}, got {size!r}")
    w, h = int(size[0]), int(size[1])
    try:
        board = BoardSpec.from_user_dict(doc["board"])
    except ValueError as exc:
        raise ValueError(f"board: {exc}") from None
    images = doc["images"]
    if not isinstance(images, list) or not images:
        raise ValueError("images must be a non-empty list of {name, corners_px[, ids, session]}")
    out, seen_names = [], set()
    for k, item in enumerate(images):
        where = f"images[{k}]"
        if not isinstance(item, dict):
            raise ValueError(f"{where} must be an object with name and corners_px")
        name = item.get("name")
        if not isinstance(name, str) or not name:
            raise ValueError(f"{where}: name must be a non-empty string")
        where = f"image {name!r}"
        if name in seen_names:
            raise ValueError(f"{where} appears twice in the corners file")
        seen_names.add(name)
        session = item.get("session")
        if session is not None and not isinstance(session, str):
            raise ValueError(f"{where}: session must be a string such as \"60-90cm\"")
        corners = _corner_array(item.get("corners_px"), where)
        if "ids" in item and item["ids"] is not None:
            ids = _id_array(item["ids"], where, board)
            if ids.size != len(corners):
                raise ValueError(f"{where}: {len(corners)} corners_px but {ids.size} ids; they must pair up")
        elif len(corners) in (board.n_corners, 0):
            ids = np.arange(len(corners))
        else:
            raise ValueError(f"{where}: {len(corners)} corners without ids; give ids, or all "
                             f"{board.n_corners} corners of the {board.cols}x{board.rows} board in row-major order")
        outside = (corners[:, 0] < -0.5) | (corners[:, 0] > w - 0.5) | (corners[:, 1] < -0.5) | (corners[:, 1] > h - 0.5)
        if outside.any():
            j = int(np.argmax(outside))
            raise ValueError(f"{where}: corner {j} at ({corners[j, 0]:g}, {corners[j, 1]:g}) px lies outside "
                             f"the {w}x{h} image")
        order = np.argsort(ids, kind="stable")
        ids, corners = ids[order], corners[order]
        if len(ids) < MIN_GIVEN_CORNERS:
            det = Detection(name, False, f"only {len(ids)} corners given; at least {MIN_GIVEN_CORNERS} needed",
                            (w, h), detector="given")
        else:
            det = Detection(name, True, None, (w, h), corners, ids, "given")
        out.append((name, session, det))
    # each found image's square size, all images in one batch (not ~70 us of numpy calls each)
    found = [det for _, _, det in out if det.found]
    if found:
        grids = np.stack([_id_grid(det.corners_px, det.ids, board) for det in found])
        for det, square in zip(found, _squares_px(grids)):
            det.square_px = float(square) if math.isfinite(square) else None
    return board, (w, h), out


_PAIR_TYPES = {list, tuple}
_NUMBER_TYPES = {float, int}


def _corner_array(value, where) -> np.ndarray:
    if not isinstance(value, list):
        raise ValueError(f"{where}: corners_px must be a list of [u, v] pixel pairs")
    # fast path: a list of pairs of plain floats / ints (what json.loads gives), checked with one
    # set of types; anything else takes the element-by-element check below and its message
    try:
        arr = np.asarray(value, dtype=np.float64)
        plain = arr.ndim == 2 and arr.shape[1] == 2 and set(map(type, value)) <= _PAIR_TYPES and set(
            map(type, itertools.chain.from_iterable(value))) <= _NUMBER_TYPES
    except (TypeError, ValueError, OverflowError):   # OverflowError: an integer beyond float range
        plain = False
    if plain:
        if not np.isfinite(arr).all():
            raise ValueError(f"{where}: corners_px contains a non-finite value")
        return arr
    for j, pair in enumerate(value):
        if (not isinstance(pair, (list, tuple)) or len(pair) != 2
                or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in pair)):
            raise ValueError(f"{where}: corners_px[{j}] must be [u, v] numbers, got {pair!r}")
    try:
        arr = np.asarray(value, dtype=np.float64).reshape(-1, 2)
    except OverflowError:   # a JSON integer beyond float range
        raise ValueError(f"{where}: corners_px contains a number beyond float range") from None
    if not np.isfinite(arr).all():
        raise ValueError(f"{where}: corners_px contains a non-finite value")
    return arr


def _id_array(value, where, board) -> np.ndarray:
    if not isinstance(value, list) or not (set(map(type, value)) <= {int} or all(
            isinstance(i, int) and not isinstance(i, bool) for i in value)):
        raise ValueError(f"{where}: ids must be a list of whole numbers")
    out_of_range = (f"is out of range; the {board.cols}x{board.rows} board has ids 0..{board.n_corners - 1}")
    try:
        ids = np.asarray(value, dtype=np.int64).reshape(-1)
    except OverflowError:   # a Python int beyond 64 bits: certainly out of range, named as given
        bad = next(i for i in value if not 0 <= i < board.n_corners)
        raise ValueError(f"{where}: id {bad} {out_of_range}") from None
    bad = (ids < 0) | (ids >= board.n_corners)
    if bad.any():
        raise ValueError(f"{where}: id {int(ids[bad][0])} {out_of_range}")
    repeated = np.flatnonzero(np.bincount(ids, minlength=board.n_corners) > 1)
    if repeated.size:
        raise ValueError(f"{where}: id {int(repeated[0])} appears more than once")
    return ids



"""Image -> board corners: chessboards (OpenCV classic and SB detectors) and ChArUco boards.

Pure: takes bytes or numpy arrays, never touches the file system.

Pipeline for a chessboard image, one module per step:
1. Find the grid (chessboard_search.py: OpenCV's detectors). Images larger than `LARGE_IMAGE_PX`
   are searched on a copy reduced to about `FIND_IMAGE_PX`; the corners are then refined at full
   resolution (~10x faster on 12 MP photos, same corners).
2. Check it (grid_checks.py): regular, and the whole board (the classic detector happily returns
   an 8x6 sub-grid of a 9x6 board: the squares beyond the grid are sampled); canonical ordering.
3. Sub-pixel refinement (corner_refinement.py): a saddle-point fit in a window chosen from the
   apparent square size.
4. Boards cut by the image border (board_border.py), see `detect`.
ChArUco boards: charuco.py. Corners another detector found: corners_file.py.

method "auto": classic first (fast, and its corners refine as well as SB's), SB
when classic finds nothing or finds a grid that fails the checks. "Better" is thus
decided by success and the grid checks, not by a race: the refinement step is the
same for both, so their accuracy after refinement is the same within noise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, cast

import numpy as np

from camsensor.core.board import BoardSpec
from camsensor.core.decode import MAX_PIXELS, decode_image, image_size_px, to_gray8

from .board_border import measured_other_size, padded_for_search, partial_chessboard, refine_near_border, visible_grid
from .charuco import find_charuco
from .chessboard_search import Found, NotFound, locate_grids
from .colour_offset import remove_colour_offset
from .corner_grid import id_grid
from .corner_uncertainty import blend_wider_window, corner_covariances, corner_noise_gray2
from .grid_checks import MAX_IRREGULARITY, chessboard_grid_problem, irregularity
from .opencv import cv2

__all__ = [
    "Detection", "decode_image", "to_gray8", "detect", "detect_bytes", "MAX_PIXELS", "LARGE_IMAGE_PX",
    "FIND_IMAGE_PX", "METHODS", "duplicate_detection",
]

LARGE_IMAGE_PX = 2_500_000     # above this, find the board on a reduced image
FIND_IMAGE_PX = 1_200_000      # size of that reduced image
METHODS = ("auto", "classic", "sb")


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
    # (cols, rows) inner corners of the checker pattern measured around a grid that is part of a
    # larger board (a wrong board size); None when not measured
    board_seen: tuple[int, int] | None = None
    # (u, v) px the detector subtracted: the offset between the two colour classes of corners
    # (colour_offset.py); None when not estimated (given corners, too few corners)
    colour_offset_px: tuple[float, float] | None = None
    # (N, 3) [var_u, cov_uv, var_v] px^2 of each corner from the image noise (corner_uncertainty.py);
    # None when not estimated (given corners, no measurable noise)
    corner_cov_px2: np.ndarray | None = None

    def __post_init__(self) -> None:
        self.corners_px = np.asarray(self.corners_px, dtype=np.float64).reshape(-1, 2)
        self.ids = np.asarray(self.ids, dtype=int).reshape(-1)
        if self.board_seen is not None:
            self.board_seen = (int(self.board_seen[0]), int(self.board_seen[1]))
        if self.corner_cov_px2 is not None:
            self.corner_cov_px2 = np.asarray(self.corner_cov_px2, dtype=np.float64).reshape(-1, 3)
            if len(self.corner_cov_px2) != len(self.ids):
                raise ValueError(f"{len(self.corner_cov_px2)} corner covariances for {len(self.ids)} corners")
        if self.image_size_px is not None:
            self.image_size_px = (int(self.image_size_px[0]), int(self.image_size_px[1]))

    @property
    def n_corners(self) -> int:
        return int(self.ids.size)

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "found": bool(self.found),
            "reason": self.reason,
            "image_size_px": None if self.image_size_px is None else list(self.image_size_px),
            "corners_px": self.corners_px.tolist(),
            "ids": [int(i) for i in self.ids],
            "detector": self.detector,
            "square_px": None if self.square_px is None else float(self.square_px),
            "board_seen": None if self.board_seen is None else list(self.board_seen),
            "colour_offset_px": None if self.colour_offset_px is None else [float(v) for v in self.colour_offset_px],
            # 4 significant digits: a variance's own sampling error is far larger
            "corner_cov_px2": None if self.corner_cov_px2 is None else
            [[float(f"{v:.4g}") for v in row] for row in self.corner_cov_px2],
        }

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> Detection:
        if not isinstance(d, dict) or "found" not in d:
            raise ValueError("a cached detection must be an object with at least 'found'")
        corners = np.asarray(d.get("corners_px") or [], dtype=np.float64).reshape(-1, 2)
        ids = np.asarray(d.get("ids") or [], dtype=int)
        if ids.size != len(corners):
            raise ValueError(f"cached detection has {len(corners)} corners but {ids.size} ids")
        size = d.get("image_size_px")
        square = d.get("square_px")
        seen, colour, cov = d.get("board_seen"), d.get("colour_offset_px"), d.get("corner_cov_px2")
        return cls(str(d.get("name", "")), bool(d["found"]), d.get("reason"),
                   None if size is None else (int(size[0]), int(size[1])), corners, ids,
                   d.get("detector"), None if square is None else float(square),
                   None if seen is None else (int(seen[0]), int(seen[1])),
                   None if colour is None else (float(colour[0]), float(colour[1])),
                   None if cov is None else np.asarray(cov, dtype=np.float64).reshape(-1, 3))


def _found(image: np.ndarray, name: str, size: tuple[int, int], board: BoardSpec, refined: Found,
           detector: str) -> Detection:
    """The Detection of refined corners (corners, ids, square_px, window half-sizes), with the
    colour-class offset removed (colour_offset.py), each corner's covariance and the wider window
    in as far as the noise allows (corner_uncertainty.py)."""
    corners_px, ids, square_px, halves = refined
    cov_px2, noise_gray2 = None, corner_noise_gray2(image, corners_px, ids, board, square_px)
    if noise_gray2 is not None:
        cov_px2, J = corner_covariances(image, corners_px, halves, noise_gray2)
        corners_px, cov_px2 = blend_wider_window(image, corners_px, ids, board, halves, cov_px2, J, noise_gray2)
    corners_px, colour_offset_px = remove_colour_offset(corners_px, ids, board)
    return Detection(name, True, None, size, corners_px, ids, detector, square_px,
                     colour_offset_px=colour_offset_px, corner_cov_px2=cov_px2)


def _failed(name: str, reason: str, size: tuple[int, int] | None = None, detector: str | None = None,
            board_seen: tuple[int, int] | None = None) -> Detection:
    return Detection(name, False, reason, size, detector=detector, board_seen=board_seen)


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

    References
    ----------
    .. [1] Bradski, G., "The OpenCV Library", Dr. Dobb's Journal of Software Tools, 2000:
       cv2.findChessboardCorners and cv2.findChessboardCornersSB locate the grid.
    .. [2] Duda, A. and Frese, U., "Accurate detection and localization of checkerboard corners
       for calibration", British Machine Vision Conference (BMVC), 2018 (the SB detector).
    .. [3] Lucchese, L. and Mitra, S. K., "Using saddle points for subpixel feature detection in
       camera calibration targets", Asia-Pacific Conference on Circuits and Systems, 2002: the
       saddle-point refinement (corner_refinement.py); docs/corners.md compares it with
       cv2.cornerSubPix and mrgingham.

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

    A located grid is refined, then checked on its refined corners (`_detect_chessboard`):
    regular, its squares alternating in colour, the outer squares around it and nothing of
    the pattern beyond them (grid_checks.py). A grid that fails does not end the search: the
    other detector, a padded copy and the partial-board search are tried, and the reason says
    what was tried. A grid that is part of a larger board ends it: the pattern is followed
    outwards and its size measured (Detection.board_seen, named in the reason).
    The found corners have the offset between the two colour classes of corners removed
    (colour_offset.py; Detection.colour_offset_px) and carry each a 2x2 covariance from the
    image noise (corner_uncertainty.py; Detection.corner_cov_px2).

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
    on the board fits (see `board_border.place_partial_grid`; detector "sb-partial"). Corners
    closer to the border than the refinement window are left out, so a detection may hold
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
        found = find_charuco(image, search, scale, board)
        if isinstance(found, NotFound):
            return _failed(name, found.reason, size)
        return _found(image, name, size, board, found, "charuco")
    return _detect_chessboard(image, search, scale, board, name, size, method)


def _detect_chessboard(image: np.ndarray, search: np.ndarray, scale: float, board: BoardSpec, name: str,
                       size: tuple[int, int], method: str) -> Detection:
    """Each of `method`'s detectors on the image, then on a copy padded with the board's light
    colour (outer squares cut by the image border close again), then the partial-board search:
    the first grid that refines and passes the checks on its refined corners wins. A grid that
    fails them does not end the search (the classic detector's unrefined corners can be more
    than a pixel off on a board whose outer squares touch the border, while the board is fine);
    only a measured larger board does, and the reason then names its size."""
    tried = _Tried(board)
    padded: np.ndarray | None = None
    offset, visible = 0.0, None
    for stage in ("image", "padded"):
        if stage == "padded":
            padded, offset = padded_for_search(search, scale)
            if tried.failures:
                # a grid was found and failed its checks: first see whether the image shows a
                # larger board, measured (then nothing else can succeed, and the reason names its size)
                visible = visible_grid(padded, scale, offset)
                if measured_other_size(image, visible, board) is not None:
                    break
        # padded is set for the "padded" stage
        for detector, grid in locate_grids(search if stage == "image" else cast(np.ndarray, padded), scale, board,
                                           method):
            found = _checked(image, grid - offset, board)
            if not isinstance(found, str):
                return _found(image, name, size, board, found, detector)
            tried.failed(detector, stage, found)
            if tried.board_seen:                     # the pattern goes on beyond the grid: wrong size
                return _failed(name, tried.reason(), size, board_seen=tried.board_seen)
    assert padded is not None   # the "padded" stage ran
    if visible is None:
        visible = visible_grid(padded, scale, offset)
    partial = partial_chessboard(image, visible, padded, board)
    if isinstance(partial, NotFound):
        return _failed(name, tried.reason(partial.reason, partial.board_seen), size, board_seen=partial.board_seen)
    return _found(image, name, size, board, partial, "sb-partial")


def _checked(image: np.ndarray, grid: np.ndarray, board: BoardSpec) -> Found | str:
    """Refine a located grid (rows, cols, 2) and check it on its refined corners: (corners,
    ids, square_px, window half-sizes px), or what is wrong with it (a phrase; "larger AxB" for
    a board that continues beyond the grid)."""
    # corners too close to the border for a refinement window are left out (the detection is
    # then partial, like a ChArUco one): a window cut by the border biases the fit
    found = refine_near_border(image, grid.reshape(-1, 2), np.arange(board.n_corners), board)
    if found[0] is None:
        return "its corners could not be refined"
    corners, ids, square_px, half = found
    refined = id_grid(corners, ids, board)
    irregular = irregularity(refined)
    if irregular > MAX_IRREGULARITY:
        return f"its {board.cols}x{board.rows} grid is irregular even after refinement ({irregular:.2f})"
    problem, extra = chessboard_grid_problem(image, refined, square_px)
    if problem is not None:
        return problem
    if extra is not None:
        return f"larger {board.cols + extra[0]}x{board.rows + extra[1]}"
    return corners, ids, square_px, half


class _Tried:
    """What the chessboard search tried and why each grid failed, for the reason of a board not found."""

    def __init__(self, board: BoardSpec):
        self.board = board
        self.failures: list[str] = []
        self.board_seen: tuple[int, int] | None = None

    def failed(self, detector: str, stage: str, problem: str) -> None:
        if problem.startswith("larger "):
            # "larger AxB": (cols, rows)
            self.board_seen = cast("tuple[int, int]", tuple(int(v) for v in problem.split()[1].split("x")))
        where = " on a padded copy" if stage == "padded" else ""
        self.failures.append(f"{problem} ({detector} detector{where})")

    def reason(self, last: str = "", board_seen: tuple[int, int] | None = None) -> str:
        cols, rows = self.board.cols, self.board.rows
        size_hint = "check the board size (inner corners, as OpenCV counts them: columns x rows)"
        seen = self.board_seen or board_seen
        if seen:
            return (f"board found but with a different grid: it has about {seen[0]}x{seen[1]} "
                    f"inner corners, not {cols}x{rows}; {size_hint}")
        if not self.failures:
            return last           # nothing of the board's size found: the last search's reason
        # A grid of the board's size was found and failed its checks: say what was tried and
        # why each failed; the board size is blamed only by the check that points at it.
        return (f"board found but {self.failures[0]}; also tried: "
                f"{'; '.join(self.failures[1:] + ['the partial-board search (nothing placed)'])}. The corners "
                f"do not form a clean checkerboard grid (blur, glare, a bent or partly hidden board?)")

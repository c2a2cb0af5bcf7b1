"""Calibration targets: chessboards and ChArUco boards, their corner ids and object points.

Corner ids index the board's inner corners row-major: corner k of a board with
`cols` inner corners per row sits at ((k mod cols) * square, (k div cols) * square, 0)
in the board frame (metres). This holds for both board types, so a pre-detected
corner file, the chessboard detectors and the ChArUco detector all speak the same ids.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, asdict
from typing import Any, cast

import numpy as np
import numpy.typing as npt

__all__ = ["BoardSpec", "square_colour_class"]

BOARD_TYPES = ("chessboard", "charuco")

# The dictionaries cv2.aruco knows by name (DICT_4X4_50 ... DICT_APRILTAG_36h11).
_DICT_RE = re.compile(r"^DICT_(\d)X\d_(50|100|250|1000)$|^DICT_ARUCO_ORIGINAL$|^DICT_APRILTAG_(16h5|25h9|36h10|36h11)$")

BOARD_KEYS = ("type", "cols", "rows", "square_mm", "marker_mm", "dictionary", "squares_x", "squares_y")


@dataclass(frozen=True)
class BoardSpec:
    """A planar target.

    chessboard: `cols` x `rows` inner corners, as OpenCV counts them.
    charuco: `squares_x` x `squares_y` squares; its inner corners are
    (squares_x - 1) x (squares_y - 1), so `cols`/`rows` are derived.
    """

    type: str
    cols: int
    rows: int
    square_mm: float
    marker_mm: float | None = None
    dictionary: str | None = None

    def __post_init__(self) -> None:
        if self.type not in BOARD_TYPES:
            raise ValueError(f"unknown board type {self.type!r}: use one of {', '.join(BOARD_TYPES)}")
        for name in ("cols", "rows"):
            value = getattr(self, name)
            if not isinstance(value, (int, np.integer)) or isinstance(value, bool):
                raise ValueError(f"board {name} must be a whole number, got {value!r}")
        if self.cols < 2 or self.rows < 2:
            what = "inner corners" if self.type == "chessboard" else "inner corners (squares - 1)"
            raise ValueError(
                f"a board needs at least 2 x 2 {what}; got {self.cols} x {self.rows}"
            )
        if self.cols > 200 or self.rows > 200:
            raise ValueError(f"board of {self.cols} x {self.rows} corners is implausibly large (max 200 x 200)")
        if not _positive_finite(self.square_mm) or self.square_mm > 10_000:
            raise ValueError(f"square size must be a positive number of millimetres (<= 10000), got {self.square_mm!r}")
        if self.type == "charuco":
            if not _positive_finite(self.marker_mm):
                raise ValueError(f"a ChArUco board needs a positive marker size in mm, got {self.marker_mm!r}")
            assert self.marker_mm is not None   # _positive_finite(None) is False
            if self.marker_mm >= self.square_mm:
                raise ValueError(
                    f"ChArUco marker ({self.marker_mm} mm) must be smaller than the square ({self.square_mm} mm)"
                )
            if not self.dictionary or not _DICT_RE.match(self.dictionary):
                raise ValueError(
                    f"unknown ArUco dictionary {self.dictionary!r}: use a cv2.aruco name such as DICT_4X4_250"
                )

    @classmethod
    def chessboard(cls, cols: int, rows: int, square_mm: float) -> BoardSpec:
        return cls("chessboard", cols, rows, float(square_mm))

    @classmethod
    def charuco(cls, squares_x: int, squares_y: int, square_mm: float, marker_mm: float,
                dictionary: str = "DICT_4X4_250") -> BoardSpec:
        if not isinstance(squares_x, (int, np.integer)) or not isinstance(squares_y, (int, np.integer)):
            raise ValueError(f"ChArUco squares must be whole numbers, got {squares_x!r} x {squares_y!r}")
        return cls("charuco", int(squares_x) - 1, int(squares_y) - 1, float(square_mm),
                   float(marker_mm), dictionary)

    @classmethod
    def parse(cls, text: str) -> BoardSpec:
        """A board from its text form.

        Parameters
        ----------
        text : str
            ``chessboard:COLSxROWS:SQUARE_MM`` (inner corners, as OpenCV counts them) or
            ``charuco:SQXxSQY:SQUARE_MM:MARKER_MM[:DICT]`` (squares, cv2.aruco's dictionary name).

        Returns
        -------
        BoardSpec

        Raises
        ------
        ValueError
            With the expected form, for text that is not a board or sizes out of range.

        References
        ----------
        .. [1] Garrido-Jurado, S. et al., "Automatic generation and detection of highly reliable
           fiducial markers under occlusion", Pattern Recognition 47(6), 2014 (ArUco, ChArUco's
           markers).

        Examples
        --------
        >>> from camsensor.core.board import BoardSpec
        >>> b = BoardSpec.parse("chessboard:9x6:25")
        >>> b.cols, b.rows, b.n_corners, b.square_m
        (9, 6, 54, 0.025)
        """
        parts = text.strip().split(":")
        kind = parts[0].lower()
        usage = ("use chessboard:COLSxROWS:SQUARE_MM (inner corners, e.g. chessboard:9x6:25) or "
                 "charuco:SQUARESXxSQUARESY:SQUARE_MM:MARKER_MM:DICT (e.g. charuco:18x9:20:15:DICT_4X4_250)")
        try:
            cols_s, rows_s = re.split(r"[xX]", parts[1])
            cols, rows = int(cols_s), int(rows_s)
            numbers = [float(p) for p in parts[2:4]]
        except (IndexError, ValueError):
            raise ValueError(f"cannot read board {text!r}: {usage}") from None
        # Shape errors above; value errors (too small, marker >= square) come from the constructor.
        if kind == "chessboard" and len(parts) == 3:
            return cls.chessboard(cols, rows, numbers[0])
        if kind == "charuco" and len(parts) in (4, 5):
            dictionary = parts[4].upper() if len(parts) == 5 else "DICT_4X4_250"
            return cls.charuco(cols, rows, numbers[0], numbers[1], dictionary)
        raise ValueError(f"cannot read board {text!r}: {usage}")

    @classmethod
    def from_user_dict(cls, data: object) -> BoardSpec:
        """from_dict for what a user wrote (an API body, a corners file): an unknown key is a
        ValueError naming it, since from_dict would silently ignore a typo ("colls")."""
        if isinstance(data, dict):
            unknown = [k for k in data if k not in BOARD_KEYS]
            if unknown:
                raise ValueError(f"unknown key{'s' if len(unknown) > 1 else ''} {', '.join(map(repr, unknown))}; "
                                 f"a board has {', '.join(BOARD_KEYS)}")
        return cls.from_dict(data)

    @classmethod
    def from_dict(cls, data: object) -> BoardSpec:
        """From the JSON shape {"type", "cols", "rows", "square_mm"[, "marker_mm", "dictionary"]}.

        For ChArUco, `squares_x`/`squares_y` may be given instead of cols/rows.
        """
        if not isinstance(data, dict):
            raise ValueError("board must be an object like {\"type\": \"chessboard\", \"cols\": 9, \"rows\": 6, \"square_mm\": 25}")
        kind = data.get("type")
        if kind == "charuco" and "squares_x" in data:
            if "squares_y" not in data:
                raise ValueError("board is missing squares_y")
            # a missing size is None here: charuco's float() rejects it
            return cls.charuco(data["squares_x"], data["squares_y"], cast(float, data.get("square_mm")),
                               cast(float, data.get("marker_mm")), data.get("dictionary", "DICT_4X4_250"))
        missing = [k for k in ("type", "cols", "rows", "square_mm") if k not in data]
        if missing:
            raise ValueError(f"board is missing {', '.join(missing)}")
        return cls(cast(str, kind), data["cols"], data["rows"], data["square_mm"], data.get("marker_mm"),
                   data.get("dictionary"))

    def to_dict(self) -> dict[str, Any]:
        out = {k: v for k, v in asdict(self).items() if v is not None}
        if self.type == "charuco":
            out["squares_x"], out["squares_y"] = self.squares_x, self.squares_y
        return out

    def __str__(self) -> str:
        if self.type == "chessboard":
            return f"chessboard:{self.cols}x{self.rows}:{self.square_mm:g}"
        return f"charuco:{self.squares_x}x{self.squares_y}:{self.square_mm:g}:{self.marker_mm:g}:{self.dictionary}"

    @property
    def squares_x(self) -> int:
        return self.cols + 1

    @property
    def squares_y(self) -> int:
        return self.rows + 1

    @property
    def n_corners(self) -> int:
        return self.cols * self.rows

    @property
    def square_m(self) -> float:
        return self.square_mm / 1000.0

    def object_points_m(self, ids: np.ndarray | None = None) -> np.ndarray:
        """(N, 3) board-frame positions in metres of the corners `ids` (all corners when None)."""
        ids = np.arange(self.n_corners) if ids is None else np.asarray(ids, dtype=int)
        if ids.size and (ids.min() < 0 or ids.max() >= self.n_corners):
            raise ValueError(f"corner ids must lie in 0..{self.n_corners - 1} for this board")
        pts = np.zeros((ids.size, 3))
        pts[:, 0] = (ids % self.cols) * self.square_m
        pts[:, 1] = (ids // self.cols) * self.square_m
        return pts


def square_colour_class(ids: npt.ArrayLike, cols: int) -> np.ndarray:
    """(N,) 0 or 1 per inner corner `ids` of a board with `cols` inner corners per row: the colour
    class of the square to the corner's upper left (board square (row, col) of corner row * cols +
    col), 0 for the colour of the board's first square. Neighbouring corners alternate, so the
    two classes see the pattern's two colours on opposite diagonals: a detector biased towards
    one colour moves the classes apart."""
    ids_ = np.asarray(ids, dtype=int)
    colour: np.ndarray = ((ids_ // int(cols)) + (ids_ % int(cols))) % 2
    return colour


def _positive_finite(value: object) -> bool:
    if not isinstance(value, (int, float, np.floating, np.integer)) or isinstance(value, bool):
        return False
    try:
        return bool(math.isfinite(value) and value > 0)
    except OverflowError:   # a JSON integer beyond float range: not a usable size
        return False

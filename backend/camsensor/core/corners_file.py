"""Pre-detected corners: the JSON corners file another detector wrote, read into Detections."""

from __future__ import annotations

import itertools
import math
from typing import Any

import numpy as np

from .board import BoardSpec
from .corner_grid import grids_square_px, id_grid
from .detection import Detection

__all__ = ["detections_from_corners_json", "MIN_GIVEN_CORNERS", "MAX_SIDE_PX"]

MIN_GIVEN_CORNERS = 4
MAX_SIDE_PX = 1_000_000   # a corners file's image side: far beyond any sensor, well inside float range


def detections_from_corners_json(
        doc: dict[str, Any]) -> tuple[BoardSpec, tuple[int, int], list[tuple[str, str | None, Detection]]]:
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
        grids = np.stack([id_grid(det.corners_px, det.ids, board) for det in found])
        for det, square in zip(found, grids_square_px(grids)):
            det.square_px = float(square) if math.isfinite(square) else None
    return board, (w, h), out
_PAIR_TYPES = {list, tuple}


_NUMBER_TYPES = {float, int}


def _corner_array(value: object, where: str) -> np.ndarray:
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


def _id_array(value: object, where: str, board: BoardSpec) -> np.ndarray:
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

"""The geometry of a grid of board corners: the (rows, cols, 2) grid by id, corner spacing, square
size in the image, and virtual rings of corners around it.

A grid is (rows, cols, 2) pixel positions; NaN marks a missing corner (ChArUco partial views,
corners cut by the image border). Pure numpy.
"""

from __future__ import annotations

import numpy as np

from .board import BoardSpec

__all__ = ["extend_grid", "grid_square_px", "grids_square_px", "id_grid", "spacing_linf"]


def spacing_linf(grid: np.ndarray) -> np.ndarray:
    """(rows, cols) Chebyshev distance from each corner to its nearest grid neighbour
    (4- and 8-neighbours); NaN corners are missing (ChArUco partial views) and give inf."""
    rows, cols = grid.shape[:2]
    best = np.full((rows, cols), np.inf)
    # four of the eight neighbours: each distance found serves both of its corners
    for (dy, dx) in ((0, 1), (1, 0), (1, 1), (1, -1)):
        a = grid[:rows - dy, max(0, -dx):cols - max(0, dx)]
        b = grid[dy:, max(0, dx):cols + min(0, dx)]
        d = np.abs(a - b).max(axis=2)
        d = np.where(np.isnan(d), np.inf, d)
        ra, ca = best[:rows - dy, max(0, -dx):cols - max(0, dx)], best[dy:, max(0, dx):cols + min(0, dx)]
        np.fmin(ra, d, out=ra)
        np.fmin(ca, d, out=ca)
    return best


def id_grid(corners: np.ndarray, ids: np.ndarray, board: BoardSpec) -> np.ndarray:
    """The (rows, cols, 2) grid with each corner at its board id, NaN where none."""
    grid = np.full((board.rows, board.cols, 2), np.nan)
    grid.reshape(-1, 2)[ids] = corners
    return grid


def grid_square_px(grid: np.ndarray) -> float:
    """Smallest Euclidean distance between row/column neighbours."""
    return float(grids_square_px(grid[None])[0])


def grids_square_px(grids: np.ndarray) -> np.ndarray:
    """grid_square_px of each grid (V, rows, cols, 2) -> (V,), NaN where no two neighbours are found."""
    V = grids.shape[0]
    d = [np.linalg.norm(np.diff(grids, axis=2), axis=3), np.linalg.norm(np.diff(grids, axis=1), axis=3)]
    values = np.concatenate([x.reshape(V, -1) for x in d], axis=1)
    smallest = np.where(np.isfinite(values), values, np.inf).min(axis=1, initial=np.inf)
    return np.where(np.isfinite(smallest), smallest, np.nan)


def extend_grid(grid: np.ndarray, n: int) -> np.ndarray:
    """Add n rings of virtual corners around a (rows, cols, 2) grid, one ring at a time
    by quadratic extrapolation from the outermost three rows/columns (linear with two),
    which follows lens distortion better than one homography for the whole board."""
    def grow(g: np.ndarray) -> np.ndarray:                                # one new row above and below
        if len(g) >= 3:
            top, bottom = 3 * g[0] - 3 * g[1] + g[2], 3 * g[-1] - 3 * g[-2] + g[-3]
        else:
            top, bottom = 2 * g[0] - g[1], 2 * g[-1] - g[-2]
        return np.concatenate([top[None], g, bottom[None]])
    for _ in range(n):
        grid = grow(grow(grid).transpose(1, 0, 2)).transpose(1, 0, 2)
    return grid

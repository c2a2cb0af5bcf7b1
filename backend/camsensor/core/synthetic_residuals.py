"""Known-truth residuals with image-to-image sigma spread, for checking the statistics.

The range fit and the image bootstrap work on residuals, so their coverage can be checked
without a calibration: each session (one range group) has `images_per_group` images; image
i is at range r_i ~ U(centre - half_width, centre + half_width), all its corners at r_i, and
its noise sigma is sigma_i = sigma(r_i) * exp(spread * Z - spread^2), Z ~ N(0, 1), so that
E[sigma_i^2] = sigma(r_i)^2 (the spread is lognormal, ~`spread` relative, and the mean
square is the truth). Corners get independent N(0, sigma_i^2) residuals in u and v.

The truth a group's sigma estimates is then sqrt(E_r[sigma(r)^2]) over its band
(`true_group_sigma_px`); the range model's truth is sigma(r) itself (with 5 cm bands the
difference, a^2 w^2 / (6 sigma), is below 1e-4 px for the slopes used here).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import numpy.typing as npt

from .image_bootstrap import ImageSums
from .range_model import GroupSigma

if TYPE_CHECKING:
    from .board import BoardSpec
    from .calibration import View

__all__ = ["ModelErrorSample", "OverdispersedSample", "model_error_views", "overdispersed_residuals"]


@dataclass
class OverdispersedSample:
    residual_px: np.ndarray          # (N, 2)
    range_m: np.ndarray              # (N,)
    image_index: np.ndarray          # (N,)
    group_index: list[np.ndarray]    # G arrays of corner indices
    group_labels: list[str]
    image_names: list[str]
    image_stratum: list[str]         # the session of each image (= its group here)
    sigma_image_px: np.ndarray       # (M,) each image's true sigma
    true_group_sigma_px: np.ndarray  # (G,)

    def group_sigmas(self) -> list[GroupSigma]:
        return [GroupSigma.from_residuals(label, self.residual_px[idx], self.range_m[idx])
                for label, idx in zip(self.group_labels, self.group_index)]

    def image_sums(self) -> ImageSums:
        return ImageSums.from_residuals(self.residual_px, self.range_m, self.image_index, self.group_index,
                                        self.group_labels, self.image_names, self.image_stratum)


def overdispersed_residuals(sigma_of_range: Callable[[np.ndarray], np.ndarray], centres_m: npt.ArrayLike,
                            rng: np.random.Generator,
                            images_per_group: int = 10, corners_per_image: int = 48, spread: float = 0.2,
                            half_width_m: float = 0.05, prefix: str = "") -> OverdispersedSample:
    """See the module doc. prefix: prepended to image names (to build two analyses that share some)."""
    centres = np.asarray(centres_m, dtype=float)
    G, m, k = centres.size, int(images_per_group), int(corners_per_image)
    r_img = rng.uniform(centres[:, None] - half_width_m, centres[:, None] + half_width_m, (G, m)).ravel()
    sig_img = np.asarray(sigma_of_range(r_img), dtype=float) * np.exp(spread * rng.standard_normal(G * m) - spread ** 2)
    image_index = np.repeat(np.arange(G * m), k)
    res = rng.standard_normal((G * m * k, 2)) * sig_img[image_index, None]
    labels = [f"{c * 100:.0f}cm" for c in centres]
    grid = np.linspace(centres[:, None] - half_width_m, centres[:, None] + half_width_m, 2001, axis=1)[..., 0]
    truth = np.sqrt(np.mean(np.asarray(sigma_of_range(grid), dtype=float) ** 2, axis=1))
    group_of_image = np.repeat(np.arange(G), m)
    return OverdispersedSample(
        residual_px=res, range_m=r_img[image_index], image_index=image_index,
        group_index=[np.flatnonzero(group_of_image[image_index] == g) for g in range(G)],
        group_labels=labels, image_names=[f"{prefix}img{i:04d}" for i in range(G * m)],
        image_stratum=[labels[g] for g in group_of_image], sigma_image_px=sig_img, true_group_sigma_px=truth)


# ------------------------------------------------------------------ views with known model error

@dataclass
class ModelErrorSample:
    """Views of a board with each part of model_error.py injected on its own (known truth)."""
    views: list[View]                # the flat board's points, the corrupted pixels
    image_size_px: tuple[int, int]
    board: BoardSpec
    parts_px: dict[str, np.ndarray]  # part -> (N, 2) the pixel displacement it put on the corners
    noise_px: np.ndarray             # (N, 2)
    session_of_view: np.ndarray      # (V,)


def model_error_views(rng: np.random.Generator, *, n_per_band: int = 10, camera_model: str = "opencv5",
                      board: BoardSpec | None = None,
                      bands: Sequence[tuple[float, float]] = ((0.45, 0.6), (0.6, 0.75), (0.75, 0.9)),
                      noise_px: float = 0.2,
                      image_field_px: float = 0.0, board_bow_mm: float = 0.0, colour_offset_px: float = 0.0,
                      per_image_field_px: float = 0.0) -> ModelErrorSample:
    """Noisy corners of a board seen by a known camera, with these parts added:

    image_field_px: a shift that depends on where in the image a corner lands, the same in every
      image: (du, dv) = A (Re z^3, Im z^3), z = s_u + i s_v the pixel coordinates scaled to [-1, 1]
      (a trefoil: no radial or tangential distortion term can take it up);
    board_bow_mm: the target bowed out of its plane (dz = bow ((1 - u^2) + (1 - v^2)) / 2 over the
      corner grid, calibration.BoardWarp's shape) while the calibration is told it is flat;
    colour_offset_px: the corners of colour class 1 shifted by this much (along the image diagonal)
      against those of class 0, half each way (board.square_colour_class);
    per_image_field_px: each image its own smooth field, degree 2 in board coordinates, random
      coefficients of this size (a different focus or flex in every shot).
    Each as a pixel displacement in `parts_px` (the board's: the projection of the bent board less
    that of the flat one, at the true poses)."""
    from .board import BoardSpec, square_colour_class
    from .calibration import View
    from .synthetic import default_camera, random_poses
    from .systematic import board_basis

    board = board or BoardSpec.chessboard(10, 7, 30.0)
    camera = default_camera(camera_model)
    w, h = camera.image_size_px
    obj = board.object_points_m()
    ids = np.arange(len(obj))
    u_b = 2.0 * obj[:, 0] / obj[:, 0].max() - 1.0
    v_b = 2.0 * obj[:, 1] / obj[:, 1].max() - 1.0
    bent = obj.copy()
    bent[:, 2] += board_bow_mm / 1000.0 * 0.5 * ((1.0 - u_b ** 2) + (1.0 - v_b ** 2))
    colour = 2.0 * square_colour_class(ids, board.cols) - 1.0
    phi = board_basis(obj, 2)
    views: list[View] = []
    parts: dict[str, list[np.ndarray]] = {k: [] for k in ("image_field", "board_field", "square_colour", "per_image")}
    noise: list[np.ndarray] = []
    sessions: list[int] = []
    for s, band in enumerate(bands):
        for T in random_poses(board, camera, band, n_per_band, rng):
            flat_px = camera.project(obj @ T[:3, :3].T + T[:3, 3])
            bent_px = camera.project(bent @ T[:3, :3].T + T[:3, 3])
            su, sv = 2.0 * flat_px[:, 0] / (w - 1) - 1.0, 2.0 * flat_px[:, 1] / (h - 1) - 1.0
            z3 = (su + 1j * sv) ** 3
            part = {"image_field": image_field_px * np.c_[z3.real, z3.imag],
                    "board_field": bent_px - flat_px,
                    "square_colour": 0.5 * colour_offset_px / math.sqrt(2.0) * np.c_[colour, colour],
                    "per_image": phi @ rng.normal(0.0, per_image_field_px, (phi.shape[1], 2))}
            e = rng.normal(0.0, noise_px, flat_px.shape)
            views.append(View(f"s{s}_{len(views):03d}", obj, flat_px + sum(part.values()) + e, ids))
            for k in parts:
                parts[k].append(part[k])
            noise.append(e)
            sessions.append(s)
    return ModelErrorSample(views, (w, h), board, {k: np.concatenate(v) for k, v in parts.items()},
                            np.concatenate(noise), np.array(sessions))

"""Rendered video clips of a board for a browser's fake camera (Chromium's
--use-file-for-fake-video-capture reads YUV4MPEG2, .y4m): the capture page's real path, tested
without a camera.

The clip holds each pose for `hold_frames` frames (a still board, as the capture page waits for)
and moves through poses spread over the range bands, rendered by synthetic.render_board_image with
corner noise of a known sigma(range). Pure: returns bytes and the truth; the CLI writes the file.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .board import BoardSpec
from .synthetic import (DEMO_BLUR_PX, DEMO_IMAGE_NOISE_GRAY, DEMO_SIGMA, SigmaModel, SyntheticCamera, default_camera,
                        noisy_corners, project_corners, random_poses, render_board_image)

__all__ = ["board_clip", "encode_y4m"]

Y4M_CHROMA_GRAY = 128


def encode_y4m(frames: list[np.ndarray], fps: int) -> bytes:
    """A YUV4MPEG2 (4:2:0) clip of 8-bit gray frames (h, w), all the same even size."""
    if not frames:
        raise ValueError("a clip needs at least one frame")
    h, w = frames[0].shape
    if w % 2 or h % 2:
        raise ValueError(f"y4m 4:2:0 needs an even frame size, got {w}x{h}")
    chroma = bytes([Y4M_CHROMA_GRAY]) * (w // 2) * (h // 2) * 2
    out = [f"YUV4MPEG2 W{w} H{h} F{int(fps)}:1 Ip A1:1 C420jpeg\n".encode()]
    for f in frames:
        if f.shape != (h, w):
            raise ValueError("every frame of a clip must have the same size")
        out += [b"FRAME\n", np.ascontiguousarray(f, dtype=np.uint8).tobytes(), chroma]
    return b"".join(out)


def board_clip(board: BoardSpec, bands_m: list[tuple[float, float]], poses_per_band: int, hold_frames: int,
               rng: np.random.Generator, camera: SyntheticCamera | None = None,
               sigma_model: SigmaModel = DEMO_SIGMA) -> tuple[list[np.ndarray], list[dict[str, Any]]]:
    """(frames, truth per pose: {T_cam_board, range_m (mean corner range), first_frame}); the bands' poses
    interleaved (near, middle, far, near, ...) so that a looped clip visits every band early."""
    camera = camera or default_camera("paper")
    per_band = [random_poses(board, camera, band, poses_per_band, rng) for band in bands_m]
    frames: list[np.ndarray] = []
    truth: list[dict[str, Any]] = []
    for k in range(poses_per_band):
        for poses in per_band:
            T = poses[k]
            exact_px, _, points_cam_m = project_corners(camera, board, T)
            range_m = np.linalg.norm(points_cam_m, axis=1)
            drawn = noisy_corners(exact_px, range_m, sigma_model, rng)
            img = render_board_image(camera, board, T, rng, corner_noise_px=drawn - exact_px,
                                     blur_px=DEMO_BLUR_PX, image_noise_gray=DEMO_IMAGE_NOISE_GRAY)
            truth.append({"T_cam_board": T.tolist(), "range_m": float(range_m.mean()), "first_frame": len(frames),
                          "corners_px": drawn.tolist()})
            frames += [img] * hold_frames
    return frames, truth

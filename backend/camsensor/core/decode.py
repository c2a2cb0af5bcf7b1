"""Image bytes -> the (h, w) uint8 gray image the detector works on.

Every decode is checked first by the parser the upload uses (core/image_probe.py): the size,
the decoded bytes, a JPEG's scan count and a TIFF's tile size come from bounded reads of the
header before OpenCV allocates anything, so a file that reached a worker some other way (the
CLI reads files nobody uploaded; an older data dir) cannot be a decode bomb either. What a
decode may cost is this process's `Limits`: the defaults below, or what
`camsensor.worker_limits.apply_worker_limits` set from the settings for a pool worker.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np

from . import image_probe
from .opencv import cv2

__all__ = ["decode_image", "to_gray8", "image_size_px", "set_limits", "limits", "MAX_PIXELS", "UNREADABLE"]

MAX_PIXELS = 50_000_000        # decompression-bomb guard: refuse larger images before decoding
UNREADABLE = "not a readable image (PNG/JPEG/TIFF/BMP expected)"
OUT_OF_MEMORY = ("decoding it needs more memory than this process may use (CAMSENSOR_WORKER_MEMORY_MB caps a "
                 "worker); reduce the image (8-bit gray is enough for calibration)")

_limits = image_probe.Limits(max_pixels=MAX_PIXELS)


def set_limits(new: image_probe.Limits) -> None:
    """What every later decode in this process may cost (a pool worker's are set once, at its start)."""
    global _limits
    _limits = new


def limits() -> image_probe.Limits:
    return _limits


def image_size_px(data: object) -> tuple[int, int] | None:
    """(w, h) from the header, None if it cannot be read."""
    return image_probe.size_px(data) if isinstance(data, (bytes, bytearray, memoryview)) else None


def decode_image(data: bytes, max_pixels: int | None = None) -> np.ndarray:
    """Bytes of a PNG/JPEG/TIFF/BMP/PGM/PPM file -> (h, w) uint8 gray image.

    The header is read and checked against this process's limits (`max_pixels` overrides their
    pixel count) before any pixel is decoded. EXIF orientation is deliberately ignored: the
    sensor's own pixel grid is what gets calibrated. 16-bit, float, colour and alpha images are
    converted by `to_gray8`. Raises ValueError with a user-facing message.
    """
    if not isinstance(data, (bytes, bytearray, memoryview)) or len(data) == 0:
        raise ValueError(f"{UNREADABLE}: the file is empty" if isinstance(data, (bytes, bytearray, memoryview))
                         else f"{UNREADABLE}: got {type(data).__name__}, not bytes")
    if image_probe.sniff(data) in (None, "zip"):
        raise ValueError(UNREADABLE)
    info = image_probe.probe(data)                      # Damaged is a ValueError with the reason
    allowed = _limits if max_pixels is None else replace(_limits, max_pixels=max_pixels)
    refused = image_probe.refusal(info, allowed)
    if refused:
        raise ValueError(refused)
    try:
        image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    except MemoryError:
        raise ValueError(OUT_OF_MEMORY) from None
    except cv2.error as exc:
        if "memory" in str(exc).lower():   # "Insufficient memory", "Failed to allocate": the worker's cap
            raise ValueError(OUT_OF_MEMORY) from None
        image = None
    if image is None:
        raise ValueError(f"{UNREADABLE}: the {info.kind.upper()} data is damaged or truncated")
    if image.shape[0] * image.shape[1] > allowed.max_pixels:   # cannot happen unless a decoder disagrees
        raise ValueError(f"image exceeds the limit of {allowed.max_pixels / 1e6:g} MP")
    try:
        return to_gray8(image)
    except MemoryError:
        raise ValueError(OUT_OF_MEMORY) from None


def to_gray8(image: np.ndarray) -> np.ndarray:
    """Any OpenCV-decoded array (gray/BGR/BGRA; uint8/uint16/float) -> (h, w) uint8.

    Alpha: transparent pixels are composited over white (a rendered board on a
    transparent background would otherwise turn black). Deeper than 8 bits: scaled
    linearly so that the 99.9th percentile maps to 255 (12-bit data stored in 16 bits
    stays usable; a few hot pixels do not darken the image).
    """
    image = np.asarray(image)
    if image.ndim == 3 and image.shape[2] == 1:
        image = image[:, :, 0]
    if image.ndim not in (2, 3) or (image.ndim == 3 and image.shape[2] not in (2, 3, 4)) or image.size == 0:
        raise ValueError(f"{UNREADABLE}: unsupported pixel layout {image.shape}")
    if image.dtype == np.bool_:
        image = image.astype(np.uint8) * 255
    alpha = None
    if image.ndim == 3:
        channels = image.shape[2]
        if channels in (2, 4):
            alpha = image[:, :, -1]
        color = image[:, :, :1] if channels == 2 else image[:, :, :3]
        if color.dtype not in (np.uint8, np.uint16, np.float32):
            color = color.astype(np.float32)
        gray = color[:, :, 0] if channels == 2 else cv2.cvtColor(np.ascontiguousarray(color), cv2.COLOR_BGR2GRAY)
    else:
        gray = image
    gray8 = _scale_to_8bit(gray)
    if alpha is not None:
        a = _scale_to_8bit(alpha) if alpha.dtype != np.uint8 else alpha
        if a.min() < 255:
            w = a.astype(np.float32) / 255.0
            gray8 = np.clip(gray8 * w + 255.0 * (1.0 - w) + 0.5, 0, 255).astype(np.uint8)
    return np.ascontiguousarray(gray8)


def _scale_to_8bit(gray: np.ndarray) -> np.ndarray:
    if gray.dtype == np.uint8:
        return gray
    g = gray.astype(np.float32)
    finite = np.isfinite(g)
    if not finite.all():
        g = np.where(finite, g, 0.0)
    step = max(1, int(math.sqrt(g.size / 250_000)))            # percentile on a subsample: fast on 12 MP
    sample = g[::step, ::step]
    lo = min(0.0, float(sample.min()))
    hi = float(np.percentile(sample, 99.9))
    if np.issubdtype(gray.dtype, np.floating) and 0.0 <= sample.min() and sample.max() <= 1.0:
        lo, hi = 0.0, 1.0                                       # float images in [0, 1]
    if hi <= lo:
        hi = lo + 1.0
    return np.clip((g - lo) * (255.0 / (hi - lo)) + 0.5, 0, 255).astype(np.uint8)

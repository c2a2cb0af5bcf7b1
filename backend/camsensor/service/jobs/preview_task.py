"""The worker task that renders an image preview (decoding needs OpenCV, which stays in the workers).

Every stored format (PNG, JPEG, TIFF, BMP, PGM; 8 or 16 bit; gray, colour or with alpha) is decoded
by core.detection.decode_image to the 8-bit gray the detector sees, scaled to fit `max_side` (0: the
native size), optionally with the detected corners drawn, and encoded as JPEG.
"""

from __future__ import annotations

from pathlib import Path

from .channel import Channel

JPEG_QUALITY = 88


def render_preview(_channel: Channel, image: str | bytes, max_side: int, corners_px: list | None) -> bytes:
    """JPEG bytes of a stored image, given its path or its bytes (a Dask worker without the data
    dir gets the bytes): gray, fitted in max_side x max_side (0 = native size). corners_px: the
    detected corners to draw (green dots and the first corner ringed), or None."""
    import cv2
    import numpy as np

    from ...core.detection import decode_image

    try:
        data = image if isinstance(image, bytes) else Path(image).read_bytes()
    except OSError as exc:
        raise ValueError(f"cannot read the stored file ({exc.strerror or exc})") from None
    gray = decode_image(data)
    h, w = gray.shape
    scale = 1.0
    if max_side and max(w, h) > max_side:
        scale = max_side / max(w, h)
        gray = cv2.resize(gray, (max(1, round(w * scale)), max(1, round(h * scale))), interpolation=cv2.INTER_AREA)
    img = cv2.cvtColor(gray, cv2.COLOR_GRAY2BGR)
    if corners_px:
        pts = (np.asarray(corners_px, float).reshape(-1, 2) + 0.5) * scale - 0.5
        radius = max(2, round(min(img.shape[:2]) / 90))
        pts_i = np.round(pts).astype(int)
        cv2.polylines(img, [pts_i.reshape(-1, 1, 2)], False, (0, 200, 255), max(1, radius // 2), cv2.LINE_AA)
        for x, y in pts_i:
            cv2.circle(img, (int(x), int(y)), radius, (40, 220, 40), -1, cv2.LINE_AA)
        cv2.circle(img, tuple(int(v) for v in pts_i[0]), radius * 3, (0, 0, 255), max(1, radius // 2), cv2.LINE_AA)
    ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, JPEG_QUALITY])
    if not ok:
        raise ValueError("the preview could not be encoded")
    return buf.tobytes()

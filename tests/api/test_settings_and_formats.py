"""Settings from CAMSENSOR_* variables; image format sniffing and header sizes (oracle: OpenCV's encoders)."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from camsensor.settings import Settings
from camsensor.core import image_probe


def test_settings_from_env_then_overrides(tmp_path):
    env = {"CAMSENSOR_DATA_DIR": str(tmp_path), "CAMSENSOR_PORT": "9000", "CAMSENSOR_DEMO": "off",
           "CAMSENSOR_MAX_UPLOAD_MB": "12.5", "CAMSENSOR_CORS_ORIGINS": "http://a.test, http://b.test",
           "CAMSENSOR_API_TOKEN": "", "CAMSENSOR_WORKERS": "3"}
    s = Settings.from_env(env, port=9001, host=None)
    assert (s.data_dir, s.port, s.host, s.demo, s.max_upload_mb, s.workers) == (tmp_path, 9001, "127.0.0.1", False, 12.5, 3)
    assert s.cors_origins == ("http://a.test", "http://b.test") and s.api_token is None
    defaults = Settings.from_env({})
    assert defaults.host == "127.0.0.1" and defaults.port == 8000 and defaults.demo and defaults.cors_origins == ()


@pytest.mark.parametrize("env, message", [
    ({"CAMSENSOR_PORT": "eighty"}, "CAMSENSOR_PORT must be a number, got 'eighty'"),
    ({"CAMSENSOR_DEMO": "maybe"}, "CAMSENSOR_DEMO must be on/off (true/false, 1/0), got 'maybe'"),
    ({"CAMSENSOR_MAX_UPLOAD_MB": "0"}, "CAMSENSOR_MAX_UPLOAD_MB must be a positive number, got 0.0"),
])
def test_bad_settings(env, message):
    with pytest.raises(ValueError) as err:
        Settings.from_env(env)
    assert str(err.value) == message


@pytest.mark.parametrize("ext, kind", [(".png", "png"), (".jpg", "jpeg"), (".tif", "tiff"), (".bmp", "bmp")])
@pytest.mark.parametrize("channels", [1, 3])
def test_sniff_and_size(ext, kind, channels):
    img = np.zeros((37, 53, channels) if channels > 1 else (37, 53), np.uint8)
    data = cv2.imencode(ext, img)[1].tobytes()
    assert image_probe.sniff(data[:16]) == kind
    assert image_probe.size_px(data) == (53, 37)


def test_jpeg_with_exif_and_real_photo():
    data = (Path(__file__).parents[1] / "data" / "opencv_left_right" / "left01.jpg").read_bytes()
    assert image_probe.size_px(data) == (640, 480)
    assert image_probe.sniff(b"GIF89a" + b"\x00" * 10) is None
    with pytest.raises(ValueError, match="damaged JPEG file"):
        image_probe.probe(data[:20])   # cut before the frame header

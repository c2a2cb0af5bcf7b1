"""The one image header parser (core/image_probe.py) against OpenCV's own decode.

Oracle: cv2.imdecode(IMREAD_UNCHANGED) on the same bytes. For every format and variant the
upload and the decode meet, the parser's width, height, channels and bytes per sample are what
OpenCV returns; where OpenCV refuses a variant, the parser refuses it too (so nothing is stored
that no worker can decode). Files OpenCV cannot write are written byte by byte
(camsensor/handmade_images.py).
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from camsensor import handmade_images as hm
from camsensor.core import decode, image_probe

DATA = Path(__file__).resolve().parents[1] / "data"


def _board(h: int = 30, w: int = 40) -> np.ndarray:
    return ((np.indices((h, w)).sum(axis=0) % 2) * 200 + 20).astype(np.uint8)


def _encoded(ext: str, image: np.ndarray, *params: int) -> bytes:
    ok, data = cv2.imencode(ext, image, list(params))
    assert ok
    return data.tobytes()


def _variants() -> dict[str, bytes]:
    g = _board()
    c = np.dstack([g, 255 - g, g // 2])                      # BGR (RGB for PNG/TIFF/PPM: the order is moot)
    a = np.dstack([c, np.full_like(g, 128)])
    g16, c16 = g.astype(np.uint16) * 257, c.astype(np.uint16) * 257
    big = _board(480, 640)
    masks = (0xFF0000, 0xFF00, 0xFF, 0xFF000000)
    return {
        # PNG
        "png 8-bit gray": _encoded(".png", g), "png 16-bit gray": _encoded(".png", g16),
        "png 16-bit RGBA": _encoded(".png", np.dstack([c16, g16])), "png 8-bit RGB": hm.png(c, 2),
        "png 1-bit gray": hm.png(g // 200, 0, 1), "png 4-bit gray": hm.png(g // 20, 0, 4),
        "png palette": hm.png(g // 100, 3, 8, palette=[(0, 0, 0), (255, 0, 0), (0, 255, 0)]),
        "png palette + tRNS": hm.png(g // 100, 3, 8, palette=[(0, 0, 0), (255, 0, 0), (0, 255, 0)], trns=b"\x00\xff"),
        "png gray + tRNS": hm.png(g, 0, 8, trns=b"\x00\x00"),
        "png RGB + tRNS": hm.png(c, 2, 8, trns=b"\x00\x00\x00\x00\x00\x00"),
        "png gray+alpha": hm.png(np.dstack([g, g]), 4, 8), "png 16-bit gray+alpha": hm.png(np.dstack([g16, g16]), 4, 16),
        "png interlaced": hm.png(g, 0, 8, interlace=True), "png interlaced 16-bit RGB": hm.png(c16, 2, 16, interlace=True),
        # JPEG
        "jpeg baseline gray": _encoded(".jpg", big), "jpeg baseline colour": _encoded(".jpg", cv2.merge([big] * 3)),
        "jpeg progressive gray": _encoded(".jpg", big, cv2.IMWRITE_JPEG_PROGRESSIVE, 1),
        "jpeg progressive colour": _encoded(".jpg", cv2.merge([big] * 3), cv2.IMWRITE_JPEG_PROGRESSIVE, 1),
        "jpeg restart intervals": _encoded(".jpg", big, cv2.IMWRITE_JPEG_RST_INTERVAL, 4),
        "jpeg 4:2:0 optimised": _encoded(".jpg", cv2.merge([big] * 3), cv2.IMWRITE_JPEG_OPTIMIZE, 1,
                                         cv2.IMWRITE_JPEG_SAMPLING_FACTOR, cv2.IMWRITE_JPEG_SAMPLING_FACTOR_420),
        "jpeg real photo (EXIF)": (DATA / "opencv_left_right" / "left01.jpg").read_bytes(),
        # TIFF
        "tiff strips": hm.tiff(g, rows_per_strip=7), "tiff one strip (OpenCV)": _encoded(".tif", g),
        "tiff tiles 32 px": hm.tiff(_board(64, 96), tile=(32, 32)), "tiff tiles deflated": hm.tiff(g, tile=(16, 16), compression=8),
        "tiff one tile larger than the image": hm.tiff(g, tile=(256, 256), compression=8),
        "tiff big-endian 16-bit": hm.tiff(g16, big_endian=True), "tiff RGB": hm.tiff(c),
        "tiff RGB 16-bit tiles": hm.tiff(c16, tile=(16, 16), compression=8),
        "tiff RGBA": hm.tiff(a, extra_samples=(2,)), "tiff gray+alpha": hm.tiff(np.dstack([g, g]), extra_samples=(2,)),
        "tiff 16-bit gray+alpha": hm.tiff(np.dstack([g16, g16]), extra_samples=(2,)),
        "tiff 16-bit RGBA": hm.tiff(np.dstack([c16, g16]), extra_samples=(2,)),
        "tiff float32": hm.tiff(g.astype(np.float32) / 255, sample_format=3), "tiff planar RGB": hm.tiff(c, planar=2),
        "tiff palette": hm.tiff(g // 100, photometric=3, palette=np.array([[0, 0, 0], [65535, 0, 0], [0, 65535, 0]]
                                                                           + [[0, 0, 0]] * 253)),
        # BMP
        "bmp OS/2 1.x 24-bit": hm.bmp(c, 24, 12), "bmp OS/2 1.x 8-bit": hm.bmp(g, 8, 12, palette=hm.GRAY_PALETTE),
        "bmp OS/2 2.x 24-bit": hm.bmp(c, 24, 64), "bmp 24-bit": _encoded(".bmp", c), "bmp 8-bit gray (OpenCV)": _encoded(".bmp", g),
        "bmp 8-bit colour palette": hm.bmp(g, 8, palette=hm.COLOUR_PALETTE),
        "bmp 4-bit gray, 16 colours used": hm.bmp(g // 20, 4, palette=hm.GRAY_PALETTE[::17], colours_used=16),
        "bmp 1-bit": hm.bmp(g // 200, 1, palette=[(0, 0, 0), (255, 255, 255)]),
        "bmp RLE8": hm.bmp(g, 8, compression=1, palette=hm.COLOUR_PALETTE, data=hm.rle8(g)),
        "bmp top-down": hm.bmp(c, 24, top_down=True), "bmp 16-bit 5-5-5": hm.bmp(g.astype(np.uint16), 16),
        "bmp 16-bit 5-6-5 bitfields": hm.bmp(g.astype(np.uint16), 16, compression=3, masks=(0xF800, 0x7E0, 0x1F)),
        "bmp 32-bit": hm.bmp(a, 32), "bmp V3 32-bit bitfields": hm.bmp(a, 32, 56, compression=3, masks=masks),
        "bmp V5 32-bit bitfields": hm.bmp(a, 32, 124, compression=3, masks=masks), "bmp V5 24-bit": hm.bmp(c, 24, 124),
        "bmp V5 BGRA (OpenCV)": _encoded(".bmp", a),
        # PGM / PPM
        "pgm 8-bit": hm.pnm(g), "pgm 16-bit": hm.pnm(g16), "ppm 8-bit": hm.pnm(c), "ppm 16-bit": hm.pnm(c16),
        "pgm with comments": hm.pnm(g, comment=b" shot 3, 60 cm"), "pgm ASCII": hm.pnm(g, ascii=True),
        "ppm ASCII": hm.pnm(c, ascii=True),
    }


VARIANTS = _variants()
# OpenCV refuses these; the parser refuses them too, with a reason
OPENCV_REFUSES = {
    "bmp V5 16-bit bitfields": (hm.bmp(_board().astype(np.uint16), 16, 124, compression=3, masks=(0xF800, 0x7E0, 0x1F)),
                                "a 16-bit BMP with its colour masks in a 124-byte header is not read by OpenCV"),
    "bmp 16-byte OS/2 header": (hm.bmp(_board(), 24, 12).replace(b"\x0c\x00\x00\x00", b"\x10\x00\x00\x00", 1),
                                "a 16-byte header is not a BMP header OpenCV reads"),
    "bmp 2-bit": (hm.bmp(_board() // 100, 2, palette=hm.GRAY_PALETTE[:4]), "2 bits per pixel is not a BMP format"),
    "bmp RLE8 at 24 bits": (hm.bmp(np.dstack([_board()] * 3), 24, compression=1), "compression 1 with 24 bits"),
}


def _opencv(data: bytes):
    image = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    if image is None:
        return None
    return image.shape[1], image.shape[0], 1 if image.ndim == 2 else image.shape[2], image.dtype.itemsize


@pytest.mark.parametrize("name", sorted(VARIANTS))
def test_the_parser_reads_what_opencv_decodes(name):
    data = VARIANTS[name]
    expected = _opencv(data)
    assert expected is not None, f"{name}: the variant must be one OpenCV decodes"
    info = image_probe.verify(data)                      # the upload's whole check passes
    assert (info.width_px, info.height_px, info.channels, info.bytes_per_sample) == expected
    assert info.decoded_bytes == int(np.prod(expected))
    assert decode.decode_image(data).shape == (expected[1], expected[0])   # the worker decodes it


@pytest.mark.parametrize("name", sorted(OPENCV_REFUSES))
def test_what_opencv_refuses_is_refused_with_a_reason(name):
    data, reason = OPENCV_REFUSES[name]
    assert _opencv(data) is None
    with pytest.raises(image_probe.Damaged, match=reason):
        image_probe.probe(data)


def test_an_os2_bitmap_is_read_as_its_16_bit_sizes():
    """The OS/2 1.x header holds 16-bit width and height: read as the Windows header's 32-bit ones,
    40 x 30 px became 1966120 x 1572865 px (3092441.3 MP) in the worker."""
    data = hm.bmp(np.dstack([_board()] * 3), 24, 12)
    assert image_probe.size_px(data) == (40, 30)
    assert decode.image_size_px(data) == (40, 30)
    assert decode.decode_image(data).shape == (30, 40)


@pytest.mark.parametrize("path", sorted(p for p in DATA.rglob("*") if p.suffix.lower() in (".jpg", ".png", ".tif", ".bmp", ".pgm")),
                         ids=lambda p: str(p.relative_to(DATA)))
def test_every_real_photo_in_tests_data(path):
    data = path.read_bytes()
    info = image_probe.verify(data)
    assert (info.width_px, info.height_px, info.channels, info.bytes_per_sample) == _opencv(data)


def test_a_cut_file_is_refused_by_the_upload_check():
    """Every variant but RLE, whose length is known only to its decoder (OpenCV fills what is missing)."""
    for name, data in VARIANTS.items():
        if "RLE" in name:
            continue
        cut = data[:int(len(data) * 0.6)]
        with pytest.raises(image_probe.Damaged):
            image_probe.verify(cut)


def test_a_progressive_jpeg_counts_its_scans():
    big = _board(480, 640)
    assert image_probe.probe(_encoded(".jpg", big)).n_scans == 1
    assert image_probe.probe(_encoded(".jpg", big, cv2.IMWRITE_JPEG_PROGRESSIVE, 1)).n_scans == 6
    assert image_probe.probe(_encoded(".jpg", cv2.merge([big] * 3), cv2.IMWRITE_JPEG_PROGRESSIVE, 1)).n_scans == 10
    bomb = hm.progressive_jpeg_bomb(4000, 4000, 20_000)
    info = image_probe.probe(bomb)
    assert info.n_scans == image_probe.MAX_JPEG_SCANS + 1      # counting stops past the limit
    # control: OpenCV decodes the same construction (50 scans of a small image)
    assert _opencv(hm.progressive_jpeg_bomb(64, 48, 50)) == (64, 48, 1, 1)


def test_the_decode_limits_refuse_before_opencv_runs(monkeypatch):
    limits = image_probe.Limits()
    cases = {
        "png_bomb": (hm.png_bomb(30000, 30000), "image is 30000 x 30000 px (900.0 megapixels), the limit is 50 "
                                                 "megapixels"),
        "deep": (hm.deep_rgba_png(7000, 7000), "image is 7000 x 7000 px 16-bit RGBA: 374 MB decoded, the limit is "
                                                "256 MB; reduce it (8-bit gray is enough for calibration)"),
        "scans": (hm.progressive_jpeg_bomb(), "progressive JPEG with more than 100 scans (a normal one has about 10, "
                                              "and each scan decodes the whole image again): re-save it as a "
                                              "baseline JPEG"),
        "tile": (hm.tiff_tile_bomb(), "TIFF tile of 16000 x 16000 px in a 1024 x 1024 px image: decoding it would "
                                      "allocate 977 MB for pixels the image does not have; re-save it with smaller "
                                      "tiles or as strips"),
    }
    def no_decoding(*args):
        raise AssertionError("OpenCV was asked to decode a refused file")

    monkeypatch.setattr(decode.cv2, "imdecode", no_decoding)
    monkeypatch.setattr(decode, "_limits", limits)   # the defaults, whatever an earlier test in this process set
    for name, (data, message) in cases.items():
        assert image_probe.refusal(image_probe.probe(data), limits) == message, name
        with pytest.raises(ValueError) as err:
            decode.decode_image(data)
        assert str(err.value) == message


def test_a_long_pgm_comment_is_refused_from_the_first_64_kb():
    data = hm.pgm_comment_bomb(45)
    with pytest.raises(image_probe.Damaged, match="within its first 64 KB"):
        image_probe.probe(data)
    assert image_probe.size_px(hm.pnm(_board(), comment=b"x" * 60_000)) == (40, 30)   # long, but inside


def test_the_sniffer_names_every_kind_and_nothing_else():
    assert {image_probe.sniff(VARIANTS[n]) for n in VARIANTS} == set(image_probe.KINDS)
    for head in (b"GIF89a" + b"\0" * 10, b"RIFF\0\0\0\0WEBPVP8 ", b"P4\n1 1\n\0", b"", b"BM"):
        assert image_probe.sniff(head) is None

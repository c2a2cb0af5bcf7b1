"""What an image file is, how large it decodes and what decoding it will cost, read from its
bytes without decoding them.

The one parser of image files: the upload checks a file with it before storing it
(store/ingest.py), and every decode checks the bytes again before OpenCV sees them
(core/decode.py), in the service's workers and in the CLI alike, so the two can never disagree
on a size. Pure Python over a bytes-like buffer (bytes, a memoryview, or an mmap the caller
opened): struct reads at known offsets, and regular expressions (C speed) where a walk crosses
data of unknown length (JPEG entropy-coded segments, PNM comments), so no file costs a Python
step per byte.

`probe(data)` reads the header and the facts a decode's cost depends on:
- PNG: IHDR (with its checksum), and tRNS before the first IDAT (transparency adds a channel);
- JPEG: the frame header, then every scan up to the end-of-image marker: each scan of a
  progressive file decodes every block again (OpenCV was still decoding a 0.67 MB 4000 x 4000
  file of 20,000 scans after 60 s: bench/bench_decode_bombs.py --raw), and a file without the
  marker is cut short;
- TIFF: the first IFD: size, samples, bits, and the tile or strip decoded at once (OpenCV
  decodes an 8-bit TIFF a block at a time into an RGBA buffer of the block's size, so one
  16000 x 16000 tile in a 1024 x 1024 image takes it to 1 GB);
- BMP: every header OpenCV reads (OS/2 1.x's 12 bytes, 40 to 124 bytes for the Windows and
  OS/2 2.x ones), and the palette, which decides gray or colour;
- PGM/PPM (binary P5/P6, ASCII P2/P3): the header's tokens, within its first 64 KB.
`refusal(info, limits)` says why a decode must not start. `verify(data)` is the upload's longer
check that the pixel data is all there (the PNG stream inflated in 1 MB pieces, never kept).

`channels` and `bytes_per_sample` are what OpenCV's IMREAD_UNCHANGED returns, quirks included
(tests/core/test_image_probe.py holds them to OpenCV's own decode over every variant).
"""

from __future__ import annotations

import mmap
import re
import struct
import zlib
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

__all__ = [
    "ByteData", "CONTENT_TYPES", "Damaged", "EXTENSIONS", "ImageInfo", "KINDS", "Limits", "MAX_JPEG_SCANS",
    "NOT_AN_IMAGE", "SNIFF_BYTES", "limit_mb", "mb_text", "probe", "refusal", "size_px", "sniff", "verify",
]

# what the readers take: a bytes-like buffer (an mmap the caller opened too)
ByteData = bytes | bytearray | memoryview | mmap.mmap

MB = 1024 * 1024
KINDS = ("png", "jpeg", "tiff", "bmp", "pnm")
CONTENT_TYPES = {"png": "image/png", "jpeg": "image/jpeg", "tiff": "image/tiff", "bmp": "image/bmp",
                 "pnm": "image/x-portable-anymap"}
EXTENSIONS = {"png": ".png", "jpeg": ".jpg", "tiff": ".tif", "bmp": ".bmp", "pnm": ".pnm"}
NOT_AN_IMAGE = "not an image (PNG, JPEG, TIFF, BMP or PGM/PPM expected)"
SNIFF_BYTES = 16

# A progressive JPEG from libjpeg's standard script has 10 scans in colour, 6 in gray; scan
# optimisers (mozjpeg, jpegrescan) write fewer than 30. Each scan costs a full pass over the
# image's blocks, so the count bounds the decode time at about 10x a normal progressive file.
MAX_JPEG_SCANS = 100
MAX_JPEG_MARKERS = 10_000          # segments and markers in one JPEG (a normal one has a few dozen)
MAX_PNG_CHUNKS = 100_000           # 8 KB IDAT chunks: 800 MB of data
MAX_PNM_HEADER_BYTES = 64 * 1024   # magic, three numbers and their comments
# A TIFF tile may be larger than its image (a 100 x 100 image in one 256 x 256 tile is valid),
# but its pixels beyond this many are allocated for nothing.
MAX_TILE_OVERHANG_PX = 1024 * 1024
PIECE_BYTES = 1024 * 1024
SLACK_BYTES = 4 * MB               # metadata, thumbnails, ICC profiles
MAX_SIZE_FACTOR = 2                # no encoding of real pixels is twice their raw size

JPEG_TRUNCATED = "truncated JPEG: the file ends before the image data does (re-copy or re-export it)"


class Damaged(ValueError):
    """The file does not decode; the message is the user's."""


class _Truncated(Exception):
    pass


@dataclass(frozen=True)
class ImageInfo:
    kind: str
    width_px: int
    height_px: int
    channels: int                          # as OpenCV decodes them (a palette PNG to BGR or BGRA ...)
    bytes_per_sample: int
    what: str                              # "16-bit RGBA", for messages
    n_scans: int = 1                       # JPEG: more than one for a progressive file
    block_px: tuple[int, int] | None = None   # TIFF: the tile (or strip) decoded at once, (w, h)

    @property
    def decoded_bytes(self) -> int:
        return self.width_px * self.height_px * self.channels * self.bytes_per_sample

    @property
    def max_file_bytes(self) -> int:
        return MAX_SIZE_FACTOR * self.decoded_bytes + SLACK_BYTES


@dataclass(frozen=True)
class Limits:
    """What one decode may cost. `name_settings`: messages name the service's settings."""
    max_pixels: int = 50_000_000
    max_decoded_bytes: int = 256 * MB
    max_jpeg_scans: int = MAX_JPEG_SCANS
    name_settings: bool = False


def sniff(head: ByteData) -> str | None:
    """'png' | 'jpeg' | 'tiff' | 'bmp' | 'pnm' | 'zip' from the first bytes, None for anything else."""
    head = bytes(head[:SNIFF_BYTES])
    if head.startswith(b"\x89PNG\r\n\x1a\n"):
        return "png"
    if head.startswith(b"\xff\xd8\xff"):
        return "jpeg"
    if head[:4] in (b"II*\x00", b"MM\x00*"):
        return "tiff"
    if head.startswith(b"BM") and len(head) >= 14:
        return "bmp"
    if head[:2] in (b"P2", b"P3", b"P5", b"P6") and head[2:3].isspace():   # PGM / PPM (OpenCV reads all four)
        return "pnm"
    if head.startswith(b"PK\x03\x04") or head.startswith(b"PK\x05\x06"):
        return "zip"
    return None


def probe(data: ByteData) -> ImageInfo:
    """The header and the decode-cost facts of an image file; `Damaged` with the user's reason."""
    return _parse(data, full=False)


def verify(data: ByteData) -> ImageInfo:
    """`probe`, and the pixel data checked to be all there (the upload's check, before storing)."""
    return _parse(data, full=True)


def size_px(data: ByteData) -> tuple[int, int] | None:
    """(width, height) from the header, or None if it cannot be read."""
    try:
        info = probe(data)
    except Damaged:
        return None
    return info.width_px, info.height_px


def refusal(info: ImageInfo, limits: Limits) -> str | None:
    """Why decoding this image must not start (a sentence for the user), or None."""
    w, h = info.width_px, info.height_px
    named = limits.name_settings
    if w * h > limits.max_pixels:
        return (f"image is {w} x {h} px ({w * h / 1e6:.1f} megapixels), the limit is {limits.max_pixels / 1e6:g} "
                "megapixels" + (" (CAMSENSOR_MAX_IMAGE_MEGAPIXELS)" if named else ""))
    if info.decoded_bytes > limits.max_decoded_bytes:
        return (f"image is {w} x {h} px {info.what}: {mb_text(info.decoded_bytes)} decoded, the limit is "
                f"{limit_mb(limits.max_decoded_bytes)}" + (" (CAMSENSOR_MAX_DECODE_MB)" if named else "")
                + "; reduce it (8-bit gray is enough for calibration)" + (" or raise the limit" if named else ""))
    if info.n_scans > limits.max_jpeg_scans:
        return (f"progressive JPEG with more than {limits.max_jpeg_scans} scans (a normal one has about 10, and "
                "each scan decodes the whole image again): re-save it as a baseline JPEG")
    if info.block_px is not None:
        tw, th = info.block_px
        if tw * th > max(w * h, MAX_TILE_OVERHANG_PX):
            return (f"TIFF tile of {tw} x {th} px in a {w} x {h} px image: decoding it would allocate "
                    f"{mb_text(tw * th * 4)} for pixels the image does not have; re-save it with smaller tiles "
                    "or as strips")
    return None


def mb_text(n_bytes: float) -> str:
    value = n_bytes / MB
    return f"{value:.2f} MB" if value < 1 else f"{value:.1f} MB" if value < 10 else f"{value:.0f} MB"


def limit_mb(limit_bytes: int) -> str:
    """A limit as the user set it (0.1, not the 0.0999994 its whole bytes give back)."""
    return f"{round(limit_bytes / MB, 3):g} MB"


# --- reading -------------------------------------------------------------------------------

def _parse(data: ByteData, full: bool) -> ImageInfo:
    kind = sniff(data)
    if kind is None or kind == "zip":
        raise Damaged(NOT_AN_IMAGE)
    try:
        return _PARSERS[kind](memoryview(data).cast("B"), full)
    except _Truncated:
        raise Damaged(f"truncated {kind.upper()} file: it ends before its image data does (re-copy or "
                      "re-export it)") from None


def _unpack(fmt: str, data: memoryview, offset: int) -> tuple[Any, ...]:
    if offset < 0:
        raise _Truncated
    try:
        return struct.unpack_from(fmt, data, offset)
    except struct.error:
        raise _Truncated from None


@contextmanager
def _header(kind: str) -> Iterator[None]:
    """Inside it, a file cut short is one whose size cannot be read."""
    try:
        yield
    except _Truncated:
        raise Damaged(f"damaged {kind} file (cannot read the image size from its header)") from None


# --- PNG -------------------------------------------------------------------------------

_PNG_SAMPLES = {0: 1, 2: 3, 3: 1, 4: 2, 6: 4}                 # per pixel, as stored
_PNG_DEPTHS = {0: (1, 2, 4, 8, 16), 2: (8, 16), 3: (1, 2, 4, 8), 4: (8, 16), 6: (8, 16)}
_PNG_WHAT = {0: "gray", 2: "RGB", 3: "palette", 4: "gray+alpha", 6: "RGBA"}
_ADAM7 = ((0, 0, 8, 8), (4, 0, 8, 8), (0, 4, 4, 8), (2, 0, 4, 4), (0, 2, 2, 4), (1, 0, 2, 2), (0, 1, 1, 2))
_PNG_DAMAGED = "damaged PNG file ({})"


def _png_chunks(data: memoryview, at: int = 8) -> Iterator[tuple[int, int, bytes]]:
    """(offset of the payload, length, type) of each chunk, checked to be a chunk header."""
    for _ in range(MAX_PNG_CHUNKS):
        length, kind = _unpack(">I4s", data, at)
        if length > 0x7FFFFFFF or not kind.isalpha():
            raise Damaged(_PNG_DAMAGED.format("a chunk header is damaged"))
        yield at + 8, length, kind
        if kind == b"IEND":
            return
        at += 12 + length
    raise Damaged(_PNG_DAMAGED.format(f"more than {MAX_PNG_CHUNKS} chunks"))


def _png(data: memoryview, full: bool) -> ImageInfo:
    with _header("PNG"):
        length, kind = _unpack(">I4s", data, 8)
        if kind != b"IHDR" or length != 13:
            raise _Truncated
        w, h, depth, color, compression, filter_method, interlace = _unpack(">IIBBBBB", data, 16)
        (crc,) = _unpack(">I", data, 29)
    if crc != zlib.crc32(data[12:29]):
        raise Damaged(_PNG_DAMAGED.format("the IHDR header fails its checksum"))
    if color not in _PNG_DEPTHS or depth not in _PNG_DEPTHS[color] or compression or filter_method \
            or interlace > 1:
        raise Damaged(_PNG_DAMAGED.format(f"bit depth {depth} with colour type {color} is not a PNG format"))
    if not (0 < w < 2 ** 31 and 0 < h < 2 ** 31):
        raise Damaged("damaged PNG file (cannot read the image size from its header)")
    transparent = False
    try:                    # a damaged chunk is verify's to report (or the decoder's): the size is known
        for _at, _length, kind in _png_chunks(data):
            if kind in (b"IDAT", b"IEND"):
                break
            transparent |= kind == b"tRNS"
    except (Damaged, _Truncated):
        pass
    # OpenCV: palette and RGB gain an alpha channel from tRNS, gray does not
    channels = {0: 1, 2: 4 if transparent else 3, 3: 4 if transparent else 3, 4: 4, 6: 4}[color]
    info = ImageInfo("png", w, h, channels, 2 if depth == 16 else 1, f"{depth}-bit {_PNG_WHAT[color]}")
    if full:
        _png_pixels(data, w, h, depth * _PNG_SAMPLES[color], bool(interlace))
    return info


def _png_raw_bytes(w: int, h: int, bits_per_pixel: int, interlaced: bool) -> tuple[int, int | None]:
    """(inflated IDAT length, row length or None when interlaced)."""
    if not interlaced:
        row = 1 + (w * bits_per_pixel + 7) // 8
        return h * row, row
    total = 0
    for x0, y0, dx, dy in _ADAM7:
        pw, ph = (w - x0 + dx - 1) // dx, (h - y0 + dy - 1) // dy
        if pw > 0 and ph > 0:
            total += ph * (1 + (pw * bits_per_pixel + 7) // 8)
    return total, None


def _png_pixels(data: memoryview, w: int, h: int, bits_per_pixel: int, interlaced: bool) -> None:
    """Every chunk's CRC, IEND present, and the IDAT stream inflated (in 1 MB pieces, never kept) to
    exactly the rows the header promises, with valid row filters."""
    expected, row = _png_raw_bytes(w, h, bits_per_pixel, interlaced)
    inflate, produced, seen_idat = zlib.decompressobj(), 0, False

    def feed(piece: bytes | memoryview) -> None:
        nonlocal produced
        while True:
            out = inflate.decompress(piece, PIECE_BYTES)
            if produced + len(out) > expected:
                raise Damaged(_PNG_DAMAGED.format("its pixel data is longer than its size says"))
            if row is not None and out:
                first = (-produced) % row             # the filter byte opening each row: 0..4
                if out[first::row] and max(out[first::row]) > 4:
                    raise Damaged(_PNG_DAMAGED.format("a row has an unknown filter type"))
            produced += len(out)
            piece = inflate.unconsumed_tail
            if inflate.eof or (not piece and len(out) < PIECE_BYTES):
                return

    for at, length, kind in _png_chunks(data):
        payload = data[at:at + length]
        if len(payload) < length:
            raise _Truncated
        (crc,) = _unpack(">I", data, at + length)
        if crc != zlib.crc32(payload, zlib.crc32(kind)):
            raise Damaged(_PNG_DAMAGED.format(f"the {kind.decode()} chunk fails its checksum"))
        if kind == b"IDAT" and not inflate.eof:        # data after the stream's end: decoders ignore it
            seen_idat = True
            try:
                for start in range(0, length, PIECE_BYTES):
                    feed(payload[start:start + PIECE_BYTES])
            except zlib.error as exc:
                raise Damaged(_PNG_DAMAGED.format(f"its pixel data does not inflate: {exc}")) from None
    if not seen_idat or not inflate.eof or produced != expected:
        raise Damaged("truncated PNG file: its pixel data ends early (re-copy or re-export it)")


# --- JPEG ------------------------------------------------------------------------------

_JPEG_SOF = {0xC0, 0xC1, 0xC2, 0xC3, 0xC5, 0xC6, 0xC7, 0xC9, 0xCA, 0xCB, 0xCD, 0xCE, 0xCF}
_JPEG_STANDALONE = {0x01, 0xD8, *range(0xD0, 0xD8)}
# The next marker after entropy-coded data: 0xFF (and fill bytes) then neither a stuffed 0x00,
# a restart marker nor another 0xFF.
_JPEG_NEXT_MARKER = re.compile(rb"\xff+[^\x00\xd0-\xd7\xff]")
_JPEG_DAMAGED = "damaged JPEG file ({})"


def _jpeg(data: memoryview, full: bool) -> ImageInfo:
    at, info, markers = 2, None, 0
    try:
        while True:                                     # segments up to the first scan
            markers += 1
            if markers > MAX_JPEG_MARKERS:
                raise Damaged(_JPEG_DAMAGED.format(f"more than {MAX_JPEG_MARKERS} segments"))
            if at + 1 >= len(data):
                raise _Truncated
            if data[at] != 0xFF:
                raise Damaged(_JPEG_DAMAGED.format("a marker is missing where the structure needs one"))
            marker = data[at + 1]
            if marker == 0xFF:                          # a fill byte
                at += 1
                continue
            if marker in _JPEG_STANDALONE:
                at += 2
                continue
            if marker == 0xD9:
                raise Damaged(_JPEG_DAMAGED.format("it ends before its image data"))
            (length,) = _unpack(">H", data, at + 2)
            if length < 2:
                raise Damaged(_JPEG_DAMAGED.format("a segment length is impossible"))
            if marker == 0xDA:
                if info is None:
                    raise Damaged(_JPEG_DAMAGED.format("its image data comes before its frame header"))
                break
            if marker in _JPEG_SOF:
                precision, h, w, components = _unpack(">BHHB", data, at + 4)
                if w == 0 or h == 0 or components not in (1, 3, 4):
                    raise Damaged(_JPEG_DAMAGED.format(f"its frame header gives {w} x {h} px, "
                                                       f"{components} components"))
                what = {1: "gray", 3: "colour", 4: "CMYK"}[components]
                info = (w, h, 1 if components == 1 else 3, 2 if precision > 8 else 1, f"{precision}-bit {what}")
            at += 2 + length
    except _Truncated:
        raise Damaged(JPEG_TRUNCATED if info else "damaged JPEG file (cannot read the image size from its "
                      "header)") from None
    w, h, channels, depth, what = info
    try:
        n_scans = _jpeg_scans(data, at, markers)
    except _Truncated:
        raise Damaged(JPEG_TRUNCATED) from None
    return ImageInfo("jpeg", w, h, channels, depth, what, n_scans=n_scans)


def _jpeg_scans(data: memoryview, at: int, markers: int) -> int:
    """Scans from the first one at `at` to the end-of-image marker (counting stops past the limit)."""
    scans = 0
    while True:
        marker = data[at + 1]
        if marker == 0xD9:
            return scans
        markers += 1
        if markers > MAX_JPEG_MARKERS:
            raise Damaged(_JPEG_DAMAGED.format(f"more than {MAX_JPEG_MARKERS} markers"))
        end = at + 2
        if marker not in _JPEG_STANDALONE:
            (length,) = _unpack(">H", data, at + 2)
            end = at + 2 + length
        if marker == 0xDA:
            scans += 1
            if scans > MAX_JPEG_SCANS:
                return scans
        found = _JPEG_NEXT_MARKER.search(data, end)
        if found is None:
            raise Damaged(JPEG_TRUNCATED)
        at = found.end() - 2


# --- TIFF ------------------------------------------------------------------------------

_TIFF_TYPES = {1: "B", 3: "H", 4: "I", 16: "Q"}
_TIFF_DAMAGED = "damaged TIFF file ({})"


def _tiff(data: memoryview, full: bool) -> ImageInfo:
    with _header("TIFF"):
        # a memoryview equals the bytes it holds (the stubs see no overlap)
        order = "<" if data[:2] == b"II" else ">"   # type: ignore[comparison-overlap]
        (magic, ifd) = _unpack(order + "HI", data, 2)
        (n_entries,) = _unpack(order + "H", data, ifd)
        tags = {}
        for k in range(min(n_entries, 4096)):
            tag, typ, count, raw = _unpack(order + "HHI4s", data, ifd + 2 + 12 * k)
            tags[tag] = (typ, count, raw)
    if magic != 42:
        raise Damaged(_TIFF_DAMAGED.format("BigTIFF and other variants are not supported; save it as a plain TIFF"))

    def values(tag: int, limit: int = 1 << 20) -> list[int]:
        if tag not in tags:
            return []
        typ, count, raw = tags[tag]
        if typ not in _TIFF_TYPES or count > limit:
            raise Damaged(_TIFF_DAMAGED.format(f"tag {tag} has a type or count it cannot have"))
        fmt = order + _TIFF_TYPES[typ] * count
        if struct.calcsize(fmt) <= 4:
            return list(struct.unpack_from(fmt, raw))
        return list(_unpack(fmt, data, _unpack(order + "I", raw, 0)[0]))

    w, h = (values(256) or [0])[0], (values(257) or [0])[0]
    if not (w and h):
        raise Damaged("damaged TIFF file (cannot read the image size from its header)")
    samples = (values(277) or [1])[0]
    bits = max(values(258) or [1])
    photometric = (values(262) or [1])[0]
    sample_format = (values(339) or [1])[0]
    if 322 in tags or 323 in tags:
        block = ((values(322) or [0])[0], (values(323) or [0])[0])
        offsets, counts = values(324), values(325)
    else:
        block = (w, min((values(278) or [h])[0], h))     # RowsPerStrip: the whole image by default
        offsets, counts = values(273), values(279)
    if not samples or not offsets or len(offsets) != len(counts) or not all(block):
        raise Damaged(_TIFF_DAMAGED.format("its image data is not described (no strips or tiles)"))
    # OpenCV: gray (an alpha channel dropped), a palette expanded to BGR, else up to 4 channels
    channels = 1 if photometric in (0, 1) else 3 if photometric == 3 else min(samples, 4)
    depth = 1 if bits <= 8 else 2 if bits <= 16 else 4 if bits <= 32 else 8
    if samples == 2 and bits <= 16:
        depth = 1                                       # gray+alpha goes through the 8-bit RGBA reader
    kind = "float" if sample_format == 3 else "bit"
    info = ImageInfo("tiff", w, h, channels, depth, f"{bits}-{kind}, {samples} samples", block_px=block)
    if full and any(o + c > len(data) for o, c in zip(offsets, counts)):
        raise _Truncated
    return info


# --- BMP -------------------------------------------------------------------------------

_BMP_DAMAGED = "damaged BMP file ({})"


def _bmp(data: memoryview, full: bool) -> ImageInfo:
    with _header("BMP"):
        pixels_at, dib = _unpack("<II", data, 10)
        if dib == 12:                                    # OS/2 1.x BITMAPCOREHEADER: 16-bit sizes
            w, h, _planes, bpp = _unpack("<HHHH", data, 18)
            compression = colours_used = 0
        elif dib >= 40:                                  # Windows 3.x to V5, OS/2 2.x
            w, h, _planes, bpp, compression = _unpack("<iiHHI", data, 18)
            (colours_used,) = _unpack("<I", data, 46)
        else:
            raise Damaged(_BMP_DAMAGED.format(f"a {dib}-byte header is not a BMP header OpenCV reads"))
    h = abs(h)                                           # negative: rows stored top-down
    if w <= 0 or h <= 0:
        raise Damaged("damaged BMP file (cannot read the image size from its header)")
    if bpp not in (1, 4, 8, 16, 24, 32) or (bpp == 16 and dib == 12):
        raise Damaged(_BMP_DAMAGED.format(f"{bpp} bits per pixel is not a BMP format OpenCV reads"))
    if compression not in (0, 1, 2, 3) or (compression == 1 and bpp != 8) or (compression == 2 and bpp != 4) \
            or (compression == 3 and bpp not in (16, 32)):
        raise Damaged(_BMP_DAMAGED.format(f"compression {compression} with {bpp} bits per pixel is not supported"))
    if compression == 3 and bpp == 16:     # OpenCV reads the masks after the header, as a 40-byte one has them
        if dib != 40:
            raise Damaged(f"a 16-bit BMP with its colour masks in a {dib}-byte header is not read by OpenCV; "
                          "save it as a 24-bit BMP")
        if _unpack("<III", data, 14 + dib) not in ((0x7C00, 0x3E0, 0x1F), (0xF800, 0x7E0, 0x1F)):
            raise Damaged(_BMP_DAMAGED.format("its 16-bit colour masks are neither 5-5-5 nor 5-6-5"))
    if dib == 12:
        channels = 1                                     # OpenCV decodes every OS/2 1.x bitmap to gray
    elif bpp <= 8:
        channels = 3 if _colour_palette(data, 14 + dib, colours_used, bpp) else 1
    else:
        channels = 4 if bpp == 32 and compression == 3 else 3
    info = ImageInfo("bmp", w, h, channels, 1, f"{bpp}-bit" if dib != 12 else f"OS/2 {bpp}-bit")
    if full and compression in (0, 3) and pixels_at + ((w * bpp + 31) // 32) * 4 * h > len(data):
        raise _Truncated
    return info


def _colour_palette(data: memoryview, at: int, colours_used: int, bpp: int) -> bool:
    n = colours_used if 0 < colours_used <= 1 << bpp else 1 << bpp
    palette = bytes(data[at:at + 4 * n])
    return palette[0::4] != palette[1::4] or palette[1::4] != palette[2::4]


# --- PGM / PPM ---------------------------------------------------------------------------

# The magic, then width, height and maxval as decimal tokens separated by whitespace and
# comments ('#' to the end of its line), then one whitespace byte.
_PNM_SEP = rb"(?:\s|#[^\r\n]*[\r\n])+"
_PNM_HEADER = re.compile(rb"P([2356])" + (_PNM_SEP + rb"(\d{1,9})") * 3 + rb"\s")
_PNM_NUMBER = re.compile(rb"\d+")


def _pnm(data: memoryview, full: bool) -> ImageInfo:
    header = _PNM_HEADER.match(data[:MAX_PNM_HEADER_BYTES])
    if header is None:
        raise Damaged("damaged PGM/PPM file (its header gives no width, height and maximum value"
                      + (f" within its first {MAX_PNM_HEADER_BYTES // 1024} KB)"
                         if len(data) >= MAX_PNM_HEADER_BYTES else ")"))
    magic, w, h, maxval = header.group(1), *map(int, header.groups()[1:])
    if not (w > 0 and h > 0 and 0 < maxval < 65536):
        raise Damaged("damaged PGM/PPM file (its header gives no width, height and maximum value)")
    channels = 1 if magic in b"25" else 3
    depth = 1 if maxval < 256 else 2
    info = ImageInfo("pnm", w, h, channels, depth, f"{8 * depth}-bit {'gray' if channels == 1 else 'RGB'}")
    samples = w * h * channels
    if full and magic in b"56" and header.end() + samples * depth > len(data):
        raise _Truncated
    if full and magic in b"23" and (2 * samples - 1 + header.end() > len(data)
                                    or _PNM_NUMBER.subn(b"", data[header.end():])[1] < samples):
        raise _Truncated                                # ASCII: a number a sample
    return info


_PARSERS = {"png": _png, "jpeg": _jpeg, "tiff": _tiff, "bmp": _bmp, "pnm": _pnm}

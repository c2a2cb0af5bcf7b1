"""Image files written byte by byte: the format variants OpenCV cannot write (OS/2 and V5 BMP,
palette and interlaced PNG, tiled and big-endian TIFF, ASCII PGM ...) and the decode bombs the
limits refuse (core/image_probe.py). The hardening tests and bench/bench_decode_bombs.py build
their files here, so the bench needs no test module.

Pure numpy, struct and zlib; every builder is deterministic and takes milliseconds, the bombs
included (their zlib streams repeat one compressed block after full flushes).
"""

from __future__ import annotations

import struct
import zlib

import numpy as np

MB = 1024 * 1024


# --- PNG -------------------------------------------------------------------------------

def png_chunk(kind: bytes, payload: bytes) -> bytes:
    return struct.pack(">I", len(payload)) + kind + payload + struct.pack(">I", zlib.crc32(kind + payload))


def _pack_rows(samples: np.ndarray, depth: int) -> list[bytes]:
    """(h, w*channels) samples -> packed rows (bit depths below 8 pack several samples a byte)."""
    if depth == 16:
        return [row.astype(">u2").tobytes() for row in samples]
    if depth == 8:
        return [row.astype(np.uint8).tobytes() for row in samples]
    per_byte = 8 // depth
    rows = []
    for row in samples.astype(np.uint8):
        padded = np.pad(row, (0, (-len(row)) % per_byte)).reshape(-1, per_byte)
        shifts = depth * np.arange(per_byte - 1, -1, -1)
        rows.append((padded << shifts).sum(axis=1).astype(np.uint8).tobytes())
    return rows


def png(samples: np.ndarray, color_type: int = 0, depth: int = 8, palette: list | None = None,
        trns: bytes | None = None, interlace: bool = False) -> bytes:
    """A PNG of `samples` ((h, w) or (h, w, c) as stored: gray, RGB, palette indices ...)."""
    samples = np.asarray(samples)
    h, w = samples.shape[:2]
    flat = samples.reshape(h, -1)
    channels = flat.shape[1] // w
    if interlace:
        passes = ((0, 0, 8, 8), (4, 0, 8, 8), (0, 4, 4, 8), (2, 0, 4, 4), (0, 2, 2, 4), (1, 0, 2, 2), (0, 1, 1, 2))
        raw = b""
        for x0, y0, dx, dy in passes:
            sub = samples[y0::dy, x0::dx]
            if sub.size:
                raw += b"".join(b"\x00" + r for r in _pack_rows(sub.reshape(sub.shape[0], -1), depth))
    else:
        raw = b"".join(b"\x00" + r for r in _pack_rows(flat, depth))
    assert channels in (1, 2, 3, 4)
    out = b"\x89PNG\r\n\x1a\n" + png_chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, depth, color_type, 0, 0,
                                                                int(interlace)))
    if palette is not None:
        out += png_chunk(b"PLTE", bytes(v for rgb in palette for v in rgb))
    if trns is not None:
        out += png_chunk(b"tRNS", trns)
    return out + png_chunk(b"IDAT", zlib.compress(raw, 6)) + png_chunk(b"IEND", b"")


def _zero_stream(n_raw: int, block_raw: int) -> bytes:
    """A zlib stream of `n_raw` zero bytes (n_raw a multiple of block_raw), built in milliseconds."""
    assert n_raw % block_raw == 0
    c = zlib.compressobj(9)
    first = c.compress(b"\x00" * block_raw) + c.flush(zlib.Z_FULL_FLUSH)
    again = c.compress(b"\x00" * block_raw) + c.flush(zlib.Z_FULL_FLUSH)
    adler = ((n_raw % 65521) << 16) | 1                  # adler32 of n zero bytes
    return first + again * (n_raw // block_raw - 1) + b"\x03\x00" + struct.pack(">I", adler)


def png_bomb(width: int = 30000, height: int = 30000) -> bytes:
    """A valid 8-bit gray PNG of zeros: width x height px decoded from ~850 KB (30000 x 30000)."""
    stream = _zero_stream((width + 1) * height, (width + 1) * 100)
    ihdr = struct.pack(">IIBBBBB", width, height, 8, 0, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + png_chunk(b"IHDR", ihdr) + png_chunk(b"IDAT", stream) + png_chunk(b"IEND", b"")


def deep_rgba_png(width: int = 7000, height: int = 7000) -> bytes:
    """A valid 16-bit RGBA PNG of zeros: 49 MP (under the pixel limit), 392 MB decoded, ~400 KB on disk."""
    stream = _zero_stream((1 + width * 8) * height, (1 + width * 8) * 100)
    ihdr = struct.pack(">IIBBBBB", width, height, 16, 6, 0, 0, 0)
    return b"\x89PNG\r\n\x1a\n" + png_chunk(b"IHDR", ihdr) + png_chunk(b"IDAT", stream) + png_chunk(b"IEND", b"")


# --- BMP -------------------------------------------------------------------------------

def bmp(pixels: np.ndarray, bpp: int, header_bytes: int = 40, compression: int = 0, palette: list | None = None,
        top_down: bool = False, masks: tuple[int, ...] | None = None, colours_used: int = 0,
        data: bytes | None = None) -> bytes:
    """A BMP of `pixels` ((h, w) palette indices or gray for bpp <= 8, (h, w, 3|4) BGR(A) above), in
    the header variant asked for: 12 = OS/2 1.x, 40 = Windows 3.x, 64 = OS/2 2.x, 108 = V4, 124 = V5.
    `data`: the pixel bytes as given (RLE), instead of `pixels` packed."""
    pixels = np.asarray(pixels)
    h, w = pixels.shape[:2]
    if data is None:
        rows = []
        for row in (pixels if top_down else pixels[::-1]):
            if bpp <= 8:
                packed = _pack_rows(row.reshape(1, -1), bpp)[0]
            elif bpp == 16:
                packed = row.astype("<u2").tobytes()
            else:
                packed = row.astype(np.uint8).tobytes()
            rows.append(packed + b"\x00" * ((-len(packed)) % 4))
        data = b"".join(rows)
    if header_bytes == 12:
        dib = struct.pack("<IHHHH", 12, w, h, 1, bpp)
        entry = 3
    else:
        dib = struct.pack("<IiiHHIIiiII", header_bytes, w, -h if top_down else h, 1, bpp, compression, len(data),
                          2835, 2835, colours_used, 0)
        if masks and header_bytes > 40:
            dib += struct.pack("<" + "I" * len(masks), *masks)
        dib += b"\x00" * (header_bytes - len(dib))
        if masks and header_bytes == 40:
            dib += struct.pack("<" + "I" * len(masks), *masks)
        entry = 4
    table = b"".join(bytes(bgr) + b"\x00" * (entry - 3) for bgr in (palette or []))
    offset = 14 + len(dib) + len(table)
    return b"BM" + struct.pack("<IHHI", offset + len(data), 0, 0, offset) + dib + table + data


GRAY_PALETTE = [(i, i, i) for i in range(256)]
COLOUR_PALETTE = [(i, 255 - i, (7 * i) % 256) for i in range(256)]


def rle8(indices: np.ndarray) -> bytes:
    """BMP RLE8 data (bottom-up) of (h, w) palette indices: runs of at most 255."""
    out = b""
    for row in indices[::-1]:
        k = 0
        while k < len(row):
            n = 1
            while k + n < len(row) and n < 255 and row[k + n] == row[k]:
                n += 1
            out += bytes([n, int(row[k])])
            k += n
        out += b"\x00\x00"
    return out + b"\x00\x01"


# --- TIFF ------------------------------------------------------------------------------

def tiff(samples: np.ndarray, tile: tuple[int, int] | None = None, rows_per_strip: int | None = None,
         compression: int = 1, big_endian: bool = False, planar: int = 1, photometric: int | None = None,
         palette: np.ndarray | None = None, sample_format: int = 1, extra_samples: tuple[int, ...] = (),
         image_size: tuple[int, int] | None = None, blocks: list[bytes] | None = None) -> bytes:
    """A TIFF of `samples` ((h, w) or (h, w, c), uint8/uint16/float32) in strips or (w, h) tiles,
    uncompressed (1) or deflated (8). `image_size` and `blocks` write a header's size and given block
    data instead (for files whose header does not match their data)."""
    samples = np.asarray(samples)
    if samples.ndim == 2:
        samples = samples[:, :, None]
    h, w, c = samples.shape
    o = ">" if big_endian else "<"
    if blocks is None:                                   # else: given as stored (compressed already)
        blocks = _tiff_blocks(samples, tile, rows_per_strip or h, planar, o)
        if compression == 8:
            blocks = [zlib.compress(b, 6) for b in blocks]
    if image_size is not None:
        w, h = image_size
    bits = samples.dtype.itemsize * 8
    if photometric is None:
        photometric = 1 if c in (1, 2) else 2
    head = (b"MM\x00*" if big_endian else b"II*\x00") + struct.pack(o + "I", 8)
    entries: list[tuple[int, int, list[int]]] = [
        (256, 4, [w]), (257, 4, [h]), (258, 3, [bits] * c), (259, 3, [compression]), (262, 3, [photometric]),
        (277, 3, [c]), (284, 3, [planar]), (339, 3, [sample_format] * c)]
    if extra_samples:
        entries.append((338, 3, list(extra_samples)))
    if palette is not None:
        entries.append((320, 3, [int(v) for v in np.asarray(palette, np.uint16).T.reshape(-1)]))
    if tile:
        entries += [(322, 4, [tile[0]]), (323, 4, [tile[1]]), (324, 4, [0] * len(blocks)),
                    (325, 4, [len(b) for b in blocks])]
    else:
        entries += [(273, 4, [0] * len(blocks)), (278, 4, [rows_per_strip or h]), (279, 4, [len(b) for b in blocks])]
    entries.sort()
    ifd_bytes = 2 + 12 * len(entries) + 4
    extra_at = 8 + ifd_bytes
    arrays = b""
    layout = []
    for tag, typ, vals in entries:
        fmt = o + ("H" if typ == 3 else "I") * len(vals)
        size = struct.calcsize(fmt)
        if size > 4:
            layout.append((tag, typ, vals, extra_at + len(arrays)))
            arrays += struct.pack(fmt, *vals) + b"\x00" * (size % 2)
        else:
            layout.append((tag, typ, vals, None))
    data_at = extra_at + len(arrays)
    offsets, at = [], data_at
    for b in blocks:
        offsets.append(at)
        at += len(b)
    ifd, arrays = struct.pack(o + "H", len(layout)), b""
    for tag, typ, vals, where in layout:
        if tag in (273, 324):
            vals = offsets
        fmt = o + ("H" if typ == 3 else "I") * len(vals)
        if where is None:
            ifd += struct.pack(o + "HHI", tag, typ, len(vals)) + struct.pack(fmt, *vals).ljust(4, b"\x00")
        else:
            ifd += struct.pack(o + "HHII", tag, typ, len(vals), extra_at + len(arrays))
            arrays += struct.pack(fmt, *vals) + b"\x00" * (struct.calcsize(fmt) % 2)
    ifd += struct.pack(o + "I", 0)
    return head + ifd + arrays + b"".join(blocks)


def _tiff_blocks(samples: np.ndarray, tile, rows_per_strip: int, planar: int, o: str) -> list[bytes]:
    h, w, c = samples.shape
    planes = [samples[:, :, k:k + 1] for k in range(c)] if planar == 2 else [samples]
    dtype = samples.dtype.newbyteorder(o) if samples.dtype.itemsize > 1 else samples.dtype
    blocks = []
    for plane in planes:
        if tile:
            tw, th = tile
            padded = np.zeros((-(-h // th) * th, -(-w // tw) * tw, plane.shape[2]), samples.dtype)
            padded[:h, :w] = plane
            for y in range(0, h, th):
                for x in range(0, w, tw):
                    blocks.append(padded[y:y + th, x:x + tw].astype(dtype).tobytes())
        else:
            for y in range(0, h, rows_per_strip):
                blocks.append(plane[y:y + rows_per_strip].astype(dtype).tobytes())
    return blocks


def tiff_tile_bomb(image_px: int = 1024, tile_px: int = 16000) -> bytes:
    """An 8-bit gray TIFF declaring image_px x image_px, in one deflated tile_px x tile_px tile of
    zeros (~250 KB on disk): OpenCV allocates the tile's RGBA buffer, 1 GB for 16000 px."""
    stream = _zero_stream(tile_px * tile_px, tile_px * 100)
    return tiff(np.zeros((1, 1), np.uint8), tile=(tile_px, tile_px), compression=8,
                image_size=(image_px, image_px), blocks=[stream])


# --- PGM / PPM ---------------------------------------------------------------------------

def pnm(samples: np.ndarray, ascii: bool = False, comment: bytes = b"") -> bytes:
    """A PGM ((h, w)) or PPM ((h, w, 3), RGB order) of uint8 or uint16 samples, binary or ASCII,
    with an optional comment line after the magic."""
    samples = np.asarray(samples)
    h, w = samples.shape[:2]
    colour = samples.ndim == 3
    maxval = 255 if samples.dtype == np.uint8 else 65535
    magic = {(False, False): b"P5", (True, False): b"P6", (False, True): b"P2", (True, True): b"P3"}[(colour, ascii)]
    head = magic + b"\n" + (b"#" + comment + b"\n" if comment else b"") + f"{w} {h}\n{maxval}\n".encode()
    if ascii:
        return head + b"\n".join(b" ".join(str(int(v)).encode() for v in row) for row in samples.reshape(h, -1)) + b"\n"
    return head + samples.astype(">u2" if maxval > 255 else np.uint8).tobytes()


def pgm_comment_bomb(comment_mb: float = 45) -> bytes:
    """A valid 64 x 48 PGM whose header holds a comment of `comment_mb` MB."""
    return pnm(np.zeros((48, 64), np.uint8), comment=b"x" * int(comment_mb * MB))


# --- JPEG ------------------------------------------------------------------------------

def _segment(marker: int, payload: bytes) -> bytes:
    return bytes([0xFF, marker]) + struct.pack(">H", len(payload) + 2) + payload


def _entropy_bytes(bits: str) -> bytes:
    """Bits (a '0'/'1' string) as entropy-coded bytes: padded with 1s, each 0xFF byte stuffed."""
    bits += "1" * (-len(bits) % 8)
    out = bytearray()
    for k in range(0, len(bits), 8):
        byte = int(bits[k:k + 8], 2)
        out.append(byte)
        if byte == 0xFF:
            out.append(0)
    return bytes(out)


def progressive_jpeg_bomb(width: int = 4000, height: int = 4000, n_scans: int = 20_000) -> bytes:
    """A gray progressive JPEG: one DC scan, then `n_scans` AC scans each of a few end-of-band runs
    that cover every block (~27 bytes a scan; 0.67 MB for 20,000). Each scan makes the decoder
    visit all the blocks again (bench/bench_decode_bombs.py --raw: what OpenCV makes of it)."""
    blocks = -(-width // 8) * -(-height // 8)
    dqt = _segment(0xDB, b"\x00" + b"\x01" * 64)
    sof = _segment(0xC2, struct.pack(">BHHB", 8, height, width, 1) + b"\x01\x11\x00")
    one_code = bytes([1] + [0] * 15)                           # one code, of length 1: "0"
    dht_dc = _segment(0xC4, b"\x00" + one_code + b"\x00")      # DC table 0: category 0 (no change)
    dht_ac = _segment(0xC4, b"\x10" + one_code + b"\xe0")      # AC table 0: EOB run of 2^14 + 14 bits
    dc_scan = _segment(0xDA, b"\x01\x01\x00\x00\x00\x00") + _entropy_bytes("0" * blocks)
    runs = -(-blocks // 32767)                                 # 32767 blocks per end-of-band run
    ac_scan = _segment(0xDA, b"\x01\x01\x00\x01\x3f\x00") + _entropy_bytes(("0" + "1" * 14) * runs)
    return b"\xff\xd8" + dqt + sof + dht_dc + dht_ac + dc_scan + ac_scan * n_scans + b"\xff\xd9"

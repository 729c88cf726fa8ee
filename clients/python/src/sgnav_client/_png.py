"""Minimal PNG writer (16-bit greyscale) and reader (non-interlaced, 8/16-bit grey, grey
+ alpha, RGB, RGBA) with zlib, struct and numpy only, so the client needs no imaging
library.

The writer uses the Sub filter on every row (each byte minus the byte one pixel to its
left), which shrinks smooth depth images several-fold at the cost of one numpy
subtraction. The reader undoes all five PNG filters; None, Sub and Up are vectorised,
Average and Paeth (which depend on the reconstructed left neighbour) run per row in
Python.
"""

from __future__ import annotations

import struct
import zlib

import numpy as np
import numpy.typing as npt

SIGNATURE = b"\x89PNG\r\n\x1a\n"
_CHANNELS = {0: 1, 2: 3, 4: 2, 6: 4}  # colour type -> samples per pixel


class PngError(ValueError):
    """The bytes are not a PNG this module can read."""


def _chunk(kind: bytes, payload: bytes) -> bytes:
    crc = zlib.crc32(kind + payload) & 0xFFFFFFFF
    return struct.pack(">I", len(payload)) + kind + payload + struct.pack(">I", crc)


def encode_gray16(samples: npt.NDArray[np.uint16], *, level: int = 1) -> bytes:
    """A 16-bit greyscale PNG of the 2D ``samples`` (row-major), compressed at zlib
    ``level``."""
    if samples.ndim != 2 or samples.shape[0] == 0 or samples.shape[1] == 0:
        raise ValueError(f"need a non-empty 2D array, got shape {samples.shape}")
    height, width = samples.shape
    raw = np.ascontiguousarray(samples, dtype=">u2").view(np.uint8).reshape(height, 2 * width)
    rows = np.empty((height, 2 * width + 1), dtype=np.uint8)
    rows[:, 0] = 1  # filter type Sub
    rows[:, 1:3] = raw[:, :2]
    np.subtract(raw[:, 2:], raw[:, :-2], out=rows[:, 3:])  # wraps modulo 256, as PNG wants
    ihdr = struct.pack(">IIBBBBB", width, height, 16, 0, 0, 0, 0)
    return (
        SIGNATURE
        + _chunk(b"IHDR", ihdr)
        + _chunk(b"IDAT", zlib.compress(rows.tobytes(), level))
        + _chunk(b"IEND", b"")
    )


def _unfilter_row_slow(kind: int, row: bytearray, prior: bytes, bpp: int) -> None:
    """Undoes filter Average (3) or Paeth (4) on ``row`` in place."""
    for i in range(len(row)):
        left = row[i - bpp] if i >= bpp else 0
        up = prior[i]
        if kind == 3:
            row[i] = (row[i] + ((left + up) >> 1)) & 0xFF
        else:
            upper_left = prior[i - bpp] if i >= bpp else 0
            p = left + up - upper_left
            pa, pb, pc = abs(p - left), abs(p - up), abs(p - upper_left)
            if pa <= pb and pa <= pc:
                pred = left
            elif pb <= pc:
                pred = up
            else:
                pred = upper_left
            row[i] = (row[i] + pred) & 0xFF


def decode(data: bytes) -> npt.NDArray[np.generic]:
    """Decodes a PNG into ``(height, width)`` for one channel or ``(height, width, c)``
    otherwise; dtype uint8 for 8-bit images and uint16 for 16-bit ones."""
    if not data.startswith(SIGNATURE):
        raise PngError("not a PNG (bad signature)")
    pos = len(SIGNATURE)
    header: tuple[int, ...] | None = None
    idat = bytearray()
    while pos + 8 <= len(data):
        (length,) = struct.unpack(">I", data[pos : pos + 4])
        tag = data[pos + 4 : pos + 8]
        payload = data[pos + 8 : pos + 8 + length]
        if len(payload) != length:
            raise PngError("truncated chunk")
        if tag == b"IHDR":
            header = struct.unpack(">IIBBBBB", payload)
        elif tag == b"IDAT":
            idat += payload
        elif tag == b"IEND":
            break
        pos += 12 + length
    if header is None:
        raise PngError("no IHDR chunk")
    width, height, bit_depth, colour, _compression, _filter, interlace = header
    if colour not in _CHANNELS or bit_depth not in (8, 16):
        raise PngError(f"unsupported PNG: colour type {colour}, bit depth {bit_depth}")
    if interlace != 0:
        raise PngError("interlaced PNGs are not supported")
    channels = _CHANNELS[colour]
    bpp = channels * bit_depth // 8
    stride = width * bpp
    try:
        raw = zlib.decompress(bytes(idat))
    except zlib.error as e:
        raise PngError(f"corrupt image data: {e}") from e
    if len(raw) != height * (stride + 1):
        raise PngError(f"image data is {len(raw)} bytes, expected {height * (stride + 1)}")
    scan = np.frombuffer(raw, dtype=np.uint8).reshape(height, stride + 1)
    out = np.zeros((height, stride), dtype=np.uint8)
    prior = np.zeros(stride, dtype=np.uint8)
    for y in range(height):
        kind = int(scan[y, 0])
        row = scan[y, 1:]
        if kind == 0:
            out[y] = row
        elif kind == 1:
            # Each byte adds the reconstructed byte bpp to its left: a running sum per
            # byte lane, modulo 256.
            lanes = row.reshape(width, bpp)
            out[y] = np.cumsum(lanes, axis=0, dtype=np.uint8).reshape(stride)
        elif kind == 2:
            out[y] = row + prior
        elif kind in (3, 4):
            buf = bytearray(row.tobytes())
            _unfilter_row_slow(kind, buf, prior.tobytes(), bpp)
            out[y] = np.frombuffer(bytes(buf), dtype=np.uint8)
        else:
            raise PngError(f"unknown filter type {kind} in row {y}")
        prior = out[y]
    if bit_depth == 16:
        samples: npt.NDArray[np.generic] = out.view(">u2").astype(np.uint16)
    else:
        samples = out
    shape = (height, width) if channels == 1 else (height, width, channels)
    return samples.reshape(shape)


def decode_u8(data: bytes) -> npt.NDArray[np.uint8]:
    """:func:`decode` for 8-bit images (such as the server's map); raises
    :class:`PngError` for a 16-bit one."""
    image = decode(data)
    if image.dtype != np.uint8:
        raise PngError(f"expected an 8-bit PNG, got {image.dtype}")
    return image.astype(np.uint8, copy=False)

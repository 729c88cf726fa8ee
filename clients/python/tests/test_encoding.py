"""Depth, RGB and detection encoding, and the pure-Python PNG codec."""

from __future__ import annotations

import struct
import zlib

import numpy as np
import pytest

from sgnav_client import EncodedImage, InvalidDetectionError
from sgnav_client import _encoding, _png


def test_metres_become_rounded_millimetres_with_invalid_readings_zero() -> None:
    depth = np.array(
        [[1.0, 2.5004, 0.0004, 0.0005], [np.nan, np.inf, -np.inf, -1.0], [65.535, 65.6, 1e9, 0.0]],
        dtype=np.float32,
    )
    mm = _encoding.depth_to_mm(depth)
    assert mm.dtype == np.uint16
    np.testing.assert_array_equal(
        mm, [[1000, 2500, 0, 1], [0, 0, 0, 0], [65535, 65535, 65535, 0]]
    )


def test_uint16_is_already_millimetres_and_other_dtypes_are_refused() -> None:
    raw = np.array([[0, 1, 65535]], dtype=np.uint16)
    np.testing.assert_array_equal(_encoding.depth_to_mm(raw), raw)
    with pytest.raises(TypeError):
        _encoding.depth_to_mm(np.array([[1, 2]], dtype=np.int32))
    with pytest.raises(ValueError):
        _encoding.depth_to_mm(np.zeros((2, 2, 2), dtype=np.float32))


def test_png16_round_trips_through_the_decoder() -> None:
    rng = np.random.default_rng(7)
    depth = rng.uniform(0.1, 9.0, size=(37, 53)).astype(np.float32)
    image = _encoding.encode_depth(depth, "png16_mm")
    assert image.encoding == "png16_mm"
    decoded = _png.decode(image.data)
    assert decoded.dtype == np.uint16
    np.testing.assert_array_equal(decoded, _encoding.depth_to_mm(depth))


def test_png16_header_is_16_bit_grey() -> None:
    data = _png.encode_gray16(np.arange(12, dtype=np.uint16).reshape(3, 4))
    assert data[:8] == _png.SIGNATURE
    width, height, depth, colour = struct.unpack(">IIBB", data[16:26])
    assert (width, height, depth, colour) == (4, 3, 16, 0)


def test_raw_encodings_are_little_endian() -> None:
    depth = np.array([[1.5, 0.25]], dtype=np.float32)
    assert _encoding.encode_depth(depth, "u16_mm").data == struct.pack("<2H", 1500, 250)
    assert _encoding.encode_depth(depth, "f32_m").data == struct.pack("<2f", 1.5, 0.25)
    mm = np.array([[1500]], dtype=np.uint16)
    assert _encoding.encode_depth(mm, "f32_m").data == struct.pack("<f", 1.5)
    with pytest.raises(ValueError):
        _encoding.encode_depth(depth, "jpeg")


def _png_with_filter(pixels: np.ndarray, kind: int) -> bytes:
    """An 8-bit PNG whose rows all use filter ``kind``, filtered here per the PNG spec
    (independently of the decoder under test)."""
    height, width = pixels.shape[:2]
    channels = 1 if pixels.ndim == 2 else pixels.shape[2]
    bpp = channels
    rows = pixels.reshape(height, width * channels).astype(int)
    out = bytearray()
    prior = [0] * (width * channels)
    for y in range(height):
        row = rows[y].tolist()
        out.append(kind)
        for i, x in enumerate(row):
            a = row[i - bpp] if i >= bpp else 0
            b = prior[i]
            c = prior[i - bpp] if i >= bpp else 0
            if kind == 0:
                pred = 0
            elif kind == 1:
                pred = a
            elif kind == 2:
                pred = b
            elif kind == 3:
                pred = (a + b) // 2
            else:
                p = a + b - c
                pa, pb, pc = abs(p - a), abs(p - b), abs(p - c)
                pred = a if pa <= pb and pa <= pc else (b if pb <= pc else c)
            out.append((x - pred) % 256)
        prior = row
    colour = {1: 0, 3: 2, 4: 6}[channels]

    def chunk(tag: bytes, payload: bytes) -> bytes:
        return struct.pack(">I", len(payload)) + tag + payload + struct.pack(">I", zlib.crc32(tag + payload))

    ihdr = struct.pack(">IIBBBBB", width, height, 8, colour, 0, 0, 0)
    return _png.SIGNATURE + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(bytes(out))) + chunk(b"IEND", b"")


@pytest.mark.parametrize("kind", [0, 1, 2, 3, 4])
@pytest.mark.parametrize("channels", [1, 3, 4])
def test_decoder_undoes_every_filter(kind: int, channels: int) -> None:
    rng = np.random.default_rng(kind * 10 + channels)
    shape = (9, 11) if channels == 1 else (9, 11, channels)
    pixels = rng.integers(0, 256, size=shape, dtype=np.uint8)
    np.testing.assert_array_equal(_png.decode(_png_with_filter(pixels, kind)), pixels)


def test_decoder_refuses_what_is_not_a_png() -> None:
    with pytest.raises(_png.PngError):
        _png.decode(b"GIF89a...")


def test_rgb_arrays_become_rgb8_and_encoded_images_pass_through() -> None:
    rgb = np.arange(2 * 3 * 3, dtype=np.uint8).reshape(2, 3, 3)
    assert _encoding.encode_rgb(rgb) == EncodedImage("rgb8", rgb.tobytes())
    jpeg = EncodedImage("jpeg", b"\xff\xd8...")
    assert _encoding.encode_rgb(jpeg) is jpeg
    with pytest.raises(ValueError):
        _encoding.encode_rgb(np.zeros((2, 3), dtype=np.uint8))


def test_valid_detections_are_encoded() -> None:
    mask = np.zeros((4, 6), dtype=bool)
    mask[1:3, 2:5] = True
    out = _encoding.encode_detections(
        [{"label": "bed", "score": 1.0, "bbox": [0, 0, 6, 4]}, {"label": "tv", "score": 0.0, "mask": mask}],
        width=6,
        height=4,
    )
    assert out[0].bbox == (0.0, 0.0, 6.0, 4.0) and out[0].mask is None
    assert out[1].bbox is None and out[1].mask is not None
    assert out[1].mask.size == (4, 6)
    assert list(out[1].mask.counts) == [9, 2, 2, 2, 2, 2, 5]


@pytest.mark.parametrize(
    ("detection", "field"),
    [
        ({"label": "bed", "score": 0.5, "bbox": [0, 0, float("nan"), 3]}, "detections[0].bbox"),
        ({"label": "bed", "score": 0.5, "bbox": [0, 0, float("inf"), 3]}, "detections[0].bbox"),
        ({"label": "bed", "score": 0.5, "bbox": [3, 0, 1, 3]}, "detections[0].bbox"),
        ({"label": "bed", "score": 0.5, "bbox": [0, 2, 3, 2]}, "detections[0].bbox"),
        ({"label": "bed", "score": 0.5, "bbox": [-1, 0, 3, 3]}, "detections[0].bbox"),
        ({"label": "bed", "score": 0.5, "bbox": [0, 0, 7, 3]}, "detections[0].bbox"),
        ({"label": "bed", "score": 0.5, "bbox": [0, 0, 3, 5]}, "detections[0].bbox"),
        ({"label": "bed", "score": 0.5, "bbox": [0, 0, 3]}, "detections[0].bbox"),
        ({"label": "bed", "score": 1.5, "bbox": [0, 0, 3, 3]}, "detections[0].score"),
        ({"label": "", "score": 0.5, "bbox": [0, 0, 3, 3]}, "detections[0].label"),
        ({"label": "bed", "score": 0.5}, "detections[0]"),
        ({"label": "bed", "score": 0.5, "mask": np.zeros((6, 4), dtype=bool)}, "detections[0].mask"),
        ({"label": "bed", "score": 0.5, "mask": {"size": [4, 6], "counts": [3]}}, "detections[0].mask"),
        ({"label": "bed", "score": 0.5, "box": [0, 0, 1, 1]}, "detections[0]"),
    ],
)
def test_bad_detections_raise_a_typed_error_naming_the_field(detection: dict[str, object], field: str) -> None:
    with pytest.raises(InvalidDetectionError) as info:
        _encoding.encode_detections([detection], width=6, height=4)
    assert info.value.field == field
    assert isinstance(info.value, ValueError)

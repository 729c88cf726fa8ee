"""Turns what ``Session.step`` receives into a transport-neutral :class:`WireFrame`.

* Depth: a float array is metres, a uint16 array millimetres. The default
  ``png16_mm`` (and ``u16_mm``) store millimetres rounded to the nearest one (halves
  up); NaN, infinities and values <= 0 become 0 ("no reading") and anything above
  65.535 m is clipped to 65535. ``f32_m`` sends float32 metres unchanged (uint16
  input is divided by 1000), leaving NaN handling to the server, which maps it to 0.
* RGB: a ``(h, w, 3)`` uint8 array is sent as ``rgb8``; an :class:`EncodedImage` is
  sent as it is (``jpeg``, ``png``, ``rgb8``).
* Detections: labels, scores in [0, 1], boxes ``[x0, y0, x1, y1]`` that are finite,
  ordered (``x0 < x1``, ``y0 < y1``) and inside the image (``0 <= x0``, ``x1 <= width``,
  likewise for y), masks of the camera's ``(height, width)`` turned into COCO RLE. A
  failure raises :class:`~sgnav_client.errors.InvalidDetectionError` naming the field.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from . import _png, _rle
from .errors import InvalidDetectionError
from .types import Detection, EncodedImage, Pose

DEPTH_ENCODINGS = ("png16_mm", "u16_mm", "f32_m")
MAX_DEPTH_MM = 65535


@dataclass(frozen=True)
class WireMask:
    size: tuple[int, int]
    counts: tuple[int, ...]


@dataclass(frozen=True)
class WireDetection:
    label: str
    score: float
    bbox: tuple[float, float, float, float] | None
    mask: WireMask | None


@dataclass(frozen=True)
class WireFrame:
    """One frame, encoded once and re-sent unchanged by every retry."""

    seq: int
    timestamp_s: float
    position: tuple[float, float, float]
    orientation: tuple[float, float, float, float]
    depth: EncodedImage
    rgb: EncodedImage | None
    detections: tuple[WireDetection, ...]


def _as_2d(depth: npt.NDArray[Any]) -> npt.NDArray[Any]:
    if depth.ndim == 3 and depth.shape[2] == 1:
        depth = depth[:, :, 0]
    if depth.ndim != 2:
        raise ValueError(f"depth must be a (height, width) array, got shape {depth.shape}")
    return depth


def depth_to_mm(depth: npt.ArrayLike) -> npt.NDArray[np.uint16]:
    """Millimetres as ``png16_mm``/``u16_mm`` carry them (see the module docstring)."""
    arr = _as_2d(np.asarray(depth))
    if arr.dtype == np.uint16:
        return arr
    if not np.issubdtype(arr.dtype, np.floating):
        raise TypeError(
            f"depth must be float metres or uint16 millimetres, got dtype {arr.dtype}"
        )
    metres = arr.astype(np.float64)
    valid = np.isfinite(metres) & (metres > 0)
    mm = np.floor(np.where(valid, metres, 0.0) * 1000.0 + 0.5)
    return np.clip(mm, 0, MAX_DEPTH_MM).astype(np.uint16)


def encode_depth(depth: npt.ArrayLike, encoding: str = "png16_mm") -> EncodedImage:
    """The depth image in ``encoding`` (one of :data:`DEPTH_ENCODINGS`)."""
    if encoding == "png16_mm":
        return EncodedImage("png16_mm", _png.encode_gray16(depth_to_mm(depth)))
    if encoding == "u16_mm":
        return EncodedImage("u16_mm", depth_to_mm(depth).astype("<u2").tobytes())
    if encoding == "f32_m":
        arr = _as_2d(np.asarray(depth))
        if arr.dtype == np.uint16:
            metres = arr.astype(np.float32) / np.float32(1000.0)
        elif np.issubdtype(arr.dtype, np.floating):
            metres = arr.astype(np.float32)
        else:
            raise TypeError(
                f"depth must be float metres or uint16 millimetres, got dtype {arr.dtype}"
            )
        return EncodedImage("f32_m", metres.astype("<f4").tobytes())
    raise ValueError(f"unknown depth encoding {encoding!r}; use one of {DEPTH_ENCODINGS}")


def encode_rgb(rgb: npt.ArrayLike | EncodedImage) -> EncodedImage:
    """``rgb8`` bytes of a ``(h, w, 3)`` uint8 array, or ``rgb`` itself if encoded."""
    if isinstance(rgb, EncodedImage):
        return rgb
    arr = np.asarray(rgb)
    if arr.ndim != 3 or arr.shape[2] != 3 or arr.dtype != np.uint8:
        raise ValueError(f"rgb must be a (height, width, 3) uint8 array, got {arr.shape} {arr.dtype}")
    return EncodedImage("rgb8", np.ascontiguousarray(arr).tobytes())


def _field(index: int, name: str) -> str:
    return f"detections[{index}].{name}" if name else f"detections[{index}]"


def _check_bbox(bbox: Sequence[float], index: int, width: int, height: int) -> tuple[float, float, float, float]:
    name = _field(index, "bbox")
    values = [float(v) for v in bbox]
    if len(values) != 4:
        raise InvalidDetectionError(name, f"needs 4 numbers [x0, y0, x1, y1], got {len(values)}")
    x0, y0, x1, y1 = values
    if not all(math.isfinite(v) for v in values):
        raise InvalidDetectionError(name, f"{values} has a value that is not finite")
    if not (x0 < x1 and y0 < y1):
        raise InvalidDetectionError(name, f"{values} needs x0 < x1 and y0 < y1")
    if x0 < 0 or y0 < 0 or x1 > width or y1 > height:
        raise InvalidDetectionError(name, f"{values} is not inside the {width}x{height} image")
    return (x0, y0, x1, y1)


def _check_mask(
    mask: npt.NDArray[np.bool_] | Mapping[str, Any], index: int, width: int, height: int
) -> WireMask:
    name = _field(index, "mask")
    if isinstance(mask, Mapping):
        try:
            size = tuple(int(v) for v in mask["size"])
            counts = tuple(int(c) for c in mask["counts"])
        except (KeyError, TypeError, ValueError) as e:
            raise InvalidDetectionError(name, f"not a COCO RLE mapping: {e}") from e
        if size != (height, width):
            raise InvalidDetectionError(name, f"size {list(size)} is not [{height}, {width}]")
        if any(c < 0 for c in counts) or sum(counts) != height * width:
            raise InvalidDetectionError(name, f"counts must be >= 0 and sum to {height * width}")
        return WireMask(size=(height, width), counts=counts)
    arr = np.asarray(mask)
    if arr.shape != (height, width):
        raise InvalidDetectionError(name, f"shape {arr.shape} is not ({height}, {width})")
    rle = _rle.encode(arr)
    return WireMask(size=(height, width), counts=tuple(rle["counts"]))


def encode_detections(
    detections: Iterable[Detection | Mapping[str, Any]], width: int, height: int
) -> tuple[WireDetection, ...]:
    """Validates and encodes detections for a ``width`` x ``height`` camera."""
    out = []
    for i, det in enumerate(detections):
        if isinstance(det, Mapping):
            unknown = set(det) - {"label", "score", "bbox", "mask"}
            if unknown:
                raise InvalidDetectionError(_field(i, ""), f"unknown keys {sorted(unknown)}")
            try:
                det = Detection(
                    label=det["label"],
                    score=det["score"],
                    bbox=det.get("bbox"),
                    mask=det.get("mask"),
                )
            except KeyError as e:
                raise InvalidDetectionError(_field(i, ""), f"missing {e.args[0]!r}") from e
        if not isinstance(det.label, str) or not det.label.strip():
            raise InvalidDetectionError(_field(i, "label"), "must be a non-empty string")
        score = float(det.score)
        if not (math.isfinite(score) and 0.0 <= score <= 1.0):
            raise InvalidDetectionError(_field(i, "score"), f"{score} is outside [0, 1]")
        if det.bbox is None and det.mask is None:
            raise InvalidDetectionError(_field(i, ""), "needs a bbox or a mask")
        bbox = None if det.bbox is None else _check_bbox(det.bbox, i, width, height)
        mask = None if det.mask is None else _check_mask(det.mask, i, width, height)
        out.append(WireDetection(label=det.label, score=score, bbox=bbox, mask=mask))
    return tuple(out)


def build_frame(
    *,
    seq: int,
    timestamp_s: float,
    pose: Pose,
    depth: npt.ArrayLike | EncodedImage,
    detections: Iterable[Detection | Mapping[str, Any]],
    rgb: npt.ArrayLike | EncodedImage | None,
    width: int,
    height: int,
    depth_encoding: str,
) -> WireFrame:
    """Encodes one frame for a ``width`` x ``height`` camera."""
    return WireFrame(
        seq=seq,
        timestamp_s=float(timestamp_s),
        position=pose.position,
        orientation=pose.orientation,
        depth=depth if isinstance(depth, EncodedImage) else encode_depth(depth, depth_encoding),
        rgb=None if rgb is None else encode_rgb(rgb),
        detections=encode_detections(detections, width, height),
    )

"""COCO uncompressed run-length encoding of binary masks, as pycocotools writes it.

The mask is read column by column (Fortran order); ``counts`` alternates runs of
zeros and ones and always starts with a run of zeros, which is 0 when the first pixel
is set. ``size`` is ``[height, width]``.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
import numpy.typing as npt


def encode(mask: npt.ArrayLike) -> dict[str, list[int]]:
    """``{"size": [h, w], "counts": [...]}`` for a 2D mask (non-zero = set)."""
    arr = np.asarray(mask)
    if arr.ndim != 2:
        raise ValueError(f"a mask must be 2D, got shape {arr.shape}")
    height, width = arr.shape
    flat = arr.astype(bool).ravel(order="F")
    if flat.size == 0:
        return {"size": [int(height), int(width)], "counts": []}
    changes = np.flatnonzero(flat[1:] != flat[:-1]) + 1
    edges = np.concatenate(([0], changes, [flat.size]))
    runs = np.diff(edges).tolist()
    if flat[0]:
        runs.insert(0, 0)
    return {"size": [int(height), int(width)], "counts": [int(r) for r in runs]}


def decode(rle: Mapping[str, Any]) -> npt.NDArray[np.bool_]:
    """The ``(height, width)`` boolean mask of an uncompressed RLE; raises
    ``ValueError`` when the counts do not cover exactly ``height * width`` pixels."""
    height, width = (int(v) for v in rle["size"])
    counts = [int(c) for c in rle["counts"]]
    if any(c < 0 for c in counts) or sum(counts) != height * width:
        raise ValueError(f"counts must be non-negative and sum to {height * width}")
    values = np.zeros(len(counts), dtype=bool)
    values[1::2] = True
    flat = np.repeat(values, counts)
    return flat.reshape((height, width), order="F")

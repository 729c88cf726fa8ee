"""COCO uncompressed RLE, byte for byte as pycocotools writes it."""

from __future__ import annotations

import numpy as np
import pytest

from sgnav_client import _rle

mask_utils = pytest.importorskip("pycocotools.mask", reason="pycocotools is not installed")


def _pycocotools_counts(mask: np.ndarray) -> bytes:
    encoded = mask_utils.encode(np.asfortranarray(mask.astype(np.uint8)))
    return bytes(encoded["counts"])


def _ours_through_pycocotools(rle: dict[str, list[int]]) -> bytes:
    # frPyObjects turns an uncompressed RLE into pycocotools' compressed one; equal
    # compressed strings mean equal run lists, since that compression is lossless.
    h, w = rle["size"]
    return bytes(mask_utils.frPyObjects(rle, h, w)["counts"])


@pytest.mark.parametrize("seed", range(40))
def test_random_masks_match_pycocotools(seed: int) -> None:
    rng = np.random.default_rng(seed)
    h, w = int(rng.integers(1, 64)), int(rng.integers(1, 64))
    density = rng.uniform(0.05, 0.95)
    if seed % 2:
        mask = rng.random((h, w)) < density  # speckle: many short runs
    else:  # blobs: a few long runs, like real instance masks
        mask = np.zeros((h, w), dtype=bool)
        for _ in range(int(rng.integers(1, 4))):
            y0, x0 = int(rng.integers(0, h)), int(rng.integers(0, w))
            mask[y0 : y0 + int(rng.integers(1, h + 1)), x0 : x0 + int(rng.integers(1, w + 1))] = True
    ours = _rle.encode(mask)
    assert ours["size"] == [h, w]
    assert _ours_through_pycocotools(ours) == _pycocotools_counts(mask)
    np.testing.assert_array_equal(mask_utils.decode(mask_utils.frPyObjects(ours, h, w)), mask)
    np.testing.assert_array_equal(_rle.decode(ours), mask)


@pytest.mark.parametrize(
    ("mask", "counts"),
    [
        (np.zeros((2, 3), dtype=bool), [6]),
        (np.ones((2, 3), dtype=bool), [0, 6]),
        (np.array([[1, 0], [0, 0]], dtype=bool), [0, 1, 3]),
        # Column-major: column 0 is (0, 1), column 1 is (1, 1).
        (np.array([[0, 1], [1, 1]], dtype=bool), [1, 3]),
        (np.array([[0, 0, 1]], dtype=bool), [2, 1]),
    ],
)
def test_hand_computed_runs(mask: np.ndarray, counts: list[int]) -> None:
    assert _rle.encode(mask)["counts"] == counts
    assert _ours_through_pycocotools(_rle.encode(mask)) == _pycocotools_counts(mask)


def test_decode_rejects_counts_that_do_not_cover_the_image() -> None:
    with pytest.raises(ValueError):
        _rle.decode({"size": [2, 2], "counts": [1, 2]})

"""Per-tile, per-CFA-cell sums of raw counts against a plain padded reshape."""

import numpy as np
import pytest

from estimator.io.image import _cell_sums


def _reference(arr, tile):
    h, w = arr.shape
    nty, ntx = -(-h // tile), -(-w // tile)
    pad = np.zeros((nty * tile, ntx * tile), np.int64)
    pad[:h, :w] = arr
    half = tile // 2
    return pad.reshape(nty, half, 2, ntx, half, 2).sum(axis=(1, 4))


@pytest.mark.parametrize("tile", [2, 4, 8, 16, 32, 64])
@pytest.mark.parametrize("shape", [(64, 64), (37, 53), (130, 97), (2, 3), (16, 1)])
def test_cell_sums_equal_a_padded_reshape(tile, shape):
    rng = np.random.default_rng(tile * 100 + shape[0])
    for top in (16383, 4095, 65535):  # 14-bit, 12-bit (uint16 row sums), full 16-bit
        arr = rng.integers(0, top + 1, shape).astype(np.uint16)
        dtype = np.uint32 if tile <= 32 else np.uint64
        want = _reference(arr, tile)
        for max_value in (None, int(arr.max()), top):
            got = _cell_sums(arr, tile, dtype, max_value)
            assert got.dtype == dtype and np.array_equal(got.astype(np.int64), want)


def test_signed_and_boolean_inputs_and_long_rows_that_wrap_the_running_sum():
    rng = np.random.default_rng(9)
    sign = rng.integers(-1, 2, (48, 70)).astype(np.int8)
    assert np.array_equal(_cell_sums(sign, 16, np.int32), _reference(sign, 16))
    mask = rng.random((33, 41)) < 0.3
    assert np.array_equal(_cell_sums(mask.view(np.uint8), 8, np.uint32), _reference(mask, 8))
    # 16 rows of 65535 over 20000 columns: the running sum passes 2**32 and wraps
    big = np.full((16, 20000), 65535, np.uint16)
    assert 8 * 65535 * 10000 > 2**32
    got = _cell_sums(big, 16, np.uint32)
    assert np.array_equal(got.astype(np.int64), _reference(big, 16))
    assert int(got[0, 0, 0, 0]) == 8 * 8 * 65535

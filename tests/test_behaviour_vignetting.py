"""tile_mean_gain on grids of unequal tile rows and columns (issue 29).

Truth: the mean of the gain over each tile's pixels (per CFA channel, over the pixels
used), by explicit loops over tiles in row-major order from the window's origin, the
last row and column partial; a tile without a pixel of a channel gets 1.
"""

import numpy as np
import pytest

from estimator.lens.vignetting import correct_tile_sums, tile_mean_gain


def _by_loops(gain, tile, channels=None, n_channels=1, use=None):
    h, w = gain.shape
    nty, ntx = -(-h // tile), -(-w // tile)
    out = np.ones((n_channels, nty * ntx))
    for ty in range(nty):
        for tx in range(ntx):
            sl = (slice(ty * tile, (ty + 1) * tile), slice(tx * tile, (tx + 1) * tile))
            g = gain[sl]
            ok = np.ones(g.shape, bool) if use is None else use[sl]
            ch = np.zeros(g.shape, int) if channels is None else channels[sl]
            for c in range(n_channels):
                sel = ok & (ch == c)
                if sel.any():
                    out[c, ty * ntx + tx] = g[sel].mean()
    return out


@pytest.mark.parametrize("shape, tile", [((10, 23), 4), ((23, 10), 4), ((9, 30), 8),
                                         ((33, 5), 6), ((16, 12), 4)])
def test_tile_mean_gain_on_grids_of_unequal_rows_and_columns(shape, tile):
    rng = np.random.default_rng(shape[0] * 100 + shape[1])
    gain = rng.uniform(0.5, 1.0, shape)
    got = tile_mean_gain(gain, tile)
    nty, ntx = -(-shape[0] // tile), -(-shape[1] // tile)
    assert nty != ntx and got.shape == (1, nty * ntx)
    np.testing.assert_allclose(got, _by_loops(gain, tile), rtol=1e-12)
    # the tile in row 1, column 0 is rows tile..2 tile of the first columns
    assert got[0, ntx] == pytest.approx(gain[tile:2 * tile, :tile].mean(), rel=1e-12)


@pytest.mark.parametrize("shape, tile", [((10, 22), 4), ((22, 10), 4)])
def test_tile_mean_gain_per_channel_and_used_pixels_on_unequal_grids(shape, tile):
    rng = np.random.default_rng(7)
    gain = rng.uniform(0.5, 1.0, shape)
    channels = np.tile(np.array([[0, 1], [3, 2]], np.uint8), (shape[0] // 2, shape[1] // 2))
    use = rng.random(shape) > 0.3
    use[:tile, :tile] = False                       # the first tile has no pixel at all
    got = tile_mean_gain(gain, tile, channels, 4, use)
    want = _by_loops(gain, tile, channels, 4, use)
    np.testing.assert_allclose(got, want, rtol=1e-12)
    assert np.all(got[:, 0] == 1.0)
    # correcting tile sums of a uniform scene s = 1 seen through the gain gives the counts
    sums = want * np.array([[np.sum(use[ty * tile:(ty + 1) * tile, tx * tile:(tx + 1) * tile]
                                    & (channels[ty * tile:(ty + 1) * tile,
                                                tx * tile:(tx + 1) * tile] == c))
                             for ty in range(-(-shape[0] // tile))
                             for tx in range(-(-shape[1] // tile))] for c in range(4)])
    counts = sums / want
    np.testing.assert_allclose(correct_tile_sums(sums, gain, tile, channels, use), counts,
                               rtol=1e-12)

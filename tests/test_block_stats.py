"""The region finder's block sums, computed as two halves in two threads, are the whole frame's."""

import numpy as np
import pytest
from conftest import mosaic_image as _image

from estimator.measure.tiles import WindowMask, block_stats, window_tile_sums
from estimator.synth import scenes as synth


@pytest.mark.parametrize("h, w, block, clip", [(96, 128, 8, False), (98, 130, 4, True),
                                               (34, 64, 8, True), (40, 36, 16, False), (56, 64, 8, True)])
def test_block_stats_equal_one_pass_over_the_frame(h, w, block, clip):
    scene = synth.render_scene(synth.SceneSpec(width=w, height=h, texture="noise", seed=h))
    counts = scene.counts.copy()
    if clip:
        counts[np.random.default_rng(1).random(counts.shape) < 0.03] = scene.camera.white_level
    img = _image(counts, scene.camera)
    sums, cnt, n_clipped = block_stats(img, block)
    nby, nbx = h // block, w // block
    s, n, _, k = window_tile_sums(img, WindowMask.rectangle(0, nby * block, 0, nbx * block), block)
    C = s.shape[0]
    assert np.array_equal(sums, s.reshape(C, nby, nbx))
    assert np.array_equal(cnt, n.reshape(C, nby, nbx))
    assert np.array_equal(n_clipped, k.reshape(nby, nbx))
    assert (n_clipped.sum() > 0) == clip

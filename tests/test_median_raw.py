"""The median from raw-count histograms and sign sums equals the median from gathered pixels."""

import numpy as np
import pytest
from conftest import mosaic_image as _image

from estimator.measure.estimators import _median_parts, _median_parts_raw
from estimator.measure.tiles import WindowMask
from estimator.synth import scenes as synth


def _check(img, wm, tile=16):
    ca, fast = _median_parts_raw(img, wm, tile)
    cb, slow = _median_parts(img, wm, tile)
    assert np.array_equal(ca, cb)
    assert fast.keys() == slow.keys()
    for c in fast:
        (la, ia, ma), (lb, ib, mb) = fast[c], slow[c]
        np.testing.assert_array_equal([la, ma], [lb, mb])  # the same median, to the last bit
        # influences: the same signs per tile, over a density equal to a few ulp
        np.testing.assert_allclose(ia, ib, rtol=1e-12, atol=0)
        assert np.array_equal(np.sign(ia), np.sign(ib))


@pytest.mark.parametrize("box", [(0, 96, 0, 128), (3, 91, 5, 120), (10, 11, 0, 128), (1, 95, 7, 8)])
def test_raw_median_on_rectangles_at_any_offset(box):
    scene = synth.render_scene(synth.SceneSpec(width=128, height=96, texture="noise", seed=4))
    img = _image(scene.counts, scene.camera)
    _check(img, WindowMask.rectangle(*box))


def test_raw_median_with_clipped_pixels_and_a_channel_at_the_black_level():
    scene = synth.render_scene(synth.SceneSpec(width=128, height=96, texture="noise", seed=5))
    cam = scene.camera
    counts = scene.counts.copy()
    rng = np.random.default_rng(0)
    hot = rng.random(counts.shape) < 0.05
    counts[hot] = cam.white_level  # clipped: left out of both
    counts[1::2, 1::2] = np.minimum(counts[1::2, 1::2], 0)  # one cell at zero: no median
    img = _image(counts, cam)
    _check(img, WindowMask.rectangle(2, 94, 3, 125))

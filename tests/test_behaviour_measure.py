"""measure_ratio's validation and interval parts (issue 29): an odd tile on a mosaic, the
band systematic's share of the interval, the coding variance of integer files.

Truth: the interval's own formulas (docs/physics.md): ``se^2 = se_stat^2 + sd_sys^2`` with
``sd_sys = 0.03 / 1.96 (r - V_l / V_s) / r``; a rounding error of sd ``step / sqrt(12)``
carried whole by the mean of an undithered patch, relative ``/ level``.
"""

import math

import numpy as np
import pytest
from conftest import mosaic_image, scene_masks

from estimator.colour.bands import LUMINANCE_SYSTEMATIC, Band
from estimator.errors import RegionError
from estimator.io.image import LinearImage
from estimator.measure.ratio import measure_ratio
from estimator.measure.regions import Rect, to_window_mask
from estimator.synth import scenes as synth

STEP = 1.0 / 255.0
LIT_LEVEL, SHADOW_LEVEL = 130 * STEP, 26 * STEP          # whole code values, a ratio of 5
LIT, SHADOW = Rect(68, 4, 124, 92), Rect(4, 4, 60, 92)   # x0, y0, x1, y1 of a 128 x 96 frame


def _step_image(lit, shadow, noise_codes, value_step=None, seed=0, band=None):
    """A 96 x 128 two-level 8-bit image: shadow | lit, Gaussian noise of `noise_codes`
    code values, rounded to whole codes."""
    rng = np.random.default_rng(seed)
    v = np.where(np.arange(128) < 64, shadow, lit)[None, :] * np.ones((96, 1))
    v = np.round((v + rng.normal(0.0, noise_codes * STEP, v.shape)) / STEP) * STEP
    return LinearImage.from_values(v, value_step=value_step, values_band=band)


def _masks(img):
    return (to_window_mask([LIT], img.frame_shape, name="lit"),
            to_window_mask([SHADOW], img.frame_shape, name="shadow"))


# ------------------------------------------------------------------ tile size
def test_an_odd_tile_on_a_mosaic_is_refused_and_an_even_one_measured():
    """A Bayer tile of 2x2 cells: a 15 px tile would hold unequal colour counts."""
    spec = synth.SceneSpec(width=128, height=96, occluder_height_px=100)
    scene = synth.render_scene(spec)
    img = mosaic_image(scene.counts, scene.camera)
    lit, shadow = scene_masks(scene, img)
    for tile in (15, 9, 1):
        with pytest.raises(RegionError, match=f"tile size {tile} must be a multiple of the CFA"):
            measure_ratio(img, lit, shadow, tile=tile)
    for tile in (16, 10, 2):
        assert measure_ratio(img, lit, shadow, tile=tile).ratio == pytest.approx(spec.ratio,
                                                                                 rel=0.02)
    # demosaiced data have no CFA period: an odd tile is fine there
    flat = _step_image(LIT_LEVEL, SHADOW_LEVEL, 2.0)
    assert measure_ratio(flat, *_masks(flat), tile=15).ratio == pytest.approx(5.0, rel=0.01)


# ----------------------------------------------------------- band systematic
@pytest.mark.parametrize("v_lit, v_shadow", [(1.0, 1.0), (1.0, 0.5), (0.8, 1.0)])
def test_the_band_systematic_share_of_the_interval(v_lit, v_shadow):
    """A luminance band adds sd 3%/1.96 relative in r - V_l/V_s (in Omega), in quadrature:
    se^2 - se_stat^2 = (0.03/1.96 (r - V_l/V_s)/r)^2, and the two intervals are
    exp(log r +/- q se) with one q."""
    lum = Band("luminance", (1.0,), "test: a luminance image")
    img = _step_image(LIT_LEVEL, SHADOW_LEVEL, 2.0, band=lum)
    m = measure_ratio(img, *_masks(img), sky_view_lit=v_lit, sky_view_shadow=v_shadow)
    r = m.ratio
    sd_sys = LUMINANCE_SYSTEMATIC / 1.96 * (r - v_lit / v_shadow) / r
    assert m.log_ratio_se ** 2 - m.log_ratio_se_statistical ** 2 == pytest.approx(
        sd_sys ** 2, rel=1e-6)
    width = math.log(m.ratio_ci[1] / m.ratio_ci[0])
    width_stat = math.log(m.ratio_ci_statistical[1] / m.ratio_ci_statistical[0])
    assert width / width_stat == pytest.approx(m.log_ratio_se / m.log_ratio_se_statistical,
                                               rel=1e-9)
    assert math.log(m.ratio_ci[1] / r) == pytest.approx(math.log(r / m.ratio_ci[0]), rel=1e-9)
    # a band that is not luminance has no systematic: both intervals are one
    green = measure_ratio(_step_image(LIT_LEVEL, SHADOW_LEVEL, 2.0, band=Band("green", (1.0,), "test")),
                          *_masks(img), sky_view_lit=v_lit, sky_view_shadow=v_shadow)
    assert green.log_ratio_se == green.log_ratio_se_statistical
    assert green.to_dict()["band_systematic"] == 0.0 and m.to_dict()["band_systematic"] == 0.03


# ----------------------------------------------------------- 8-bit coding
def test_undithered_8_bit_coding_adds_step_over_sqrt_12_per_region():
    """Noise 0.2 code values: every pixel of a patch rounds the same way, each region's mean
    carries one rounding error, sd step/sqrt(12), relative to its level; the two add."""
    plain = _step_image(LIT_LEVEL, SHADOW_LEVEL, 0.2)
    coded = _step_image(LIT_LEVEL, SHADOW_LEVEL, 0.2, value_step=STEP)
    a, b = (measure_ratio(i, *_masks(i)) for i in (plain, coded))
    assert a.ratio == b.ratio
    extra = (STEP / math.sqrt(12) / b.lit_level) ** 2 + (STEP / math.sqrt(12) / b.shadow_level) ** 2
    assert b.log_ratio_se_statistical ** 2 - a.log_ratio_se_statistical ** 2 == pytest.approx(
        extra, rel=1e-6)
    assert b.lit_level == pytest.approx(LIT_LEVEL, abs=STEP / 10)
    assert b.shadow_level == pytest.approx(SHADOW_LEVEL, abs=STEP / 10)


def test_noise_above_a_code_value_dithers_the_coding_away():
    """Noise of 3 code values (sd >= step in both regions): rounding averages out like
    noise, nothing is added to the variance."""
    plain = _step_image(LIT_LEVEL, SHADOW_LEVEL, 3.0)
    coded = _step_image(LIT_LEVEL, SHADOW_LEVEL, 3.0, value_step=STEP)
    a, b = (measure_ratio(i, *_masks(i)) for i in (plain, coded))
    assert b.log_ratio_se_statistical == a.log_ratio_se_statistical
    assert b.shadow_snr == pytest.approx(SHADOW_LEVEL / (3 * STEP), rel=0.15)   # the noise is there


def test_only_the_undithered_region_pays_for_the_coding():
    """Lit region noisy (3 codes), shadow quiet (0.2 codes): only the shadow's term."""
    rng = np.random.default_rng(1)
    v = np.where(np.arange(128) < 64, SHADOW_LEVEL, LIT_LEVEL)[None, :] * np.ones((96, 1))
    noise = np.where(np.arange(128) < 64, 0.2, 3.0)[None, :] * STEP
    v = np.round((v + rng.normal(0.0, 1.0, v.shape) * noise) / STEP) * STEP
    a = measure_ratio(img := LinearImage.from_values(v), *_masks(img))
    coded = LinearImage.from_values(v, value_step=STEP)
    b = measure_ratio(coded, *_masks(coded))
    assert b.log_ratio_se_statistical ** 2 - a.log_ratio_se_statistical ** 2 == pytest.approx(
        (STEP / math.sqrt(12) / b.shadow_level) ** 2, rel=1e-6)

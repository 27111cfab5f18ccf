"""Vignetting gain maps: flat fields, lensfun's pa profile, and how they enter tile sums."""

import math

import numpy as np
import pytest

from estimator.errors import InputValueError
from estimator.lens import vignetting as vg

H, W = 240, 360
PATTERN = np.array([[0, 1], [3, 2]], np.uint8)   # RGGB as channel indices R, G, B, G2
CELL_GAIN = np.array([[0.55, 1.0], [1.0, 0.75]])  # the camera's relative channel sensitivities
BLACK, WHITE = 256, 16383
AXIS = (0.38 * H, 0.64 * W)                      # the optical axis, off the frame's centre


def _vignette(shape=(H, W), k1=-0.5, center=AXIS):
    return vg.profile_gain(shape, k1, center=center).astype(np.float64)


def _expose(level, gain, rng, e_per_dn=1.0, read_dn=3.0):
    """Raw counts of a uniform scene at `level` (of white - black) seen through `gain`."""
    h, w = gain.shape
    signal = level * (WHITE - BLACK) * gain * np.tile(CELL_GAIN, (h // 2, w // 2))
    counts = BLACK + rng.poisson(signal * e_per_dn) / e_per_dn + rng.normal(0, read_dn, (h, w))
    return np.clip(np.round(counts), 0, WHITE).astype(np.uint16)


def _channel_blocks(values, c, n=6):
    """Means of channel c over an n x n grid of blocks."""
    m = np.tile(PATTERN, (values.shape[0] // 2, values.shape[1] // 2)) == c
    plane = values[m].reshape(values.shape[0] // 2, values.shape[1] // 2)
    hb, wb = plane.shape[0] // n, plane.shape[1] // n
    return plane[:hb * n, :wb * n].reshape(n, hb, n, wb).mean(axis=(1, 3))


# ------------------------------------------------------------------- flat
def test_an_off_centre_vignetted_frame_corrected_by_its_own_flat_is_flat_to_half_a_percent():
    rng = np.random.default_rng(7)
    g = _vignette()
    flat = _expose(0.6, g, rng)
    photo = _expose(0.35, g, rng)
    fg = vg.flat_gain_map(flat, PATTERN, BLACK, WHITE, smooth_px=12, expected_shape=(H, W),
                          expected_cfa=PATTERN)
    values = (photo.astype(np.float64) - BLACK) / (WHITE - BLACK)
    corrected = vg.correct_values(values, fg.window(0, H, 0, W))
    for c in range(4):
        raw_blocks = _channel_blocks(values, c)
        assert raw_blocks.max() / raw_blocks.min() - 1 > 0.5  # the frame is strongly vignetted
        blocks = _channel_blocks(corrected, c)
        assert np.abs(blocks / blocks.mean() - 1).max() < 0.005, c
    assert "flat field" in fg.source and 0 < fg.rel_sd < 0.005


def test_the_flat_gain_is_exact_for_a_quadratic_fall_off_and_has_mean_one_per_channel():
    g = _vignette()
    flat = BLACK + 8000 * g * np.tile(CELL_GAIN, (H // 2, W // 2))
    for smooth in (8, 24, 48):
        est = vg.flat_gain_map(flat, PATTERN, BLACK, WHITE, smooth_px=smooth).full()
        chans = np.tile(PATTERN, (H // 2, W // 2))
        for c in range(4):
            ratio = est[chans == c] / g[chans == c]
            assert ratio.std() / ratio.mean() < 1e-6, (smooth, c)  # the shape, edges included
            assert est[chans == c].mean() == pytest.approx(1.0, abs=3e-4)


def test_the_flat_noise_estimate_matches_the_gain_error():
    rng = np.random.default_rng(3)
    g = _vignette()
    fg = vg.flat_gain_map(_expose(0.5, g, rng), PATTERN, BLACK, WHITE, smooth_px=8)
    chans = np.tile(PATTERN, (H // 2, W // 2))
    est = fg.full().astype(np.float64)
    inner = (slice(24, -24), slice(24, -24))
    for c in range(4):
        truth = g / g[chans == c].mean()
        err = (est / truth - 1)[inner][chans[inner] == c]
        assert 0.6 < err.std() / fg.channel_rel_sd[c] < 1.5, c


def test_a_window_of_the_flat_gain_is_the_same_as_the_full_map_there():
    rng = np.random.default_rng(1)
    fg = vg.flat_gain_map(_expose(0.5, _vignette(), rng), PATTERN, BLACK, WHITE)
    full = fg.full()
    for y0, y1, x0, x1 in ((0, H, 0, W), (37, 101, 55, 290), (1, 2, 3, 5), (200, 240, 300, 360)):
        assert np.array_equal(fg.window(y0, y1, x0, x1), full[y0:y1, x0:x1])


def test_a_single_channel_flat_works_too():
    g = _vignette((120, 180), center=(40, 120))
    fg = vg.flat_gain_map(0.4 * g, None, smooth_px=6)
    ratio = fg.full() / g
    assert ratio.std() / ratio.mean() < 1e-6


@pytest.mark.parametrize("change, message", [
    (dict(expected_shape=(H, W + 2)), "same camera"),
    (dict(expected_cfa=np.array([[1, 0], [2, 3]])), "CFA"),
    (dict(level=1.5), "clipped"),
    (dict(level=0.004), "too dark"),
    (dict(level=0.08, e_per_dn=0.05, smooth_px=2.0), "too noisy"),
])
def test_flat_checks_say_what_is_wrong(change, message):
    rng = np.random.default_rng(5)
    level, e = change.pop("level", 0.5), change.pop("e_per_dn", 1.0)
    flat = _expose(level, _vignette(), rng, e_per_dn=e)
    with pytest.raises(InputValueError, match=message) as err:
        vg.flat_gain_map(flat, PATTERN, BLACK, WHITE, **change)
    assert "\n" not in str(err.value)


def test_a_flat_with_black_corners_is_refused():
    """A fisheye's image circle, or a lens hood in the frame: not a flat of the photo's lens."""
    y, x = np.mgrid[0:H, 0:W]
    circle = np.hypot(y - H / 2, x - W / 2) < 0.45 * math.hypot(H, W)
    with pytest.raises(InputValueError, match="nearly black"):
        vg.flat_gain_map(BLACK + 8000.0 * circle, PATTERN, BLACK, WHITE)


# ---------------------------------------------------------------- profile
def test_profile_gain_by_hand():
    k1, k2, k3 = -0.3, 0.1, -0.05
    g = vg.profile_gain((201, 201), k1, k2, k3, center=(100, 100), norm_radius=100)
    assert g[100, 100] == pytest.approx(1.0)
    assert g[100, 150] == pytest.approx(1 + k1 / 4 + k2 / 16 + k3 / 64, rel=1e-6)  # r = 0.5
    assert g[160, 180] == pytest.approx(1 + k1 + k2 + k3, rel=1e-6)               # r = 1 (3-4-5)
    assert g[100, 30] == pytest.approx(1 + k1 * 0.49 + k2 * 0.49 ** 2 + k3 * 0.49 ** 3, rel=1e-6)
    # lensfun's default normalisation: r = 1 at the corner pixel centres, axis at the centre
    d = vg.profile_gain((101, 201), k1, k2, k3)
    assert d[0, 0] == pytest.approx(1 + k1 + k2 + k3, rel=1e-6) == d[100, 200]
    assert d[50, 100] == pytest.approx(1.0)
    # half mode: data pixel i is centred at frame coordinate 2 i + 0.5
    half = vg.profile_gain((100, 200), k1, window=(0, 50, 0, 100), scale=2)
    r2 = ((2 * 10 + 0.5 - 49.5) ** 2 + (2 * 70 + 0.5 - 99.5) ** 2) / (math.hypot(99, 199) / 2) ** 2
    assert half.shape == (50, 100) and half[10, 70] == pytest.approx(1 + k1 * r2, rel=1e-6)


def test_a_profile_window_is_the_same_as_the_full_map_there():
    p = vg.ProfileGain((300, 400), -0.4, 0.1, -0.02, center=(120.5, 250.0))
    full = p.full()
    assert full.shape == p.shape == (300, 400)
    assert np.array_equal(p.window(10, 90, 200, 399), full[10:90, 200:399])


# ---------------------------------------------------------------- lensfun
def _needs_lensfun():
    return pytest.importorskip("lensfunpy")


def test_lensfun_lookup_of_a_kit_lens_matches_lensfuns_own_correction():
    lf = _needs_lensfun()
    shape = (201, 301)
    gain = vg.lensfun_gain_for("Canon", "Canon EOS 600D", "EF-S18-55mm f/3.5-5.6 IS", 18.0, 5.6,
                               None, shape)
    assert gain is not None and "EF-S 18-55mm f/3.5-5.6 IS" in gain.source
    db = lf.Database()
    cam = db.find_cameras("Canon", "Canon EOS 600D")[0]
    lens = db.find_lenses(cam, "Canon", "EF-S18-55mm f/3.5-5.6 IS")[0]
    assert (gain.k1, gain.k2, gain.k3) == pytest.approx(
        lens.interpolate_vignetting(18.0, 5.6, 1000.0).terms[:3])
    # lensfun divides each pixel by its gain: apply it to ones and invert
    mod = lf.Modifier(lens, cam.crop_factor, shape[1], shape[0])
    mod.initialize(18.0, 5.6, 1000.0, pixel_format=np.float32, flags=lf.ModifyFlags.VIGNETTING)
    ones = np.ones(shape + (3,), np.float32)
    assert mod.apply_color_modification(ones)
    np.testing.assert_allclose(gain.full(), 1.0 / ones[..., 1], rtol=2e-5)
    assert gain.full()[0, 0] < 0.75  # the kit lens at 18 mm f/5.6 loses ~0.5 stop at the corner


def test_lensfun_unknown_lenses_and_impossible_pairings_give_none_or_a_reason():
    _needs_lensfun()
    args = (18.0, 5.6, None, (200, 300))
    assert vg.lensfun_gain_for("Canon", "Canon EOS 600D", "Nonexistent 13mm f/1.1", *args) is None
    assert vg.lensfun_gain_for("Canon", "Canon EOS 600D", None, *args) is None
    with pytest.raises(LookupError, match="smaller sensor"):  # an APS-C profile on full frame
        vg.lensfun_profile("Canon", "Canon EOS 5D Mark II", "EF-S18-55mm f/3.5-5.6 IS", *args)
    with pytest.raises(LookupError, match="outside"):
        vg.lensfun_profile("Canon", "Canon EOS 600D", "EF-S18-55mm f/3.5-5.6 IS", 70.0, 5.6,
                           None, (200, 300))
    # a body lensfun does not know: the lens by name, on the sensor it was calibrated on
    g = vg.lensfun_gain_for("Acme", "Prototype 1", "EF-S18-55mm f/3.5-5.6 IS", *args)
    assert g is not None and g.max_radius == pytest.approx(1.0)


# -------------------------------------------------------- into tile sums
def test_corrected_tile_sums_match_per_pixel_division():
    rng = np.random.default_rng(11)
    gain = vg.ProfileGain((H, W), -0.5, center=AXIS)
    y0, y1, x0, x1, tile = 30, 190, 200, 356, 16
    g = gain.window(y0, y1, x0, x1)
    counts = _expose(0.4, _vignette(), rng)[y0:y1, x0:x1]
    vals = (counts - BLACK) / (WHITE - BLACK)
    chans = np.tile(PATTERN, ((y1 - y0) // 2, (x1 - x0) // 2))
    use = rng.random(vals.shape) > 0.05  # a few clipped or masked pixels
    h, w = vals.shape
    ntx = -(-w // tile)
    tid = (np.arange(h) // tile)[:, None] * ntx + (np.arange(w) // tile)[None, :]
    G = (-(-h // tile)) * ntx
    idx = (chans.astype(np.int64) * G + tid)[use]
    sums = np.bincount(idx, weights=vals[use], minlength=4 * G).reshape(4, G)
    exact = np.bincount(idx, weights=(vals / g)[use], minlength=4 * G).reshape(4, G)
    approx = vg.correct_tile_sums(sums, g, tile, chans, use)
    assert np.abs(approx / exact - 1).max() < 3e-4  # exact but for noise x within-tile gain
    clean = 0.4 * g * np.tile(CELL_GAIN, ((y1 - y0) // 2, (x1 - x0) // 2))
    clean_sums = np.bincount(idx, weights=clean[use], minlength=4 * G).reshape(4, G)
    clean_exact = np.bincount(idx, weights=(clean / g)[use], minlength=4 * G).reshape(4, G)
    np.testing.assert_allclose(vg.correct_tile_sums(clean_sums, g, tile, chans, use),
                               clean_exact, rtol=1e-9)
    assert np.abs(sums / exact - 1).max() > 0.05  # uncorrected tiles are far off


def test_a_lit_shadow_ratio_across_the_frame_comes_back_with_either_correction():
    """Lit patch near the axis, shadow near a corner, true ratio 5."""
    rng = np.random.default_rng(2)
    g = _vignette()
    scene = np.full((H, W), 0.08)
    lit, shadow = (slice(70, 118), slice(200, 260)), (slice(180, 236), slice(10, 70))
    scene[lit] = 0.4
    photo = (_expose(1.0, g * scene, rng).astype(np.float64) - BLACK) / (WHITE - BLACK)
    flat = vg.flat_gain_map(_expose(0.6, g, rng), PATTERN, BLACK, WHITE, smooth_px=12)
    profile = vg.ProfileGain((H, W), -0.5, center=AXIS)
    chans = np.tile(PATTERN, (H // 2, W // 2))

    def ratio(gain_map):
        out = []
        for c in range(4):
            def mean(win):
                (ys, xs), g = win, 1.0
                if gain_map is not None:
                    g = gain_map.window(ys.start, ys.stop, xs.start, xs.stop)
                return (photo[win] / g)[chans[win] == c].mean()
            out.append(mean(lit) / mean(shadow))
        return np.array(out)

    assert np.all(np.abs(ratio(None) / 5 - 1) > 0.3)
    assert np.all(np.abs(ratio(flat) / 5 - 1) < 0.005)
    assert np.all(np.abs(ratio(profile) / 5 - 1) < 0.005)

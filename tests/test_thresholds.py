"""Every flag of estimator.measure.flags pinned on both sides of its threshold (issue 19).

Scenes are made to land just below and just above each threshold; the expected
values are derived independently (camera noise model, hand-computed statistics,
the CIE u'v' formulas), not copied from the code.
"""

import math
import statistics
import types
from dataclasses import replace

import numpy as np
import pytest
from conftest import mosaic_image, scene_masks

from estimator.colour.bands import image_band
from estimator.constants import SUN_SOLID_ANGLE_SR
from estimator.io.image import LinearImage
from estimator.measure import flags
from estimator.measure.estimators import METHODS
from estimator.measure.ratio import ChannelRatio, measure_ratio, region_stats
from estimator.measure.regions import parse_region_list, to_window_mask
from estimator.measure.tiles import WindowMask, region_tile_stats
from estimator.stats import robust as _stats
from estimator.synth import scenes as synth

BLACK, WHITE = 256, 16383
RANGE = WHITE - BLACK


def names(m):
    return set(m.flag_names)


# ------------------------------------------------------------------ statistics helpers
def test_mad_constant_is_one_over_the_normal_quartile():
    expected = 1.0 / statistics.NormalDist().inv_cdf(0.75)  # 1.482602...
    assert _stats.MAD_TO_SD == pytest.approx(expected, abs=1e-4)


def test_cluster_var_hand_computed():
    infl = np.array([1.0, -1.0, 2.0, -2.0])
    # sum z^2 = 10, G/(G-1) = 4/3
    assert _stats.cluster_var(infl) == pytest.approx(40.0 / 3.0, rel=1e-12)
    assert _stats.cluster_var(np.array([3.0])) == math.inf


def _grid(ny, nx, tile=16.0):
    iy, ix = np.mgrid[0:ny, 0:nx]
    centers = np.stack([(iy.ravel() + 0.5) * tile, (ix.ravel() + 0.5) * tile], axis=1)
    return centers, iy.ravel(), ix.ravel()


def test_blocked_var_takes_the_largest_level_for_correlated_tiles():
    # 8 x 10 tiles; +-a constant over 2x2 blocks: level 1 gives 80/79 * 80 a^2,
    # level 2 (20 blocks, sums 4a) gives 20/19 * 20 * 16 a^2; level 4 has 6 blocks (< 10)
    centers, iy, ix = _grid(8, 10)
    a = 0.5
    infl = a * np.where(((iy // 2) + (ix // 2)) % 2 == 0, 1.0, -1.0)
    v, units = _stats.blocked_var(infl, centers, 16.0)
    assert v == pytest.approx(20 / 19 * 320 * a * a, rel=1e-12)
    assert units == 20
    rows_v, rows_u = _stats.blocked_var_rows(np.stack([infl, 2 * infl]), _stats.BlockIndex(centers, 16.0))
    assert rows_v == pytest.approx([20 / 19 * 320 * a * a, 4 * 20 / 19 * 320 * a * a], rel=1e-12)
    assert list(rows_u) == [20, 20]


def test_blocked_var_keeps_the_tile_level_for_anticorrelated_tiles():
    # a checkerboard cancels inside every 2x2 block: blocked variance 0, the tile level wins
    centers, iy, ix = _grid(8, 10)
    infl = np.where((iy + ix) % 2 == 0, 1.0, -1.0)
    v, units = _stats.blocked_var(infl, centers, 16.0)
    assert v == pytest.approx(80 / 79 * 80, rel=1e-12)
    assert units == 80
    rows_v, rows_u = _stats.blocked_var_rows(infl[None, :], _stats.BlockIndex(centers, 16.0))
    assert rows_v[0] == pytest.approx(80 / 79 * 80, rel=1e-12) and rows_u[0] == 80


# ------------------------------------------------------------------ low_snr
def _shadow_dn_for_snr(snr, gain, read):
    """Shadow signal S [DN] with S / sqrt(S/g + r^2 + 1/12) = snr (shot, read, rounding noise)."""
    a = snr * snr
    c = read * read + 1.0 / 12.0
    return (a / gain + math.sqrt((a / gain) ** 2 + 4 * a * c)) / 2


@pytest.mark.parametrize("target, gain, read", [(8.0, 1.0, 3.0), (13.0, 1.0, 3.0),
                                                (8.5, 4.0, 6.0), (12.0, 4.0, 6.0)])
def test_low_snr_on_both_sides_of_10(target, gain, read):
    s = _shadow_dn_for_snr(target, gain, read)
    spec = synth.SceneSpec(width=256, height=192)  # ratio 5, V = 1: shadow = lit / 5
    cam = synth.CameraSpec(channel_gains=(1.0, 1.0, 1.0), gain_e_per_dn=gain, read_noise_dn=read,
                           lit_level=spec.ratio * s / RANGE)
    scene = synth.render_scene(spec, cam)
    image = mosaic_image(scene.counts, cam)
    m = measure_ratio(image, *scene_masks(scene, image))
    # the MAD of integer differences is itself quantised: a few % off at sigma ~ 9 DN
    assert m.shadow_snr == pytest.approx(target, rel=0.07)
    assert ("low_snr" in names(m)) == (target < flags.MIN_SHADOW_SNR)


# ------------------------------------------------------------------ few_pixels
@pytest.fixture(scope="module")
def quiet_scene():
    spec = synth.SceneSpec(width=256, height=192)
    cam = synth.CameraSpec(gain_e_per_dn=4.0, read_noise_dn=1.0, lit_level=0.5)
    scene = synth.render_scene(spec, cam)
    return scene, mosaic_image(scene.counts, cam)


BIG_LIT = WindowMask.rectangle(8, 184, 136, 248)


@pytest.mark.parametrize("h, w, flagged", [(19, 20, True), (20, 21, False)])
def test_few_pixels_at_400(quiet_scene, h, w, flagged):
    _, image = quiet_scene
    shadow = WindowMask.rectangle(40, 40 + h, 20, 20 + w)  # 380 or 420 pixels, tile 4: >= 25 tiles
    m = measure_ratio(image, BIG_LIT, shadow, tile=4)
    assert m.n_shadow == h * w
    assert min(m.n_lit, m.n_shadow) >= 380
    assert ("few_pixels" in names(m)) == flagged


@pytest.mark.parametrize("h, w, flagged", [(48, 48, True), (48, 64, False)])
def test_few_pixels_needs_ten_tiles(quiet_scene, h, w, flagged):
    _, image = quiet_scene
    shadow = WindowMask.rectangle(32, 32 + h, 16, 16 + w)  # 9 or 12 tiles of 16 px
    ss = region_tile_stats(image, shadow, 16)
    assert ss.n_pixels == h * w >= 2000 and ss.n_tiles == (h // 16) * (w // 16)
    m = measure_ratio(image, BIG_LIT, shadow, tile=16)
    assert ("few_pixels" in names(m)) == flagged


# ------------------------------------------------------------------ function-level pins
@pytest.fixture(scope="module")
def stats(quiet_scene):
    scene, image = quiet_scene
    lit, shadow = scene_masks(scene, image)
    ls, ss = region_stats(image, lit, shadow, 16)
    return image, ls, ss


def _mflags(stats, method="mean", tex=(0.0, 0.0), ci=(4.9, 5.1), snr=50.0, no_sun=1.0):
    image, ls, ss = stats
    return {f.name for f in flags.measurement_flags(image, ls, ss, None, ci, snr, tex[0], tex[1],
                                                    no_sun, METHODS[method])}


def test_scene_stats_raise_nothing(stats):
    assert _mflags(stats) == set()


@pytest.mark.parametrize("tex, flagged", [
    ((0.039, 0.0), False), ((0.041, 0.0), True),        # MIXED_TEXTURE 0.04
    ((0.0, 0.041), True),                               # either side may be the textured one
    ((0.05, 0.021), False), ((0.05, 0.019), True),      # gap 0.03 dominates
    ((0.10, 0.055), False), ((0.10, 0.045), True),      # gap half the larger spread
])
def test_mixed_materials_thresholds(stats, tex, flagged):
    assert ("mixed_materials" in _mflags(stats, tex=tex)) == flagged
    assert ("mixed_materials" in _mflags(stats, method="median", tex=tex)) == flagged
    assert ("mixed_materials" in _mflags(stats, method="fit", tex=tex)) == flagged


def test_mixed_materials_not_for_the_edge_method(stats):
    assert "mixed_materials" not in _mflags(stats, method="edge", tex=(0.3, 0.0))


@pytest.mark.parametrize("snr, flagged", [(9.99, True), (10.0, False), (10.01, False)])
def test_low_snr_function_threshold(stats, snr, flagged):
    assert ("low_snr" in _mflags(stats, snr=snr)) == flagged


@pytest.mark.parametrize("lo, flagged", [(0.999, True), (1.0, True), (1.001, False)])
def test_ratio_near_one_threshold(stats, lo, flagged):
    assert ("ratio_near_one" in _mflags(stats, ci=(lo, 2.0))) == flagged


@pytest.mark.parametrize("sky_view_shadow, flagged", [(0.2, True), (0.25, False)])
def test_ratio_near_one_on_a_scene(quiet_scene, sky_view_shadow, flagged):
    # true ratio 5; no-sun ratio V_lit / V_shadow = 5 (interval reaches it) or 4 (it does not)
    scene, image = quiet_scene
    m = measure_ratio(image, *scene_masks(scene, image), sky_view_shadow=sky_view_shadow)
    assert m.ratio_ci[0] < 5.0 < m.ratio_ci[1] and m.ratio_ci[0] > 4.5
    assert ("ratio_near_one" in names(m)) == flagged


@pytest.fixture(scope="module")
def fit(quiet_scene):
    scene, image = quiet_scene
    m = measure_ratio(image, *scene_masks(scene, image))
    assert m.illumination is not None
    return replace(m.illumination, surface="planar", delta_bic=50.0, log_ratio=math.log(5.0),
                   log_ratio_se=0.001, edge_residual_lit=0.0, edge_residual_shadow=0.0,
                   edge_residual_se_lit=0.001, edge_residual_se_shadow=0.001)


def _iflags(fit, method="mean", log_r=math.log(5.0), **kw):
    return {f.name for f in flags.illumination_flags(replace(fit, **kw), METHODS[method], log_r)}


def test_illumination_flags_quiet_fit(fit):
    assert _iflags(fit) == set()
    assert flags.illumination_flags(None, METHODS["mean"], 0.0) == []


@pytest.mark.parametrize("delta_bic, flagged", [(9.9, False), (10.1, True)])
def test_gradient_delta_bic(fit, delta_bic, flagged):
    got = _iflags(fit, log_r=math.log(5.0) - 0.05, delta_bic=delta_bic)
    assert ("illumination_gradient" in got) == flagged


@pytest.mark.parametrize("shift, se, flagged", [
    (0.0049, 0.001, False), (0.0051, 0.001, True), (-0.0051, 0.001, True),   # MIN_EFFECT 0.5%
    (0.0299, 0.01, False), (0.0301, 0.01, True),                             # 3 sigma of the fit
])
def test_gradient_effect_size(fit, shift, se, flagged):
    got = _iflags(fit, log_r=math.log(5.0) - shift, log_ratio_se=se)
    assert ("illumination_gradient" in got) == flagged


def test_gradient_not_for_constant_surface_or_fit_method(fit):
    assert "illumination_gradient" not in _iflags(fit, log_r=1.0, surface="constant")
    assert "illumination_gradient" not in _iflags(fit, method="fit", log_r=1.0)


@pytest.mark.parametrize("kw, flagged", [
    ({"edge_residual_lit": -0.019}, False), ({"edge_residual_lit": -0.021}, True),
    ({"edge_residual_lit": +0.05}, False),           # lit tiles brighter at the edge: no penumbra
    ({"edge_residual_shadow": 0.019}, False), ({"edge_residual_shadow": 0.021}, True),
    ({"edge_residual_shadow": -0.05}, False),        # shadow darker at the edge: no penumbra
    ({"edge_residual_lit": -0.029, "edge_residual_se_lit": 0.01}, False),
    ({"edge_residual_lit": -0.031, "edge_residual_se_lit": 0.01}, True),
    ({"edge_residual_shadow": 0.029, "edge_residual_se_shadow": 0.01}, False),
    ({"edge_residual_shadow": 0.031, "edge_residual_se_shadow": 0.01}, True),
])
def test_penumbra_step_and_sign(fit, kw, flagged):
    assert ("penumbra" in _iflags(fit, **kw)) == flagged


def _est(log_ratio, var=0.0, om=6.8e-5, ci=None):
    return types.SimpleNamespace(log_ratio=log_ratio, var=var, solid_angle_sr=om,
                                 solid_angle_ci_sr=ci)


@pytest.mark.parametrize("gap, var, flagged", [
    (0.019, 1e-8, False), (0.021, 1e-8, True), (-0.021, 1e-8, True),   # DISAGREEMENT_MIN 2%
    (0.059, 2e-4, False), (0.061, 2e-4, True),                         # 3 sqrt(2e-4 + 2e-4) = 0.06
])
def test_method_disagreement(gap, var, flagged):
    got = flags.method_disagreement(_est(1.0 + gap, var), _est(1.0, var))
    assert bool(got) == flagged
    assert all(f.name == "method_disagreement" for f in got)


@pytest.mark.parametrize("half, flagged", [(0.024, False), (0.026, True)])
def test_imprecise(half, flagged):
    om = 6.8e-5
    got = flags.imprecise(_est(0, om=om, ci=(om * (1 - half), om * (1 + half))))
    assert [f.name for f in got] == (["imprecise"] if flagged else [])
    assert flags.imprecise(_est(0, om=om, ci=None)) == []


@pytest.mark.parametrize("factor, flagged", [(0.08, True), (0.199, True), (0.201, False),
                                             (1.0, False), (4.99, False), (5.01, True)])
def test_implausible_solid_angle(factor, flagged):
    # PLAUSIBLE_SUN_FACTOR: 0.2x-5x the real sun (0.08x is the Kodak photo of issue 26)
    got = flags.implausible(_est(0, om=factor * SUN_SOLID_ANGLE_SR))
    assert [f.name for f in got] == (["implausible_solid_angle"] if flagged else [])


# ------------------------------------------------------------------ invalid pixels
@pytest.mark.parametrize("n_bad", [0, 5])
def test_invalid_pixels(n_bad):
    rng = np.random.default_rng(3)
    vals = np.full((96, 128), 0.1, np.float32)
    vals[:, 64:] = 0.5
    vals += rng.normal(0, 0.002, vals.shape).astype(np.float32)
    vals[10, 10:10 + n_bad] = np.nan
    image = LinearImage.from_values(vals, invalid=~np.isfinite(vals))  # as load_linear marks them
    m = measure_ratio(image, WindowMask.rectangle(4, 92, 68, 124), WindowMask.rectangle(4, 92, 4, 60))
    assert m.n_shadow == 88 * 56 - n_bad
    assert ("invalid_pixels" in names(m)) == (n_bad > 0)
    assert m.ratio == pytest.approx(5.0, rel=0.01)


# ------------------------------------------------------------------ colour flags
def _uv(xyz):
    x, y, z = xyz
    d = x + 15 * y + 3 * z
    return np.array([4 * x / d, 9 * y / d])


def _xyz_from_uv(u, v):
    d = 6 * u - 16 * v + 12
    x, y = 9 * u / d, 4 * v / d
    return np.array([x / y, 1.0, (1 - x - y) / y])


D55 = (0.33242, 0.34743)  # CIE 15:2004 table T.3


def _colour_image(lit_rgb, ratios=(5.0, 5.0, 5.0)):
    """A noise-free mosaic: lit half at lit_rgb (fraction of range), shadow half at lit / ratio."""
    cam = synth.CameraSpec()
    pattern = synth.CFA_PATTERNS[cam.cfa]
    h, w = 64, 128
    cidx = np.tile(pattern, (h // 2, w // 2))
    colour = np.array([0, 1, 2, 1])[cidx]  # R G B G2 -> R G B
    lit = np.asarray(lit_rgb)[colour]
    shadow = lit / np.asarray(ratios)[colour]
    frac = np.where(np.arange(w)[None, :] >= 64, lit, shadow)
    noise = np.random.default_rng(7).normal(0.0, 3.0, frac.shape)  # a zero-width interval is no test
    counts = np.round(BLACK + frac * RANGE + noise).astype(np.uint16)
    return mosaic_image(counts, cam), WindowMask.rectangle(0, 64, 66, 128), WindowMask.rectangle(0, 64, 0, 62)


@pytest.mark.parametrize("duv, flagged", [(0.0, False), (0.019, False), (0.021, True), (0.06, True)])
def test_coloured_surface_at_duv_002(duv, flagged):
    m_xyz_to_cam = synth.grey_world_matrix(synth.CameraSpec())
    wu, wv = _uv(np.array([D55[0] / D55[1], 1.0, (1 - sum(D55)) / D55[1]]))
    xyz = _xyz_from_uv(wu + duv * 0.6, wv - duv * 0.8)  # a unit direction in u'v'
    rgb = m_xyz_to_cam @ xyz
    rgb = 0.4 * rgb / rgb.max()
    image, lit, shadow = _colour_image(rgb)
    m = measure_ratio(image, lit, shadow)
    assert m.ratio == pytest.approx(5.0, rel=2e-3)
    assert ("coloured_surface" in names(m)) == flagged
    assert "channel_disagreement" not in names(m)


def _channels(image, ratio_r, lit_rgb):
    out = []
    for name, k in (("R", 0), ("G", 1), ("B", 2), ("G2", 1)):
        r = ratio_r if name == "R" else 5.0
        out.append(ChannelRatio(name, r, (r * 0.999, r * 1.001), 1000, 1000,
                                lit_rgb[k] * image.count_step(image.channel_names.index(name)), 1.0))
    return tuple(out)


def test_channel_disagreement_outside_the_daylight_band():
    m_xyz_to_cam = synth.grey_world_matrix(synth.CameraSpec())
    white = m_xyz_to_cam @ np.array([D55[0] / D55[1], 1.0, (1 - sum(D55)) / D55[1]])
    image, lit, _ = _colour_image(0.4 * white / white.max())
    band = image_band(image, "luminance")
    lo, hi = flags.expected_excess_band(band.xyz_to_camera)
    no_sun, ratio = 1.0, 5.0
    excess = ratio - no_sun
    sd = (5.0 * 0.002) / (2 * 1.96) / excess  # the G channels' interval, R's is close to it
    for q, flagged in ((hi[0] + 3.5 * sd + 0.01, True), (hi[0] - 0.01, False),
                       (lo[0] + 0.01, False), (lo[0] - 3.5 * sd - 0.02, True)):
        r = no_sun + q * excess
        got = {f.name for f in flags.colour_flags(image, band, ratio, _channels(image, r, white),
                                                  no_sun)}
        assert ("channel_disagreement" in got) == flagged, q
        assert "coloured_surface" not in got


def test_daylight_scene_coloured_patch_flagged_grey_not():
    pytest.importorskip("colour")
    pytest.importorskip("pvlib")
    got = {}
    for surface in ("grey", "red"):
        spec = synth.SceneSpec(width=128, height=96, spectrum="daylight", surface=surface)
        try:
            scene = synth.render_scene(spec, synth.CameraSpec(lit_level=0.15))
        except Exception as e:  # a surface name this colour-science lacks
            pytest.skip(f"{surface}: {e}")
        cam = synth.CameraSpec(lit_level=0.15)
        image = mosaic_image(scene.counts, cam)
        if scene.xyz_to_camera is not None:
            image = replace_matrix(image, scene.xyz_to_camera, scene.counts)
        got[surface] = names(measure_ratio(image, *scene_masks(scene, image)))
    assert "coloured_surface" not in got["grey"] and "channel_disagreement" not in got["grey"]
    assert "coloured_surface" in got["red"]


def replace_matrix(image, matrix, counts):
    md = replace(image.metadata, xyz_to_camera=tuple(map(tuple, np.asarray(matrix))))
    return LinearImage.from_mosaic(counts, image.cfa_pattern, black_level=BLACK,
                                   white_level=WHITE, metadata=md)


# ------------------------------------------------------------------ generic vs fast path
def test_generic_path_on_a_polygon_with_clipped_pixels():
    spec = synth.SceneSpec(width=256, height=192)
    cam = synth.CameraSpec(clip_fraction=0.05)
    scene = synth.render_scene(spec, cam)
    image = mosaic_image(scene.counts, cam)
    poly = [[140.3, 10.7], [245.5, 20.2], [230.9, 180.4], [150.1, 170.6]]
    wm = to_window_mask(parse_region_list([{"polygon": poly}], "lit"), image.frame_shape)
    assert not wm.is_solid
    st = region_tile_stats(image, wm, 16)
    full = wm.full(scene.counts.shape)
    clipped = scene.counts >= WHITE
    assert st.n_saturated == np.count_nonzero(full & clipped) > 50
    assert st.n_pixels == np.count_nonzero(full & ~clipped)
    use = full & ~clipped
    expected_sum = ((scene.counts[use].astype(float) - BLACK) / RANGE).sum()
    assert st.sums.sum() == pytest.approx(expected_sum, rel=1e-6)
    # fast path on the bounding rectangle vs generic on the same rectangle minus one pixel
    rect = WindowMask.rectangle(40, 120, 150, 230)
    mask = np.ones((80, 80), bool)
    mask[0, 0] = False
    holed = WindowMask(40, 120, 150, 230, mask)
    fast, generic = region_tile_stats(image, rect, 16), region_tile_stats(image, holed, 16)
    c00 = int(scene.counts[40, 150])
    lost_sat = int(c00 >= WHITE)
    assert generic.n_saturated == fast.n_saturated - lost_sat
    assert generic.n_pixels == fast.n_pixels - (1 - lost_sat)
    assert fast.n_saturated == np.count_nonzero(clipped[40:120, 150:230]) > 0
    lost = 0.0 if lost_sat else (c00 - BLACK) / RANGE
    assert generic.sums.sum() == pytest.approx(fast.sums.sum() - lost, rel=1e-6)


# ----------------------------------------------- channel band, in units of sigma
def _band_case(q_r, sd_q):
    """colour_flags on a grey-world mosaic whose R channel's excess ratio is q_r +/- sd_q."""
    from conftest import mosaic_image

    from estimator.colour.bands import band_for_mosaic
    from estimator.measure.flags import colour_flags
    from estimator.measure.ratio import ChannelRatio

    cam = synth.CameraSpec()
    img = mosaic_image(np.full((64, 64), 1000, np.uint16), cam)
    band = band_for_mosaic(img, "luminance")
    r_y, b = 5.0, 1.0
    excess = r_y - b

    def ch(name, q, sd, gain):
        r = b + q * excess
        half = 1.96 * sd * excess
        step = img.count_step(img.channel_names.index(name))
        return ChannelRatio(name, r, (r - half, r + half), 1000, 1000, gain * 0.3 * step, 0.06)

    chans = (ch("R", q_r, sd_q, 0.55), ch("G", 1.0, 0.001, 1.0), ch("B", 1.0, 0.001, 0.75),
             ch("G2", 1.0, 0.001, 1.0))
    return [f.name for f in colour_flags(img, band, r_y, chans, b)]


def test_channel_band_counts_three_sigma():
    from estimator.measure.flags import expected_excess_band
    from estimator.synth.scenes import grey_world_matrix

    lo, _ = expected_excess_band(grey_world_matrix(synth.CameraSpec()))
    sd = 0.05
    assert "channel_disagreement" not in _band_case(lo[0] - 2.9 * sd, sd)  # inside 3 sigma
    assert "channel_disagreement" in _band_case(lo[0] - 3.1 * sd, sd)      # beyond it
    assert "channel_disagreement" not in _band_case(lo[0] + 0.01, 0.0001)   # inside the band


def test_channel_band_margin_around_equal_colours():
    """Sun and sky of one colour (q = 1) lie inside, 1 +/- the margin is the edge."""
    from estimator.measure.flags import CHANNEL_BAND_MARGIN, expected_excess_band
    from estimator.synth.scenes import grey_world_matrix

    lo, hi = expected_excess_band(grey_world_matrix(synth.CameraSpec()))
    assert np.all(lo <= 1 - CHANNEL_BAND_MARGIN + 1e-12) and np.all(hi >= 1 + CHANNEL_BAND_MARGIN - 1e-12)
    assert "channel_disagreement" not in _band_case(1.0 + 0.0001, 0.0)  # rounding of a grey world

"""Gaps in the flags' tests that mutation testing found (docs/mutation.md).

tests/test_thresholds.py pins every threshold; these pin what each flag *tells*: its
machine-readable name and the numbers, units and bounds in its sentence (the prose around
them is free to change). Inputs are plain namespaces with hand-chosen values, so every
expected number is written out by hand.
"""

import math
import types

import numpy as np
import pytest
from conftest import mosaic_image

from estimator.colour.bands import Band, band_for_mosaic
from estimator.measure import flags
from estimator.measure.estimators import METHODS
from estimator.measure.ratio import ChannelRatio
from estimator.synth import scenes as synth

NS = types.SimpleNamespace


def _one(got, name):
    assert [f.name for f in got] == [name]
    return got[0].message


def test_flag_to_dict():
    assert flags.Flag("low_snr", "why").to_dict() == {"name": "low_snr", "message": "why"}


# ------------------------------------------------------------------- measurement flags
@pytest.mark.parametrize("approximate, how", [
    (True, "decoded with the inverse sRGB curve"), (False, "assumed linear on the user's word")])
def test_nonlinear_says_why(approximate, how):
    msg = _one(flags._nonlinear(NS(known_linear=False, approximate=approximate)), "nonlinear")
    assert f"({how}" in msg and "measure the camera RAW" in msg
    assert flags._nonlinear(NS(known_linear=True, approximate=False)) == []


def test_clipped_counts_and_percentages():
    ls, ss = NS(n_saturated=25, n_pixels=975), NS(n_saturated=0, n_pixels=500)
    msg = _one(flags._clipped(ls, ss, 0), "clipped")
    assert "25 of 1000 lit pixels (2.5%) are saturated" in msg and "shadow" not in msg
    ss = NS(n_saturated=3, n_pixels=297)
    msg = _one(flags._clipped(ls, ss, 7), "clipped")
    assert "25 of 1000 lit pixels (2.5%)" in msg and "3 of 300 shadow pixels (1.0%)" in msg
    assert "7 clipped pixels next to the lit region" in msg
    assert msg.index("lit pixels") < msg.index("shadow pixels") < msg.index("7 clipped")
    msg = _one(flags._clipped(NS(n_saturated=0, n_pixels=9), NS(n_saturated=0, n_pixels=9), 4),
               "clipped")
    assert msg.startswith("4 clipped pixels next to the lit region")
    assert flags._clipped(NS(n_saturated=0, n_pixels=9), NS(n_saturated=0, n_pixels=9), 0) == []


def test_invalid_pixels_counts():
    ls = NS(n_invalid=5, n_pixels=90, n_saturated=5)
    ss = NS(n_invalid=2, n_pixels=48, n_saturated=0)
    msg = _one(flags._invalid(ls, ss), "invalid_pixels")
    assert msg.startswith("5 of 100 lit pixels and 2 of 50 shadow pixels hold no usable value")
    msg = _one(flags._invalid(NS(n_invalid=0, n_pixels=9, n_saturated=0), ss), "invalid_pixels")
    assert msg.startswith("2 of 50 shadow pixels hold")
    assert flags._invalid(NS(n_invalid=0, n_pixels=9, n_saturated=0),
                          NS(n_invalid=0, n_pixels=9, n_saturated=0)) == []


def test_few_pixels_message_and_either_region():
    msg = _one(flags._few_pixels(NS(n_pixels=5000, n_tiles=40), NS(n_pixels=399, n_tiles=30)),
               "few_pixels")
    assert "only 5000 lit and 399 shadow pixels in 30 tiles" in msg
    assert flags._few_pixels(NS(n_pixels=400, n_tiles=10), NS(n_pixels=400, n_tiles=10)) == []
    _one(flags._few_pixels(NS(n_pixels=399, n_tiles=40), NS(n_pixels=5000, n_tiles=40)),
         "few_pixels")
    _one(flags._few_pixels(NS(n_pixels=5000, n_tiles=9), NS(n_pixels=5000, n_tiles=40)),
         "few_pixels")


def test_low_snr_message():
    msg = _one(flags._low_snr(8.04), "low_snr")
    assert "ratio is 8.0 (< 10)" in msg


def test_mixed_materials_message():
    msg = _one(flags._mixed_materials(0.0612, 0.0101), "mixed_materials")
    assert "albedo varies 0.061 (lit) vs 0.010 (shadow) in log units" in msg
    assert "--method edge" in msg


def test_ratio_near_one_message():
    msg = _one(flags._ratio_near_one((1.2346, 3.0), 1.5), "ratio_near_one")
    assert "reaches 1.235, at or below the no-sun ratio 1.5" in msg
    assert "lower bound is 0" in msg


def test_measurement_flags_in_a_fixed_order():
    image = NS(known_linear=False, approximate=True)
    ls = NS(n_saturated=1, n_pixels=99, n_invalid=1, n_tiles=5)
    ss = NS(n_saturated=0, n_pixels=100, n_invalid=0, n_tiles=5)
    got = flags.measurement_flags(image, ls, ss, None, (0.9, 2.0), 3.0, 0.2, 0.0, 1.0,
                                  METHODS["mean"], excluded_clipped=2)
    assert [f.name for f in got] == ["nonlinear", "invalid_pixels", "clipped", "few_pixels",
                                     "low_snr", "mixed_materials", "ratio_near_one"]
    assert "2 clipped pixels next to the lit region" in got[2].message


# ------------------------------------------------------------------ illumination flags
def _fit(**kw):
    base = dict(surface="planar", delta_bic=50.4, log_ratio=math.log(5.25), log_ratio_se=0.001,
                edge_residual_lit=0.0, edge_residual_shadow=0.0, edge_residual_se_lit=0.001,
                edge_residual_se_shadow=0.001)
    base.update(kw)
    return NS(**base)


def test_gradient_message_gives_both_ratios():
    got = flags.illumination_flags(_fit(), METHODS["mean"], math.log(5.0))
    msg = _one(got, "illumination_gradient")
    assert "(a planar surface is preferred by BIC, delta 50)" in msg
    assert "the ratio is 5.2500, not 5.0000" in msg and "--method fit" in msg


def test_penumbra_message_in_percent():
    got = flags.illumination_flags(_fit(log_ratio=math.log(5.0), edge_residual_lit=-0.0312,
                                        edge_residual_shadow=0.0071), METHODS["mean"],
                                   math.log(5.0))
    msg = _one(got, "penumbra")
    assert "(lit -3.1%, shadow +0.7% against the rest)" in msg


def test_both_illumination_flags_gradient_first():
    got = flags.illumination_flags(_fit(edge_residual_shadow=0.05), METHODS["median"],
                                   math.log(5.0))
    assert [f.name for f in got] == ["illumination_gradient", "penumbra"]


# --------------------------------------------------------------- the estimate's flags
def _est(log_ratio=0.0, var=0.0, om=6.8e-5, ci=None):
    return NS(log_ratio=log_ratio, var=var, solid_angle_sr=om, solid_angle_ci_sr=ci)


def test_method_disagreement_message():
    msg = _one(flags.method_disagreement(_est(math.log(5.3)), _est(math.log(5.0))),
               "method_disagreement")
    assert "the edge pairs give 5.3000 but the region means 5.0000" in msg


def test_implausible_message():
    msg = _one(flags.implausible(_est(om=2.5e-3)), "implausible_solid_angle")
    assert "the solid angle 0.0025 sr is 37x the real sun's (6.79e-05 sr)" in msg
    assert "outside the 0.2x-5x that the K of real skies allows" in msg
    assert "--luminance-ratio" in msg and "the regions (" in msg


def _solved(om, ratio, k=300_000.0, zenith_deg=0.0, source="assumed"):
    model = NS(incidence_rad=math.radians(zenith_deg), incidence_source=source)
    return NS(solid_angle_sr=om, ratio=ratio, luminance_ratio=k, model=model, sun=None)


def test_implausible_names_what_to_check():
    # 0.08x the real sun with the zenith assumed: K would have to be 0.08 x 300,000, the
    # sun 85.4 deg from the zenith (cos = 0.08), or the shadow is faint
    msg = _one(flags.implausible(_solved(0.08 * 6.79e-5, 1.52)), "implausible_solid_angle")
    assert "0.08x the real sun's" in msg
    assert "a ratio of 1.52 is a faint shadow" in msg and "`sunangle pick`" in msg
    assert "incidence 0.0 deg assumed; the real sun needs 85.4 deg" in msg
    assert "--sun-zenith" in msg
    assert "K (--luminance-ratio 3e+05; the real sun needs 2.4e+04)" in msg
    # 6x with the zenith assumed: a lower sun would only make it larger, so no angle advice
    msg = _one(flags.implausible(_solved(6 * 6.79e-5, 60.0)), "implausible_solid_angle")
    assert "a deep shadow" in msg and "--sky-view-shadow" in msg
    assert "sun angle" not in msg and "the real sun needs 1.8e+06" in msg
    # 6x with a given zenith of 80 deg: a higher sun (cos 0.174 x 6 = 1.04 > 1) cannot do it;
    # at 85 deg (cos 0.0872 x 6 = 0.523) it can: 58.4 deg
    assert "sun angle" not in _one(flags.implausible(_solved(6 * 6.79e-5, 60.0, zenith_deg=80,
                                                              source="the user")), "implausible_solid_angle")
    msg = _one(flags.implausible(_solved(6 * 6.79e-5, 60.0, zenith_deg=85, source="the user")),
               "implausible_solid_angle")
    assert "incidence 85.0 deg given; the real sun needs 58.5 deg" in msg
    assert "--sun-zenith" not in msg


def test_imprecise_message():
    msg = _one(flags.imprecise(_est(om=1e-4, ci=(0.9e-4, 1.1e-4))), "imprecise")
    assert "interval [9e-05, 0.00011] sr spans more than +/-2.5%" in msg


# ------------------------------------------------------------------------ colour flags
@pytest.mark.parametrize("duv, pct", [(0.02, 5), (0.025, 5), (0.035, 6), (0.045, 8), (0.055, 9),
                                      (0.07, 11), (0.09, 14), (0.12, 23), (0.3, 36)])
def test_coloured_surface_error_from_the_table(duv, pct):
    # docs/daylight.md sec. 3: 95th percentiles 5.1, 6.2, 7.8, 8.6, 11, 13.7, 22.7, 36.2 %
    msg = _one(flags._coloured(duv), "coloured_surface")
    assert f"(u'v' {duv:.3f} from white, >= 0.02)" in msg
    assert f"off by up to ~{pct}% in the solid angle" in msg


def test_coloured_surface_below_the_threshold():
    assert flags._coloured(0.0199) == []


@pytest.fixture(scope="module")
def grey_mosaic():
    cam = synth.CameraSpec()
    img = mosaic_image(np.full((64, 64), 1000, np.uint16), cam)
    return img, band_for_mosaic(img, "luminance")


def _ch(img, name, ratio, half, lit_dn):
    step = img.count_step(img.channel_names.index(name))
    return ChannelRatio(name, ratio, (ratio - half, ratio + half), 1000, 1000, lit_dn * step, 0.1)


def _grey_channels(img, r_red=5.0, half=0.005):
    return tuple(_ch(img, n, r_red if n == "R" else 5.0, half, d)
                 for n, d in (("R", 165.0), ("G", 300.0), ("B", 225.0), ("G2", 300.0)))


def test_colour_flags_only_for_luminance(grey_mosaic):
    img, band = grey_mosaic
    chans = _grey_channels(img, r_red=9.0)
    assert flags.colour_flags(img, None, 5.0, chans, 1.0) == []
    assert flags.colour_flags(img, band_for_mosaic(img, "green"), 5.0, chans, 1.0) == []
    got = flags.colour_flags(img, band, 5.0, chans, 1.0)
    msg = _one(got, "channel_disagreement")
    lo, hi = flags.expected_excess_band(band.xyz_to_camera)
    # R: (9 - 1) / (5 - 1) = 2.00 times the excess
    assert f"R 9.000 (excess x2.00, daylight {lo[0]:.2f}-{hi[0]:.2f})" in msg
    assert "G 5.000" not in msg


def test_no_colour_matrix_flag(grey_mosaic):
    img, _ = grey_mosaic
    band = Band("luminance", None, "no matrix", None, True)
    msg = _one(flags.colour_flags(img, band, 5.0, _grey_channels(img), 1.0), "no_colour_matrix")
    assert "10-20% low" in msg and "--band green" in msg
    assert flags.colour_flags(img, Band("luminance", (1.0,), "w", None, False), 5.0,
                              _grey_channels(img, 9.0), 1.0) == []  # no matrix to judge by


def test_channel_check_needs_every_colour_and_a_sun(grey_mosaic):
    img, band = grey_mosaic
    chans = _grey_channels(img, r_red=9.0)
    no_blue = tuple(c for c in chans if c.channel != "B")
    assert flags.colour_flags(img, band, 5.0, no_blue, 1.0) == []
    assert flags._lit_camera_rgb(img, no_blue) is None
    # no excess over the no-sun ratio: nothing to compare channels with
    assert flags._channel_disagreement(band, 1.0, chans, 1.0) == []
    assert flags._channel_disagreement(band, 0.9, chans, 1.0) == []
    dark = tuple(ChannelRatio(c.channel, c.ratio, c.ratio_ci, 1, 1, 0.0, 0.0) for c in chans)
    assert flags.colour_flags(img, band, 5.0, dark, 1.0) == []  # no lit colour to judge by


def test_lit_camera_rgb_in_dn_per_colour(grey_mosaic):
    img, _ = grey_mosaic
    chans = list(_grey_channels(img))
    chans[3] = _ch(img, "G2", 5.0, 0.005, 310.0)  # the greens average: (300 + 310) / 2
    assert flags._lit_camera_rgb(img, chans) == pytest.approx([165.0, 305.0, 225.0])


def test_channel_disagreement_below_the_band_and_by_sigma(grey_mosaic):
    img, band = grey_mosaic
    lo, hi = flags.expected_excess_band(band.xyz_to_camera)
    # B's excess ratio well below its band, interval +/-0.005 (sd 0.0026 in ratio)
    q = lo[2] - 0.1
    chans = list(_grey_channels(img))
    r = 1.0 + q * 4.0
    chans[2] = _ch(img, "B", r, 0.005, 225.0)
    msg = _one(flags.colour_flags(img, band, 5.0, tuple(chans), 1.0), "channel_disagreement")
    assert f"B {r:.3f} (excess x{q:.2f}, daylight {lo[2]:.2f}-{hi[2]:.2f})" in msg
    # the same offset with an interval of +/-1.96 * 4 * 0.04 in ratio: sd 0.04 in q, 2.5 sd
    chans[2] = _ch(img, "B", r, 1.96 * 4 * 0.04, 225.0)
    assert flags.colour_flags(img, band, 5.0, tuple(chans), 1.0) == []


def test_channel_names_outside_rgb_are_not_judged(grey_mosaic):
    img, band = grey_mosaic
    chans = _grey_channels(img)
    odd = ChannelRatio("Y", 50.0, (49.9, 50.1), 1, 1, 1.0, 0.1)
    assert flags._channel_disagreement(band, 5.0, chans + (odd,), 1.0) == []


def test_expected_band_contains_one_with_the_margin():
    m = synth.grey_world_matrix(synth.CameraSpec())
    lo, hi = flags.expected_excess_band(m)
    assert lo.shape == hi.shape == (3,)
    assert np.all(hi - lo >= 2 * flags.CHANNEL_BAND_MARGIN - 1e-12)
    assert np.all(lo < 1.0) and np.all(hi > 1.0)


# -------------------------------------------------- thresholds are strict ("above which")
def test_thresholds_exactly_at_their_values_do_not_flag():
    assert flags._mixed_materials(flags.MIXED_TEXTURE, 0.0) == []       # big must exceed 0.04
    assert flags._mixed_materials(0.5, 0.25) == []                      # gap = half of big
    _one(flags._mixed_materials(0.5, 0.2499), "mixed_materials")
    # |gap| = 1.5 = 3 * sqrt(0.125 + 0.125)
    assert flags.method_disagreement(_est(2.5, 0.125), _est(1.0, 0.125)) == []
    _one(flags.method_disagreement(_est(2.5001, 0.125), _est(1.0, 0.125)), "method_disagreement")
    om = 8.0
    half = flags.IMPRECISE * om
    assert flags.imprecise(_est(om=om, ci=(0.0, 2 * half))) == []     # half-width = 2.5%
    _one(flags.imprecise(_est(om=om, ci=(0.0, 2 * half * 1.0001))), "imprecise")


def test_channel_band_edges_are_inside(grey_mosaic):
    """No sun-free light (no-sun ratio 0) and a zero-width interval: q is the ratio itself,
    so a channel exactly at its band's edge can be placed there."""
    img, band = grey_mosaic
    lo, hi = flags.expected_excess_band(band.xyz_to_camera)
    for q in (lo[0], hi[0]):
        chans = list(_grey_channels(img))
        chans = [ChannelRatio(c.channel, 1.0, (1.0, 1.0), 1, 1, c.lit_mean, 0.1) for c in chans]
        chans[0] = ChannelRatio("R", float(q), (float(q), float(q)), 1, 1, chans[0].lit_mean, 0.1)
        assert flags._channel_disagreement(band, 1.0, chans, 0.0) == [], q
    # at the top of the band with a wide interval (sd 0.01 in q): inside by far
    chans = list(_grey_channels(img))
    r = 1.0 + hi[0] * 4.0
    chans[0] = _ch(img, "R", r, 1.96 * 4 * 0.01, 165.0)
    assert flags._channel_disagreement(band, 5.0, tuple(chans), 1.0) == []


def test_channel_check_with_a_small_excess(grey_mosaic):
    # ratio 1.5 over a no-sun ratio of 1: excess 0.5, R at twice that excess
    img, band = grey_mosaic
    chans = [ChannelRatio(n, 2.0 if n == "R" else 1.5, (r - 0.001, r + 0.001), 1, 1, d, 0.1)
             for n, r, d in (("R", 2.0, 0.1), ("G", 1.5, 0.2), ("B", 1.5, 0.15), ("G2", 1.5, 0.2))]
    msg = _one(flags._channel_disagreement(band, 1.5, chans, 1.0), "channel_disagreement")
    assert "R 2.000 (excess x2.00" in msg


def test_a_channel_outside_rgb_does_not_stop_the_check(grey_mosaic):
    img, band = grey_mosaic
    odd = ChannelRatio("Y", 50.0, (49.9, 50.1), 1, 1, 1.0, 0.1)
    chans = (odd,) + _grey_channels(img, r_red=9.0)
    msg = _one(flags._channel_disagreement(band, 5.0, chans, 1.0), "channel_disagreement")
    assert "R 9.000" in msg and "Y 50" not in msg


@pytest.mark.parametrize("n_sd, flagged", [(2.9, False), (3.1, True)])
def test_channel_band_counts_three_sigma_above_too(grey_mosaic, n_sd, flagged):
    img, band = grey_mosaic
    lo, hi = flags.expected_excess_band(band.xyz_to_camera)
    sd = 0.05  # in q; excess 4, so 0.2 in ratio
    r = 1.0 + (hi[0] + n_sd * sd) * 4.0
    chans = list(_grey_channels(img))
    chans[0] = _ch(img, "R", r, 1.96 * sd * 4.0, 165.0)
    got = flags._channel_disagreement(band, 5.0, tuple(chans), 1.0)
    assert [f.name for f in got] == (["channel_disagreement"] if flagged else [])


def test_clipped_percentage_of_a_half_clipped_region():
    msg = _one(flags._clipped(NS(n_saturated=500, n_pixels=500), NS(n_saturated=0, n_pixels=9), 0),
               "clipped")
    assert "500 of 1000 lit pixels (50.0%) are saturated" in msg


def test_penumbra_percentages_of_large_deviations():
    got = flags.illumination_flags(_fit(log_ratio=math.log(5.0), edge_residual_lit=-0.25,
                                        edge_residual_shadow=0.5), METHODS["mean"], math.log(5.0))
    assert "(lit -25.0%, shadow +50.0% against the rest)" in _one(got, "penumbra")


@pytest.mark.parametrize("duv, pct", [(0.03, 6), (0.10, 23), (0.15, 36)])
def test_coloured_surface_error_at_the_table_bounds(duv, pct):
    # each row holds up to, not including, its bound
    assert f"~{pct}% in the solid angle" in _one(flags._coloured(duv), "coloured_surface")


def test_illumination_thresholds_exactly_at_their_values():
    # delta BIC exactly 10: not "very strong"
    assert flags.illumination_flags(_fit(delta_bic=10.0), METHODS["mean"], math.log(5.0)) == []
    # shift exactly 3 standard errors (0.75 = 3 * 0.25): not beyond them
    fit = _fit(log_ratio=1.75, log_ratio_se=0.25)
    assert flags.illumination_flags(fit, METHODS["mean"], 1.0) == []
    # edge residuals exactly 3 standard errors
    fit = _fit(log_ratio=1.0, edge_residual_lit=-0.75, edge_residual_se_lit=0.25,
               edge_residual_shadow=0.75, edge_residual_se_shadow=0.25)
    assert flags.illumination_flags(fit, METHODS["mean"], 1.0) == []


# ------------------------------------------------------- demosaiced images: the preview
def _preview_image(rgb):
    from estimator.io.image import LinearImage
    preview = np.broadcast_to(np.asarray(rgb, np.float32), (8, 8, 3)).copy()
    return LinearImage.from_values(np.full((64, 64), 0.3, np.float32), rgb_preview=preview,
                                   preview_block=8)


def test_colour_flags_of_demosaiced_data_read_the_preview():
    from estimator.measure.tiles import WindowMask
    m = synth.grey_world_matrix(synth.CameraSpec())
    band = Band("luminance", (1.0,), "test", np.asarray(m), False)
    lit = WindowMask.rectangle(0, 64, 0, 64)
    white = m @ np.array([0.9505, 1.0, 1.089])  # D65, near the D55 reference
    grey = _preview_image(0.4 * white / white.max())
    assert flags.colour_flags(grey, band, 5.0, (), 1.0, lit=lit) == []
    red = _preview_image([0.5, 0.1, 0.05])
    _one(flags.colour_flags(red, band, 5.0, (), 1.0, lit=lit), "coloured_surface")
    # no lit region, or a preview colour at zero: nothing to judge by
    assert flags.colour_flags(red, band, 5.0, (), 1.0) == []
    assert flags.colour_flags(_preview_image([0.5, 0.1, 0.0]), band, 5.0, (), 1.0, lit=lit) == []

"""Every CLI option's unit conversion and effect, in-process (issue 19).

Expected values come from independent derivations: the incidence from unit vectors
(not the code's spherical-cosine formula), the solid angle from the irradiance model
E_lit / E_shadow = (K Omega cos i / pi + V_lit) / V_shadow solved by hand, the noise
from the camera model var = S/g + r^2 + 1/12, the sun zenith at solar noon from the
solstice declination.
"""

import io
import json
import math

import numpy as np
import pytest

from estimator.cli.command import main

K_TEXTBOOK = 300000.0


def run(argv):
    out = io.StringIO()
    rc = main([str(a) for a in argv], out=out)
    return rc, out.getvalue()


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    d = tmp_path_factory.mktemp("cli_units")
    rc, text = run(["synth", "-o", d / "s.dng", "--size", "256x192", "--noise", "low"])
    assert rc == 0, text
    return d / "s.dng", d / "s.json"


def measure(scene, *extra):
    dng, side = scene
    rc, text = run(["measure", dng, "--regions", side, "--json", *extra])
    assert rc == 0, text
    return json.loads(text)


def unit(zenith_deg, azimuth_deg):
    """Unit vector (east, north, up) of a direction at zenith angle and compass azimuth."""
    z, a = math.radians(zenith_deg), math.radians(azimuth_deg)
    return np.array([math.sin(z) * math.sin(a), math.sin(z) * math.cos(a), math.cos(z)])


def omega_by_hand(r, cos_i, k=K_TEXTBOOK, v_lit=1.0, v_shadow=1.0):
    return math.pi * (r * v_shadow - v_lit) / (k * cos_i)


def test_sun_zenith_and_elevation_are_degrees(scene):
    flat = measure(scene)
    a = measure(scene, "--sun-zenith", 60)
    b = measure(scene, "--sun-elevation", 30)
    for d in (a, b):
        assert d["sun_incidence_deg"] == pytest.approx(60.0, abs=1e-9)
        # cos 60 = 1/2: the same ratio asks for twice the solid angle
        assert d["solid_angle_sr"] == pytest.approx(2 * flat["solid_angle_sr"], rel=1e-6)
        assert d["solid_angle_sr"] == pytest.approx(omega_by_hand(d["ratio"], 0.5), rel=2e-3)


@pytest.mark.parametrize("zen, az, tilt, saz", [
    (30, 100, 20, 150), (40, 200, 35, 170), (10, -90, 45, 90 - 360), (55, 250, 15, -110),
])
def test_tilted_surface_incidence_from_vectors(scene, zen, az, tilt, saz):
    d = measure(scene, "--sun-zenith", zen, "--sun-azimuth", az, "--surface-tilt", tilt,
                "--surface-azimuth", saz)
    cos_i = float(unit(zen, az) @ unit(tilt, saz))
    assert d["sun_incidence_deg"] == pytest.approx(math.degrees(math.acos(cos_i)), abs=1e-6)
    assert d["solid_angle_sr"] == pytest.approx(omega_by_hand(d["ratio"], cos_i), rel=2e-3)


def test_sky_view_factors_enter_the_solver(scene):
    base = measure(scene)
    d = measure(scene, "--sky-view-lit", 0.9, "--sky-view-shadow", 0.6)
    assert (d["sky_view_lit"], d["sky_view_shadow"]) == (0.9, 0.6)
    r = d["ratio"]
    assert r == pytest.approx(base["ratio"], rel=1e-12)  # the views do not change the ratio
    assert d["solid_angle_sr"] == pytest.approx(omega_by_hand(r, 1.0, v_lit=0.9, v_shadow=0.6),
                                                rel=2e-3)
    # swapped views would give pi (0.9 r - 0.6) / K: far from it
    assert abs(d["solid_angle_sr"] / omega_by_hand(r, 1.0, v_lit=0.6, v_shadow=0.9) - 1) > 0.2


def test_luminance_ratio_and_its_interval(scene):
    base = measure(scene)
    d = measure(scene, "-K", 150000)
    assert d["luminance_ratio"] == 150000.0
    assert d["solid_angle_sr"] == pytest.approx(2 * base["solid_angle_sr"], rel=1e-6)
    w = measure(scene, "--luminance-ratio-ci", 200000, 450000)
    assert w["luminance_ratio_ci"] == [200000.0, 450000.0]
    lo, hi = w["solid_angle_ci_sr"]
    blo, bhi = base["solid_angle_ci_sr"]
    assert lo < blo and hi > bhi  # K's uncertainty widens the interval
    r_lo, r_hi = base["ratio_ci"]
    assert lo >= 0.99 * omega_by_hand(r_lo, 1.0, k=450000)
    assert hi <= 1.01 * omega_by_hand(r_hi, 1.0, k=200000)


def test_band_selects_the_channel(scene):
    truth = measure(scene)["truth"]
    for band, key in (("green", "channel_ratio_G"), ("red", "channel_ratio_R"),
                      ("blue", "channel_ratio_B"), ("luminance", "camera_luminance_ratio")):
        d = measure(scene, "--band", band)
        assert d["band"] == band
        assert d["ratio"] == pytest.approx(truth[key], rel=0.01), band
    # the channels differ enough for a wrong choice to fail
    assert truth["channel_ratio_R"] / truth["channel_ratio_B"] > 1.3


@pytest.mark.parametrize("mode", ["mosaic", "rgb", "half"])
def test_mode_decodes_and_keeps_the_luminance_ratio(scene, mode):
    d = measure(scene, "--mode", mode)
    assert d["mode"] == mode
    assert d["ratio"] == pytest.approx(d["truth"]["camera_luminance_ratio"], rel=0.01)


@pytest.mark.parametrize("preset, gain, read", [("low", 4.0, 1.0), ("medium", 1.0, 3.0),
                                                ("high", 0.25, 8.0), ("none", None, 0.0)])
def test_synth_noise_preset_sets_the_gain(tmp_path, preset, gain, read):
    rawpy = pytest.importorskip("rawpy")
    rc, text = run(["synth", "-o", tmp_path / "n.dng", "--size", "256x192", "--noise", preset,
                    "--spectrum", "grey"])
    assert rc == 0, text
    side = json.loads((tmp_path / "n.json").read_text())
    assert side["camera"]["gain_e_per_dn"] == gain and side["camera"]["read_noise_dn"] == read
    x0, y0, x1, y1 = side["regions"]["shadow"][0]["rect"]
    with rawpy.imread(str(tmp_path / "n.dng")) as raw:
        counts = raw.raw_image_visible.astype(float)
    green = counts[y0:y1, x0:x1][(y0 % 2)::2, ((x0 + 1) % 2)::2]  # RGGB: G at (even, odd)
    s = green.mean() - side["camera"]["black_level"]
    v = green.var()
    if gain is None:
        assert v < 0.25
    else:
        expected = s / gain + read * read + 1.0 / 12.0
        assert v == pytest.approx(expected, rel=0.08), (s, v, expected)


def test_s_w_coordinates_and_negative_offset_through_a_dng(tmp_path):
    pytest.importorskip("exiv2")
    pytest.importorskip("pvlib")
    from estimator.io import exif
    rc, text = run(["synth", "-o", tmp_path / "g.dng", "--size", "256x192", "--noise", "low"])
    assert rc == 0, text
    # Santiago de Chile on the June solstice; local solar noon at 12:44:40 (UTC-4):
    # 12:00 + (70.67 - 60) deg * 4 min/deg + 1.7 min (equation of time)
    lat, lon = -33.45, -70.67
    exif.write_metadata(tmp_path / "g.dng", dict(capture_time="2026-06-21T12:44:40",
                                                 utc_offset="-04:00", gps_latitude_deg=lat,
                                                 gps_longitude_deg=lon, gps_altitude_m=520.0))
    rc, text = run(["measure", tmp_path / "g.dng", "--regions", tmp_path / "g.json", "--json"])
    assert rc == 0, text
    d = json.loads(text)
    md = d["metadata"]
    assert md["gps_latitude_deg"] == pytest.approx(lat, abs=1e-4)
    assert md["gps_longitude_deg"] == pytest.approx(lon, abs=1e-4)
    assert md["utc_offset"] in ("-04:00", "-4:00", -4.0, -240)
    # noon zenith = latitude + declination (23.44 deg at the solstice): 56.89 deg;
    # a flipped latitude gives 10 deg, a flipped offset a sun 8 hours off
    assert d["sun_incidence_deg"] == pytest.approx(33.45 + 23.44, abs=0.3)

"""Sky fractions F and view factors V by quadrature against occluder geometry (issue 25)."""

import math

import numpy as np
import pytest

from estimator.errors import InputValueError
from estimator.scene.occluders import direction_grid, sky_fraction
from estimator.scene.skyview import sky_view_boxes, sky_view_canyon, sky_view_wall

Z30, Z40 = math.radians(30), math.radians(40)


def _corner_factor(a, b, c):
    """Configuration factor from a point to an a x b rectangle parallel to it at distance c,
    the point under a corner (Howell's catalogue, B-3)."""
    A, B = a / c, b / c
    return (A / math.sqrt(1 + A * A) * math.atan(B / math.sqrt(1 + A * A))
            + B / math.sqrt(1 + B * B) * math.atan(A / math.sqrt(1 + B * B))) / (2 * math.pi)


def test_weights_are_the_projected_hemisphere():
    _, a, dx, dy, dz, w = direction_grid()
    assert w.sum() * a.size == pytest.approx(1.0)
    np.testing.assert_allclose(dx**2 + dy**2 + dz**2, 1.0)
    # the cos-weighted mean of cos Z over the hemisphere is 2/3
    assert float((w * dz).sum()) * a.size == pytest.approx(2 / 3, rel=1e-4)


@pytest.mark.parametrize("sky", [1, 12, 15])
def test_blocked_cells_only_equals_the_whole_grid_sum(sky):
    """F from the blocked cells and a coarse total equals the full fine-grid ratio."""
    from estimator.scene.occluders import blocked_mask
    from estimator.scene.sky import relative_luminance
    zs, az = math.radians(35), 1.0
    spec = {"wall": {"height": 1.0, "distance": 0.7}}
    z, a, dx, dy, dz, w = direction_grid()
    seen = ~blocked_mask(spec, "shadow", (dx, dy, dz), zs, az)
    lum = w * relative_luminance(sky, z, a, zs, az)
    want = float(lum[seen].sum() / lum.sum())
    assert sky_fraction(spec, "shadow", sky, zs, az).fraction == pytest.approx(want, abs=1e-4)


@pytest.mark.parametrize("w, l, h", [(0.3, 0.3, 1.0), (1.0, 1.0, 1.0), (0.4, 1.2, 0.8)])
def test_plate_over_the_patch_hides_the_rectangles_view_factor(w, l, h):
    want = 4 * _corner_factor(w / 2, l / 2, h)
    got = sky_fraction({"plate": {"width": w, "length": l, "height": h}}, "shadow")
    assert 1 - got.view_factor == pytest.approx(want, rel=4e-3)
    assert got.fraction == got.view_factor  # uniform sky: F = V, the same sum


def test_off_centre_plate_by_superposition():
    # a 0.4 x 0.4 plate with one corner above the patch: one corner factor
    spec = {"plate": {"width": 0.4, "length": 0.4, "height": 1.0, "x": 0.2, "y": 0.2}}
    assert 1 - sky_fraction(spec, "lit").view_factor == pytest.approx(_corner_factor(0.4, 0.4, 1), rel=5e-3)


@pytest.mark.parametrize("h, d", [(1.0, 0.5), (2.0, 1.0), (1.0, 3.0)])
def test_wall_matches_the_2d_configuration_factor(h, d):
    got = sky_fraction({"wall": {"height": h, "distance": d}}, "shadow", "uniform", Z40)
    assert got.view_factor == pytest.approx(sky_view_wall(h, d), abs=5e-4)


def test_canyon_and_boxes_match_skyview():
    got = sky_fraction({"canyon": {"height1": 1, "distance1": 0.5, "height2": 2, "distance2": 1.5}},
                       "shadow")
    assert got.view_factor == pytest.approx(sky_view_canyon(1, 0.5, 2, 1.5), abs=5e-4)
    boxes = [[0.5, 1.5, -0.4, 0.4, 1.0], [-2, -1, 1, 3, 0.5]]
    got = sky_fraction({"boxes": boxes}, "shadow")
    assert got.view_factor == pytest.approx(sky_view_boxes(boxes, 512, 1024), abs=2e-3)


def test_tall_pole_hides_its_azimuth_wedge():
    # an infinitely tall cylinder of radius r at distance d hides asin(r/d)/pi of V
    got = sky_fraction({"pole": {"diameter": 0.2, "height": 1e5, "distance": 1.0}}, "shadow")
    assert 1 - got.view_factor == pytest.approx(math.asin(0.1) / math.pi, rel=0.03)
    short = sky_fraction({"pole": {"diameter": 0.2, "height": 0.5, "distance": 1.0}}, "shadow")
    assert short.view_factor > got.view_factor


# --- the issue's numbers (numerical quadrature, CIE type 12)
def test_issue_plate_numbers():
    plate = {"plate": {"width": 0.3, "length": 0.3, "height": 1.0}}
    assert 0.027 <= 1 - sky_fraction(plate, "shadow", "uniform", 0.0).fraction <= 0.028
    assert 1 - sky_fraction(plate, "shadow", 12, 0.0).fraction == pytest.approx(0.068, abs=1e-3)
    assert 1 - sky_fraction(plate, "shadow", 12, Z30).fraction == pytest.approx(0.048, abs=1e-3)
    assert 1 - sky_fraction(plate, "shadow", "uniform", Z30).fraction == pytest.approx(0.016, abs=1e-3)
    big = {"plate": {"width": 1.0, "length": 1.0, "height": 1.0}}
    assert 1 - sky_fraction(big, "shadow", 12, 0.0).fraction == pytest.approx(0.37, abs=0.005)
    assert 1 - sky_fraction(big, "shadow", "uniform", 0.0).fraction == pytest.approx(0.24, abs=0.005)


def test_issue_wall_numbers():
    wall = {"wall": {"height": 1.0, "distance": 0.5}}
    u = sky_fraction(wall, "shadow", "uniform", Z40)
    c = sky_fraction(wall, "shadow", 12, Z40)
    assert u.view_factor == pytest.approx(0.72, abs=0.005)
    assert c.fraction == pytest.approx(0.50, abs=0.005)
    assert u.sun_hidden and c.sun_hidden


def test_default_placement_shades_the_shadow_patch_not_the_lit_one():
    wall = {"wall": {"height": 1.0, "distance": 0.5}}
    assert sky_fraction(wall, "shadow", 12, Z40).sun_hidden
    lit = sky_fraction(wall, "lit", 12, Z40)
    assert not lit.sun_hidden
    # the wall away from the sun hides the dim sky: F above V
    assert lit.fraction > lit.view_factor


def test_rotating_sun_and_geometry_together_changes_nothing():
    spec = {"boxes": [[0.3, 1.0, -0.2, 0.5, 1.0]]}
    a = sky_fraction(spec, "shadow", 12, Z30, math.radians(90)).fraction
    rot = {"boxes": [[-0.5, 0.2, 0.3, 1.0, 1.0]]}  # the same box turned by 90 deg (x, y) -> (-y, x)
    b = sky_fraction(rot, "shadow", 12, Z30, math.radians(0)).fraction
    assert a == pytest.approx(b, abs=1e-3)
    wall = sky_fraction({"wall": {"height": 1, "distance": 1, "azimuth": 200}}, "shadow", 12, Z30,
                        math.radians(200))
    assert wall.fraction == pytest.approx(
        sky_fraction({"wall": {"height": 1, "distance": 1}}, "shadow", 12, Z30).fraction, abs=1e-3)


def test_clear_sky_fraction_below_view_factor_when_the_sun_side_is_hidden():
    for sky in (11, 12, 13):
        f = sky_fraction({"plate": {"width": 0.5, "length": 0.5, "height": 1.0}}, "shadow", sky, Z30)
        assert f.fraction < f.view_factor


def test_lit_plate_needs_a_position():
    with pytest.raises(InputValueError, match="lit patch needs its position"):
        sky_fraction({"plate": {"width": 0.3, "length": 0.3, "height": 1.0}}, "lit")
    with pytest.raises(InputValueError, match="both x and y"):
        sky_fraction({"plate": {"width": 0.3, "length": 0.3, "height": 1.0, "x": 1}}, "shadow")


@pytest.mark.parametrize("x, y, az", [(0.0, 0.0, 0.0), (0.7, -0.2, 0.5), (-3.0, 2.0, 2.0)])
def test_plate_rows_shortcut_equals_every_direction(x, y, az):
    from estimator.scene.occluders import plate_blocked
    _, _, dx, dy, dz, _ = direction_grid(64, 128)
    fast = plate_blocked(dx, dy, dz, 0.4, 0.9, 1.2, x, y, az)
    full = plate_blocked(dx.ravel(), dy.ravel(), np.broadcast_to(dz, dx.shape).ravel(), 0.4, 0.9,
                         1.2, x, y, az)
    assert fast.any()
    np.testing.assert_array_equal(fast.ravel(), full)


def test_extent_gives_the_area_mean():
    spec = {"plate": {"width": 1.0, "length": 1.0, "height": 1.0}}
    got = sky_fraction(spec, "shadow", 12, 0.0, extent=(0.6, 0.4))
    mid = (np.arange(12) + 0.5) / 12 - 0.5  # cell midpoints across the extent
    pts = [(0.6 * ox, 0.4 * oy) for ox in mid for oy in mid]
    # the same fraction at each point: the plate moved the other way, over the point
    brute = np.mean([sky_fraction({"plate": {"width": 1.0, "length": 1.0, "height": 1.0,
                                             "x": -ox, "y": -oy}}, "lit", 12, 0.0,
                                  grid=(128, 256)).fraction for ox, oy in pts])
    centre = sky_fraction(spec, "shadow", 12, 0.0).fraction
    assert got.fraction == pytest.approx(brute, abs=1e-3)
    assert got.fraction - centre > 5e-3  # the area mean sees more sky than the centre

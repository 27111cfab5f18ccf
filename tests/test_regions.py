"""Region specs, rasterising, validation, and automatic lit/shadow finding."""

import json

import numpy as np
import pytest

from estimator.errors import RegionError, SegmentationError
from estimator.io.decode import load_linear
from estimator.io.image import LinearImage
from estimator.measure.regions import (
    Polygon,
    Rect,
    check_disjoint,
    find_regions,
    load_regions_file,
    parse_rect,
    parse_region_list,
    rasterize,
    to_window_mask,
)
from estimator.synth import scenes as synth


def test_parse_rect():
    assert parse_rect("1,2,30,40") == Rect(1, 2, 30, 40)
    assert parse_rect(" 1, 2, 30 ,40") == Rect(1, 2, 30, 40)
    for bad in ("1,2,3", "a,b,c,d", "1,2,3,4,5"):
        with pytest.raises(RegionError, match="four integers"):
            parse_rect(bad)
    with pytest.raises(RegionError, match="empty"):
        parse_rect("10,10,5,20")


def test_rect_is_half_open():
    m = rasterize([Rect(2, 1, 5, 3)], (6, 8))
    assert m.sum() == 3 * 2
    assert m[1, 2] and m[2, 4] and not m[3, 2] and not m[1, 5]


def test_polygon_uses_pixel_centres():
    # a square from (2,2) to (6,6) holds the pixels with centres 2.5..5.5: 4x4
    m = rasterize([Polygon(((2, 2), (6, 2), (6, 6), (2, 6)))], (10, 10))
    assert m.sum() == 16 and m[2:6, 2:6].all()
    # a triangle: pixel (0,0) centre (0.5,0.5) is inside x+y<=4, pixel (3,3) is not
    t = rasterize([Polygon(((0, 0), (4, 0), (0, 4)))], (8, 8))
    assert t[0, 0] and not t[3, 3]


def test_union_of_regions():
    m = rasterize([Rect(0, 0, 2, 2), Rect(5, 5, 7, 7)], (8, 8))
    assert m.sum() == 8


def test_outside_frame():
    with pytest.raises(RegionError, match="outside the image frame"):
        to_window_mask([Rect(0, 0, 20, 5)], (10, 10))
    with pytest.raises(RegionError, match="outside"):
        to_window_mask([Rect(-1, 0, 5, 5)], (10, 10))


def test_half_scale_window():
    wm = to_window_mask([Rect(3, 3, 11, 9)], (20, 20), scale=2)
    # data pixels fully inside: frame columns 4..9 -> data 2..4, rows 4..7 -> data 2..3
    full = wm.full((10, 10))
    assert full.sum() == 3 * 2 and full[2:4, 2:5].all()


def test_region_too_small_for_half_size():
    with pytest.raises(RegionError, match="half size"):
        to_window_mask([Rect(3, 3, 4, 4)], (20, 20), scale=2)


def test_overlap_detected():
    a = to_window_mask([Rect(0, 0, 10, 10)], (20, 20))
    b = to_window_mask([Rect(5, 5, 15, 15)], (20, 20))
    with pytest.raises(RegionError, match="overlap in 25 pixels"):
        check_disjoint(a, b)
    check_disjoint(a, to_window_mask([Rect(10, 0, 20, 10)], (20, 20)))


def test_region_list_errors(tmp_path):
    with pytest.raises(RegionError, match="non-empty list"):
        parse_region_list([], "lit")
    with pytest.raises(RegionError, match="unknown kind"):
        parse_region_list([{"circle": [1, 2, 3]}], "lit")
    with pytest.raises(RegionError, match="3 finite"):
        parse_region_list([{"polygon": [[0, 0], [1, 1]]}], "lit")


def test_mask_region(tmp_path):
    mask = np.zeros((12, 16, 1), np.uint8)
    mask[2:5, 3:9] = 255
    synth.write_oiio(str(tmp_path / "m.png"), mask, "uint8")
    (tmp_path / "r.json").write_text(json.dumps({"lit": [{"mask": "m.png"}],
                                                 "shadow": [{"rect": [10, 6, 16, 12]}]}))
    lit, shadow, _ = load_regions_file(tmp_path / "r.json")
    assert rasterize(lit, (12, 16)).sum() == 18
    with pytest.raises(RegionError, match="mask"):
        to_window_mask(lit, (10, 10))


def test_regions_file_errors(tmp_path):
    with pytest.raises(RegionError, match="not found"):
        load_regions_file(tmp_path / "none.json")
    (tmp_path / "bad.json").write_text("{not json")
    with pytest.raises(RegionError, match="not a readable JSON"):
        load_regions_file(tmp_path / "bad.json")
    (tmp_path / "x.json").write_text(json.dumps({"lit": []}))
    with pytest.raises(RegionError, match='"lit"'):
        load_regions_file(tmp_path / "x.json")


def test_sidecar_accepted_as_regions(write_scene):
    scene, _, side = write_scene()
    lit, shadow, doc = load_regions_file(side)
    assert doc["truth"]["ratio"] == pytest.approx(5.0)
    assert rasterize(lit, (192, 256)).sum() > 1000


# ------------------------------------------------------------------ auto
@pytest.mark.parametrize("texture,contrast,scale", [("uniform", 0.0, 6), ("noise", 0.2, 6),
                                                    ("tiles", 0.35, 40)])
def test_auto_finds_the_shadow(tmp_path, texture, contrast, scale):
    spec = synth.SceneSpec(width=480, height=320, texture=texture, texture_contrast=contrast,
                           texture_scale_px=scale, seed=5)
    scene = synth.render_scene(spec, synth.CameraSpec())
    p, _ = synth.write_scene(scene, tmp_path / "a.dng")
    found = find_regions(load_linear(p))
    lit, shadow = found.lit.full((320, 480)), found.shadow.full((320, 480))
    assert lit.sum() > 0.2 * lit.size and shadow.sum() > 0.2 * shadow.size
    # every pixel chosen is in full sun or full shadow: the penumbra band is left out
    assert (scene.sun_fraction[lit] == 1).all()
    assert (scene.sun_fraction[shadow] == 0).all()
    assert found.separation > 3.5
    assert set(np.unique(found.labels)) >= {1, 2, 3}


def test_auto_refuses_uniform_image():
    with pytest.raises(SegmentationError, match="uniform|no clear"):
        find_regions(LinearImage.from_values(np.full((200, 200), 0.3)))


def test_auto_refuses_pure_noise(rng):
    with pytest.raises(SegmentationError, match="no clear lit/shadow structure"):
        find_regions(LinearImage.from_values(rng.normal(0.3, 0.03, (300, 300))))


def test_auto_refuses_smooth_gradient():
    x = np.linspace(0.1, 0.5, 300)
    with pytest.raises(SegmentationError):
        find_regions(LinearImage.from_values(np.tile(x, (300, 1))))


def test_auto_refuses_tiny_image():
    with pytest.raises(SegmentationError, match="too small"):
        find_regions(LinearImage.from_values(np.ones((6, 6))))


def test_auto_marks_clipped_blocks(tmp_path):
    spec = synth.SceneSpec(width=400, height=300, texture="noise", texture_contrast=0.3, seed=2)
    scene = synth.render_scene(spec, synth.CameraSpec(clip_fraction=0.1))
    p, _ = synth.write_scene(scene, tmp_path / "c.dng")
    found = find_regions(load_linear(p))
    assert found.n_clipped_blocks > 0 and (found.labels == 4).any()
    assert not (load_linear(p).saturated & found.lit.full((300, 400))).any()


# ------------------------------------------------------------ strict parsing
from estimator.measure.regions import parse_regions_document  # noqa: E402

RECT = {"rect": [10, 10, 20, 20]}
OK = {"lit": [RECT], "shadow": [{"rect": [30, 10, 40, 20]}]}


def _doc(**kw):
    return json.dumps({**OK, **kw})


@pytest.mark.parametrize("text,needle", [
    ('{"lit": [{"rect": [NaN, 0, 1, 1]}], "shadow": []}', "NaN"),
    ('{"lit": [{"rect": [Infinity, 0, 1, 1]}], "shadow": []}', "Infinity"),
    ('{"lit": [{"rect": [-Infinity, 0, 1, 1]}], "shadow": []}', "-Infinity"),
    ('{"lit": [{"rect": [1e400, 0, 1, 1]}], "shadow": []}', "beyond the float range"),
    ('{"lit": [[406], [1]], "shadow": [[2]]}', "expected one of"),
    ('{"lit": [{"rect": [406.7, 24, 776, 576]}], "shadow": [{"rect": [1, 1, 5, 5]}]}',
     "whole pixel"),
    ('{"lit": [{"rect": ["406", 24, 776, 576]}], "shadow": [{"rect": [1, 1, 5, 5]}]}',
     "must be an integer"),
    ('{"lit": [{"rect": [true, 24, 776, 576]}], "shadow": [{"rect": [1, 1, 5, 5]}]}',
     "must be an integer"),
    ('{"lit": [{"rect": [1, 2, 3]}], "shadow": [{"rect": [1, 1, 5, 5]}]}', "x0, y0, x1, y1"),
    ('{"lit": [{"rect": [99999999999, 2, 3, 4]}], "shadow": [{"rect": [1, 1, 5, 5]}]}',
     "out of range"),
    ('{"lit": [{"rect": [1' + "0" * 5000 + ', 2, 3, 4]}], "shadow": []}', "not a readable JSON"),
    (_doc(geometry="shadow"), "geometry must be an object"),
    (_doc(geometry={"wall": {"height": 3, "distance": 1}}), "geometry key 'wall'"),
    (_doc(geometry={"shadow": {"wall": {"height": 3}}}), "wall must be"),
    (_doc(geometry={"shadow": {"wall": {"height": -3, "distance": 1}}}), ">= 0"),
    (_doc(geometry={"shadow": {"wall": {"height": "3", "distance": 1}}}), "finite number"),
    (_doc(geometry={"shadow": {"tower": 3}}), "wall, canyon, boxes, sky_view"),
    (_doc(geometry={"shadow": {"sky_view": 1.5}}), "(0, 1]"),
    (_doc(geometry={"shadow": {"boxes": [[0, 1, 0, 1]]}}), "boxes must be"),
    (_doc(wall={"height": 3, "distance": 1}), "unknown key 'wall'"),
    ('{"lit": [], "lit": [], "shadow": []}', "appears twice"),
    ('[1, 2, 3]', "JSON object"),
    ('"lit"', "JSON object"),
    ('{"regions": {"lit": [], "shadow": [], "extra": 1}}', "optionally under"),
    ('{"regions": "x"}', "optionally under"),
    ('{"regions": {"lit": [{"rect": [1, 1, 5, 5]}], "shadow": [{"rect": [6, 1, 9, 5]}]}, '
     '"truth": [1]}', "wrong type"),
    ('{"regions": {"lit": [{"rect": [1, 1, 5, 5]}], "shadow": [{"rect": [6, 1, 9, 5]}]}, '
     '"truth": {"ratio": [5]}}', "must be a number"),
    ('{"lit": [{"polygon": [[0, 0], [1, 1]]}], "shadow": [{"rect": [1, 1, 5, 5]}]}',
     "at least 3"),
    ('{"lit": [{"polygon": [[0, 0], [1, 1], [2]]}], "shadow": [{"rect": [1, 1, 5, 5]}]}',
     "[x, y] pairs"),
    ('{"lit": [{"polygon": [[0, 0], [1, 1], [true, 2]]}], "shadow": [{"rect": [1, 1, 5, 5]}]}',
     "must be a number"),
    ('{"lit": [{"mask": 5}], "shadow": [{"rect": [1, 1, 5, 5]}]}', "file name"),
    ('{"lit": [{"mask": "none.png"}], "shadow": [{"rect": [1, 1, 5, 5]}]}', "not found"),
    ('{"lit": [{"rect": [1, 1, 5, 5], "polygon": []}], "shadow": []}', "expected one of"),
])
def test_strict_regions_json(tmp_path, text, needle):
    with pytest.raises(RegionError) as info:
        parse_regions_document(text, tmp_path)
    assert needle in str(info.value)
    assert "\n" not in str(info.value)


def test_bytes_that_are_not_utf8_or_nested_too_deep(tmp_path):
    with pytest.raises(RegionError, match="not UTF-8"):
        parse_regions_document(b'{"lit": "\xff\xfe"}', tmp_path)
    with pytest.raises(RegionError, match="nested too deeply"):
        parse_regions_document("[" * 100_000 + "]" * 100_000, tmp_path)
    with pytest.raises(RegionError, match="nested too deeply"):
        parse_regions_document('{"a":' * 100_000 + "1" + "}" * 100_000, tmp_path)
    lit, shadow, _ = parse_regions_document(b"\xef\xbb\xbf" + json.dumps(OK).encode(), tmp_path)
    assert lit == [Rect(10, 10, 20, 20)]  # a UTF-8 byte order mark is fine


def test_integral_floats_and_geometry_accepted(tmp_path):
    text = _doc(lit=[{"rect": [10.0, 10, 20, 20]}],
                geometry={"shadow": {"wall": {"height": 3, "distance": 1.5}},
                          "lit": {"boxes": [[-1, 1, 2, 3, 4]]}})
    lit, _, doc = parse_regions_document(text, tmp_path)
    assert lit == [Rect(10, 10, 20, 20)] and "geometry" in doc


def test_sidecar_of_a_newer_format_may_carry_more_keys(tmp_path):
    doc = {"format": "estimator-scene/2", "regions": OK, "noise_model": {"a": 1}}
    assert parse_regions_document(json.dumps(doc), tmp_path)[0] == [Rect(10, 10, 20, 20)]
    with pytest.raises(RegionError, match="unknown key 'noise_model'"):
        parse_regions_document(json.dumps({"regions": OK, "noise_model": 1}), tmp_path)


def test_regions_file_that_is_not_a_regular_file(tmp_path):
    with pytest.raises(RegionError, match="not a regular file"):
        load_regions_file("/dev/zero")
    with pytest.raises(RegionError, match="cannot read"):
        load_regions_file(tmp_path)


def test_error_names_the_file(tmp_path):
    (tmp_path / "r.json").write_text('{"lit": [{"rect": [NaN, 1, 2, 3]}], "shadow": []}')
    with pytest.raises(RegionError, match=r"r\.json: JSON holds NaN"):
        load_regions_file(tmp_path / "r.json")


def test_cli_rectangle_text_is_strict():
    for bad in ("1,2,3,4.5", "1,2,3,١", "1,2,3,1_0", "1,2,3,0x10", "1,2,3,99999999999"):
        with pytest.raises(RegionError):
            parse_rect(bad)
    assert parse_rect("+1,2,3,4") == Rect(1, 2, 3, 4)


@pytest.mark.parametrize("rect", [(0, 0, 33, 10), (0, 0, 10, 25), (-1, 0, 10, 10),
                                  (0, -1, 10, 10)])
def test_one_past_the_frame_on_every_side(rect):
    frame = (24, 32)  # height, width
    with pytest.raises(RegionError, match="outside the image frame"):
        to_window_mask([Rect(*rect)], frame)
    with pytest.raises(RegionError, match="outside the image frame"):
        to_window_mask([Rect(0, 0, 2, 2), Rect(*rect)], frame)
    x0, y0, x1, y1 = rect
    poly = Polygon(((x0, y0), (x1, y0), (x1, y1), (x0, y1)))
    with pytest.raises(RegionError, match="outside the image frame"):
        to_window_mask([poly], frame)
    assert to_window_mask([Rect(0, 0, 32, 24)], frame).count == 32 * 24  # the frame itself


# ------------------------------------------------------------- rasterising
def test_polygon_matches_point_in_polygon_test(rng):
    from matplotlib.path import Path

    yy, xx = np.mgrid[0:40, 0:50]
    centres = np.c_[xx.ravel() + 0.5, yy.ravel() + 0.5]
    for _ in range(100):
        pts = rng.uniform(0, 40, (int(rng.integers(3, 12)), 2))
        got = rasterize([Polygon(tuple(map(tuple, pts)))], (40, 50))
        want = Path(pts).contains_points(centres).reshape(40, 50)
        assert (got == want).all()


def test_polygons_sharing_an_edge_do_not_overlap():
    """A centre on a shared diagonal edge belongs to exactly one of the two triangles."""
    a = to_window_mask([Polygon(((0, 0), (20, 0), (0, 20)))], (20, 20))
    b = to_window_mask([Polygon(((20, 0), (20, 20), (0, 20)))], (20, 20))
    check_disjoint(a, b)
    assert a.count + b.count == 400


def test_polygon_of_200k_vertices():
    t = np.linspace(0, 2 * np.pi, 200_000, endpoint=False)
    pts = tuple(zip(300 + 290 * np.cos(t), 200 + 190 * np.sin(t)))
    m = rasterize([Polygon(pts)], (400, 600))
    assert m.sum() == pytest.approx(np.pi * 290 * 190, rel=1e-3)
    assert m[200, 300] and not m[5, 5]


def test_polygon_too_complex_refused():
    # 20,000 edges each spanning every row: 20,000 x 2,000 crossings
    xs = np.linspace(0, 99, 20_000)
    pts = tuple((float(x), 0.0 if i % 2 else 1999.0) for i, x in enumerate(xs))
    with pytest.raises(RegionError, match="simplify it"):
        rasterize([Polygon(pts)], (2000, 100))


def test_many_rectangles_are_cheap():
    rects = [Rect(i, 0, i + 1, 10) for i in range(0, 1000, 2)]
    assert rasterize(rects, (10, 1000)).sum() == 5000


# ---------------------------------------------------- property: never a crash
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402

_scalars = (st.none() | st.booleans() | st.integers(-10**6, 10**6) | st.integers()
            | st.floats(allow_nan=False, allow_infinity=False) | st.text(max_size=8))
_json = st.recursive(_scalars, lambda c: st.lists(c, max_size=5)
                     | st.dictionaries(st.text(max_size=8), c, max_size=5), max_leaves=30)
_num = st.integers(-5, 80) | st.floats(-5, 80, allow_nan=False) | _scalars
_good_rect = st.tuples(st.integers(0, 100), st.integers(1, 40), st.integers(0, 70),
                       st.integers(1, 40)).map(lambda v: {"rect": [v[0], v[2], v[0] + v[1],
                                                                   v[2] + v[3]]})
_good_polygon = st.lists(st.tuples(st.floats(0, 96), st.floats(0, 64)), min_size=3,
                         max_size=12).map(lambda pts: {"polygon": [list(p) for p in pts]})
_region = st.one_of(
    _good_rect, _good_polygon,
    st.fixed_dictionaries({"rect": st.lists(_num, min_size=3, max_size=5)}),
    st.fixed_dictionaries({"polygon": st.lists(st.lists(_num, min_size=1, max_size=3),
                                               max_size=8)}),
    st.fixed_dictionaries({"mask": _scalars}),
    st.dictionaries(st.sampled_from(["rect", "polygon", "circle"]), _json, max_size=2))
_geometry = st.dictionaries(
    st.sampled_from(["lit", "shadow", "wall"]),
    st.dictionaries(st.sampled_from(["wall", "canyon", "boxes", "sky_view", "x"]),
                    _json | st.fixed_dictionaries({"height": _num, "distance": _num}),
                    max_size=2), max_size=3)
_regions_doc = st.fixed_dictionaries(
    {"lit": st.lists(_region, min_size=1, max_size=3) | _json,
     "shadow": st.lists(_region, min_size=1, max_size=3) | _json},
    optional={"geometry": _geometry | _json})
_sidecar_extra = {"truth": _json | st.dictionaries(st.text(max_size=5), _scalars), "extra": _json}
_document = st.one_of(
    _json, _regions_doc, _regions_doc.map(lambda d: {**d, "wall": 1}),
    st.fixed_dictionaries({"regions": _regions_doc}, optional=_sidecar_extra),
    st.fixed_dictionaries({"format": st.just("estimator-scene/1"), "regions": _regions_doc},
                          optional=_sidecar_extra))


def _parse_or_region_error(data, base):
    try:
        lit, shadow, doc = parse_regions_document(data, base)
    except RegionError as exc:
        assert str(exc) and "\n" not in str(exc)
        return
    assert isinstance(doc, dict)
    for regs in (lit, shadow):
        assert regs and all(isinstance(r, (Rect, Polygon)) for r in regs)
        for r in regs:
            try:  # a parsed region rasterises, or is refused as outside/empty, never a crash
                to_window_mask([r], (64, 96))
            except RegionError:
                pass


@settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(_document)
def test_any_json_document_parses_or_raises_region_error(tmp_path_factory, doc):
    base = tmp_path_factory.getbasetemp()
    _parse_or_region_error(json.dumps(doc), base)


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=200) | st.text(max_size=200).map(str.encode))
def test_any_bytes_parse_or_raise_region_error(tmp_path_factory, data):
    _parse_or_region_error(data, tmp_path_factory.getbasetemp())


def test_half_size_windows_keep_the_data_pixels_wholly_inside():
    """scale 2: a data pixel is in when its 2x2 frame pixels all are (checked by brute force)."""
    from estimator.measure.regions import Polygon, Rect, to_window_mask
    frame = (40, 60)
    cases = [[Rect(4, 6, 20, 30)], [Rect(5, 7, 21, 30)], [Rect(4, 6, 20, 30), Rect(30, 2, 50, 12)],
             [Polygon([(3.0, 3.0), (40.0, 5.0), (20.0, 33.0)])]]
    for regions in cases:
        full = np.zeros(frame, bool)
        for r in regions:
            x0, y0, x1, y1 = (int(round(v)) for v in r.bbox())
            if isinstance(r, Rect):
                full[y0:y1, x0:x1] = True
        if isinstance(regions[0], Polygon):
            full = to_window_mask(regions, frame, 1).full(frame)
        want = full.reshape(20, 2, 30, 2).all(axis=(1, 3))
        got = to_window_mask(regions, frame, 2).full((20, 30))
        assert np.array_equal(got, want), regions
    solid = to_window_mask([Rect(4, 6, 20, 30)], frame, 2)
    assert solid.is_solid and (solid.y0, solid.y1, solid.x0, solid.x1) == (3, 15, 2, 10)

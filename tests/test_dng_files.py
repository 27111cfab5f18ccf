"""Phone, drone and converter DNGs (issue 27): every writer round-tripped through rawpy, what
LibRaw does with each tag, and the ratios measured on them against the synthetic truth."""

import io
import json

import numpy as np
import pytest

rawpy = pytest.importorskip("rawpy")
pytest.importorskip("pidng")

from estimator.cli.command import main
from estimator.io.decode import load_linear
from estimator.io.dng import read_raw_ifd_tags
from estimator.io.dng_opcodes import encode_opcode_list, gain_map_opcode
from estimator.measure.regions import Rect
from estimator.pipeline import measure_photo
from estimator.synth import scenes as S
from estimator.synth.dng_variants import DngVariant
from estimator.synth.files import dng_bytes, write_scene

CAM = S.CameraSpec()
# a 3x corner fall-off (g = 1/3 at the corners); lit patch at the centre, shadow in a corner
LIT, SHADOW = [Rect(270, 170, 330, 230)], [Rect(10, 10, 70, 70)]
RECTS = ["--lit", "270,170,330,230", "--shadow", "10,10,70,70"]


def _scene(vignetting):
    spec = S.SceneSpec(width=600, height=400, vignetting=vignetting, shadow_fraction=0.3, seed=5)
    return S.render_scene(spec, CAM)


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """name -> (path, true ratio) of every variant, written once."""
    d = tmp_path_factory.mktemp("dng")
    shaded, flat = _scene(2.0 / 3.0), _scene(0.0)
    cases = {
        "opcodelist2": (shaded, DngVariant(gain_map="opcodelist2")),
        "opcodelist3": (shaded, DngVariant(gain_map="opcodelist3")),
        "radial": (flat, DngVariant(gain_map="radial")),
        "linear_raw": (shaded, DngVariant(linear_raw=True)),
        "active_area": (shaded, DngVariant(gain_map="opcodelist2", active_area=(6, 10))),
        "linearization": (flat, DngVariant(linearization_table=True)),
        "black_delta": (flat, DngVariant(black_delta=True)),
        "required_opcode": (flat, DngVariant(unknown_opcode="required")),
        "optional_opcode": (flat, DngVariant(unknown_opcode="optional")),
        "plain_shaded": (shaded, None),
    }
    out = {}
    for name, (scene, variant) in cases.items():
        path = d / f"{name}.dng"
        write_scene(scene, path, dng=variant)
        out[name] = (str(path), scene.spec.ratio)
    return out


def _run(*argv):
    out = io.StringIO()
    return main(list(argv), out=out), out.getvalue()


# ------------------------------------------------------------ what LibRaw does with each tag
def _write(tmp_path, counts, **kw):
    p = tmp_path / "t.dng"
    p.write_bytes(dng_bytes(counts, CAM, **kw))
    return str(p)


def _counts(shape, seed=0):
    return np.random.default_rng(seed).integers(300, 9000, shape).astype(np.uint16)


def test_opcode_lists_are_stored_and_left_alone_by_libraw(tmp_path):
    c = _counts((40, 60))
    lists = {k: encode_opcode_list([gain_map_opcode(np.full((2, 2), 1.0 + k), area=(0, 0, 40, 60))])
             for k in (1, 2, 3)}
    p = _write(tmp_path, c, opcode_lists=lists)
    tags = read_raw_ifd_tags(p)
    assert [tags[f"OpcodeList{k}"] for k in (1, 2, 3)] == [lists[k] for k in (1, 2, 3)]
    with rawpy.imread(p) as r:
        assert np.array_equal(r.raw_image_visible, c)  # LibRaw applies none of them


def test_libraw_applies_the_linearization_table(tmp_path):
    table = np.rint((np.arange(4096) / 4095.0) ** 2 * 16383).astype(int)
    codes = _counts((40, 60)) % 4096
    p = _write(tmp_path, codes, linearization_table=table)
    with rawpy.imread(p) as r:
        assert np.array_equal(r.raw_image_visible, table[codes])
    assert read_raw_ifd_tags(p)["LinearizationTable"] == tuple(table.tolist())


def test_libraw_folds_only_the_means_of_black_level_deltas(tmp_path):
    c = _counts((40, 60))
    dh, dv = np.round(np.linspace(0, 9, 60), 3), np.round(np.linspace(4, 0, 40), 3)
    p = _write(tmp_path, c, black_delta=(dh, dv))
    with rawpy.imread(p) as r:
        assert np.array_equal(r.raw_image_visible, c)
        base = CAM.black_tile().ravel()[np.array(r.raw_pattern).ravel()]
        assert np.allclose(np.array(r.black_level_per_channel), base + dh.mean() + dv.mean(), atol=0.5)
    # so the decoder applies them per pixel: the file's black BlackLevel + dH[x] + dV[y]
    img = load_linear(p)
    vals, _, _ = img.window(0, 40, 0, 60)
    black = np.tile(CAM.black_tile(), (20, 30)) + dh[None, :] + dv[:, None]
    assert np.allclose(vals, (c - black) / (CAM.white_level - black), rtol=0, atol=2e-7)


def test_active_area_is_libraws_visible_frame(tmp_path):
    c = _counts((40, 60))
    p = _write(tmp_path, c, active_area=(4, 6, 40, 60))
    with rawpy.imread(p) as r:
        assert r.raw_image.shape == (40, 60)
        assert np.array_equal(r.raw_image_visible, c[4:, 6:])


def test_linear_raw_round_trip(tmp_path):
    c = _counts((40, 60, 3))
    p = _write(tmp_path, c, linear_raw=True)
    with rawpy.imread(p) as r:
        assert r.raw_type == rawpy.RawType.Stack
        assert np.array_equal(r.raw_image_visible[..., :3], c)
    img = load_linear(p)
    b = float(np.rint(CAM.black_tile().mean()))
    assert img.mode == "rgb" and "PhotometricInterpretation LinearRaw" in img.dng_opcodes
    rgb = (c - b) / (CAM.white_level - b)
    # the colour checks' 8x8 block means are of the linear samples themselves
    blocks = rgb[:40, :56].reshape(5, 8, 7, 8, 3).mean(axis=(1, 3))
    assert img.rgb_preview.shape == (5, 7, 3) and np.allclose(img.rgb_preview, blocks, atol=1e-6)


def test_synth_variants_round_trip(files):
    """Each synth variant decodes to the counts it was given (LibRaw's part of the decode)."""
    p, _ = files["active_area"]
    with rawpy.imread(p) as r:
        assert r.raw_image_visible.shape == (400, 600) and r.raw_image.shape == (406, 610)
    tags = read_raw_ifd_tags(files["opcodelist2"][0])
    assert "OpcodeList2" in tags and "OpcodeList3" not in tags
    assert "OpcodeList3" in read_raw_ifd_tags(files["opcodelist3"][0])
    assert read_raw_ifd_tags(files["linear_raw"][0])["PhotometricInterpretation"] == 34892


# ------------------------------------------------------------------- the must-show ratios
@pytest.mark.parametrize("name", ["opcodelist2", "opcodelist3", "radial", "linear_raw",
                                  "active_area"])
def test_gain_map_ratio_within_half_a_percent(files, name):
    path, truth = files[name]
    res = measure_photo(path, lit=LIT, shadow=SHADOW)
    assert res.to_dict()["vignetting"] == "dng_gain_map"
    assert abs(res.measurement.ratio / truth - 1) < 0.005
    assert "illumination_gradient" not in res.measurement.flag_names
    off = measure_photo(path, lit=LIT, shadow=SHADOW, vignetting="none")
    assert off.measurement.ratio / truth - 1 > 0.5  # off by the shading (2-3x at the corner)
    assert "illumination_gradient" in off.measurement.flag_names
    assert off.to_dict()["vignetting"] == "none"


@pytest.mark.parametrize("name", ["linearization", "black_delta"])
def test_linearisation_and_black_deltas_ratio_within_half_a_percent(files, name):
    path, truth = files[name]
    res = measure_photo(path, lit=LIT, shadow=SHADOW)
    assert abs(res.measurement.ratio / truth - 1) < 0.005


def test_fast_path_equals_the_per_pixel_path(files, monkeypatch):
    """The raw-count tile sums with per-tile gain factors against the exact per-pixel gain."""
    from estimator.io.dng_opcodes import DngGain

    path, _ = files["opcodelist2"]
    fast = measure_photo(path, lit=LIT, shadow=SHADOW).measurement.ratio
    monkeypatch.setattr(DngGain, "tiles_ok", property(lambda self: False))
    slow = measure_photo(path, lit=LIT, shadow=SHADOW).measurement.ratio
    assert fast == pytest.approx(slow, rel=3e-5)


def test_shading_without_a_map_is_flagged(files):
    path, _ = files["plain_shaded"]
    res = measure_photo(path, lit=LIT, shadow=SHADOW)
    assert res.to_dict()["vignetting"] == "none" and res.to_dict()["dng_opcodes"] == []
    assert "illumination_gradient" in res.measurement.flag_names


# ---------------------------------------------------------------------------- the CLI
def test_required_unknown_opcode_is_one_line_exit_2(files, capsys):
    path, _ = files["required_opcode"]
    code, out = _run("measure", path, *RECTS)
    err = capsys.readouterr().err
    assert code == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and "opcode 99" in err and "not optional" in err


def test_optional_unknown_opcode_is_named(files):
    path, _ = files["optional_opcode"]
    code, out = _run("measure", path, *RECTS, "--json")
    d = json.loads(out)
    assert code == 0 and d["dng_opcodes"] == ["OpcodeList2 unknown opcode 99 (optional, not applied)"]


def test_flat_on_a_file_with_a_gain_map_is_refused_unless_asked(files, capsys, tmp_path):
    path, _ = files["opcodelist2"]
    code, _ = _run("measure", path, *RECTS, "--vignetting", "flat", "--flat", path)
    err = capsys.readouterr().err
    assert code == 2 and "twice" in err and "--ignore-gain-map" in err
    # asked for: the flat replaces the map (here the photo is its own, far from uniform,
    # "flat": refused for its own reasons, but no longer for the double correction)
    code, _ = _run("measure", path, *RECTS, "--vignetting", "flat", "--flat", path,
                   "--ignore-gain-map")
    assert "twice" not in capsys.readouterr().err


def test_json_names_the_correction(files):
    path, _ = files["opcodelist2"]
    code, out = _run("measure", path, *RECTS, "--json")
    d = json.loads(out)
    assert code == 0 and d["vignetting"] == "dng_gain_map"
    assert d["vignetting_detail"] == "dng gain map: OpcodeList2 GainMap x4"
    assert d["dng_opcodes"] == ["OpcodeList2 GainMap"] * 4


def test_synth_cli_writes_a_gain_map_dng(tmp_path):
    out = tmp_path / "phone.dng"
    code, _ = _run("synth", "-o", str(out), "--size", "200x160", "--vignetting", "0.5",
                   "--dng-gain-map", "opcodelist2", "--spectrum", "grey")
    assert code == 0 and "OpcodeList2" in read_raw_ifd_tags(str(out))
    code, _ = _run("synth", "-o", str(tmp_path / "x.exr"), "--linear-raw", "--spectrum", "grey")
    assert code == 2


def test_opcode_list1_gain_map_refers_to_the_stored_image(tmp_path):
    """OpcodeList1 applies to the stored image (masked borders included): with an ActiveArea at
    (6, 10) its map is shifted by the margins. Black level 0, where a list-1 gain is a gain."""
    cam = S.CameraSpec(black_level=0)
    spec = S.SceneSpec(width=600, height=400, vignetting=2.0 / 3.0, shadow_fraction=0.3, seed=5)
    scene = S.render_scene(spec, cam)
    top, left = 6, 10
    hs, ws = 400 + top, 600 + left
    full = np.zeros((hs, ws), np.uint16)
    full[top:, left:] = scene.counts
    rs, cs = np.linspace(0, 1, 49), np.linspace(0, 1, 65)
    ya = ((rs * hs - 0.5 - top) + 0.5) / 400 - 0.5  # the active area's relative position - 1/2
    xa = ((cs * ws - 0.5 - left) + 0.5) / 600 - 0.5
    lens = 1.0 - spec.vignetting * (ya[:, None] ** 2 + xa[None, :] ** 2) / 0.5
    op = gain_map_opcode(1.0 / lens, area=(0, 0, hs, ws))
    p = tmp_path / "list1.dng"
    p.write_bytes(dng_bytes(full, cam, opcode_lists={1: encode_opcode_list([op])},
                            active_area=(top, left, hs, ws)))
    res = measure_photo(str(p), lit=LIT, shadow=SHADOW)
    assert res.vignetting == "dng gain map: OpcodeList1 GainMap"
    assert abs(res.measurement.ratio / spec.ratio - 1) < 0.005
    # read as if it referred to the active area, the map would be off by its shift
    off = measure_photo(str(p), lit=LIT, shadow=SHADOW, vignetting="none")
    assert off.measurement.ratio / spec.ratio - 1 > 0.5

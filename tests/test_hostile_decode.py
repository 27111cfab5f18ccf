"""Hostile files at the decoder (issue 26 items 3, 11, 12, 22): a truncated JPEG, absurd pixel
values, broken chromaticities, a broken DNG colour matrix, an unsupported DNG compression, an
IFD past the end. Each is one clear line and exit 2, or a measurement that says what it left out."""

import io
import json
import struct

import numpy as np
import pytest

from estimator.cli.command import main

oiio = pytest.importorskip("OpenImageIO")

LIT, SHADOW = "60,5,90,60", "5,5,40,60"


def _run(*argv):
    out = io.StringIO()
    return main(list(argv), out=out), out.getvalue()


def _step_image():
    pix = np.full((64, 96, 3), 0.1, np.float32)
    pix[:, 48:] = 0.5  # lit on the right: ratio 5
    return pix


def _write_oiio(path, pix, chromaticities=None):
    spec = oiio.ImageSpec(pix.shape[1], pix.shape[0], 3, "float")
    if chromaticities is not None:
        spec.attribute("chromaticities", oiio.TypeDesc("float[8]"), chromaticities)
    out = oiio.ImageOutput.create(str(path))
    assert out.open(str(path), spec) and out.write_image(pix)
    out.close()


def test_truncated_jpeg_is_an_error_even_with_assume_srgb(tmp_path, capsys):
    """Item 3: the JPEG library fills the missing half with grey and says so: not measured."""
    pytest.importorskip("pidng")
    from estimator.synth import scenes as S
    from estimator.synth.files import write_scene

    scene = S.render_scene(S.SceneSpec(width=320, height=240, seed=1), S.CameraSpec())
    whole = tmp_path / "whole.jpg"
    write_scene(scene, whole)
    data = whole.read_bytes()
    cut = tmp_path / "cut.jpg"
    cut.write_bytes(data[: len(data) // 2])
    (tmp_path / "cut.json").write_text((tmp_path / "whole.json").read_text())
    assert _run("measure", str(whole), "--regions", str(tmp_path / "whole.json"), "--assume-srgb")[0] == 0
    code, out = _run("measure", str(cut), "--regions", str(tmp_path / "cut.json"), "--assume-srgb")
    err = capsys.readouterr().err
    assert code == 2 and out == "" and len(err.strip().splitlines()) == 1
    assert "truncated" in err and "Premature end" in err


@pytest.mark.parametrize("ext", [".exr", ".tif"])
def test_huge_finite_pixels_are_left_out_and_counted(tmp_path, ext):
    """Item 11: a finite 3e38 pixel is no light a camera records; its sums overflow."""
    clean, bad = _step_image(), _step_image()
    bad[10, 60] = 3e38
    _write_oiio(tmp_path / f"clean{ext}", clean)
    _write_oiio(tmp_path / f"bad{ext}", bad)
    results = []
    for name in ("clean", "bad"):
        code, out = _run("measure", str(tmp_path / f"{name}{ext}"), "--lit", LIT, "--shadow",
                         SHADOW, "--json")
        assert code == 0
        results.append(json.loads(out))
    assert results[1]["ratio"] == pytest.approx(results[0]["ratio"], rel=1e-9)
    assert "invalid_pixels" in results[1]["flags"] and "invalid_pixels" not in results[0]["flags"]


@pytest.mark.parametrize("chrom, why", [
    ([0.0] * 8, "a y of 0"),
    ([0.64, 0.33, 0.64, 0.33, 0.15, 0.06, 0.3127, 0.329], "degenerate"),
    ([float("nan")] * 8, "not 8 finite"),
])
def test_broken_exr_chromaticities_fall_back_flagged(tmp_path, chrom, why):
    """Item 12: zero, collinear or NaN primaries: no matrix (flagged), never a crash, never
    'Y from the file's chromaticities'."""
    path = tmp_path / "c.exr"
    _write_oiio(path, _step_image(), chrom)
    from estimator.io.decode import load_linear

    img = load_linear(str(path))
    assert img.metadata.xyz_to_camera is None and why in img.metadata.color_matrix_source
    code, out = _run("measure", str(path), "--lit", LIT, "--shadow", SHADOW, "--json")
    d = json.loads(out)
    assert code == 0 and "no_colour_matrix" in d["flags"]
    assert d["ratio"] == pytest.approx(5.0, rel=1e-6)


def _dng(tmp_path):
    pytest.importorskip("pidng")
    from estimator.synth import scenes as S
    from estimator.synth.files import write_scene

    scene = S.render_scene(S.SceneSpec(width=200, height=160, seed=1), S.CameraSpec())
    path = tmp_path / "base.dng"
    write_scene(scene, path)
    return path, bytearray(path.read_bytes())


def _entries(data):
    """(tag, type, count, value, position of the value field) of IFD0 (little-endian, pidng)."""
    off = struct.unpack_from("<I", data, 4)[0]
    n = struct.unpack_from("<H", data, off)[0]
    for i in range(n):
        pos = off + 2 + 12 * i
        tag, typ, count, value = struct.unpack_from("<HHII", data, pos)
        yield tag, typ, count, value, pos + 8


def _patched(tmp_path, data, name):
    path = tmp_path / f"{name}.dng"
    path.write_bytes(bytes(data))
    (tmp_path / f"{name}.json").write_text((tmp_path / "base.json").read_text())
    return str(path), str(tmp_path / f"{name}.json")


def test_dng_with_a_broken_colour_matrix_is_not_used(tmp_path):
    """Item 22: ColorMatrix1 entries of 1e9 are a broken tag: no matrix, flagged."""
    _, data = _dng(tmp_path)
    (_, _, count, value, _), = [e for e in _entries(data) if e[0] == 50721]
    for k in range(count):
        num, _ = struct.unpack_from("<ii", data, value + 8 * k)
        struct.pack_into("<ii", data, value + 8 * k, 1_000_000_000 if num else 0, 1)
    path, side = _patched(tmp_path, data, "cm")
    code, out = _run("measure", path, "--regions", side, "--json")
    d = json.loads(out)
    assert code == 0 and "no_colour_matrix" in d["flags"]
    assert d["metadata"]["xyz_to_camera"] is None


@pytest.mark.parametrize("compression, name", [(52546, "JPEG XL"), (99, "unknown")])
def test_dng_with_an_unsupported_compression_names_it(tmp_path, capsys, compression, name):
    """Item 22: not 'too dark', not a generic 'not a camera RAW': the compression, by number."""
    _, data = _dng(tmp_path)
    (_, _, _, _, pos), = [e for e in _entries(data) if e[0] == 259]
    struct.pack_into("<H", data, pos, compression)
    path, side = _patched(tmp_path, data, "comp")
    code, out = _run("measure", path, "--regions", side)
    err = capsys.readouterr().err
    assert code == 2 and out == "" and len(err.strip().splitlines()) == 1
    assert f"compression {compression} ({name})" in err


def test_dng_whose_ifd_offset_is_past_the_end(tmp_path, capsys):
    """Item 22: one line, exit 2, nothing measured (no library warning and exit 0)."""
    _, data = _dng(tmp_path)
    struct.pack_into("<I", data, 4, len(data) + 1000)
    path, side = _patched(tmp_path, data, "ifd")
    code, out = _run("measure", path, "--regions", side)
    err = capsys.readouterr().err
    assert code == 2 and out == "" and len(err.strip().splitlines()) == 1

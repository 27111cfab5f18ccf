"""Linear decoding: exact DNG round trips, mode agreement, other formats, refusals."""

import math

import numpy as np
import pytest
from conftest import KODAK, requires_realdata
from numpy.testing import assert_allclose, assert_array_equal

from estimator.errors import DecodeError, NonLinearInputError, UnsupportedFormatError
from estimator.io import decode
from estimator.io.decode import load_linear
from estimator.io.image import LinearImage
from estimator.synth import scenes as synth


def _write_dng(path, counts, cfa="RGGB", black=256, white=16383):
    cam = synth.CameraSpec(cfa=cfa, black_level=black, white_level=white)
    path.write_bytes(synth.dng_bytes(counts, cam))
    return path


def _two_patch_counts(shape=(200, 300), lit=4000, shadow=800, black=256):
    c = np.full(shape, black + lit, np.uint16)
    c[:, : shape[1] // 2] = black + shadow
    return c


# ------------------------------------------------------------------------ DNG
def test_dng_round_trip_mosaic_exact(tmp_path, rng):
    counts = rng.integers(256, 16384, (64, 96)).astype(np.uint16)
    p = _write_dng(tmp_path / "k.dng", counts)
    img = load_linear(p)
    assert img.mode == "mosaic" and img.source_format == "dng" and img.known_linear
    expected = (counts.astype(np.float64) - 256) / (16383 - 256)
    assert img.data.dtype == np.float32
    assert_allclose(img.data, expected, rtol=0, atol=2e-7)  # float32 rounding only
    assert_array_equal(img.saturated, counts >= 16383)
    assert_array_equal(img.channel_index, np.tile([[0, 1], [3, 2]], (32, 48)))
    assert img.channel_names == ("R", "G", "B", "G2")


def test_dng_per_channel_black_levels(tmp_path, rng):
    counts = rng.integers(400, 16000, (32, 48)).astype(np.uint16)
    black = (250, 260, 270, 280)  # per CFA cell in reading order
    p = _write_dng(tmp_path / "b.dng", counts, cfa="GRBG", black=black)
    img = load_linear(p)
    cell = np.tile(np.array(black, float).reshape(2, 2), (16, 24))
    assert_allclose(img.data, (counts - cell) / (16383 - cell), atol=2e-7)


def test_window_equals_full_frame(tmp_path, rng):
    counts = rng.integers(256, 16384, (64, 96)).astype(np.uint16)
    img = load_linear(_write_dng(tmp_path / "w.dng", counts, black=(250, 260, 270, 280)))
    v, s, c = img.window(5, 40, 7, 61)  # odd offsets: the CFA phase must follow
    full = load_linear(tmp_path / "w.dng")
    assert_allclose(v, full.data[5:40, 7:61], atol=0)
    assert_array_equal(c, full.channel_index[5:40, 7:61])
    assert_array_equal(s, full.saturated[5:40, 7:61])


@pytest.mark.parametrize("mode", ["mosaic", "rgb", "half"])
def test_modes_agree_on_two_flat_patches(tmp_path, mode):
    counts = _two_patch_counts()
    img = load_linear(_write_dng(tmp_path / "f.dng", counts), mode)
    s = img.scale
    lit = img.data[40 // s:160 // s, 180 // s:280 // s].mean()
    shadow = img.data[40 // s:160 // s, 20 // s:120 // s].mean()
    assert lit / shadow == pytest.approx(5.0, rel=5e-3)  # the 0.5%
    assert lit == pytest.approx(4000 / (16383 - 256), rel=1e-3)  # 1.0 = white level


def test_half_mode_frame_convention(tmp_path):
    img = load_linear(_write_dng(tmp_path / "h.dng", _two_patch_counts()), "half")
    assert img.scale == 2 and img.shape == (100, 150) and img.frame_shape == (200, 300)


def test_doubling_exposure_doubles_signal(tmp_path):
    for mode in ("mosaic", "rgb", "half"):
        a = load_linear(_write_dng(tmp_path / "a.dng", np.full((64, 64), 256 + 3000, np.uint16)), mode)
        b = load_linear(_write_dng(tmp_path / "b.dng", np.full((64, 64), 256 + 6000, np.uint16)), mode)
        assert b.data.mean() / a.data.mean() == pytest.approx(2.0, rel=1e-3), mode


def test_saturation_mask_in_every_mode(tmp_path):
    counts = _two_patch_counts()
    counts[100:110, 200:210] = 16383
    p = _write_dng(tmp_path / "s.dng", counts)
    m = load_linear(p)
    assert m.saturated.sum() == 100
    r = load_linear(p, "rgb")
    assert r.saturated[100:110, 200:210].all() and r.saturated.sum() >= 100
    h = load_linear(p, "half")
    assert h.saturated[50:55, 100:105].all()


def test_metadata_from_dng(tmp_path):
    img = load_linear(_write_dng(tmp_path / "m.dng", _two_patch_counts()))
    md = img.metadata
    assert md.exposure_time_s == pytest.approx(1e-3)
    assert md.f_number == pytest.approx(8.0)
    assert md.iso == 100
    assert md.capture_time == "2026-06-21T12:00:00"
    assert md.make == "estimator" and md.gps_latitude_deg is None


@pytest.mark.parametrize("cfa", list(synth.CFA_PATTERNS))
def test_cfa_pattern_decoded(tmp_path, cfa, rng):
    counts = rng.integers(256, 16000, (32, 32)).astype(np.uint16)  # LibRaw reads >= 22 px
    img = load_linear(_write_dng(tmp_path / "c.dng", counts, cfa=cfa))
    assert_array_equal(img.cfa_pattern, synth.CFA_PATTERNS[cfa])


# ----------------------------------------------------------- other formats
def write_oiio(path, pixels, fmt):
    synth.write_oiio(str(path), pixels, fmt)
    return path


@pytest.mark.parametrize("ext", [".exr", ".tif"])
def test_float_round_trip(tmp_path, ext, rng):
    rgb = rng.uniform(0.01, 3.0, (20, 30, 3)).astype(np.float32)
    img = load_linear(write_oiio(tmp_path / f"x{ext}", rgb, "float"))
    assert img.known_linear and not img.approximate and img.mode == "linear"
    # luminance of linear Rec. 709 RGB (the OpenEXR default primaries), with the
    # coefficients published in ITU-R BT.709-6 (rounded to 4 digits there)
    y = 0.2126 * rgb[..., 0] + 0.7152 * rgb[..., 1] + 0.0722 * rgb[..., 2]
    assert_allclose(img.data, y, rtol=2e-4)
    mix = load_linear(tmp_path / f"x{ext}", band="channels")  # v0.1's (R + 2G + B) / 4
    assert_allclose(mix.data, (rgb[..., 0] + 2 * rgb[..., 1] + rgb[..., 2]) / 4, rtol=1e-6)
    green = load_linear(tmp_path / f"x{ext}", band="green")
    assert_allclose(green.data, rgb[..., 1], rtol=1e-6)


def test_16bit_tiff_needs_assume_linear(tmp_path):
    pix = np.full((10, 10, 3), 20000, np.uint16)
    p = write_oiio(tmp_path / "i.tif", pix, "uint16")
    with pytest.raises(NonLinearInputError, match="--assume-linear"):
        load_linear(p)
    img = load_linear(p, assume_linear=True)
    assert img.data.mean() == pytest.approx(20000 / 65535, rel=1e-6)
    assert not img.known_linear  # assumed, not known


def test_jpeg_refused_then_flagged(tmp_path):
    code = np.full((16, 16, 3), 128, np.uint8)
    p = write_oiio(tmp_path / "d.jpg", code, "uint8")
    with pytest.raises(NonLinearInputError, match="display encoded.*RAW"):
        load_linear(p)
    img = load_linear(p, assume_srgb=True)
    assert img.approximate and not img.known_linear
    # sRGB 128/255 decodes to 0.2158
    assert img.data.mean() == pytest.approx(0.2158, abs=2e-3)


def test_png_refused(tmp_path):
    p = write_oiio(tmp_path / "d.png", np.full((8, 8, 3), 200, np.uint8), "uint8")
    with pytest.raises(NonLinearInputError):
        load_linear(p)


def test_from_array():
    img = LinearImage.from_values(np.ones((4, 5)))
    assert img.data.shape == (4, 5) and img.known_linear
    with pytest.raises(DecodeError, match="2-D"):
        LinearImage.from_values(np.ones(3))


# ---------------------------------------------------------------- bad input
def test_missing_file(tmp_path):
    with pytest.raises(DecodeError, match="file not found"):
        load_linear(tmp_path / "nope.dng")


def test_directory(tmp_path):
    with pytest.raises(DecodeError, match="directory"):
        load_linear(tmp_path)


def test_empty_file(tmp_path):
    (tmp_path / "e.dng").write_bytes(b"")
    with pytest.raises(DecodeError, match="empty"):
        load_linear(tmp_path / "e.dng")


@pytest.mark.parametrize("name", ["junk.dng", "junk.nef", "junk.exr", "junk.tif"])
def test_corrupt_file(tmp_path, name):
    (tmp_path / name).write_bytes(b"this is not an image at all" * 40)
    with pytest.raises(DecodeError, match=name):
        load_linear(tmp_path / name)


def test_truncated_dng(tmp_path):
    p = _write_dng(tmp_path / "t.dng", _two_patch_counts())
    data = p.read_bytes()
    p.write_bytes(data[: len(data) // 3])
    with pytest.raises(DecodeError):
        load_linear(p).data  # noqa: B018 - either the open or the read must fail cleanly


def test_unsupported_format(tmp_path):
    (tmp_path / "notes.xyz").write_text("hello " * 100)
    with pytest.raises(UnsupportedFormatError, match="neither LibRaw nor OpenImageIO"):
        load_linear(tmp_path / "notes.xyz")


def test_entirely_saturated(tmp_path):
    p = _write_dng(tmp_path / "sat.dng", np.full((32, 32), 16383, np.uint16))
    with pytest.raises(DecodeError, match="every pixel is saturated"):
        load_linear(p)


def test_unknown_mode(tmp_path):
    p = _write_dng(tmp_path / "u.dng", _two_patch_counts())
    with pytest.raises(DecodeError, match="unknown decode mode"):
        load_linear(p, "fancy")


def test_mode_for_exr_rejected(tmp_path):
    p = write_oiio(tmp_path / "x.exr", np.ones((8, 8, 3), np.float32), "float")
    with pytest.raises(DecodeError, match="already demosaiced"):
        load_linear(p, "mosaic")


# ----------------------------------------------------------------- real RAW
@requires_realdata
def test_real_raw_mosaic_matches_independent_computation():
    import rawpy

    img = load_linear(KODAK)
    with rawpy.imread(str(KODAK)) as raw:
        counts = raw.raw_image_visible.astype(np.float64)
        colors = raw.raw_colors_visible.copy()
        black = np.asarray(raw.black_level_per_channel, float)[colors]
        white = float(raw.white_level)
    assert img.source_format == "raw" and img.known_linear
    assert_allclose(img.data, (counts - black) / (white - black), atol=2e-7)
    assert_array_equal(img.channel_index, colors)
    assert img.metadata.exposure_time_s == pytest.approx(0.00435, rel=1e-3)
    assert img.metadata.capture_time == "1997-04-23T08:00:47"
    assert "Kodak" in img.metadata.make


@requires_realdata
def test_real_raw_modes_agree():
    """Two patches of the real scene: their ratio agrees between modes within 1%."""
    patches = {"a": (60, 124, 100, 164), "b": (300, 364, 500, 564)}  # y0, y1, x0, x1
    ratios = {}
    for mode in ("mosaic", "rgb", "half"):
        img = load_linear(KODAK, mode)
        s = img.scale
        means = {k: img.data[y0 // s:y1 // s, x0 // s:x1 // s].mean()
                 for k, (y0, y1, x0, x1) in patches.items()}
        ratios[mode] = means["a"] / means["b"]
    assert math.isfinite(ratios["mosaic"]) and abs(math.log(ratios["mosaic"])) > 0.05
    assert ratios["rgb"] == pytest.approx(ratios["mosaic"], rel=0.01)
    assert ratios["half"] == pytest.approx(ratios["mosaic"], rel=0.01)


def test_rgb_preview_block_means_equal_a_plain_float_mean():
    from estimator.io.decode import _rgb_preview
    rng = np.random.default_rng(5)
    for rgb in (rng.integers(0, 65536, (67, 45, 3)).astype(np.uint16),
                rng.random((40, 56, 3)).astype(np.float32)):
        h, w = rgb.shape[0] // 8, rgb.shape[1] // 8
        ref = (rgb[:h * 8, :w * 8].astype(np.float64).reshape(h, 8, w, 8, 3).mean(axis=(1, 3))
               * (1 / 65535)).astype(np.float32)
        assert np.array_equal(_rgb_preview(rgb, 1 / 65535), ref)


def test_weighted_channel_sum_in_row_blocks_is_the_whole_array_expression():
    from estimator.io.decode import _weighted_sum
    rng = np.random.default_rng(6)
    rgb = rng.integers(0, 65536, (37, 29, 3)).astype(np.uint16)  # 37 rows: a partial block
    weights = [(0, np.float32(0.31)), (1, np.float32(0.83)), (2, np.float32(-0.14))]
    rgb32 = rgb.astype(np.float32)
    scale = np.float32(1 / 65535)
    ref = (weights[0][1] * rgb32[..., 0] + weights[1][1] * rgb32[..., 1]
           + weights[2][1] * rgb32[..., 2]) * scale
    got = _weighted_sum(rgb, weights, scale)
    assert got.dtype == np.float32 and np.array_equal(got, ref)
    assert np.array_equal(_weighted_sum(rgb, weights[1:2], scale), weights[1][1] * rgb32[..., 1] * scale)

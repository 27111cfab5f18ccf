"""DNG opcode lists: the byte layout of the DNG specification 1.7 (chapter 7), GainMap and
FixVignetteRadial gains against per-pixel reference formulas, and what is refused."""

import math
import struct

import numpy as np
import pytest

from estimator.errors import DecodeError
from estimator.io.dng_opcodes import (
    DngGain,
    FixVignetteRadial,
    GainMap,
    Opcode,
    UnknownOpcodeError,
    decode_opcodes,
    encode_opcode_list,
    fix_vignette_radial_opcode,
    gain_map_opcode,
    parse_opcode_list,
)

# One GainMap, assembled by hand from the specification's layout: a uint32 count, then the
# opcode's uint32 id, 4-byte DNG version, uint32 flags, uint32 parameter byte count; GainMap's
# parameters Top, Left, Bottom, Right, Plane, Planes, RowPitch, ColPitch, MapPointsV,
# MapPointsH (uint32), MapSpacingV/H, MapOriginV/H (double), MapPlanes (uint32), then the
# gains (float32, row by row). All big-endian.
HAND = bytes.fromhex(
    "00000001"            # one opcode
    "00000009"            # GainMap
    "01030000"            # DNG 1.3.0.0
    "00000001"            # flags: optional
    "0000005c"            # 92 parameter bytes: 76 + 4 gains
    "00000000" "00000001" "00000004" "00000006"   # Top 0, Left 1, Bottom 4, Right 6
    "00000000" "00000001" "00000002" "00000002"   # Plane 0, Planes 1, RowPitch 2, ColPitch 2
    "00000002" "00000002"                         # 2 x 2 map points
    "3fe0000000000000" "3ff0000000000000"         # spacing 0.5 (V), 1.0 (H)
    "3fd0000000000000" "0000000000000000"         # origin 0.25 (V), 0.0 (H)
    "00000001"                                    # one map plane
    "3f800000" "3fc00000" "40000000" "40200000")  # 1.0, 1.5, 2.0, 2.5


def test_encoder_matches_the_hand_assembled_bytes():
    op = gain_map_opcode([[1.0, 1.5], [2.0, 2.5]], area=(0, 1, 4, 6), pitch=(2, 2),
                         spacing=(0.5, 1.0), origin=(0.25, 0.0), flags=1)
    assert encode_opcode_list([op]) == HAND


def test_parser_reads_the_hand_assembled_bytes():
    (op,) = parse_opcode_list(HAND)
    assert (op.id, op.version, op.flags, op.optional, op.name) == (9, (1, 3, 0, 0), 1, True, "GainMap")
    gm = GainMap.from_params(op.params)
    assert gm.area == (0, 1, 4, 6) and gm.pitch == (2, 2) and gm.planes == 1
    assert gm.spacing == (0.5, 1.0) and gm.origin == (0.25, 0.0)
    assert gm.gains[:, :, 0].tolist() == [[1.0, 1.5], [2.0, 2.5]]


def test_fix_vignette_radial_bytes():
    op = fix_vignette_radial_opcode((0.5, -0.25), cx=0.4, cy=0.6, flags=0)
    data = encode_opcode_list([op])
    assert data[:20] == bytes.fromhex("00000001" "00000003" "01030000" "00000000" "00000038")
    assert struct.unpack(">7d", data[20:]) == (0.5, -0.25, 0.0, 0.0, 0.0, 0.4, 0.6)
    fv = FixVignetteRadial.from_params(parse_opcode_list(data)[0].params)
    assert fv.k == (0.5, -0.25, 0.0, 0.0, 0.0) and fv.center == (0.4, 0.6)


def _sdk_gain_map(gm, y, x, shape):
    """The DNG SDK's interpolation, one pixel at a time (dng_gain_map.cpp)."""
    g = gm.gains[:, :, 0].astype(float)

    def index(pix, size, origin, spacing, n):
        f = ((pix + 0.5) / size - origin) / spacing
        if f <= 0:
            return 0, 0, 0.0
        if f >= n - 1:
            return n - 1, n - 1, 0.0
        i = int(f)
        return i, i + 1, f - i

    i0, i1, ty = index(y, shape[0], gm.origin[0], gm.spacing[0], g.shape[0])
    j0, j1, tx = index(x, shape[1], gm.origin[1], gm.spacing[1], g.shape[1])
    top = g[i0, j0] * (1 - tx) + g[i0, j1] * tx
    bottom = g[i1, j0] * (1 - tx) + g[i1, j1] * tx
    return top * (1 - ty) + bottom * ty


def test_gain_map_matches_the_sdk_pixel_by_pixel_on_its_lattice():
    rng = np.random.default_rng(3)
    shape = (23, 31)
    op = gain_map_opcode(rng.uniform(1.0, 3.0, (4, 5)), area=(1, 0, 21, 31), pitch=(2, 3),
                         spacing=(0.3, 0.22), origin=(0.05, 0.1))
    gm = GainMap.from_params(op.params)
    got = DngGain([gm], shape, cfa_planes=True).factor(0, shape[0], 0, shape[1])
    for y in range(shape[0]):
        for x in range(shape[1]):
            on = 1 <= y < 21 and (y - 1) % 2 == 0 and x % 3 == 0
            want = _sdk_gain_map(gm, y, x, shape) if on else 1.0
            assert got[y, x] == pytest.approx(want, rel=2e-6), (y, x)
    # a window reads the same gains as the whole frame
    win = DngGain([gm], shape, cfa_planes=True).factor(5, 17, 4, 29)
    assert np.array_equal(win, got[5:17, 4:29])


def test_fix_vignette_radial_formula():
    shape = (30, 50)
    fv = FixVignetteRadial((0.8, 0.3, 0.0, 0.0, 0.1), (0.3, 0.7))
    got = DngGain([fv], shape, cfa_planes=True).factor(0, 30, 0, 50)
    cy, cx = 0.7 * 30, 0.3 * 50
    rmax = math.hypot(max(cy, 30 - cy), max(cx, 50 - cx))  # the farthest corner
    for y, x in [(0, 0), (29, 49), (21, 15), (3, 40)]:
        r2 = ((y + 0.5 - cy) ** 2 + (x + 0.5 - cx) ** 2) / rmax ** 2
        assert got[y, x] == pytest.approx(1 + 0.8 * r2 + 0.3 * r2 ** 2 + 0.1 * r2 ** 5, rel=1e-6)


def test_tile_factors_and_points_match_the_per_pixel_gain():
    # smooth maps with points tiles apart, as a phone's are (hundreds of px): the tile factor
    # 1 / mean(1 / G) is taken at four points per tile, exact for a quadratic; a map point
    # inside a tile (a kink of the bilinear map) costs a little
    rng = np.random.default_rng(5)
    shape = (64, 80)
    u, v = np.meshgrid(np.linspace(-1, 1, 3), np.linspace(-1, 1, 3))
    ops = [GainMap.from_params(gain_map_opcode(1.0 / (1.0 - a * (u * u + v * v) / 2),
                                               area=(i, j, 64, 80), pitch=(2, 2)).params)
           for a, (i, j) in zip((0.6, 0.5, 0.55, 0.65), ((0, 0), (0, 1), (1, 0), (1, 1)))]
    gain = DngGain(ops + [FixVignetteRadial((0.3, 0, 0, 0, 0), (0.5, 0.5))], shape, cfa_planes=True)
    assert gain.tiles_ok
    y0, y1, x0, x1, tile = 3, 61, 5, 77, 16
    full = gain.factor(y0, y1, x0, x1).astype(float)
    for p in (0, 1):
        for q in (0, 1):
            tf = gain.tile_factors(y0, y1, x0, x1, tile, p, q)
            for ty in range(tf.shape[0]):
                for tx in range(tf.shape[1]):
                    rows = [r for r in range(p, y1 - y0, 2) if r // tile == ty]
                    cols = [c for c in range(q, x1 - x0, 2) if c // tile == tx]
                    want = 1.0 / np.mean(1.0 / full[np.ix_(rows, cols)])
                    assert tf[ty, tx] == pytest.approx(want, rel=1e-4)  # (the radial part: 3e-5)
    ys, xs = rng.integers(0, 64, 50), rng.integers(0, 80, 50)
    assert np.allclose(gain.points(ys, xs), gain.factor(0, 64, 0, 80)[ys, xs], rtol=2e-6)


def test_unknown_opcodes():
    required = encode_opcode_list([Opcode(99, (1, 7, 0, 0), 0, b"\0" * 4)])
    with pytest.raises(UnknownOpcodeError, match="not optional"):
        decode_opcodes({2: required}, "x.dng")
    optional = encode_opcode_list([Opcode(99, (1, 7, 0, 0), 1, b"")])
    gains, names = decode_opcodes({3: optional})
    assert gains == {} and names == ("OpcodeList3 unknown opcode 99 (optional, not applied)",)
    # a non-optional opcode that changes values and is not applied (MapTable) is refused too
    with pytest.raises(UnknownOpcodeError, match="MapTable"):
        decode_opcodes({2: encode_opcode_list([Opcode(7, (1, 3, 0, 0), 0, b"")])})
    # a lossy DNG's MapPolynomial in OpcodeList2 is LibRaw's to apply (lossy_dng_load_raw)
    poly = encode_opcode_list([Opcode(8, (1, 3, 0, 0), 0, b"")])
    with pytest.raises(UnknownOpcodeError):
        decode_opcodes({2: poly})
    assert decode_opcodes({2: poly}, libraw_applies=((2, 8),))[1] == (
        "OpcodeList2 MapPolynomial (applied by LibRaw)",)
    # geometry and bad pixels are named and left alone
    _, names = decode_opcodes({1: encode_opcode_list([Opcode(1, (1, 3, 0, 0), 0, b"")])})
    assert names == ("OpcodeList1 WarpRectilinear (left alone: does not change a ratio)",)


@pytest.mark.parametrize("data", [b"", b"\0\0\0\2" + HAND[4:], HAND[:-3],
                                  HAND[:20] + b"\0" * 72])
def test_malformed_lists_are_decode_errors(data):
    with pytest.raises(DecodeError):
        decode_opcodes({2: data})


def test_a_map_per_colour_plane_on_a_mosaic_is_the_planes_mean():
    """OpcodeList3 maps per colour (for demosaiced RGB) on a CFA frame: their mean per pixel."""
    g = np.stack([np.full((2, 2), 1.0), np.full((2, 2), 2.0), np.full((2, 2), 4.0)], axis=2)
    op = GainMap.from_params(gain_map_opcode(g, area=(0, 0, 8, 8), planes=3).params)
    gain = DngGain([op], (8, 8), cfa_planes=True)
    assert np.allclose(gain.factor(0, 8, 0, 8), 7.0 / 3.0)
    assert np.allclose(gain.tile_factors(0, 8, 0, 8, 4, 0, 1), 7.0 / 3.0)
    # demosaiced data (rgb mode): the planes' mean too
    assert np.allclose(DngGain([op], (8, 8)).factor(0, 8, 0, 8), 7.0 / 3.0)

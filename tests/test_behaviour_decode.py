"""decode and image weak spots (issue 29): a half-mode pixel is clipped when any of its four
sensor samples clipped; from_mosaic refuses a black level equal to the white level.

Truth: a DNG written with four known clipped samples, one of each CFA colour, each in
its own 2x2 cell (LibRaw averages the two greens of a cell, so a clipped green does not
reach 65535 in the half-size output: only the raw samples tell); a black level equal to
the white one leaves no range (1 / (white - black) is infinite).
"""

import numpy as np
import pytest

from estimator.errors import DecodeError
from estimator.io.decode import load_linear
from estimator.io.image import LinearImage
from estimator.synth import scenes as synth
from estimator.synth.files import dng_bytes

CAM = synth.CameraSpec()                  # RGGB, black 256, white 16383
CLIPPED = [(10, 20), (10, 29), (17, 20), (17, 29)]   # R, G, G2, B of four different cells


@pytest.fixture(scope="module")
def clipped_dng(tmp_path_factory):
    rng = np.random.default_rng(0)
    counts = (256 + 4000 + rng.normal(0, 20, (64, 64))).astype(np.uint16)
    for y, x in CLIPPED:
        counts[y, x] = CAM.white_level
    path = tmp_path_factory.mktemp("clip") / "clip.dng"
    path.write_bytes(dng_bytes(counts, CAM))
    return str(path)


def test_mosaic_mode_marks_exactly_the_clipped_samples(clipped_dng):
    img = load_linear(clipped_dng, "mosaic")
    assert sorted(map(tuple, np.argwhere(img.saturated).tolist())) == CLIPPED
    colours = [img.channel_names[img.cfa_pattern[y % 2, x % 2]] for y, x in CLIPPED]
    assert sorted(colours) == ["B", "G", "G2", "R"]


def test_a_half_mode_pixel_with_one_clipped_sample_of_four_is_clipped(clipped_dng):
    """Each half-size pixel is one 2x2 cell: one clipped sample (of any colour, a green
    too, whose average with the other green stays below full scale) makes it clipped."""
    img = load_linear(clipped_dng, "half")
    assert (img.scale, img.shape) == (2, (32, 32))
    want = sorted({(y // 2, x // 2) for y, x in CLIPPED})
    assert sorted(map(tuple, np.argwhere(img.saturated).tolist())) == want
    assert len(want) == 4


# ------------------------------------------------------------------ from_mosaic
@pytest.mark.parametrize("black", [16383, 16384, [256, 256, 16383, 256]])
def test_from_mosaic_refuses_a_black_level_at_or_above_white(black):
    counts = np.full((8, 8), 300, np.uint16)
    with pytest.raises(DecodeError, match="is not below the white level 16383"):
        LinearImage.from_mosaic(counts, [[0, 1], [3, 2]], white_level=16383,
                                black_level=np.reshape(black, (2, 2)) if np.ndim(black) else black)


def test_from_mosaic_accepts_a_black_level_one_below_white():
    counts = np.full((8, 8), 16383, np.uint16)
    img = LinearImage.from_mosaic(counts, [[0, 1], [3, 2]], black_level=16382, white_level=16383)
    vals, _, _ = img.window(0, 8, 0, 8)
    assert np.all(vals == 1.0)                      # (16383 - 16382) / (16383 - 16382)

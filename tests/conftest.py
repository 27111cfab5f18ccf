"""Shared fixtures: synthetic scenes written as real files, and the real camera RAW."""

import os
import signal
from pathlib import Path

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")

# A job started in the background of a non-interactive shell (some CI runners, `cmd &`)
# inherits SIGINT ignored, and Python then never raises KeyboardInterrupt; the Ctrl-C tests
# need the default. A handler (unlike "ignored") is reset to the default in child processes.
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

from estimator.io.image import LinearImage, Metadata  # noqa: E402
from estimator.measure.regions import parse_region_list, to_window_mask  # noqa: E402
from estimator.synth import scenes as synth  # noqa: E402

REALDATA = Path(os.environ.get("ESTIMATOR_REALDATA",
                               Path(__file__).resolve().parents[2] / "shared" / "realdata"))
KODAK = REALDATA / "kodak_dc50_outdoor.kdc"

requires_realdata = pytest.mark.skipif(not KODAK.exists(),
                                       reason=f"real camera RAW not found at {KODAK}")


@pytest.fixture
def write_scene(tmp_path):
    """Render a scene and write it; returns (scene, image path, sidecar path)."""

    def _write(spec=None, camera=None, name="scene.dng"):
        scene = synth.render_scene(spec or synth.SceneSpec(width=256, height=192),
                                   camera or synth.CameraSpec())
        img, side = synth.write_scene(scene, tmp_path / name)
        return scene, img, side

    return _write


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


def mosaic_image(counts, cam=synth.CameraSpec()):
    """A mosaic LinearImage straight from a synthetic camera's counts (as load_linear makes it)."""
    md = Metadata(xyz_to_camera=tuple(map(tuple, synth.grey_world_matrix(cam))),
                  color_matrix_source="the grey-world camera's matrix")
    return LinearImage.from_mosaic(counts, synth.CFA_PATTERNS[cam.cfa],
                                   black_level=cam.black_tile(), white_level=cam.white_level,
                                   metadata=md)


def scene_masks(scene, image):
    """The synthetic scene's lit and shadow regions as WindowMasks of `image`."""
    return tuple(to_window_mask(parse_region_list(scene.regions[k], k), image.frame_shape,
                                image.scale, k) for k in ("lit", "shadow"))

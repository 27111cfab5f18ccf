"""Shared fixtures: synthetic scenes written as real files, and the real camera RAW."""

import os
from pathlib import Path

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")

from estimator import synth  # noqa: E402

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

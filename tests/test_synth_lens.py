"""synth writes what a real camera would: a lens's vignetting with its EXIF, a flat frame, GPS
and time; measure corrects the vignetting and finds the sun from the file alone."""

import io
import json
import math

import pytest

from estimator.cli.command import main

pytest.importorskip("lensfunpy")
pytest.importorskip("exiv2")
pytest.importorskip("pvlib")

LENS = "Canon|Canon EOS 600D|Canon EF-S 18-55mm f/3.5-5.6 IS|18|5.6"
# lit near the optical axis, shadow at the frame's edge: the lens's fall-off biases the ratio
RECTS = ["--lit", "420,200,560,400", "--shadow", "20,20,240,580"]


def _run(*argv):
    out = io.StringIO()
    code = main(list(argv), out=out)
    return code, out.getvalue()


@pytest.fixture(scope="module")
def photo(tmp_path_factory):
    d = tmp_path_factory.mktemp("lens")
    path = d / "l.dng"
    code, _ = _run("synth", "-o", str(path), "--spectrum", "grey", "--lens", LENS, "--write-flat",
                   "--gps=-33.45,-70.67,520", "--capture-time", "2026-12-21T13:00:00",
                   "--exif-utc-offset=-03:00", "--solid-angle", "6.8e-5")
    assert code == 0
    truth = json.loads((d / "l.json").read_text())["truth"]
    return path, d / "l_flat.dng", truth


@pytest.mark.parametrize("how", ["none", "lensfun", "auto", "flat"])
def test_vignetting_corrections_and_the_sun_from_exif(photo, how):
    path, flat, truth = photo
    extra = ["--flat", str(flat)] if how == "flat" else []
    code, out = _run("measure", str(path), *RECTS, "--vignetting", how, *extra, "--json")
    assert code == 0
    d = json.loads(out)
    # the sun's position from the file's own GPS, time and offset is the one synth rendered
    assert d["model"] == "incidence"
    assert d["sun_incidence_deg"] == pytest.approx(truth["sun_zenith_deg"], abs=1e-6)
    err = d["solid_angle_sr"] / truth["solid_angle_sr"] - 1
    if how == "none":
        assert abs(err) > 0.1 and "illumination_gradient" in d["flags"]
    else:
        assert abs(err) < 0.01 and d["vignetting"].startswith(("lensfun", "flat"))


def test_exif_options_need_a_dng(tmp_path):
    code, _ = _run("synth", "-o", str(tmp_path / "x.exr"), "--gps", "10,10")
    assert code == 2 and not list(tmp_path.iterdir())

"""Report figures: contents through the Figure object, valid files, safe writes."""

import io

import pytest

from estimator.cli.command import main
from estimator.errors import OutputExistsError
from estimator.pipeline import measure_photo
from estimator.report import measurement_figure, pitfall_figure, save_figure
from estimator.sample import sample_path


@pytest.fixture(scope="module")
def hard_result():
    return measure_photo(sample_path("hard.dng"), regions_file=sample_path("hard.json"))


@pytest.fixture(scope="module")
def auto_result():
    return measure_photo(sample_path("hard.dng"), auto=True)


def _gids(fig):
    out = []
    for ax in fig.axes:
        for artist in ax.get_children():
            if artist.get_gid():
                out.append(artist.get_gid())
    return out


def test_measurement_figure_panels(hard_result):
    fig = measurement_figure(hard_result)
    assert len(fig.axes) == 5  # image, histograms, ratio, solid angle, the K-Omega picture
    gids = _gids(fig)
    assert gids.count("region-lit") == 1 and gids.count("region-shadow") == 1
    assert "excluded-clipped" in gids  # the clipped pixels are marked
    text = [t.get_text() for ax in fig.axes for t in ax.texts if t.get_gid() == "summary-text"]
    assert len(text) == 1 and "flags: clipped" in text[0] and "model: textbook" in text[0]
    labels = [ax.get_xlabel() for ax in fig.axes]
    assert "x (column) [px]" in labels and any("[sr]" in x for x in labels)
    assert any("log10 value" in x for x in labels)
    assert any("[unitless]" in x for x in labels)
    ratio_ax = [ax for ax in fig.axes if "ratio (mean method)" in ax.get_title()][0]
    # each channel beside the band the ratio is of (luminance by default)
    assert [t.get_text() for t in ratio_ax.get_yticklabels()] == ["R", "G", "B", "G2", "luminance"]


def test_auto_figure_has_segmentation_map(auto_result):
    fig = measurement_figure(auto_result)
    assert len(fig.axes) == 6  # with the segmentation map and the K-Omega picture
    gids = _gids(fig)
    assert "segmentation" in gids and "excluded-band" in gids


def test_no_flags_text():
    res = measure_photo(sample_path("textbook.dng"), regions_file=sample_path("textbook.json"))
    fig = measurement_figure(res)
    text = [t.get_text() for ax in fig.axes for t in ax.texts if t.get_gid() == "summary-text"]
    assert "flags: none" in text[0]


@pytest.mark.parametrize("ext,magic", [(".png", b"\x89PNG"), (".pdf", b"%PDF"), (".svg", b"<?xml")])
def test_files_valid_and_deterministic(tmp_path, hard_result, ext, magic):
    a, b = tmp_path / f"a{ext}", tmp_path / f"b{ext}"
    save_figure(measurement_figure(hard_result), a)
    save_figure(measurement_figure(hard_result), b)
    assert a.read_bytes().startswith(magic)
    assert a.read_bytes() == b.read_bytes()


def test_overwrite_needs_force(tmp_path, hard_result):
    p = tmp_path / "r.png"
    p.write_bytes(b"precious")
    with pytest.raises(OutputExistsError, match="--force"):
        save_figure(measurement_figure(hard_result), p)
    assert p.read_bytes() == b"precious"
    save_figure(measurement_figure(hard_result), p, force=True)
    assert p.read_bytes().startswith(b"\x89PNG")


def test_failed_write_leaves_no_partial_file(tmp_path, hard_result, monkeypatch):
    fig = measurement_figure(hard_result)

    def broken(target, **kw):  # the figure is rendered into memory, then written
        target.write(b"half a figure")
        raise OSError("disk full")

    monkeypatch.setattr(fig, "savefig", broken)
    with pytest.raises(OSError, match="disk full"):
        save_figure(fig, tmp_path / "r.png")
    assert list(tmp_path.iterdir()) == []


def test_bad_extension(tmp_path, hard_result):
    with pytest.raises(Exception, match=r"\.png, \.pdf or \.svg"):
        save_figure(measurement_figure(hard_result), tmp_path / "r.gif")


def test_pitfall_figure_numbers():
    from estimator.pipeline import pitfall_results, pitfall_summary

    results = pitfall_results()
    fig, summary = pitfall_figure(*results), pitfall_summary(*results)
    assert len(fig.axes) == 3
    bars = [ax for ax in fig.axes if ax.get_title() == "the same scene, three ways"][0]
    widths = [p.get_width() for p in bars.patches]
    truth = 4.18879e-5
    assert widths[0] == pytest.approx(truth, rel=0.01)          # RAW: right
    assert abs(widths[1] / truth - 1) > 0.3                      # JPEG as linear: badly wrong
    assert abs(widths[2] / truth - 1) > 0.1                      # sRGB inverse: still wrong
    assert "JPEG taken as linear" in summary


def test_cli_report_and_pitfall(tmp_path):
    out = io.StringIO()
    rep = tmp_path / "rep.pdf"
    assert main(["measure", sample_path("textbook.dng"), "--regions",
                 sample_path("textbook.json"), "--report", str(rep)], out=out) == 0
    assert rep.read_bytes().startswith(b"%PDF") and "report:" in out.getvalue()
    # a second run refuses before measuring, and keeps the file
    before = rep.read_bytes()
    assert main(["measure", sample_path("textbook.dng"), "--regions",
                 sample_path("textbook.json"), "--report", str(rep)], out=io.StringIO()) == 2
    assert rep.read_bytes() == before
    pit = tmp_path / "pit.png"
    assert main(["pitfall", "-o", str(pit)], out=io.StringIO()) == 0
    assert pit.read_bytes().startswith(b"\x89PNG")


def _backend_after_pyplot(setup, env_extra):
    import os
    import subprocess
    import sys
    env = {k: v for k, v in os.environ.items() if k != "MPLBACKEND"}
    env.update(env_extra)
    code = (f"import matplotlib; {setup}; from estimator.report import pyplot; pyplot(); "
            "print(matplotlib.get_backend().lower())")
    return subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                          text=True, check=True, timeout=120).stdout.strip()


def test_figures_draw_off_screen_unless_the_session_chose_a_backend():
    # a fresh process, even with a display: Agg (nothing pops up, files are written)
    assert _backend_after_pyplot("pass", {"DISPLAY": ":99"}) == "agg"
    # a backend the session chose (pyplot loaded, or MPLBACKEND) is kept
    assert _backend_after_pyplot("matplotlib.use('template'); import matplotlib.pyplot",
                                 {}) == "template"
    assert _backend_after_pyplot("pass", {"MPLBACKEND": "template"}) == "template"


def test_clipped_legend_counts_what_the_regions_left_out(tmp_path):
    """Clipped pixels only outside the regions: none were left out of the measurement."""
    from estimator.synth import scenes as synth
    scene = synth.render_scene(synth.SceneSpec(width=96, height=64), synth.CameraSpec())
    counts = scene.counts.copy()
    counts[:2, :2] = scene.camera.white_level  # a clipped corner, outside both regions
    (tmp_path / "c.dng").write_bytes(synth.dng_bytes(counts, scene.camera))
    import json
    (tmp_path / "c.json").write_text(json.dumps(scene.regions))
    res = measure_photo(str(tmp_path / "c.dng"), regions_file=str(tmp_path / "c.json"))
    labels = [t.get_text() for t in measurement_figure(res).axes[0].get_legend().get_texts()]
    assert "clipped (4 px; none in the regions)" in labels, labels


def test_clipped_legend_with_clipped_pixels_in_the_regions(hard_result):
    m = hard_result.measurement
    n = m.n_lit_saturated + m.n_shadow_saturated
    labels = [t.get_text() for t in measurement_figure(hard_result).axes[0].get_legend().get_texts()]
    assert any(x.endswith(f"; {n} in the regions, left out)") for x in labels), labels


def test_histogram_title_gives_the_green_channels_ratio_then_the_bands(hard_result):
    import math
    m = hard_result.measurement
    green = [c.ratio for c in m.channels if c.channel == "G"][0]
    ax = [a for a in measurement_figure(hard_result).axes if "their gap" in a.get_title()][0]
    assert ax.get_title().splitlines()[1] == (f"log10 r = {math.log10(green):.4f} (green channel); "
                                             f"luminance: {math.log10(m.ratio):.4f}")


def test_non_square_pixels_are_drawn_with_their_aspect(tmp_path):
    from nonsquare import nonsquare_dng
    path, side = nonsquare_dng(tmp_path)
    res = measure_photo(str(path), regions_file=str(side))
    assert measurement_figure(res).axes[0].get_aspect() == 0.5  # y unit half the x unit
    square = measure_photo(sample_path("textbook.dng"), regions_file=sample_path("textbook.json"))
    assert measurement_figure(square).axes[0].get_aspect() == 1.0

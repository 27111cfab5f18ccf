"""The refactors keep the numbers: `measure --json` on every sample, method and mode as v0.1 gave.

`tests/data/golden_v0_1.json` was recorded with v0.1 (commit 283559b) before the
middle of the package was split into image / tiles / estimators / flags. The
channel combination of v0.1 is the ``channels`` band. ``realsun`` and ``hard`` are
v0.1's grey-world samples, kept in ``tests/data/v0_1`` (the bundled ones are spectral
now); ``textbook`` is still the same grey-world mosaic. The demo measures luminance
since the luminance issue, so its numbers are no longer v0.1's (intended).
"""

import io
import json
from pathlib import Path

import pytest

from estimator.cli.command import main
from estimator.sample import sample_path

DATA = Path(__file__).parent / "data"
GOLDEN = json.loads((DATA / "golden_v0_1.json").read_text())


def _file(name):
    old = DATA / "v0_1" / name
    return str(old if old.exists() else sample_path(name))


def _run(args):
    out = io.StringIO()
    assert main(args, out=out) == 0
    return json.loads(out.getvalue())


def _same(got, want, path):
    if isinstance(want, float):
        # the same arithmetic in the same order: equal to the last bit, but allow
        # 1e-12 for sums whose order numpy may change between versions
        assert got == pytest.approx(want, rel=1e-12, abs=0), path
    elif isinstance(want, list):
        assert len(got) == len(want), path
        for i, (g, w) in enumerate(zip(got, want)):
            _same(g, w, f"{path}[{i}]")
    else:
        assert got == want, path


@pytest.mark.parametrize("case", [k for k in GOLDEN if k != "demo"])
def test_measure_json_unchanged(case):
    entry = GOLDEN[case]
    args = [_file(a) if a.endswith((".dng", ".json")) else a for a in entry["args"]]
    got = _run(["measure", *args, "--band", "channels", "--json"])
    # intended: channel_disagreement now means "outside what daylight gives" and is
    # judged on luminance only (v0.1's chi-square version fired on every spread)
    drop = {"channel_disagreement"}
    for key, want in entry["result"].items():
        if key == "flags":
            got[key], want = ([f for f in v if f not in drop] for v in (got[key], want))
        _same(got[key], want, key)
    assert [c["channel"] for c in got["channels"]] == [c["channel"] for c in entry["channels"]]
    _same([c["ratio"] for c in got["channels"]], [c["ratio"] for c in entry["channels"]],
          "channels")

"""docs/physics.md says what the code does today (issue 26, item 24): no stale "not yet",
every option it names is one the CLI takes, every flag it names is one the code raises."""

import argparse
import re
from pathlib import Path

import pytest

from estimator.cli.command import COMMANDS, build_parser

ROOT = Path(__file__).resolve().parents[1]
PHYSICS = (ROOT / "docs" / "physics.md").read_text()


def _options():
    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    return {o for name in COMMANDS for o in sub.choices[name]._option_string_actions}


@pytest.mark.parametrize("stale", ["does not apply Y weights yet", "Penumbra profiles are not fitted",
                                   "(no limb darkening)", "combines the channel log-ratios with "
                                   "inverse-variance weights. `median`"])
def test_no_stale_statement(stale):
    assert stale not in " ".join(PHYSICS.split()), stale


def test_every_option_named_is_real():
    named = set(re.findall(r"`(--[a-z][a-z-]*)", PHYSICS))
    assert named and not named - _options(), named - _options()


def test_every_flag_named_is_raised_somewhere():
    code = " ".join(p.read_text() for p in (ROOT / "estimator").rglob("*.py"))
    raised = set(re.findall(r'Flag\(\s*"([a-z_]+)"', code)) | set(re.findall(r'"([a-z]+_[a-z_]+)"', code))
    flags = {"no_colour_matrix", "coloured_surface", "channel_disagreement", "penumbra_unresolved",
             "edge_not_straight", "plateaus_slope", "geometry_disagreement", "ratio_near_one",
             "illumination_gradient"}
    mentioned = {f for f in flags if f"`{f}`" in PHYSICS}
    assert mentioned == flags  # the doc names each
    assert not mentioned - raised, mentioned - raised

"""`--method fit` never manufactures a sun signal (issue 26, item 2).

Two patches of one surface in the same light, far apart in a vignetted frame: the region
means read ~1 (`ratio_near_one`); a quadratic surface fitted to the two patches extrapolates
across the gap, where it can pass for a lit/shadow step, and cleared the flag (1.076
[1.002, 1.157] on seed 3 below). Fit must keep the flag, hold 1 in its interval, and say that
the gradient cannot be told from the step; the gradient flag of the other methods must point
to a flat frame, a lens profile or closer regions there, not to fit.
"""

import math
from types import SimpleNamespace

import numpy as np
import pytest
import surface_scenes as S

from estimator.measure import flags
from estimator.measure.estimators import METHODS
from estimator.measure.flags import FIT_CONFOUNDED
from estimator.measure.illumination import step_confounding
from estimator.measure.ratio import measure_ratio
from estimator.measure.tiles import WindowMask

FAR = (WindowMask.rectangle(50, 350, 10, 160), WindowMask.rectangle(50, 350, 440, 590))


@pytest.mark.parametrize("seed, patches", [(3, 0.0), (3, 0.05), (0, 0.05)])
def test_fit_on_equally_lit_far_patches_keeps_ratio_near_one(seed, patches):
    img = S.one_light(seed=seed, patches=patches)
    mean, fit = (measure_ratio(img, *FAR, m) for m in ("mean", "fit"))
    assert "ratio_near_one" in mean.flag_names
    assert fit.illumination.surface != "constant"           # the fit did model a gradient
    assert fit.ratio_ci[0] <= 1.0 <= fit.ratio_ci[1]
    assert "ratio_near_one" in fit.flag_names and "gradient_confounded" in fit.flag_names
    # the widened interval holds the region means' whole interval
    assert fit.ratio_ci[0] <= mean.ratio_ci[0] and fit.ratio_ci[1] >= mean.ratio_ci[1]
    assert fit.illumination.step_confounding > FIT_CONFOUNDED


def _fit(confounding, surface="quadratic"):
    return SimpleNamespace(surface=surface, delta_bic=50.0, log_ratio=math.log(1.2),
                           log_ratio_se=0.01, edge_residual_lit=0.0, edge_residual_shadow=0.0,
                           edge_residual_se_lit=0.001, edge_residual_se_shadow=0.001,
                           step_confounding=confounding)


@pytest.mark.parametrize("confounding, separable", [(0.75, True), (0.949, True), (0.951, False),
                                                    (0.964, False)])
def test_gradient_advice_names_the_remedy_that_works(confounding, separable):
    got = flags.illumination_flags(_fit(confounding), METHODS["mean"], 0.0)
    msg = next(f.message for f in got if f.name == "illumination_gradient")
    assert "flat frame" in msg and "lens profile" in msg
    assert ("use --method fit" in msg) == separable
    assert ("closer together" in msg) == (not separable)
    assert bool(flags.gradient_confounded(_fit(confounding), True)) == (not separable)
    assert flags.gradient_confounded(_fit(confounding, "constant"), True) == []


def test_fit_still_corrects_a_gradient_across_a_real_edge():
    # adjacent regions across a shadow edge: the step is not a gradient's, nothing is widened
    img = S.sun_and_shade(gradient=0.4, sd=0.02)
    lit, shadow = WindowMask.rectangle(20, 380, 20, 280), WindowMask.rectangle(20, 380, 320, 580)
    mean, fit = (measure_ratio(img, lit, shadow, m) for m in ("mean", "fit"))
    # the rendered luminance ratio of the grey in sun and shade, through the photo's matrix
    wy = np.linalg.solve(np.asarray(S._light()[2]).T, [0.0, 1.0, 0.0])
    lit_rgb, shade_rgb = (np.array(S.response("neutral 5 (.70 D)", li)) for li in ("sun", "shade"))
    truth = (wy @ lit_rgb) / (wy @ shade_rgb)
    assert fit.illumination.step_confounding < FIT_CONFOUNDED
    assert "gradient_confounded" not in fit.flag_names
    assert "illumination_gradient" in mean.flag_names
    assert abs(math.log(fit.ratio / truth)) < abs(math.log(mean.ratio / truth))
    assert fit.ratio_ci[0] <= truth <= fit.ratio_ci[1]


def _design_of(lit_x, shadow_x, surface="planar"):
    """Design of tiles on one row: lit tile centres `lit_x`, shadow `shadow_x` (frame units)."""
    x = np.concatenate([lit_x, shadow_x])
    uv = np.column_stack([x, np.zeros_like(x)])
    flag = np.concatenate([np.ones(len(lit_x)), np.zeros(len(shadow_x))])
    u, v = uv[:, 0], uv[:, 1]
    cols = [np.ones_like(x), flag, u, v] + ([u * u, u * v, v * v] if surface == "quadratic" else [])
    return np.column_stack(cols)  # fit_illumination's design: intercept, lit, the gradient terms


@pytest.mark.parametrize("gap, want", [(0.0, 0.75), (1.0, 12 / 13), (2.0, 0.964)])
def test_step_confounding_known_values(gap, want):
    # two regions of width a, a gap of gap * a apart, on a line: R^2 of the indicator on
    # position is ((g + a)/2)^2 / (((g + a)/2)^2 + a^2/12)
    a = 0.2
    t = (np.arange(2000) + 0.5) / 2000 * a
    lit, shadow = -gap * a / 2 - t, gap * a / 2 + t
    assert step_confounding(_design_of(lit, shadow)) == pytest.approx(want, abs=1e-3)


def test_step_confounding_of_interleaved_regions_is_zero():
    x = (np.arange(400) + 0.5) / 400 - 0.5
    assert step_confounding(_design_of(x[0::2], x[1::2])) < 1e-4
    assert step_confounding(_design_of(x[0::2], x[1::2], "quadratic")) < 1e-3

"""The sun's angular size from the penumbra of a straight edge, and K from the photo itself.

An edge at height H above flat ground casts a penumbra: the visible fraction of the
limb-darkened solar disk, blurred by the lens. Fitting it gives the sun's angular radius
without K, then K from the lit/shadow ratio (docs/penumbra.md). Pure functions.

Common parameters
-----------------
alpha, theta, u : float
    The sun's angular radius and zenith angle in the vertical plane across the edge [rad]
    (theta > 0: the sun leans towards the shadow side, :func:`sun_in_edge_plane`); linear
    limb-darkening coefficient, ``I(mu)/I(1) = 1 - u (1 - mu)`` [unitless].
H_px, blur_px : float
    Edge height in ground pixels, H [m] / ground scale [m/px]; lens PSF sd [px].
values, mask_or_window : (H, W) array; bool array, (row0, row1, col0, col1) or None
    Linear single-channel (luminance) image [image units]; the pixels to use [px].
edge_point, edge_angle_rad : (float, float), float
    A point (x, y) of the edge, x = column + 0.5, y = row + 0.5 [px]; its normal towards
    lit, from +x towards +y [rad] (as in :mod:`estimator.synth.scenes`).

References
----------
.. [1] H. Neckel and D. Labs, "Solar limb darkening 1986-1990 (lambda 303 to 1099 nm),"
   *Solar Phys.* 153, 91-114, 1994, doi:10.1007/BF00712494.
.. [2] D. M. Bates and D. G. Watts, *Nonlinear Regression Analysis and Its Applications*,
   Wiley, 1988, doi:10.1002/9780470316757 (covariance and profile intervals, ch. 6).
.. [3] D. J. Venzon and S. H. Moolgavkar, "A method for computing profile-likelihood-based
   confidence intervals," *Appl. Statist.* 37(1), 87-94, 1988, doi:10.2307/2347496.
.. [4] H. Flyvbjerg and H. G. Petersen, "Error estimates on averages of correlated data,"
   *J. Chem. Phys.* 91, 461-466, 1989, doi:10.1063/1.457480.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import InputValueError
from ..measure.flags import Flag
from ..stats.robust import t_quantile

__all__ = ["U_VISIBLE", "MIN_WIDTH_PX", "MAX_BLUR_FRACTION", "GIVEN_BLUR_FRACTION",
           "STRAIGHT_FRACTION", "SLOPE_T", "SLOPE_MIN_EFFECT", "U_VISIBLE_RANGE", "penumbra_width",
           "sun_in_edge_plane", "disk_offset", "disk_visible_fraction_ld", "edge_profile",
           "render_edge", "Profile", "measure_profile", "EdgeEstimate", "find_edge", "PenumbraFit",
           "fit_penumbra", "geometric_solid_angle", "implied_luminance_ratio",
           "geometry_disagreement"]

#: Linear limb-darkening coefficient of the visible solar disk (~550 nm) [1].
U_VISIBLE = 0.6
#: Its range for a photo's band, +-: the linear-law u of [1] falls from about 0.75 in the
#: blue to 0.55 in the red, so a camera's luminance (or one channel) may sit anywhere in
#: 0.4-0.8. A bound, not a standard deviation: its effect on alpha (the fit's response to
#: u moved by the whole range, either way) is added to the interval linearly.
U_VISIBLE_RANGE = 0.2
#: Narrowest penumbra fitted [px]: below it the pixel box and bins (1/12 px^2 each) hold
#: as much of the profile's spread as the sun does. Fitted blur (sd) / width above which
#: blur and penumbra trade off (penumbra sd ~w/4.2; errors reach 5-10%, docs table);
#: given blur / width above which the answer rests on the given blur, not the data.
MIN_WIDTH_PX, MAX_BLUR_FRACTION, GIVEN_BLUR_FRACTION = 3.0, 1.0 / 3.0, 0.5
#: Edge wander along its length (RMS / width) flagged: it smears the averaged profile
#: (bias ~10 (rms/w)^2 if the blur cannot absorb it). Plateau slope flagged beyond
#: SLOPE_T sd and a change over the plateau above SLOPE_MIN_EFFECT of the step (alpha
#: moves by about twice that change, docs).
STRAIGHT_FRACTION, SLOPE_T, SLOPE_MIN_EFFECT = 0.05, 3.0, 0.005
_NODES = 64      # Chebyshev nodes of the spline across the penumbra (2e-7; 32 give 1e-6)
_CUT = 8.0       # Gaussian support [sd]: Phi(-8) ~ 6e-16


# ------------------------------------------------------------------ geometry
def penumbra_width(H, theta, alpha):
    """Ground width ``H (tan(theta + alpha) - tan(theta - alpha)) ~ 2 alpha H / cos^2 theta``
    [unit of H, m or px]: 9.3 mm for H = 1 m, sun at zenith, alpha = 0.2666 deg."""
    return H * (np.tan(np.add(theta, alpha)) - np.tan(np.subtract(theta, alpha)))


def sun_in_edge_plane(zenith, relative_azimuth):
    """The sun in the vertical plane across the edge: (theta [rad], cos_lat).

    Z: true zenith angle; phi: sun azimuth minus that of the across-edge direction from
    lit to shadow [rad]. ``theta = atan(tan Z cos phi)``; the disk looks 1/cos_lat wider,
    ``cos_lat = sqrt(1 - sin^2 Z sin^2 phi)``: true radius ``asin(cos_lat sin alpha_fit)``.
    """
    theta = math.atan2(math.sin(zenith) * math.cos(relative_azimuth), math.cos(zenith))
    return theta, math.sqrt(1.0 - (math.sin(zenith) * math.sin(relative_azimuth)) ** 2)


def disk_offset(dx, *, alpha, H, theta):
    """Sun centre's offset past the edge seen from ``dx`` (+ towards lit, in H's unit) from
    the penumbra centre (``H tan theta`` from the edge's foot): the edge is at zenith angle
    ``zeta = atan(tan theta + dx / H)``; ``(zeta - theta) / alpha`` [disk radii]."""
    return (np.arctan(math.tan(theta) + np.asarray(dx, float) / H) - theta) / alpha


def disk_visible_fraction_ld(s, u=U_VISIBLE):
    """Visible flux fraction of a linearly limb-darkened disk cut by a straight edge.

    The chord at height y carries ``(1 - u) 2 sqrt(1 - y^2) + u pi (1 - y^2) / 2``; its
    integral from -s to 1 over the flux ``pi (1 - u/3)`` is this closed form (u = 0: the
    uniform disk's segment). s: the centre's offset past the edge [disk radii] (<= -1
    hidden, >= 1 whole); u in [0, 1]. Returns the visible fraction [unitless].
    """
    if not 0.0 <= u <= 1.0:
        raise InputValueError(f"limb-darkening coefficient must be in [0, 1], got {u!r}")
    s = np.clip(np.asarray(s, float), -1.0, 1.0)
    uniform = 0.5 * math.pi + s * np.sqrt(1.0 - s * s) + np.arcsin(s)
    darkened = 0.5 * math.pi * (2.0 / 3.0 + s - s ** 3 / 3.0)
    return np.clip(((1 - u) * uniform + u * darkened) / (math.pi * (1 - u / 3.0)), 0.0, 1.0)


def _blurred_fraction(dx, alpha, H_px, theta, u, sigma):
    """Visible fraction at dx [px] convolved with a Gaussian of sd sigma [px]: a cubic
    Hermite spline on Chebyshev nodes in disk offset, each piece convolved in closed form
    by ``J_m(z) = int_-inf^z t^m phi dt`` (only pieces near a point count: no cancelling)."""
    if not (alpha > 0 and H_px > 0 and abs(theta) + alpha < 0.5 * math.pi):
        raise InputValueError(f"need alpha > 0, H > 0 and |theta| + alpha < 90 deg; got "
                              f"alpha={alpha!r} rad, H={H_px!r}, theta={theta!r} rad")
    dx = np.asarray(dx, float)
    if sigma <= 0:
        return disk_visible_fraction_ld(disk_offset(dx, alpha=alpha, H=H_px, theta=theta), u)
    from scipy.special import ndtr  # lazy: only the penumbra model needs the normal CDF
    sk = -np.cos(np.pi * np.arange(_NODES + 1) / _NODES)
    xk = H_px * (np.tan(theta + alpha * sk) - math.tan(theta))
    if xk[-1] - xk[0] < 1e-6 * sigma:
        return ndtr(dx / sigma)                                 # a blurred step
    fk, c2 = disk_visible_fraction_ld(sk, u), 1.0 - sk * sk
    gk = ((1 - u) * 2 * np.sqrt(c2) + u * 0.5 * math.pi * c2) / (math.pi * (1 - u / 3.0)) \
        * np.cos(theta + alpha * sk) ** 2 / (H_px * alpha)      # df/dx at the nodes
    h, dl = np.diff(xk), np.diff(fk) / np.diff(xk)
    a = (fk[:-1], gk[:-1], (3 * dl - 2 * gk[:-1] - gk[1:]) / h, (gk[:-1] + gk[1:] - 2 * dl) / h**2)
    d1 = dx.ravel()
    flat = (d1 > xk[-1] + _CUT * sigma).astype(float)
    mid = np.flatnonzero((d1 >= xk[0] - _CUT * sigma) & (d1 <= xk[-1] + _CUT * sigma))
    for i in range(0, mid.size, 8192):
        part = mid[i:i + 8192]
        D = d1[part, None] - xk[None, :]
        z = D / sigma
        phi, cdf = np.exp(-0.5 * z * z) / math.sqrt(2.0 * math.pi), ndtr(z)
        m = [J[:, :-1] - J[:, 1:] for J in (cdf, -phi, cdf - z * phi, -(z * z + 2.0) * phi)]
        Dk, sg = D[:, :-1], sigma
        mom = (m[0], Dk * m[0] - sg * m[1],                     # int (D - sg t)^j phi dt
               Dk**2 * m[0] - 2 * sg * Dk * m[1] + sg**2 * m[2],
               Dk**3 * m[0] - 3 * sg * Dk**2 * m[1] + 3 * sg**2 * Dk * m[2] - sg**3 * m[3])
        flat[part] = sum(mj @ aj for mj, aj in zip(mom, a)) + cdf[:, -1]
    return np.clip(flat, 0.0, 1.0).reshape(dx.shape)


def edge_profile(x_px, *, x0, alpha, H_px, theta, u=U_VISIBLE, blur_px=0.0,
                 level_shadow=0.0, level_lit=1.0):
    """Image level across a penumbra, point-sampled, with a Gaussian lens blur.

    ``level_shadow + (level_lit - level_shadow) (f * G)(x_px - x0)`` [image units], to 2e-7
    of the step: x_px the ground position across the edge (+ towards lit), x0 the
    penumbra centre [px], the levels in full shadow and sun [image units], the rest as in
    the module docstring. A pixel's box (variance 1/12 px^2) is not included.
    """
    frac = _blurred_fraction(np.asarray(x_px, float) - x0, alpha, H_px, theta, u,
                             float(blur_px))
    return level_shadow + (level_lit - level_shadow) * frac


def render_edge(shape, *, alpha, H_px, theta, u=U_VISIBLE, blur_px=0.0, edge_angle=0.0,
                levels=(0.2, 1.0), noise_sd=0.0, seed=None, edge_point=None,
                supersample=4, bend_px=0.0):
    """Synthetic penumbra image (float, `shape` [px]), box-integrated: ground truth.

    Each pixel: the mean of ``supersample^2`` samples of :func:`edge_profile` (via a table
    at <= 0.01 px steps). ``edge_angle`` [rad], ``edge_point`` (x, y) [px] (the image
    centre by default) place the centre line, bowed by ``bend_px (t / T)^2`` [px] at t
    along it (T: half the diagonal); ``levels`` (shadow, lit) and the additive Gaussian
    ``noise_sd`` [image units]. The other parameters: module docstring.
    """
    ny, nx = shape
    ex, ey = edge_point if edge_point is not None else (nx / 2.0, ny / 2.0)
    c, s = math.cos(edge_angle), math.sin(edge_angle)
    xx, yy = np.arange(nx) + 0.5 - ex, (np.arange(ny) + 0.5 - ey)[:, None]
    d = xx * c + yy * s - bend_px * ((yy * c - xx * s) / (0.5 * math.hypot(nx, ny))) ** 2
    lo = H_px * (math.tan(theta - alpha) - math.tan(theta)) - _CUT * blur_px - 2.0
    hi = H_px * (math.tan(theta + alpha) - math.tan(theta)) + _CUT * blur_px + 2.0
    grid = np.linspace(lo, hi, int(math.ceil((hi - lo) / min(0.01, (hi - lo) / 2000))) + 1)
    table = _blurred_fraction(grid, alpha, H_px, theta, u, float(blur_px))
    off = (np.arange(supersample) + 0.5) / supersample - 0.5
    acc = sum(np.interp(d + (ox * c + oy * s), grid, table) for ox in off for oy in off)
    img = levels[0] + (levels[1] - levels[0]) * acc / supersample ** 2
    if noise_sd:
        img = img + np.random.default_rng(seed).normal(0.0, noise_sd, img.shape)
    return img


# ------------------------------------------------------------- measurement
def _window(shape, mw):
    """(row0, row1, col0, col1, sub-mask or None) of a bool mask, a window or None."""
    if isinstance(mw, np.ndarray) and mw.shape == tuple(shape):
        rows, cols = np.flatnonzero(mw.any(1)), np.flatnonzero(mw.any(0))
        if rows.size == 0:
            raise InputValueError("the penumbra mask is empty")
        r0, r1, c0, c1 = rows[0], rows[-1] + 1, cols[0], cols[-1] + 1
        return r0, r1, c0, c1, mw[r0:r1, c0:c1].astype(bool)
    r0, r1, c0, c1 = (0, shape[0], 0, shape[1]) if mw is None else (int(v) for v in mw)
    if not (0 <= r0 < r1 <= shape[0] and 0 <= c0 < c1 <= shape[1]):
        raise InputValueError(f"window (row0, row1, col0, col1) = {mw} is empty or outside "
                              f"the {shape[0]}x{shape[1]} image")
    return r0, r1, c0, c1, None


@dataclass(frozen=True, eq=False)
class Profile:
    """A profile across an edge, averaged along it in strips. Per bin: ``centres_px``
    (mean signed distance, + towards lit) [px], ``means``, ``se`` (over strips) [image
    units], ``counts``, ``n_strips``; per strip and bin ``strip_means``, ``strip_counts``;
    ``strip_t_px`` [px]; ``smear_var_px2``: pixel box + within-bin spread [px^2]."""

    centres_px: np.ndarray
    means: np.ndarray
    se: np.ndarray
    counts: np.ndarray
    n_strips: np.ndarray
    strip_means: np.ndarray
    strip_counts: np.ndarray
    strip_t_px: np.ndarray
    smear_var_px2: float
    bin_px: float


def measure_profile(values, mask_or_window, edge_point, edge_angle_rad, *, bin_px=1.0,
                    half_length=None, strip_px=None):
    """Average a linear image along a straight edge into a :class:`Profile` across it.

    ``bin_px``: bin width across the edge (0.5 or 1); ``half_length``: largest distance
    kept (all); ``strip_px``: strip length along it (length / 48 within 4-64) [px]. The
    spread of strip means counts texture correlated within a strip (the fit blocks
    strips further [4]_). Other parameters: module docstring.
    """
    v = np.asarray(values)
    r0, r1, c0, c1, m = _window(v.shape, mask_or_window)
    sub = np.asarray(v[r0:r1, c0:c1], float)
    c, s = math.cos(edge_angle_rad), math.sin(edge_angle_rad)
    dx = np.arange(c0, c1) + 0.5 - edge_point[0]
    dy = (np.arange(r0, r1) + 0.5 - edge_point[1])[:, None]
    d, t = dx * c + dy * s, dy * c - dx * s
    L = float(half_length) if half_length else float(np.abs(d).max()) + bin_px
    keep = np.isfinite(sub) & (np.abs(d) <= L) & (m if m is not None else True)
    d, t, val = d[keep], t[keep], sub[keep]
    if not val.size:
        raise InputValueError("no pixels within half_length of the edge")
    nb = 2 * int(math.ceil(L / bin_px))
    b = np.clip(np.floor(d / bin_px).astype(np.int64) + nb // 2, 0, nb - 1)
    extent = float(np.ptp(t)) + 1.0
    ns = max(1, int(round(extent / (strip_px or min(64.0, max(4.0, extent / 48.0))))))
    sidx = np.minimum(((t - t.min()) / (extent / ns)).astype(np.int64), ns - 1)
    cnt, sv, sd, sd2 = (np.bincount(sidx * nb + b, w, minlength=ns * nb).reshape(ns, nb)
                        for w in (None, val, d, d * d))
    used = cnt.sum(0) > 0
    cnt, sv, n = cnt[:, used], sv[:, used], cnt.sum(0)[used]
    centres, means = sd.sum(0)[used] / n, sv.sum(0) / n
    spread = np.sum(sd2.sum(0)[used] - n * centres ** 2) / n.sum()
    with np.errstate(invalid="ignore", divide="ignore"):
        smeans = sv / cnt
        z = np.where(cnt > 0, cnt * (np.nan_to_num(smeans) - means), 0.0)
        k = (cnt > 0).sum(0)
        se = np.where(k > 1, np.sqrt(k / (k - 1.0) * np.sum(z * z, 0)) / n, np.nan)
    st = np.bincount(sidx, t, minlength=ns) / np.maximum(np.bincount(sidx, minlength=ns), 1)
    return Profile(centres, means, se, n, k, smeans, cnt, st,
                   1.0 / 12.0 + max(float(spread), 0.0), float(bin_px))


@dataclass(frozen=True, eq=False)
class EdgeEstimate:
    """A straight edge: ``point`` (x, y) [px], ``angle_rad`` (normal towards lit) [rad];
    ``rms_px`` of the strip crossings about it, ``noise_px`` expected from noise, 5-95%
    ``width_px`` [px]; ``levels`` (shadow, lit) [image units]."""

    point: tuple
    angle_rad: float
    rms_px: float
    noise_px: float
    width_px: float
    levels: tuple
    flags: tuple


def _rough_edge(sub, ok, g):
    """Normal direction [rad] and a point (sub-image px) from g x g block-mean gradients."""
    ny, nx = (sub.shape[0] // g) * g, (sub.shape[1] // g) * g
    if min(ny, nx) < 3 * g:
        raise InputValueError(f"edge region {sub.shape} too small for {g} px blocks")
    val = np.where(ok, sub, 0.0)[:ny, :nx].reshape(ny // g, g, nx // g, g).sum((1, 3))
    cnt = ok[:ny, :nx].reshape(ny // g, g, nx // g, g).sum((1, 3))
    gy, gx = np.gradient(np.where(cnt > 0.5 * g * g, val / np.maximum(cnt, 1), np.nan))
    mag = np.hypot(gx, gy)
    sel = np.isfinite(mag) & (mag > 0.2 * np.nanmax(mag))
    w, (by, bx) = mag[sel], np.nonzero(sel)
    return (math.atan2(np.sum(gy[sel] * w), np.sum(gx[sel] * w)),
            (g * (np.sum(bx * w) / w.sum() + 0.5), g * (np.sum(by * w) / w.sum() + 0.5)))


def _strip_line(prof, lo, hi, half):
    """Strip crossings (t, d) [px], ``d = d_start + bin sum(1 - y)`` over normalised levels
    within `half` (exact for a box-integrated step, a penumbra's centroid), and a line
    through them (one 4-MAD rejection): kept residuals [px], slope, offset."""
    sel = np.abs(prof.centres_px) <= half
    full = (prof.strip_counts[:, sel] > 0).all(1)      # strips with every bin near the edge
    if full.sum() < 4:
        return None
    y = (prof.strip_means[full][:, sel] - lo) / (hi - lo)
    t = prof.strip_t_px[full]
    d = prof.centres_px[sel][0] - 0.5 * prof.bin_px + prof.bin_px * np.sum(1.0 - y, 1)
    keep = np.ones(t.size, bool)
    for _ in range(2):
        B, A = np.polyfit(t[keep], d[keep], 1)
        res = (d - A - B * t) / math.hypot(1.0, B)
        keep = np.abs(res) <= max(4 * 1.4826 * np.median(np.abs(res[keep])), 1e-9)
    return t, d, res[keep], B, A


def find_edge(values, mask_or_window=None, *, block_px=8, strip_px=None):
    """Find a straight lit/shadow edge (:class:`EdgeEstimate`) in `values`.

    A rough direction from ``block_px`` block gradients [px], then twice: a profile in
    strips (``strip_px`` [px]), its levels (medians of its outer sixths), each strip's
    mid-level crossing, and a line through them correcting point and direction. Flag
    ``edge_not_straight`` when the crossings scatter about the line by more than twice
    their noise and STRAIGHT_FRACTION of the edge's width.
    """
    v = np.asarray(values, float)
    r0, r1, c0, c1, m = _window(v.shape, mask_or_window)
    ok = np.isfinite(v[r0:r1, c0:c1]) & (m if m is not None else True)
    angle, pt = _rough_edge(v[r0:r1, c0:c1], ok, block_px)
    point = np.array([pt[0] + c0, pt[1] + r0])
    for _ in range(2):
        prof = measure_profile(v, mask_or_window, point, angle, strip_px=strip_px)
        n6 = max(2, prof.means.size // 6)
        lo, hi = float(np.median(prof.means[:n6])), float(np.median(prof.means[-n6:]))
        if not hi - lo > 10 * np.nanmedian(prof.se):
            raise InputValueError("no lit/shadow edge in the region: give a window across it")
        y, k = (prof.means - lo) / (hi - lo), int(np.argmin(np.abs(prof.centres_px)))
        left, right = np.flatnonzero(y[:k + 1] <= 0.05), k + np.flatnonzero(y[k:] >= 0.95)
        ends = [left[-1] if left.size else 0, right[0] if right.size else y.size - 1]
        width = float(np.ptp(prof.centres_px[ends])) + 1.0     # the run around the centre
        if (line := _strip_line(prof, lo, hi, 0.75 * width + 2 * block_px)) is None:
            raise InputValueError("too few strips cross the edge: give a longer window")
        t, d, res, B, A = line
        point = point + A * np.array([math.cos(angle), math.sin(angle)])
        angle -= math.atan(B)
    rms = float(np.sqrt(np.mean(res ** 2)))
    noise = float(np.sqrt(np.mean(np.diff(res) ** 2) / 2.0)) if res.size > 2 else rms
    straight = rms <= max(2.0 * noise, STRAIGHT_FRACTION * width)
    flags = () if straight else (Flag("edge_not_straight", f"edge crossings scatter {rms:.2f} "
                                      f"px RMS about a line (noise {noise:.2f} px, edge "
                                      f"{width:.1f} px wide): choose a straight stretch"),)
    return EdgeEstimate((float(point[0]), float(point[1])), math.atan2(math.sin(angle),
                        math.cos(angle)), rms, noise, width, (lo, hi), flags)


# --------------------------------------------------------------------- fit
@dataclass(frozen=True, eq=False)
class PenumbraFit:
    """The sun's angular radius fitted to a penumbra profile (projected radii [rad]).

    ``alpha_rad``, ``alpha_ci_rad`` (hull of the covariance and profile intervals, plus
    systematics): None if ``penumbra_unresolved``; ``alpha_fit_rad``: the best fit. [px]:
    ``blur_px`` (lens sd), ``width_px``, ``edge_rms_px`` (wander beyond noise);
    ``levels`` [image units]; ``edge_profile(x, **model_args)`` is the fitted curve.
    """

    alpha_rad: float | None
    alpha_ci_rad: tuple | None
    alpha_fit_rad: float
    alpha_ci_covariance_rad: tuple
    alpha_ci_profile_rad: tuple | None
    levels: tuple
    blur_px: float
    blur_fitted: bool
    width_px: float
    edge_rms_px: float
    chi2: float
    dof: int
    flags: tuple
    model_args: dict


class _Problem:
    """Bins, fixed geometry and parameters [x0, alpha, lo, hi, (lens blur variance)]."""

    def __init__(self, profile, H_px, theta, u, blur_px):
        ok = np.isfinite(profile.se) & (profile.se > 0) & (profile.n_strips > 1)
        if ok.sum() < 8:
            raise InputValueError(f"only {int(ok.sum())} profile bins with a standard error: "
                                  f"give a longer edge or a wider window")
        self.x, self.y, self.prof = profile.centres_px[ok], profile.means[ok], profile
        self.se = np.maximum(profile.se[ok], 1e-3 * np.median(profile.se[ok]))
        self.ok, self.H, self.theta, self.u, self.blur = ok, H_px, theta, u, blur_px
        n = max(3, self.x.size // 6)                    # start: plateau medians, the area-
        lo, hi = float(np.median(self.y[:n])), float(np.median(self.y[-n:]))
        f = np.clip((self.y - lo) / (hi - lo), 0.0, 1.0)  # method centre, the 10-90% width
        mid = (f > 0.1) & (f < 0.9)
        w = max(float(np.ptp(self.x[mid])) if mid.sum() > 1 else 1.0, 1.0)
        self.amax = 0.49 * (0.5 * math.pi - abs(theta))
        self.a0 = min(w * math.cos(theta) ** 2 / (1.4 * H_px), 0.9 * self.amax)
        self.p0 = np.array([self.x[0] + np.sum((1.0 - f)[:-1] * np.diff(self.x)), self.a0,
                            lo, hi] + [(w / 8.0) ** 2] * (blur_px is None))
        self.lb = np.array([self.x.min(), 1e-6 * self.a0, -np.inf, -np.inf, 0.0][:self.p0.size])
        self.ub = np.array([self.x.max(), self.amax, np.inf, np.inf, np.ptp(self.x) ** 2]
                           [:self.p0.size])

    def args(self, p):
        var = p[4] if self.blur is None else self.blur ** 2
        return dict(x0=p[0], alpha=p[1], H_px=self.H, theta=self.theta, u=self.u,
                    blur_px=math.sqrt(var + self.prof.smear_var_px2), level_shadow=p[2],
                    level_lit=p[3])

    def curve(self, p):
        return edge_profile(self.x, **self.args(p))

    def resid(self, p):
        return (self.curve(p) - self.y) / self.se


def _solve(prob, p0, fixed_alpha=None):
    """Weighted least squares; with ``fixed_alpha`` the others only (a profile point)."""
    from scipy.optimize import least_squares  # lazy: ~0.15 s import, only this fit needs it
    lo, hi = prob.lb, prob.ub
    p0 = np.clip(p0, lo, hi)
    if fixed_alpha is None:
        return least_squares(prob.resid, p0, bounds=(lo, hi), x_scale="jac", method="trf")
    free, p = np.arange(p0.size) != 1, p0.copy()
    p[1] = fixed_alpha

    def res(q):
        p[free] = q
        return prob.resid(p)
    r = least_squares(res, p0[free], bounds=(lo[free], hi[free]), x_scale="jac")
    p[free] = r.x
    return p.copy(), 2.0 * r.cost


def _profile_interval(prob, p, chi2_min, target, start):
    """Profile-likelihood interval: alpha where the refitted chi2 rises by `target`, by a
    secant in sqrt(delta chi2) from each covariance bound (open side: alpha's bound)."""
    amin, out = 1e-6 * prob.a0, []
    for a in start:
        q = p.copy()
        for _ in range(8):
            a = min(max(a, amin), prob.amax)
            q, chi2 = _solve(prob, q, fixed_alpha=a)
            ratio = math.sqrt(max(chi2 - chi2_min, 1e-12) / target)
            if abs(ratio - 1.0) < 0.01 or (ratio < 1.0 and a in (amin, prob.amax)):
                break
            a = p[1] + (a - p[1]) / ratio
        out.append(float(a))
    return tuple(out)


def _strip_var(prob, p, A, jac):
    """Cluster-robust variance of alpha [rad^2] and dof from strip influences ``A J^T e_j``
    (texture within a strip counts), blocked by 2, 4 ... strips [4]_ (max, >= 10 blocks)."""
    pr = prob.prof
    e = np.nan_to_num(pr.strip_counts[:, prob.ok] / pr.counts[prob.ok]
                      * (pr.strip_means[:, prob.ok] - prob.curve(p)) / prob.se)
    z, levels = e @ jac[:prob.x.size] @ A[:, 1], []
    while z.size >= 10 or not levels:
        k = z.size
        levels.append((k / max(k - 1, 1) * float(np.sum(z * z)), max(k - 1, 1)))
        z = z[:k // 2 * 2].reshape(-1, 2).sum(1)
    return max(levels)


def _plateau_flags(prob, p, frac):
    """`plateaus_slope` when a plateau's weighted line has a significant, real slope."""
    out, step = [], abs(p[3] - p[2])
    for name, sel in (("shadow", frac < 1e-3), ("lit", frac > 1.0 - 1e-3)):
        if sel.sum() < 5:
            continue
        x, y = prob.x[sel], prob.y[sel]
        (b, a), cov = np.polyfit(x, y, 1, w=1.0 / prob.se[sel], cov="unscaled")
        chi2 = np.sum(((y - a - b * x) / prob.se[sel]) ** 2) / (sel.sum() - 2)
        se, change = math.sqrt(max(chi2, 1.0) * cov[0, 0]), abs(b) * np.ptp(x) / step
        if abs(b) > SLOPE_T * se and change > SLOPE_MIN_EFFECT:
            out.append(Flag("plateaus_slope", f"the {name} plateau changes by {100 * change:.1f}"
                            f"% of the step over {np.ptp(x):.0f} px ({abs(b) / se:.1f} sd): "
                            f"flat-field the image or narrow the window (half_length)"))
    return out


def _fit_flags(prob, p, width, blur):
    """The fit's flags, and the edge's wander along its length beyond noise [px]."""
    flags, frac = [], (prob.curve(p) - p[2]) / (p[3] - p[2])
    limit = MAX_BLUR_FRACTION if prob.blur is None else GIVEN_BLUR_FRACTION
    if width < MIN_WIDTH_PX or blur > limit * width:
        flags.append(Flag("penumbra_unresolved", f"penumbra {width:.2f} px, blur {blur:.2f} px "
                          f"sd (need >= {MIN_WIDTH_PX:g} px, blur < {limit:.2g} x width): get "
                          f"closer or a higher edge, or give --blur-px from a sharp edge"))
    line = _strip_line(prob.prof, p[2], p[3], 0.5 * width + 3.0 * blur + 2.0)
    _, d, res, B, _ = line or (0, np.full(2, np.nan), np.full(3, np.nan), 0.0, 0)
    noise = math.sqrt(np.mean(np.diff(res) ** 2) / 2.0)         # a tilt smears as a bend:
    excess = math.sqrt(max(float(np.var(d)) - noise ** 2, 0.0))  # nan if too few strips
    if excess > max(2.0 * noise, STRAIGHT_FRACTION * width):
        flags.append(Flag("edge_not_straight", f"the edge wanders {excess:.2f} px RMS along "
                          f"its length ({100 * excess / width:.0f}% of the penumbra; tilt "
                          f"{1e3 * B:.2f} mrad): use a straight stretch, re-run find_edge"))
    return flags + _plateau_flags(prob, p, frac), excess


def _u_shift(prob, p, A, jac, u_range):
    """Largest move of alpha [rad] when u moves by +-`u_range` (within [0, 1]): the fit's
    linear response ``-(J^T J)^-1 J^T dr`` to the whole change of the curve."""
    moves = [0.0]
    for u in (max(prob.u - u_range, 0.0), min(prob.u + u_range, 1.0)):
        if u != prob.u:
            dr = (edge_profile(prob.x, **{**prob.args(p), "u": u}) - prob.curve(p)) / prob.se
            moves.append(abs(float((A @ (jac.T @ dr))[1])))
    return max(moves)


def fit_penumbra(profile, *, H, theta, ground_scale, u=U_VISIBLE, blur_px=None, blur_sd_px=0.0,
                 confidence=0.95, H_rel_sd=0.0, scale_rel_sd=0.0, theta_sd_rad=0.0,
                 check_interval=True, u_range=U_VISIBLE_RANGE):
    """Fit the sun's angular radius to a measured penumbra profile.

    Weighted least squares of :func:`edge_profile` (pixel box and bin spread added to the
    blur) for edge position, levels, alpha and, unless given, the blur. The covariance
    interval [2]_ (scaled by the larger of chi2/dof and the blocked strip variance; t
    quantile) is checked by the profile likelihood [3]_, which follows the skewed chi2 of
    a penumbra near the blur or the pixel: the hull of both, plus systematics.

    Parameters
    ----------
    profile, H, ground_scale, theta, u : Profile, float
        From :func:`measure_profile`; edge height [m]; ground size of a pixel [m/px];
        theta [rad] and u as in the module docstring.
    blur_px, blur_sd_px : float or None, float
        Known lens blur (sd), held fixed (None fits it), and its uncertainty [px].
    confidence, check_interval : float, bool
        Two-sided confidence; compute the profile-likelihood interval (4-16 refits).
    H_rel_sd, scale_rel_sd, theta_sd_rad : float
        Relative sd of H and of the scale [unitless]; sd of theta [rad].
    u_range : float
        How far the true limb darkening may be from `u`, +- [unitless]; default
        :data:`U_VISIBLE_RANGE` (a band anywhere in the visible); 0 for a known disk.

    Returns
    -------
    PenumbraFit
        Flags ``penumbra_unresolved`` (alpha None), ``edge_not_straight``, ``plateaus_slope``.
    """
    if not (H > 0 and ground_scale > 0):
        raise InputValueError(f"need H > 0 m, ground scale > 0 m/px: {H!r}, {ground_scale!r}")
    prob = _Problem(profile, H / ground_scale, theta, u, blur_px)
    r = _solve(prob, prob.p0)
    p, chi2, dof = r.x, 2.0 * float(r.cost), int(r.fun.size - r.x.size)
    A = np.linalg.pinv(r.jac.T @ r.jac)
    var_strips, dof_strips = _strip_var(prob, p, A, r.jac)
    inflate = max(1.0, chi2 / max(dof, 1), var_strips / A[1, 1])
    se, tq = math.sqrt(A[1, 1] * inflate), t_quantile(confidence, min(dof, dof_strips))
    cov_ci = (p[1] - tq * se, p[1] + tq * se)
    prof_ci = (_profile_interval(prob, p, chi2, tq * tq * inflate, cov_ci)
               if check_interval else None)
    lo, hi = (min(cov_ci[0], prof_ci[0]), max(cov_ci[1], prof_ci[1])) if prof_ci else cov_ci
    width, var_s = float(penumbra_width(prob.H, theta, p[1])), (0.25 - u * 7 / 60) / (1 - u / 3)
    sp, sm = 1.0 / math.cos(theta + p[1]) ** 2, 1.0 / math.cos(theta - p[1]) ** 2
    rel = (H_rel_sd, scale_rel_sd, (sm - sp) / (sp + sm) / p[1] * theta_sd_rad,  # fixed width;
           (blur_px or 0.0) * blur_sd_px / (var_s * width ** 2 / 4))  # fixed total variance
    sys = tq * p[1] * math.hypot(*rel)
    shift = _u_shift(prob, p, A, r.jac, u_range) if u_range else 0.0  # a bound: added linearly
    ci = (max(p[1] - math.hypot(p[1] - lo, sys) - shift, 0.0),
          p[1] + math.hypot(hi - p[1], sys) + shift)
    blur = math.sqrt(p[4]) if blur_px is None else float(blur_px)
    flags, excess = _fit_flags(prob, p, width, blur)
    bad = any(f.name == "penumbra_unresolved" for f in flags)
    return PenumbraFit(None if bad else float(p[1]), None if bad else ci, float(p[1]),
                       cov_ci, prof_ci, (float(p[2]), float(p[3])), blur,
                       blur_px is None, width, excess, chi2, dof, tuple(flags), prob.args(p))


# --------------------------------------------------------- solid angle and K
def geometric_solid_angle(alpha):
    """Solid angle ``2 pi (1 - cos alpha) = 4 pi sin^2(alpha / 2)`` of a cap of angular
    radius alpha [rad] [sr] (the second form keeps precision for small alpha)."""
    return 4.0 * math.pi * np.sin(np.asarray(alpha, float) / 2.0) ** 2


def implied_luminance_ratio(ratio, ratio_ci, omega_geo, omega_geo_ci, theta_i=0.0,
                            V_lit=1.0, V_shadow=1.0):
    """K = L_sun / L_sky the photo implies, ``pi (r V_s - V_l) / (Omega cos i)``, and its
    interval: ``(K, (lo, hi))`` [unitless].

    The ratio (levels of two regions) and Omega (shape of a profile) are independent, so
    their log half-widths add in quadrature on each side (the corners ``K(r_lo, Omega_hi)``,
    ``K(r_hi, Omega_lo)`` would make two 95% intervals a ~99.8% one).

    Parameters
    ----------
    ratio, ratio_ci, omega_geo, omega_geo_ci : float, (float, float)
        Lit/shadow ratio and its interval [unitless]; geometric solid angle and its [sr].
    theta_i, V_lit, V_shadow : float
        Incidence angle [rad] (horizontal ground: the true zenith angle, not the projected
        one); sky view factors [unitless]. Lower bound 0 if r_lo has no sun signal.
    """
    s_lo, s, s_hi = (r * V_shadow - V_lit for r in (ratio_ci[0], ratio, ratio_ci[1]))
    if s <= 0 or not omega_geo > 0:
        raise InputValueError(f"no sun signal: ratio {ratio!r} must exceed V_lit/V_shadow = "
                              f"{V_lit / V_shadow:.4g}, and Omega {omega_geo!r} sr be > 0")
    k = math.pi * s / (omega_geo * math.cos(theta_i))
    d_om = math.log(omega_geo / omega_geo_ci[0]) if omega_geo_ci[0] > 0 else math.inf
    hi = k * math.exp(math.hypot(math.log(s_hi / s), d_om))
    lo = k * math.exp(-math.hypot(math.log(s / s_lo), math.log(omega_geo_ci[1] / omega_geo))
                      ) if s_lo > 0 else 0.0
    return k, (lo, hi)


def geometry_disagreement(omega_photo, omega_photo_ci, omega_geo, omega_geo_ci):
    """A ``geometry_disagreement`` Flag if each Omega [sr] is outside the other's interval."""
    if (omega_geo_ci[0] <= omega_photo <= omega_geo_ci[1]
            or omega_photo_ci[0] <= omega_geo <= omega_photo_ci[1]):
        return None
    return Flag("geometry_disagreement", f"photometric Omega {omega_photo:.3g} sr, geometric "
                f"{omega_geo:.3g} sr: beyond both intervals; the assumed K is off (see the "
                f"implied K), or the regions, sky view or edge height")

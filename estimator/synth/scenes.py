"""Synthetic shadow scenes from known truth, written as real DNG/EXR/JPEG files.

Scene: horizontal ground seen from above (orthographic), lit by a sun disk of
solid angle Omega at zenith angle theta and a uniform sky, with an opaque
half-plane occluder at height h whose edge casts a straight shadow. The
penumbra is the visible fraction of the sun disk at each ground point,
computed from the disk geometry (not a blur). Irradiance is in units of
``pi * L_sky``: ``V_shadow`` in full shadow and ``K*Omega*cos(theta)/pi + V_lit``
in full sun (docs/physics.md).

Camera: exposure, a Bayer CFA with per-channel gains, black and white levels,
clipping, shot noise (gain in e-/DN), read noise (DN) and quantisation.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace

import numpy as np

from .. import radiometry as rad
from ..colour.spectral import spectral_scene
from ..constants import SUN_SOLID_ANGLE_SR, TEXTBOOK_LUMINANCE_RATIO
from ..errors import InputValueError
from ..lens.vignetting import lensfun_profile
from ..measure.regions import parse_region_list, rasterize
from ..penumbra.profile import disk_visible_fraction_ld
from .files import (OUTPUT_EXTENSIONS, display_encode, dng_bytes, grey_world_matrix,  # noqa: F401
                    sidecar_path, srgb_encode, write_oiio, write_scene)
from .sources import SPECTRAL_INSTALL, spectral_missing, validate_sources  # noqa: F401

__all__ = ["SceneSpec", "CameraSpec", "SyntheticScene", "CFA_PATTERNS", "NOISE_PRESETS",
           "PRESETS", "disk_visible_fraction", "penumbra_width_px", "render_scene",
           "write_scene", "srgb_encode", "display_encode"]

#: CFA tile per pattern name, as channel indices 0=R, 1=G, 2=B, 3=G2 (LibRaw's RGBG).
CFA_PATTERNS = {
    "RGGB": np.array([[0, 1], [3, 2]], np.uint8),
    "BGGR": np.array([[2, 3], [1, 0]], np.uint8),
    "GRBG": np.array([[1, 0], [2, 3]], np.uint8),
    "GBRG": np.array([[3, 2], [0, 1]], np.uint8),
}

#: name -> (gain [e-/DN], read noise [DN]); None gain means no noise at all.
NOISE_PRESETS = {"none": (None, 0.0), "low": (4.0, 1.0), "medium": (1.0, 3.0),
                 "high": (0.25, 8.0)}


@dataclass(frozen=True)
class SceneSpec:
    """What is in front of the camera. Lengths in pixels of ground, angles in radians.

    Attributes
    ----------
    width, height : int
        Image size. [px]
    solid_angle_sr : float
        Sun solid angle. [sr]
    luminance_ratio : float
        Sun/sky luminance ratio K. [unitless]
    sun_zenith_rad : float
        Sun zenith angle (the ground is horizontal). [rad]
    sky_view_lit, sky_view_shadow : float
        Sky view factors. [unitless]
    shadow_fraction : float
        Fraction of the image width on the shadow side of the edge. [unitless]
    edge_angle_rad : float
        Rotation of the shadow edge from vertical. [rad]
    occluder_height_px : float
        Height of the occluder's edge above the ground. [px]
    texture : str
        ``uniform``, ``noise`` (log-normal field) or ``tiles`` (materials).
    albedo : float
        Mean albedo. [unitless]
    texture_contrast : float
        Standard deviation of log albedo (noise) or the spread of tile albedos.
    texture_scale_px : float
        Correlation length of the noise texture / tile size. [px]
    vignetting : float
        Fractional fall-off at the image corners (0 = none).
    gradient : float
        Fractional linear illumination change across the image width.
    seed : int
    spectrum : {'grey', 'daylight'}
        ``grey``: sun and sky of one colour, every channel sees the same ratio.
        ``daylight``: clear-sky SPCTRL2 sun and sky spectra through `camera_model`'s
        sensitivities onto `surface` (needs ``sunangle[spectral]``); the ratio
        is then the illuminance (CIE Y) ratio and the channels differ.
    camera_model : str
        Camera sensitivities (:func:`estimator.colour.spectral.camera_names`).
    surface : str
        Reflectance (:func:`estimator.colour.spectral.surface_names`: ``grey`` or a ColorChecker patch).
    turbidity : float
        Aerosol optical depth at 500 nm of the clear sky. [unitless]
    limb_darkening : float
        Linear limb-darkening coefficient u of the sun's disk, I(mu)/I(1) = 1 - u(1 - mu)
        (about 0.6 in the visible; 0 = a uniform disk, the default). [unitless]
    blur_px : float
        Lens blur of the penumbra: Gaussian sd across the edge (0 = sharp). [px]
    lens : (make, model, lens model, focal length [mm], f-number) or None
        Vignette with this lens's lensfun profile (needs ``sunangle[lenses]``); the
        DNG then carries these EXIF tags, so the correction finds the same profile.
    """

    width: int = 800
    height: int = 600
    solid_angle_sr: float = 4.0 * math.pi / TEXTBOOK_LUMINANCE_RATIO
    luminance_ratio: float = TEXTBOOK_LUMINANCE_RATIO
    sun_zenith_rad: float = 0.0
    sky_view_lit: float = 1.0
    sky_view_shadow: float = 1.0
    shadow_fraction: float = 0.5
    edge_angle_rad: float = 0.0
    occluder_height_px: float = 300.0
    texture: str = "uniform"
    albedo: float = 0.3
    texture_contrast: float = 0.0
    texture_scale_px: float = 6.0
    vignetting: float = 0.0
    gradient: float = 0.0
    seed: int = 0
    spectrum: str = "grey"
    limb_darkening: float = 0.0
    blur_px: float = 0.0
    lens: tuple | None = None
    camera_model: str = "Nikon 5100 (NPL)"
    surface: str = "grey"
    turbidity: float = 0.1

    @property
    def ratio(self):
        """True lit/shadow irradiance ratio. [unitless]"""
        return rad.ratio_from_solid_angle(self.solid_angle_sr, self.luminance_ratio,
                                          self.sun_zenith_rad, self.sky_view_lit,
                                          self.sky_view_shadow)

    @property
    def sun_radius_rad(self):
        return rad.cap_half_angle(self.solid_angle_sr)


@dataclass(frozen=True)
class CameraSpec:
    """How the camera turns scene radiance into raw counts.

    Attributes
    ----------
    cfa : str
        ``RGGB``, ``BGGR``, ``GRBG`` or ``GBRG``.
    channel_gains : (float, float, float)
        Relative R, G, B sensitivity (both greens share G).
    black_level : int or (int, int, int, int)
        Black level, one value or one per CFA cell in reading order. [DN]
    white_level : int
        Saturation level (16-bit storage). [DN]
    lit_level : float
        Median lit green signal as a fraction of (white - black).
    clip_fraction : float or None
        If set, expose so that this fraction of lit-region pixels clips
        (overrides lit_level).
    gain_e_per_dn : float or None
        Conversion gain; None for no noise at all. [e-/DN]
    read_noise_dn : float
        Read noise standard deviation. [DN]
    """

    cfa: str = "RGGB"
    channel_gains: tuple = (0.55, 1.0, 0.75)
    black_level: object = 256
    white_level: int = 16383
    lit_level: float = 0.45
    clip_fraction: float | None = None
    gain_e_per_dn: float | None = 1.0
    read_noise_dn: float = 3.0

    def black_tile(self):
        b = np.atleast_1d(np.asarray(self.black_level, dtype=float))
        if b.size == 1:
            b = np.repeat(b, 4)
        if b.size != 4:
            raise InputValueError(f"black level must be one value or four, got {self.black_level!r}")
        return b.reshape(2, 2)


@dataclass(frozen=True)
class SyntheticScene:
    """A rendered scene: raw counts, the noise-free signal and the truth.

    Attributes
    ----------
    counts : (M, N) uint16 ndarray
        Raw mosaic with black level and noise, clipped at the white level.
    signal : (M, N) float32 ndarray
        Noise-free mosaic signal as a fraction of (white - black), unclipped.
    radiance : (M, N) float32 ndarray
        Scene radiance (irradiance x albedo x shading) before the camera; ``rgb``
        is derived from it for EXR/display output.
    irradiance : (M, N) float32 ndarray
        Irradiance in units of pi*L_sky (before albedo and vignetting); in a
        ``daylight`` scene, the green channel's relative irradiance.
    sun_fraction : (M, N) float32 ndarray
        Visible fraction of the sun disk.
    regions : dict
        ``{"lit": [...], "shadow": [...]}`` region specs clear of the penumbra.
    xyz_to_camera : (3, 3) ndarray or None
        The camera's colour matrix for the DNG (None: the grey-world one).
    spectral : SpectralScene or None
        The spectral rendering of a ``daylight`` scene (channel levels, truth).
    """

    spec: SceneSpec
    camera: CameraSpec
    counts: np.ndarray = field(repr=False)
    signal: np.ndarray = field(repr=False)
    radiance: np.ndarray = field(repr=False)
    irradiance: np.ndarray = field(repr=False)
    sun_fraction: np.ndarray = field(repr=False)
    exposure: float
    regions: dict
    penumbra_width_px: float
    clipped_fraction_lit: float
    xyz_to_camera: np.ndarray | None = field(default=None, repr=False)
    spectral: object = field(default=None, repr=False)

    @property
    def rgb(self):
        """(M, N, 3) float32 noise-free linear camera RGB signal (on demand: 12 bytes/px)."""
        if self.spectral is not None:
            shadow, lit = _channel_levels(self.spectral)
            frac = self.sun_fraction[..., None]
            levels = shadow[None, None, :] + frac * (lit - shadow)[None, None, :]
            return (self.surface_factor[..., None] * levels * np.float32(self.exposure)).astype(
                np.float32)
        gains = np.asarray(self.camera.channel_gains, np.float32) * np.float32(self.exposure)
        return self.radiance[..., None] * gains[None, None, :]

    @property
    def surface_factor(self):
        """(M, N) albedo texture times shading: what multiplies each channel's irradiance."""
        return self.radiance / self.irradiance

    def truth(self):
        s = self.spec
        extra = {}
        if self.spectral is not None:
            sp = self.spectral
            extra = {**{f"channel_ratio_{c}": float(v) for c, v in zip("RGB", sp.channel_ratios)},
                     "camera_luminance_ratio": float(sp.camera_luminance_ratio),
                     "reflected_luminance_ratio": float(sp.reflected_luminance_ratio)}
        return {
            "ratio": s.ratio,
            "solid_angle_sr": s.solid_angle_sr,
            "luminance_ratio": s.luminance_ratio,
            "sun_zenith_deg": math.degrees(s.sun_zenith_rad),
            "sky_view_lit": s.sky_view_lit,
            "sky_view_shadow": s.sky_view_shadow,
            "sun_angular_radius_deg": math.degrees(s.sun_radius_rad),
            "penumbra_width_px": self.penumbra_width_px,
            "clipped_fraction_lit": self.clipped_fraction_lit,
            **extra,
        }

    def sidecar(self, image_name, command=None):
        spec = asdict(self.spec)
        for k in ("sun_zenith_rad", "edge_angle_rad"):
            spec[k.replace("_rad", "_deg")] = math.degrees(spec.pop(k))
        cam = asdict(self.camera)
        cam["channel_gains"] = list(cam["channel_gains"])
        return {
            "format": "estimator-scene/1",
            "image": image_name,
            "truth": self.truth(),
            "scene": spec,
            "camera": {**cam, "exposure": self.exposure},
            "regions": self.regions,
            "command": command,
        }


# ---------------------------------------------------------------- geometry
def disk_visible_fraction(offset):
    """Visible area fraction of a unit disk whose centre lies `offset` radii past a straight edge.

    ``f(d) = 1/2 + (d*sqrt(1 - d^2) + arcsin(d)) / pi`` for -1 <= d <= 1, 0 below
    and 1 above: the area of a circular segment over the disk's area.
    """
    d = np.clip(np.asarray(offset, dtype=float), -1.0, 1.0)
    return 0.5 + (d * np.sqrt(1.0 - d * d) + np.arcsin(d)) / math.pi


def penumbra_width_px(occluder_height_px, sun_zenith_rad, sun_radius_rad):
    """Ground width of the penumbra of a straight edge at height h, perpendicular to the sun azimuth.

    ``h * (tan(theta + alpha) - tan(theta - alpha))``, about 2*h*tan(alpha) at zenith. [px]
    """
    h, t, a = occluder_height_px, sun_zenith_rad, sun_radius_rad
    return h * (math.tan(t + a) - math.tan(t - a))


def _edge_coordinate(spec):
    """Signed distance of pixel centres from the penumbra's centre line, + toward the sun. [px]

    Broadcastable: (1, W) for a vertical edge, (H, W) otherwise.
    """
    y = (np.arange(spec.height) + 0.5 - spec.height / 2.0)[:, None]
    x = (np.arange(spec.width) + 0.5 - spec.shadow_fraction * spec.width)[None, :]
    c, s = math.cos(spec.edge_angle_rad), math.sin(spec.edge_angle_rad)
    return x * c if s == 0 else x * c + y * s


def _sun_fraction(u, spec):
    """Visible sun fraction at edge coordinate u (the occluder edge above u_e, height h)."""
    h, t, a = spec.occluder_height_px, spec.sun_zenith_rad, spec.sun_radius_rad
    # the occluder edge sits above ground at u = h*tan(t) (penumbra centre at u = 0);
    # a point at u sees the edge at zenith angle zeta, and the sun centre beta = t - zeta past it.
    # Outside the band u_lo < u < u_hi the sun is wholly hidden or wholly seen.
    u_lo, u_hi = h * (math.tan(t) - math.tan(t + a)), h * (math.tan(t) - math.tan(t - a))
    frac = (u >= u_hi).astype(np.float32)
    band = (u > u_lo) & (u < u_hi)
    zeta = np.arctan((h * math.tan(t) - u[band]) / h)
    if spec.limb_darkening:
        frac[band] = disk_visible_fraction_ld((t - zeta) / a, spec.limb_darkening)
    else:
        frac[band] = disk_visible_fraction((t - zeta) / a)
    if spec.blur_px > 0:
        frac = _blur_across_edge(u, frac, spec.blur_px)
    return frac


def _blur_across_edge(u, frac, sd):
    """A Gaussian lens blur of the sun fraction, which varies only across the edge (along u)."""
    lo, hi = float(u.min()) - 5 * sd, float(u.max()) + 5 * sd
    grid = np.arange(lo, hi, min(0.25, sd / 4))
    order = np.argsort(u.ravel())
    f = np.interp(grid, u.ravel()[order], frac.ravel()[order])
    k = np.arange(-int(4 * sd / (grid[1] - grid[0])) - 1, int(4 * sd / (grid[1] - grid[0])) + 2)
    w = np.exp(-0.5 * (k * (grid[1] - grid[0]) / sd) ** 2)
    fb = np.convolve(np.pad(f, k.size // 2, mode="edge"), w / w.sum(), mode="valid")
    return np.interp(u, grid, fb).astype(np.float32)


def _albedo(spec, rng):
    """Albedo map (H, W) float32, or a scalar for a uniform surface."""
    shape = (spec.height, spec.width)
    if spec.texture == "uniform" or spec.texture_contrast == 0:
        if spec.texture not in ("uniform", "noise", "tiles"):
            raise InputValueError(f"unknown texture {spec.texture!r}; use uniform, noise or tiles")
        return np.float32(spec.albedo)
    if spec.texture == "noise":
        from scipy import ndimage  # lazy: textured scenes only
        field_ = ndimage.gaussian_filter(rng.standard_normal(shape, dtype=np.float32),
                                         spec.texture_scale_px, mode="wrap")
        field_ *= np.float32(spec.texture_contrast / field_.std())
        field_ -= np.float32(spec.texture_contrast**2 / 2)
        np.exp(field_, out=field_)
        field_ *= np.float32(spec.albedo)
        return field_
    if spec.texture == "tiles":
        size = max(int(round(spec.texture_scale_px)), 2)
        ny, nx = -(-spec.height // size), -(-spec.width // size)
        levels = spec.albedo * np.exp(spec.texture_contrast * np.array([-1.0, 0.0, 1.0]))
        tiles = levels.astype(np.float32)[rng.integers(0, levels.size, (ny, nx))]
        tiles = np.repeat(np.repeat(tiles, size, axis=0), size, axis=1)
        return np.ascontiguousarray(tiles[: spec.height, : spec.width])
    raise InputValueError(f"unknown texture {spec.texture!r}; use uniform, noise or tiles")


def _shading(spec):
    """Vignetting times illumination gradient (camera and sky-side, both multiplicative).

    A scalar 1 when there is neither; otherwise broadcastable to (H, W).
    """
    lens = np.float32(1.0)
    if spec.lens is not None:
        make, model, lens_model, focal, f_number = spec.lens
        lens = lensfun_profile(make, model, lens_model, focal, f_number, None,
                               (spec.height, spec.width)).full().astype(np.float32)
    if spec.vignetting == 0 and spec.gradient == 0:
        return lens
    xn = ((np.arange(spec.width) + 0.5) / spec.width - 0.5)[None, :].astype(np.float32)
    yn = ((np.arange(spec.height) + 0.5) / spec.height - 0.5)[:, None].astype(np.float32)
    r2 = (xn**2 + yn**2) / np.float32(0.5)  # 1 at the corners
    return lens * (1.0 - np.float32(spec.vignetting) * r2) * (1.0 + np.float32(spec.gradient) * xn)


def flat_frame(scene, level=0.5, seed=None):
    """The flat-field frame of a scene's camera and lens: uniform light, its vignetting, noise.

    Returns raw counts (M, N) uint16 for :func:`estimator.synth.files.dng_bytes`.
    """
    spec, cam = scene.spec, scene.camera
    shading = np.broadcast_to(_shading(spec), (spec.height, spec.width))
    pattern = CFA_PATTERNS[cam.cfa]
    g = np.array([cam.channel_gains[0], cam.channel_gains[1], cam.channel_gains[2],
                  cam.channel_gains[1]], np.float32)
    gains = np.tile(g[pattern] / g.max(), (spec.height // 2, spec.width // 2))
    black = np.tile(cam.black_tile().astype(np.float32), (spec.height // 2, spec.width // 2))
    dn = np.float32(level) * shading * gains * (np.float32(cam.white_level) - black)
    if cam.gain_e_per_dn is not None:
        dn = _noisy_dn(dn, cam, np.random.default_rng(spec.seed + 7 if seed is None else seed))
    return np.clip(np.rint(dn + black), 0, cam.white_level).astype(np.uint16)


def _noisy_dn(dn, camera, rng):
    """Shot noise (Poisson in electrons; its Gaussian limit above 50 e-) and read noise. [DN]"""
    g = camera.gain_e_per_dn
    lam = np.clip(dn, 0, None) * np.float32(g)
    small = lam < 50.0
    if small.any():
        e = np.empty_like(lam)
        e[small] = rng.poisson(lam[small])
        big = ~small
        e[big] = lam[big] + np.sqrt(lam[big]) * rng.standard_normal(int(big.sum()), dtype=np.float32)
    else:
        # same mean and variance as Poisson; skewness 1/sqrt(lam) < 0.14
        e = rng.standard_normal(lam.shape, dtype=np.float32)
        e *= np.sqrt(lam)
        e += lam
    e /= np.float32(g)
    if camera.read_noise_dn > 0:
        e += rng.standard_normal(e.shape, dtype=np.float32) * np.float32(camera.read_noise_dn)
    return e


#: Largest synthetic image: rendering takes about 20 bytes per pixel. [px]
MAX_SYNTH_PIXELS = 200_000_000


def _validate(spec, cam):
    # LibRaw refuses DNGs smaller than 22 px on a side
    if spec.width < 32 or spec.height < 32 or spec.width % 2 or spec.height % 2:
        raise InputValueError(f"image size must be even and at least 32x32, got "
                              f"{spec.width}x{spec.height}")
    if spec.width * spec.height > MAX_SYNTH_PIXELS:
        raise InputValueError(f"image size {spec.width}x{spec.height} is over "
                              f"{MAX_SYNTH_PIXELS / 1e6:.0f} MP (about 20 bytes a pixel to render)")
    if not (spec.seed >= 0 and int(spec.seed) == spec.seed):
        raise InputValueError(f"seed must be a whole number >= 0, got {spec.seed}")
    if not (spec.texture_contrast >= 0 and math.isfinite(spec.texture_contrast)):
        raise InputValueError(f"texture contrast must be >= 0, got {spec.texture_contrast}")
    if not 0 < spec.texture_scale_px <= max(spec.width, spec.height):
        raise InputValueError(f"texture scale must be in (0, {max(spec.width, spec.height)}] px, "
                              f"got {spec.texture_scale_px}")
    if not (spec.solid_angle_sr > 0 and spec.luminance_ratio > 0):
        raise InputValueError("solid angle and K must be > 0")
    # the penumbra must be a real band inside the frame: both disk limbs above the horizon
    alpha = spec.sun_radius_rad
    if not 0 <= spec.sun_zenith_rad < math.pi / 2 - alpha:
        raise InputValueError(f"sun zenith {math.degrees(spec.sun_zenith_rad):.4g} deg leaves no "
                              f"penumbra on the ground; use 0 to {90 - math.degrees(alpha):.2f} deg")
    width = penumbra_width_px(spec.occluder_height_px, spec.sun_zenith_rad, alpha)
    if not width < 0.25 * spec.width:
        raise InputValueError(f"the penumbra would be {width:.0f} px wide, more than a quarter of "
                              f"the {spec.width} px frame: lower the occluder or the sun zenith")
    if cam.cfa not in CFA_PATTERNS:
        raise InputValueError(f"unknown CFA pattern {cam.cfa!r}; use one of {', '.join(CFA_PATTERNS)}")
    if not 0.0 < spec.shadow_fraction < 1.0:
        raise InputValueError(f"shadow fraction must be in (0, 1), got {spec.shadow_fraction}")
    if not 0 <= spec.vignetting < 1 or not -1 < spec.gradient < 1:
        raise InputValueError("vignetting must be in [0, 1) and gradient in (-1, 1)")
    if cam.clip_fraction is not None and not 0.0 <= cam.clip_fraction < 1.0:
        raise InputValueError(f"clip fraction must be in [0, 1), got {cam.clip_fraction}")
    if not 0 < cam.lit_level <= 1:
        raise InputValueError(f"lit level must be in (0, 1], got {cam.lit_level}")
    if not 0 < cam.white_level <= 65535 or np.any(cam.black_tile() >= cam.white_level):
        raise InputValueError("white level must be in (black level, 65535]")
    if spec.occluder_height_px <= 0:
        raise InputValueError("occluder height must be > 0")
    if spec.spectrum not in SPECTRA:
        raise InputValueError(f"unknown spectrum {spec.spectrum!r}; use one of {', '.join(SPECTRA)}")
    if spec.spectrum == "daylight" and not 0 < spec.turbidity <= 2:
        raise InputValueError(f"turbidity must be in (0, 2], got {spec.turbidity}")
    validate_sources(spec)


#: Sun and sky light of a synthetic scene: one colour, or clear-sky spectra.
SPECTRA = ("grey", "daylight")


def _regions(spec, width_px, margin_px):
    """Lit and shadow regions, `margin_px` clear of the penumbra and of the image border."""
    half = width_px / 2.0 + margin_px
    border = max(4, int(0.04 * min(spec.width, spec.height)))
    box = [(border, border), (spec.width - border, border),
           (spec.width - border, spec.height - border), (border, spec.height - border)]
    xc, yc = spec.shadow_fraction * spec.width, spec.height / 2.0
    c, s = math.cos(spec.edge_angle_rad), math.sin(spec.edge_angle_rad)

    def side(sign):
        # keep points with sign*u >= half, u = (x - xc)*c + (y - yc)*s
        def u(p):
            return sign * ((p[0] - xc) * c + (p[1] - yc) * s) - half
        return _clip_polygon(box, u)

    lit, shadow = side(+1.0), side(-1.0)
    out = {}
    for name, poly in (("lit", lit), ("shadow", shadow)):
        if len(poly) < 3:
            raise InputValueError(f"no room for a {name} region clear of the penumbra; "
                                  "move the edge (shadow fraction) or lower the occluder")
        xs, ys = [p[0] for p in poly], [p[1] for p in poly]
        if spec.edge_angle_rad == 0.0:
            out[name] = [{"rect": [int(math.ceil(min(xs))), int(math.ceil(min(ys))),
                                   int(math.floor(max(xs))), int(math.floor(max(ys)))]}]
        else:
            out[name] = [{"polygon": [[round(px, 2), round(py, 2)] for px, py in poly]}]
    return out


def _clip_polygon(poly, f):
    """Sutherland-Hodgman: the part of a convex polygon where f(p) >= 0 (f affine)."""
    out = []
    for i, p in enumerate(poly):
        q = poly[(i + 1) % len(poly)]
        fp, fq = f(p), f(q)
        if fp >= 0:
            out.append(p)
        if (fp >= 0) != (fq >= 0):
            t = fp / (fp - fq)
            out.append((p[0] + t * (q[0] - p[0]), p[1] + t * (q[1] - p[1])))
    return out


def _region_mask(spec, regions, name):
    return rasterize(parse_region_list(regions[name], name), (spec.height, spec.width))


# --------------------------------------------------------------- rendering
def _channel_levels(sp):
    """Shadow and lit camera responses (3,) of a spectral scene, normalised to the shadow's G."""
    shadow = np.asarray(sp.shadow_rgb, np.float32) / np.float32(sp.shadow_rgb[1])
    lit = np.asarray(sp.lit_rgb, np.float32) / np.float32(sp.shadow_rgb[1])
    return shadow, lit


def _spectral_mosaic(spec, frac, pattern, shape, rng):
    """The mosaic of a daylight scene: each channel's irradiance from its own sun and sky.

    A channel's irradiance is ``shadow_c + frac * (lit_c - shadow_c)``, its shadow
    and lit responses from :func:`estimator.colour.spectral.spectral_scene` rendered at
    the scene's illuminance ratio (which is then the truth).
    """
    sp = spectral_scene(math.degrees(spec.sun_zenith_rad), spec.camera_model, spec.surface,
                        illuminance_ratio=spec.ratio, sky_view_lit=spec.sky_view_lit,
                        sky_view_shadow=spec.sky_view_shadow,
                        aerosol_turbidity_500nm=spec.turbidity)
    shadow, lit = _channel_levels(sp)
    surface = np.broadcast_to(_albedo(spec, rng) * _shading(spec), shape)
    mosaic = np.empty(shape, np.float32)
    for i in range(2):
        for j in range(2):
            c = int(pattern[i, j]) if pattern[i, j] < 3 else 1  # G2 is green
            level = shadow[c] + np.broadcast_to(frac, shape)[i::2, j::2] * (lit[c] - shadow[c])
            np.multiply(surface[i::2, j::2], level, out=mosaic[i::2, j::2])
    irradiance = (shadow[1] + frac * (lit[1] - shadow[1])).astype(np.float32)
    return sp, mosaic, irradiance, np.broadcast_to(irradiance * surface, shape)


def render_scene(spec=SceneSpec(), camera=CameraSpec(), *, region_margin_px=None):
    """Render a scene and its camera image from known truth.

    Deterministic for a given ``spec.seed``.

    Returns
    -------
    SyntheticScene
    """
    _validate(spec, camera)
    rng = np.random.default_rng(spec.seed)
    shape = (spec.height, spec.width)
    frac = _sun_fraction(_edge_coordinate(spec), spec)
    width = penumbra_width_px(spec.occluder_height_px, spec.sun_zenith_rad, spec.sun_radius_rad)
    margin = region_margin_px if region_margin_px is not None else max(4.0, 0.05 * width + 4.0)
    regions = _regions(spec, width, margin)

    pattern = CFA_PATTERNS[camera.cfa]
    mosaic = np.empty(shape, np.float32)
    sp = None
    if spec.spectrum == "daylight":
        sp, mosaic, irradiance, radiance = _spectral_mosaic(spec, frac, pattern, shape, rng)
    else:
        sun = spec.luminance_ratio * spec.solid_angle_sr * math.cos(spec.sun_zenith_rad) / math.pi
        sky = spec.sky_view_shadow + frac * np.float32(spec.sky_view_lit - spec.sky_view_shadow)
        irradiance = (np.float32(sun) * frac + sky).astype(np.float32)
        radiance = np.broadcast_to(irradiance * _albedo(spec, rng) * _shading(spec), shape)
        gains = np.array([camera.channel_gains[0], camera.channel_gains[1],
                          camera.channel_gains[2], camera.channel_gains[1]], np.float32)
        for i in range(2):
            for j in range(2):
                np.multiply(radiance[i::2, j::2], gains[pattern[i, j]], out=mosaic[i::2, j::2])
    lit_mask = _region_mask(spec, regions, "lit")
    if camera.clip_fraction:
        exposure = 1.0 / np.quantile(mosaic[lit_mask], 1.0 - camera.clip_fraction)
    else:
        green = np.zeros(shape, bool)
        for i in range(2):
            for j in range(2):
                green[i::2, j::2] = pattern[i, j] in (1, 3)
        exposure = camera.lit_level / np.median(mosaic[lit_mask & green])
    signal = mosaic
    signal *= np.float32(exposure)

    black = np.tile(camera.black_tile().astype(np.float32), (spec.height // 2, spec.width // 2))
    dn = signal * (np.float32(camera.white_level) - black)
    if camera.gain_e_per_dn is not None:
        dn = _noisy_dn(dn, camera, rng)
    dn += black
    np.rint(dn, out=dn)
    counts = np.clip(dn, 0, camera.white_level).astype(np.uint16)
    clipped = float(np.mean(counts[lit_mask] >= camera.white_level))
    return SyntheticScene(spec=spec, camera=camera, counts=counts, signal=signal,
                          radiance=radiance, irradiance=np.broadcast_to(irradiance, shape),
                          sun_fraction=np.broadcast_to(frac, shape), exposure=float(exposure),
                          regions=regions, penumbra_width_px=float(width),
                          clipped_fraction_lit=clipped,
                          xyz_to_camera=None if sp is None else sp.xyz_to_camera, spectral=sp)


# ----------------------------------------------------------------- presets
#: The bundled sample scenes: name -> (SceneSpec, CameraSpec, file name).
PRESETS = {
    "textbook": (SceneSpec(seed=1), CameraSpec(gain_e_per_dn=4.0, read_noise_dn=2.0),
                 "textbook.dng"),
    # K = 400,000 and the sun 22.5 deg from zenith give the clear-sky ratio of about 9;
    # realsun and hard are spectral (clear-sky sun and sky through a Nikon's sensitivities),
    # textbook stays grey so that it reproduces the seed's r = 5 in every channel
    "realsun": (SceneSpec(solid_angle_sr=SUN_SOLID_ANGLE_SR, luminance_ratio=400_000.0,
                          sun_zenith_rad=math.radians(22.5), texture="noise",
                          texture_contrast=0.05, seed=2, spectrum="daylight"),
                CameraSpec(cfa="BGGR", gain_e_per_dn=2.0, read_noise_dn=3.0), "realsun.dng"),
    "hard": (SceneSpec(texture="tiles", texture_contrast=0.35, texture_scale_px=40,
                       vignetting=0.25, shadow_fraction=0.45, seed=3, spectrum="daylight"),
             CameraSpec(clip_fraction=0.15, gain_e_per_dn=1.0, read_noise_dn=4.0), "hard.dng"),
    "textbook_display": (SceneSpec(seed=1), CameraSpec(gain_e_per_dn=None, read_noise_dn=0.0),
                         "textbook_display.jpg"),
}


def preset(name):
    if name not in PRESETS:
        raise InputValueError(f"unknown preset {name!r}; use one of {', '.join(PRESETS)}")
    return PRESETS[name]


def with_overrides(spec, **kw):
    return replace(spec, **{k: v for k, v in kw.items() if v is not None})

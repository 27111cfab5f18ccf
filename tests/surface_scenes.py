"""Synthetic photos of materials in sun and shade, rendered spectrally (for the same-surface tests).

Each pixel is a material (a ColorChecker reflectance, the sky seen directly, or water
mirroring the sky) under clear-sky daylight (SPCTRL2, sun 30 deg from zenith) seen
through a Nikon D5100's sensitivities; the photo carries the colour matrix fitted to
that camera, as the bundled spectral samples do. Truth is known: which pixels are one
surface in sun and in shade, and which are not.
"""

import functools

import numpy as np

from estimator.colour import spectral as sp
from estimator.io.image import LinearImage, Metadata

CAMERA = "Nikon 5100 (NPL)"
RGGB = np.array([[0, 1], [3, 2]], np.uint8)
BLACK, WHITE = 512, 16383


@functools.lru_cache(maxsize=None)
def _light():
    day = sp.daylight_spectra(30.0)
    sens = sp.camera_sensitivities(CAMERA)[1]
    matrix = sp.fit_xyz_to_camera(sens).xyz_to_camera
    return day, sens, matrix


@functools.lru_cache(maxsize=None)
def response(material, light="sun"):
    """Camera R, G, B of a material: a surface under sun + sky (``sun``) or sky alone
    (``shade``); ``sky`` is the sky's radiance seen directly, ``water`` half of it mirrored."""
    day, sens, _ = _light()
    sky = day.diffuse_w_m2_nm
    if material in ("sky", "water"):
        rgb = sp.channel_responses(sky / np.pi, np.ones_like(sky), sens) * np.pi
        return tuple(rgb * (1.0 if material == "sky" else 0.5))
    rho = sp.surface_reflectance(material)[1]
    e = day.direct_w_m2_nm + sky if light == "sun" else sky
    return tuple(sp.channel_responses(e, rho, sens))


def _field(shape, rng, scale, sd):
    """A smooth log-normal texture: white noise averaged over `scale`-px cells, upsampled."""
    h, w = shape
    cells = rng.normal(0.0, sd, (h // scale + 2, w // scale + 2))
    up = np.repeat(np.repeat(cells, scale, 0), scale, 1)[:h, :w]
    return np.exp(up)


def render(layers, shape=(400, 600), seed=0, level=0.45, glints=0.0, shading=None):
    """A mosaic LinearImage of `layers`: [(bool mask (H, W), material, light, texture sd), ...].

    `level`: the brightest layer's green at this fraction of white. `glints`: the fraction
    of water pixels replaced by clipped specular highlights. `shading`: an (H, W) factor on
    every channel (vignetting, uneven light).
    """
    rng = np.random.default_rng(seed)
    h, w = shape
    rgb = np.zeros((3, h, w))
    for mask, material, light, sd in layers:
        tex = _field(shape, rng, 8, sd) if sd else np.ones(shape)
        for c, v in enumerate(response(material, light)):
            rgb[c][mask] = v * tex[mask]
    rgb /= max(response(m, li)[1] for _, m, li, _ in layers) / level
    if shading is not None:
        rgb *= shading
    chan = np.where(RGGB == 3, 1, RGGB)
    sig = np.empty(shape)
    for i in range(2):
        for j in range(2):
            sig[i::2, j::2] = rgb[chan[i, j], i::2, j::2]
    dn = sig * (WHITE - BLACK)
    dn += rng.normal(0.0, 1.0, shape) * np.sqrt(dn / 2.0 + 9.0)  # 2 e-/DN, 3 DN read noise
    if glints:  # on water, or on the sunlit layers when there is none
        wet = np.zeros(shape, bool)
        for mask, material, light, _ in layers:
            wet |= mask & (material == "water")
        if not wet.any():
            for mask, _, light, _ in layers:
                wet |= mask & (light == "sun")
        dn[wet & (rng.random(shape) < glints)] = WHITE
    counts = np.clip(np.rint(dn + BLACK), 0, WHITE).astype(np.uint16)
    md = Metadata(xyz_to_camera=tuple(map(tuple, _light()[2])),
                  color_matrix_source="the fitted Nikon D5100 matrix")
    return LinearImage.from_mosaic(counts, RGGB, black_level=BLACK, white_level=WHITE,
                                   metadata=md)


def rows(shape, y0, y1):
    m = np.zeros(shape, bool)
    m[y0:y1] = True
    return m


def cols(shape, x0, x1):
    m = np.zeros(shape, bool)
    m[:, x0:x1] = True
    return m


def landscape(shape=(400, 600), seed=0):
    """No shadow anywhere: sky (top), water with glints, sunlit grass (bottom)."""
    h = shape[0]
    return render([(rows(shape, 0, int(0.35 * h)), "sky", "sun", 0.02),
                   (rows(shape, int(0.35 * h), int(0.55 * h)), "water", "sun", 0.05),
                   (rows(shape, int(0.55 * h), h), "foliage", "sun", 0.15)],
                  shape, seed, glints=0.002)


def two_materials(left="neutral 8 (.23 D)", right="dark skin", light="sun", shape=(400, 600),
                  seed=1, sd=(0.05, 0.05)):
    """Two materials side by side, both in the same light."""
    w = shape[1]
    return render([(cols(shape, 0, w // 2), left, light, sd[0]),
                   (cols(shape, w // 2, w), right, light, sd[1])], shape, seed)


def sun_and_shade(material="neutral 5 (.70 D)", shape=(400, 600), seed=2, sd=0.05, gradient=0.0,
                  glints=0.0):
    """One surface, its left half in sun and its right half in shade (a real shadow edge),
    the light falling off by `gradient` from the left edge to the right (uneven light);
    `glints`: the fraction of sunlit pixels that are clipped highlights (a wet surface)."""
    w = shape[1]
    ramp = 1.0 - gradient * (np.arange(w) + 0.5) / w
    return render([(cols(shape, 0, w // 2), material, "sun", sd),
                   (cols(shape, w // 2, w), material, "shade", sd)], shape, seed,
                  shading=np.broadcast_to(ramp, shape) if gradient else None, glints=glints)


def write_dng(image, path):
    """`image` (from :func:`render`) as a real DNG with the fitted matrix as ColorMatrix1."""
    from estimator.synth.files import dng_bytes
    from estimator.synth.scenes import CameraSpec

    cam = CameraSpec(cfa="RGGB", black_level=BLACK, white_level=WHITE)
    path.write_bytes(dng_bytes(image.counts, cam, xyz_to_camera=_light()[2]))
    return path


def vignetting(shape, fall_off):
    """cos^4-like radial fall-off: 1 at the centre, 1 - `fall_off` at the corners."""
    h, w = shape
    y, x = np.mgrid[0:h, 0:w]
    rr = ((x - w / 2) ** 2 + (y - h / 2) ** 2) / ((w / 2) ** 2 + (h / 2) ** 2)
    return 1.0 - fall_off * rr


def one_light(material="foliage", shape=(400, 600), seed=3, sd=0.15, fall_off=0.3, patches=0.0):
    """One surface all in the same light (no shadow), vignetted; `patches`: log-sd of a
    texture varying over 100 px (grass is not the same everywhere)."""
    rng = np.random.default_rng(seed + 100)
    shade = vignetting(shape, fall_off)
    if patches:
        shade = shade * _field(shape, rng, 100, patches)
    return render([(np.ones(shape, bool), material, "sun", sd)], shape, seed, shading=shade)

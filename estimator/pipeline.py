"""The main job: photo -> linear image -> regions -> ratio -> solid angle."""

from __future__ import annotations

import os
from dataclasses import dataclass, field, replace

from .colour.bands import BANDS
from .constants import RAW_EXTENSIONS, TEXTBOOK_LUMINANCE_RATIO
from .errors import EstimatorError, RegionError
from .io.decode import exiv2_metadata, load_linear
from .measure import estimators
from .measure.flags import (implausible, imprecise, occluder_hides_sky, occluder_reflection,
                            shadow_not_shaded, sky_view_gradient)
from .measure.ratio import measure_ratio
from .measure.regions import find_regions, load_regions_file, to_window_mask
from .sample import sample_path
from .scene.model import SceneInputs, choose_scene_model, resolve_scene_model, solve
from .scene.sun import real_sun_from_metadata

__all__ = ["PhotoResult", "measure_photo", "measure_image"]


@dataclass(frozen=True)
class PhotoResult:
    """Everything `sunangle measure` reports about one photo."""

    image: object = field(repr=False)  # LinearImage
    measurement: object                # RatioMeasurement
    estimate: object                   # SolidAngleEstimate
    region_source: str
    lit: object = field(repr=False)    # WindowMask
    shadow: object = field(repr=False)
    auto: object = field(default=None, repr=False)  # AutoRegions or None
    truth: dict | None = None
    vignetting: str = "none"           # the correction used, for people
    geometry: object = None            # GeometricEstimate or None

    def to_dict(self):
        m, e = self.measurement.to_dict(), self.estimate.to_dict()
        out = {
            "file": self.image.path,
            "source_format": self.image.source_format,
            "mode": self.image.mode,
            "known_linear": self.image.known_linear,
            "region_source": self.region_source,
            **{k: m[k] for k in ("ratio", "ratio_ci", "method", "confidence", "flags",
                                 "flag_messages", "n_lit", "n_shadow", "n_lit_saturated",
                                 "n_shadow_saturated", "shadow_snr", "lit_level",
                                 "shadow_level", "n_tiles", "image_model",
                                 "image_model_delta_bic", "band", "band_source",
                                 "band_systematic", "log_ratio_se_statistical",
                                 "ratio_ci_statistical")},
            "channels": m["channels"],
            **{k: v for k, v in e.items() if k not in ("ratio", "ratio_ci")},
            "metadata": self.image.metadata.to_dict(),
            "vignetting": vignetting_kind(self.vignetting),
            "vignetting_detail": self.vignetting,
            "dng_opcodes": list(self.image.dng_opcodes),
            **(self.geometry.to_dict() if self.geometry is not None else {}),
        }
        if self.truth is not None:
            out["truth"] = self.truth
        return out


def measure_image(image, lit, shadow, *, method="mean", luminance_ratio=TEXTBOOK_LUMINANCE_RATIO,
                  luminance_ratio_ci=None, model=None, region_source="user", auto=None,
                  truth=None, band="luminance", vignetting="none", penumbra=None, real_sun=None):
    """Measure a LinearImage with given WindowMasks and solve for the solid angle.

    Parameters
    ----------
    image : LinearImage
    lit, shadow : WindowMask
    method : str
        A name in :data:`estimator.measure.estimators.METHODS`.
    luminance_ratio, luminance_ratio_ci : float, (float, float)
        K and its interval. [unitless]
    model : SceneModel, optional
        Default: the textbook rung.
    region_source : str
        ``user``, ``file`` or ``auto`` (reported).
    auto : AutoRegions, optional
        The region finder's result: its block sums are measured directly.
    truth : dict, optional
        A synthetic scene's truth, carried into the result.
    band : str
        What the ratio is of (see :mod:`estimator.colour.bands`).
    penumbra : dict, optional
        ``occluder_height_m``, ``ground_scale_m_per_px`` and optionally ``blur_px``:
        fit the penumbra for the sun's size without K (:mod:`estimator.penumbra.geometry`).
    real_sun : RealSun, optional
        The real sun compared with; default: on the photo's capture date, else the mean sun.
    """
    model = model or choose_scene_model()
    if real_sun is None:
        real_sun = real_sun_from_metadata(image.metadata)
    est = estimators.get(method)
    excluded = auto.n_clipped_blocks * auto.block**2 if auto is not None else 0
    kw = {}
    if auto is not None and auto.block_sums is not None and not est.reads_pixels:
        # the region finder already summed every block: measure from those sums
        tile = est.tile_size(16, image.cfa_period)
        kw = dict(stats=(auto.tile_stats(image, "lit", tile), auto.tile_stats(image, "shadow", tile)),
                  tile=auto.tile_size(tile))
    meas = measure_ratio(image, lit, shadow, method, sky_view_lit=model.sky_view_lit,
                         sky_view_shadow=model.sky_view_shadow, excluded_clipped=excluded,
                         band=band, **kw)
    sol = solve(meas.ratio, luminance_ratio, ratio_ci=meas.ratio_ci,
                luminance_ratio_ci=luminance_ratio_ci, model=model, real_sun=real_sun)
    # precision is judged without the band's systematic (a floor every luminance has)
    stat = solve(meas.ratio, luminance_ratio, ratio_ci=meas.ratio_ci_statistical,
                 luminance_ratio_ci=luminance_ratio_ci, model=model)
    meas = replace(meas, flags=meas.flags + tuple(imprecise(stat)) + tuple(implausible(sol))
                   + tuple(occluder_reflection(meas.ratio, model.sky_view_lit, model.sky_view_shadow,
                                               model.occluder_view, model.occluder_albedo))
                   + tuple(sky_view_gradient(method, meas.ratio, model.sky_view_lit,
                                             model.sky_view_shadow, model.fraction_spread))
                   + tuple(shadow_not_shaded(model.shadow_sunlit, model.incidence_source != "assumed"))
                   + tuple(_hidden_sky(meas.ratio, model, image, shadow, penumbra)))
    geo = None
    if penumbra:
        from .penumbra.geometry import geometric_estimate  # optional feature: loaded when asked for
        geo = geometric_estimate(image, lit, shadow, meas, sol, model, **penumbra)
        meas = replace(meas, flags=meas.flags + geo.flags)
    return PhotoResult(image=image, measurement=meas, estimate=sol, region_source=region_source,
                       lit=lit, shadow=shadow, auto=auto, truth=truth, vignetting=vignetting,
                       geometry=geo)


def measure_photo(path, *, lit=None, shadow=None, regions_file=None, auto=False, method="mean",
                  mode=None, luminance_ratio=TEXTBOOK_LUMINANCE_RATIO, luminance_ratio_ci=None,
                  scene=SceneInputs(), assume_linear=False, assume_srgb=False, band="luminance",
                  vignetting=None, flat=None, penumbra=None, ignore_gain_map=False):
    """Measure a photo file.

    Parameters
    ----------
    path : str
    lit, shadow : list of Rect/Polygon/MaskRegion, optional
        User regions (frame coordinates).
    regions_file : str, optional
        JSON regions file or a synthetic sidecar (its truth and geometry are carried along).
    auto : bool
        Find the regions automatically.
    method : str
        A name in :data:`estimator.measure.estimators.METHODS`.
    mode : {'mosaic', 'rgb', 'half'}, optional
        RAW decode mode (see :func:`estimator.io.decode.load_linear`).
    luminance_ratio, luminance_ratio_ci : float, (float, float)
        K and its interval. [unitless]
    scene : SceneInputs
        What the user says about the scene; see :func:`estimator.scene.model.resolve_scene_model`.
    assume_linear, assume_srgb : bool
        See :func:`estimator.io.decode.load_linear`.
    band : str
        What the ratio is of: ``luminance`` (default), ``green``, ``red``, ``blue`` or
        ``channels`` (see :mod:`estimator.colour.bands`).
    vignetting : {None, 'none', 'flat', 'lensfun', 'auto', 'dng_gain_map'}
        Vignetting correction: a flat-field frame (`flat`), the lens's lensfun profile
        from the photo's metadata, ``auto`` (the DNG's own gain map, else the profile when
        lensfun knows the lens), ``dng_gain_map`` (the DNG's GainMap / FixVignetteRadial
        opcodes), ``none``; None (default): the DNG's gain map when it has one, else none.
    flat : str, optional
        Flat-field frame: same camera, lens, focal length and aperture.
    ignore_gain_map : bool
        Let a flat frame or a lens profile replace a DNG's own gain map (refused
        otherwise: both would correct the shading twice).
    penumbra : dict, optional
        See :func:`measure_image`.

    Returns
    -------
    PhotoResult
    """
    sources = sum([bool(lit or shadow), regions_file is not None, bool(auto)])
    if sources == 0:
        raise RegionError("no regions: give --lit and --shadow rectangles, --regions FILE, "
                          "or --auto")
    if sources > 1:
        raise RegionError("give regions one way only: --lit/--shadow, --regions or --auto")
    if (lit or shadow) and not (lit and shadow):
        raise RegionError("give both a --lit and a --shadow region")
    check_options(method, band, vignetting, flat)
    truth = None
    source = "user"
    if regions_file is not None:  # a bad regions file fails before the decode
        lit, shadow, doc = load_regions_file(regions_file)
        truth = doc.get("truth") if isinstance(doc, dict) else None
        if isinstance(doc, dict) and doc.get("geometry") and scene.geometry is None:
            scene = replace(scene, geometry=doc["geometry"])
        source = "file"
    _, image, vignetting_used = decode_for_measurement(
        path, mode, band=band, assume_linear=assume_linear, assume_srgb=assume_srgb,
        vignetting=vignetting, flat=flat, ignore_gain_map=ignore_gain_map)
    model = resolve_scene_model(image, scene)
    found = None
    if auto:
        found = find_regions(image)
        lit_wm, shadow_wm, source = found.lit, found.shadow, "auto"
    else:
        lit_wm = to_window_mask(lit, image.frame_shape, image.scale, "lit")
        shadow_wm = to_window_mask(shadow, image.frame_shape, image.scale, "shadow")
    if scene.footprint is not None:
        model = _footprint(scene, image, shadow_wm, lit_wm, penumbra, found)
    return measure_image(image, lit_wm, shadow_wm, method=method, luminance_ratio=luminance_ratio,
                         luminance_ratio_ci=luminance_ratio_ci, model=model,
                         region_source=source, auto=found, truth=truth, band=band,
                         vignetting=vignetting_used, penumbra=penumbra,
                         real_sun=real_sun_from_metadata(image.metadata, scene.utc_offset))


def _footprint(scene, image, shadow, lit, penumbra, found):
    """Footprint mode's model: the shadow region as a plate at the occluder's height."""
    if not penumbra or scene.geometry:
        raise EstimatorError("--footprint needs --occluder-height and --ground-scale (or "
                             "--ground-points), and no geometry in the regions file")
    # --auto leaves a band along the edge out of the shadow: the footprint gets it back
    band = scene.footprint + (found.band_blocks * found.block * image.scale if found is not None
                              else 0.0)
    from .scene.footprint import footprint_model  # optional feature: loaded when asked for
    return footprint_model(image, scene, shadow, lit, penumbra, band)


def _hidden_sky(ratio, model, image, shadow, penumbra):
    """`occluder_hides_sky` for a scene with the occluder's height and scale but no geometry."""
    if not penumbra or model.view_factor_shadow is not None or model.name == "sky_view":
        return []
    from .scene.footprint import footprint_bias, footprint_geometry  # with the penumbra options only
    geo = footprint_geometry(shadow, image.scale, penumbra["ground_scale_m_per_px"],
                             penumbra["occluder_height_m"])
    zen = model.incidence_rad if model.incidence_source != "assumed" else 0.0
    fs, biases = footprint_bias(ratio, geo, zen)
    plate = geo["shadow"]["plate"]
    return occluder_hides_sky(fs, biases, (plate["width"], plate["length"]), plate["height"])


#: Vignetting corrections `measure_photo` knows.
VIGNETTING = ("none", "flat", "lensfun", "auto", "dng_gain_map")


def vignetting_kind(used):
    """The correction's kind (dng_gain_map, flat, lensfun, none) from its one-line description."""
    for prefix, kind in (("dng gain map", "dng_gain_map"), ("flat frame", "flat"),
                         ("lensfun", "lensfun")):
        if used.startswith(prefix):
            return kind
    return "none"


def check_options(method, band, vignetting, flat):
    """RegionError for an unknown method, band or vignetting correction, before any decode."""
    estimators.get(method)
    if band not in BANDS:
        raise RegionError(f"unknown band {band!r}; use one of {', '.join(BANDS)}")
    if vignetting is not None and vignetting not in VIGNETTING:
        raise RegionError(f"unknown vignetting correction {vignetting!r}; use one of "
                          f"{', '.join(VIGNETTING)}")
    if (flat is not None) != (vignetting == "flat"):
        raise RegionError("a flat frame goes with --vignetting flat, and --vignetting flat "
                          "needs --flat FLAT")


def decode_for_measurement(path, mode=None, *, band="luminance", assume_linear=False,
                           assume_srgb=False, vignetting=None, flat=None, ignore_gain_map=False):
    """(decoded, image, vignetting used): the photo as decoded, and with its vignetting
    gain divided out (the same object when there is none)."""
    decoded = load_linear(path, mode, assume_linear=assume_linear, assume_srgb=assume_srgb,
                          band=band)
    gain, used = vignetting_gain(decoded, vignetting, flat, ignore_gain_map)
    return decoded, (decoded.with_gain(gain) if gain is not None else decoded), used


def vignetting_gain(image, vignetting, flat=None, ignore_gain_map=False):
    """(gain or None, what was used) for a photo: the DNG's own gain map, a flat frame's gain,
    the lens profile, none.

    The DNG's map is applied per pixel where the values are read (``LinearImage.window``:
    the generic path, the raw-count fast path is off); see docs/raw_decoding.md.
    """
    own = image.dng_gain
    if vignetting in (None, "auto", "dng_gain_map") and own is not None:
        return own, f"dng gain map: {own.source}"
    if vignetting == "dng_gain_map":
        raise EstimatorError("this photo has no lens-shading gain map (no GainMap or "
                             "FixVignetteRadial opcode); use --vignetting flat, lensfun or none")
    if vignetting in (None, "none"):
        return None, "none"
    if own is not None and not ignore_gain_map:
        raise EstimatorError(f"this DNG carries its own lens-shading correction ({own.source}); "
                             f"--vignetting {vignetting} as well would correct the shading twice: "
                             "drop --vignetting (the file's map is used), or add "
                             "--ignore-gain-map to use the other correction instead")
    from .lens.vignetting import flat_gain_map, lensfun_profile  # optional feature, as geometry
    if vignetting == "flat":
        mode = image.mode if image.mode != "linear" else None
        if mode and os.path.splitext(os.fspath(flat))[1].lower() not in RAW_EXTENSIONS:
            raise EstimatorError(f"{flat}: the flat frame must be a camera RAW or DNG as the photo "
                                 f"is ({mode} mode), not an image already demosaiced")
        f = load_linear(flat, mode)
        vals, sat, _ = f.window(0, f.shape[0], 0, f.shape[1])
        name = os.path.basename(os.fspath(flat))
        gain = flat_gain_map(vals, f.cfa_pattern, saturated=sat, expected_shape=image.shape,
                             expected_cfa=image.cfa_pattern, source=name)
        return gain, f"flat frame {name} (its noise {100 * gain.rel_sd:.2f}% in the interval)"
    md = {**image.metadata.to_dict(), **exiv2_metadata(image.path)} if image.path else {}
    focal, f35 = md.get("focal_length_mm"), md.get("focal_length_35mm_mm")
    try:
        gain = lensfun_profile(md.get("make"), md.get("model"), md.get("lens_model"), focal,
                               md.get("f_number"), md.get("focus_distance_m"), image.frame_shape,
                               crop_factor=f35 / focal if f35 and focal else None,
                               lens_make=md.get("lens_make"), scale=image.scale)
    except (ImportError, LookupError, ValueError, TypeError) as exc:
        if vignetting == "lensfun":
            raise EstimatorError(f"no lens profile for this photo ({exc}); use --vignetting "
                                 "flat with a flat frame, or none") from None
        return None, f"none (no lens profile: {exc})"
    return gain, f"lensfun profile: {gain.source}"


def pitfall_results():
    """The bundled textbook scene measured three ways: RAW, JPEG as linear, JPEG via inverse sRGB.

    Returns
    -------
    (PhotoResult, PhotoResult, PhotoResult)
        raw, naive, srgb; `raw` carries the truth.
    """
    raw = measure_photo(sample_path("textbook.dng"), regions_file=sample_path("textbook.json"))
    jpeg, regions = sample_path("textbook_display.jpg"), sample_path("textbook_display.json")
    naive = measure_photo(jpeg, regions_file=regions, assume_linear=True)
    srgb = measure_photo(jpeg, regions_file=regions, assume_srgb=True)
    return raw, naive, srgb


def pitfall_summary(raw, naive, srgb):
    """One paragraph with the pitfall's numbers (see :func:`pitfall_results`)."""
    truth = raw.truth
    oms = [r.estimate.solid_angle_sr for r in (raw, naive, srgb)]
    return (f"truth: ratio {truth['ratio']:.3g}, solid angle {truth['solid_angle_sr']:.4g} sr. "
            f"RAW: ratio {raw.measurement.ratio:.4f} -> {oms[0]:.4g} sr. "
            f"JPEG taken as linear: ratio {naive.measurement.ratio:.3f} -> {oms[1]:.4g} sr "
            f"({oms[1] / truth['solid_angle_sr'] - 1:+.0%}). JPEG through the inverse sRGB "
            f"curve: ratio {srgb.measurement.ratio:.3f} -> {oms[2]:.4g} sr "
            f"({oms[2] / truth['solid_angle_sr'] - 1:+.0%}; the camera's tone curve is not sRGB).")

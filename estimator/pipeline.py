"""The main job: photo -> linear image -> regions -> ratio -> solid angle."""

from __future__ import annotations

from dataclasses import dataclass, field, replace

from .constants import TEXTBOOK_LUMINANCE_RATIO
from .decode import load_linear
from .errors import RegionError
from .measure import Flag, measure_ratio
from .model import choose_scene_model, solve
from .regions import find_regions, load_regions_file, to_window_mask

__all__ = ["PhotoResult", "measure_photo", "measure_image", "IMPRECISE"]

#: Relative half-width of the solid angle's interval above which `imprecise` is raised.
IMPRECISE = 0.025  # a 5% error is then a 4-sigma event, not a silent one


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
                                 "image_model_delta_bic")},
            "channels": m["channels"],
            **{k: v for k, v in e.items() if k not in ("ratio", "ratio_ci")},
            "metadata": self.image.metadata.to_dict(),
        }
        if self.truth is not None:
            out["truth"] = self.truth
        return out


MODELS = ("auto", "textbook", "incidence", "sky_view")


def resolve_scene_model(image=None, *, model="auto", sun_zenith_rad=None, sun_azimuth_rad=None,
                        surface_tilt_rad=0.0, surface_azimuth_rad=0.0, sky_view_lit=None,
                        sky_view_shadow=None, geometry=None, utc_offset=None):
    """Choose the scene-model rung from what the user and the photo supply.

    ``auto`` uses every parameter the scene supplies and nothing else: the
    sun's angle from the user, else from the photo's time and GPS (pvlib);
    view factors from the user, else from the regions file's geometry.
    ``textbook``, ``incidence`` and ``sky_view`` force a rung and fail clearly
    when its parameters are missing.

    Returns
    -------
    SceneModel
    """
    import math as _m

    from .errors import EstimatorError
    from .skyview import sky_view_from_geometry
    from .sun import incidence_angle, parse_utc_offset, sun_from_metadata

    if model not in MODELS:
        raise EstimatorError(f"unknown model {model!r}; use one of {', '.join(MODELS)}")
    given_angle = sun_zenith_rad is not None
    given_view = sky_view_lit is not None or sky_view_shadow is not None
    if model == "textbook":
        if given_angle or given_view or surface_tilt_rad:
            raise EstimatorError("--model textbook assumes the sun at zenith and open sky: "
                                 "drop the sun angle / view factor options, or use --model auto")
        return choose_scene_model()
    note = ""
    inc, inc_src = None, "the user"
    if given_angle:
        inc = sun_zenith_rad
        if surface_tilt_rad:
            if sun_azimuth_rad is None:
                raise EstimatorError("a tilted surface needs the sun's azimuth too: give "
                                     "--sun-azimuth")
            inc = incidence_angle(sun_zenith_rad, sun_azimuth_rad, surface_tilt_rad,
                                  surface_azimuth_rad)
            inc_src = (f"the user's sun position on a surface tilted "
                       f"{_m.degrees(surface_tilt_rad):.3g} deg")
    elif image is not None and model in ("auto", "incidence", "sky_view"):
        md = image.metadata
        if md.capture_time and md.gps_latitude_deg is not None:
            tz = utc_offset
            if tz is None and md.utc_offset:
                tz = parse_utc_offset(md.utc_offset)
            try:
                pos, why = sun_from_metadata(md, tz)
            except EstimatorError as exc:
                if model == "incidence":
                    raise
                note = f"sun angle not computed ({exc})"
            else:
                inc = incidence_angle(pos.zenith_rad, pos.azimuth_rad, surface_tilt_rad,
                                      surface_azimuth_rad)
                inc_src = why.split(" from ", 1)[1] if " from " in why else why
    if model == "incidence" and inc is None:
        raise EstimatorError("--model incidence needs the sun's angle: give --sun-zenith or "
                             "--sun-elevation, or a photo with capture time and GPS")
    vl, vs, v_src = sky_view_lit, sky_view_shadow, "given"
    if not given_view and geometry:
        srcs = []
        if "lit" in geometry:
            vl, why = sky_view_from_geometry(geometry["lit"])
            srcs.append(f"lit: {why}")
        if "shadow" in geometry:
            vs, why = sky_view_from_geometry(geometry["shadow"])
            srcs.append(f"shadow: {why}")
        v_src = "from the regions file's geometry: " + ", ".join(srcs)
    if model == "sky_view" and vl is None and vs is None:
        raise EstimatorError("--model sky_view needs view factors: give --sky-view-lit/"
                             "--sky-view-shadow or a geometry entry in the regions file")
    return choose_scene_model(inc, vl, vs, inc_src, v_src, note)


def measure_image(image, lit, shadow, *, method="mean", luminance_ratio=TEXTBOOK_LUMINANCE_RATIO,
                  luminance_ratio_ci=None, sun_zenith_rad=None, sky_view_lit=None,
                  sky_view_shadow=None, region_source="user", auto=None, truth=None,
                  incidence_source="the user", model=None):
    """Measure a LinearImage with given WindowMasks and solve for the solid angle.

    `model` (a SceneModel) overrides the rung chosen from the other scene arguments.
    """
    if model is None:
        model = choose_scene_model(sun_zenith_rad, sky_view_lit, sky_view_shadow,
                                   incidence_source)
    excluded = auto.n_clipped_blocks * auto.block**2 if auto is not None else 0
    kw = {}
    if auto is not None and auto.block_sums is not None and method != "median":
        # the region finder already summed every block: measure from those sums
        tile = 8 if method == "edge" else 16  # as measure_ratio's own tiles
        kw = dict(stats=(auto.tile_stats(image, "lit", tile), auto.tile_stats(image, "shadow", tile)),
                  tile=auto.tile_size(tile))
    meas = measure_ratio(image, lit, shadow, method, sky_view_lit=model.sky_view_lit,
                         sky_view_shadow=model.sky_view_shadow, excluded_clipped=excluded, **kw)
    est = solve(meas.ratio, luminance_ratio, ratio_ci=meas.ratio_ci,
                luminance_ratio_ci=luminance_ratio_ci, model=model)
    ci = est.solid_angle_ci_sr
    if ci is not None and (ci[1] - ci[0]) / 2 > IMPRECISE * est.solid_angle_sr:
        meas = replace(meas, flags=meas.flags + (Flag(
            "imprecise", f"the solid angle's interval [{ci[0]:.3g}, {ci[1]:.3g}] sr spans more "
            f"than +/-{100 * IMPRECISE:g}%: do not read the estimate to better than that"),))
    return PhotoResult(image=image, measurement=meas, estimate=est, region_source=region_source,
                       lit=lit, shadow=shadow, auto=auto, truth=truth)


def measure_photo(path, *, lit=None, shadow=None, regions_file=None, auto=False, method="mean",
                  mode=None, luminance_ratio=TEXTBOOK_LUMINANCE_RATIO, luminance_ratio_ci=None,
                  sun_zenith_rad=None, sky_view_lit=None, sky_view_shadow=None,
                  assume_linear=False, assume_srgb=False, model="auto", sun_azimuth_rad=None,
                  surface_tilt_rad=0.0, surface_azimuth_rad=0.0, utc_offset=None):
    """Measure a photo file.

    Parameters
    ----------
    path : str
    lit, shadow : list of Rect/Polygon/MaskRegion, optional
        User regions (frame coordinates).
    regions_file : str, optional
        JSON regions file or a synthetic sidecar (its truth is carried along).
    auto : bool
        Find the regions automatically.
    method, mode, luminance_ratio, ... :
        See :func:`estimator.measure.measure_ratio` and :func:`estimator.model.solve`.
        ``sun_zenith_rad`` None means "not given".
    model : {'auto', 'textbook', 'incidence', 'sky_view'}
        Scene-model rung; see :func:`resolve_scene_model`.
    sun_azimuth_rad, surface_tilt_rad, surface_azimuth_rad : float
        For a tilted surface. [rad]
    utc_offset : datetime.tzinfo, optional
        Time zone of the photo's EXIF time (for the sun's position).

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
    image = load_linear(path, mode, assume_linear=assume_linear, assume_srgb=assume_srgb)
    truth = None
    found = None
    geometry = None
    if regions_file is not None:
        lit, shadow, doc = load_regions_file(regions_file)
        truth = doc.get("truth") if isinstance(doc, dict) else None
        geometry = doc.get("geometry") if isinstance(doc, dict) else None
        source = "file"
    scene = resolve_scene_model(image, model=model, sun_zenith_rad=sun_zenith_rad,
                                sun_azimuth_rad=sun_azimuth_rad, surface_tilt_rad=surface_tilt_rad,
                                surface_azimuth_rad=surface_azimuth_rad, sky_view_lit=sky_view_lit,
                                sky_view_shadow=sky_view_shadow, geometry=geometry,
                                utc_offset=utc_offset)
    if auto:
        found = find_regions(image)
        lit_wm, shadow_wm, source = found.lit, found.shadow, "auto"
    else:
        lit_wm = to_window_mask(lit, image.frame_shape, image.scale, "lit")
        shadow_wm = to_window_mask(shadow, image.frame_shape, image.scale, "shadow")
        source = source if regions_file is not None else "user"
    return measure_image(image, lit_wm, shadow_wm, method=method, luminance_ratio=luminance_ratio,
                         luminance_ratio_ci=luminance_ratio_ci, region_source=source, auto=found,
                         truth=truth, model=scene)


"""Scene models: which rung of the ladder a scene needs, and the solved estimate.

Rungs (``docs/physics.md``), each adding one named parameter:

1. ``textbook``   sun at zenith, open sky, horizontal surface (r, K only);
2. ``incidence``  + the sun's incidence angle on the surface;
3. ``sky_view``   + sky view factors of the lit and shadow patches.

A rung is used only when the scene supplies its parameter: an incidence of 0
or view factors of 1 are the textbook scene, and are reported as such.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, replace

from .. import radiometry as rad
from ..constants import TEXTBOOK_LUMINANCE_RATIO
from ..errors import EstimatorError, InputValueError
from .sun import MEAN_SUN, incidence_angle, parse_utc_offset, sun_from_metadata

__all__ = ["TEXTBOOK_OCCLUDER", "MODELS", "SceneInputs", "SceneModel", "SolidAngleEstimate", "choose_scene_model",
           "resolve_scene_model", "solve"]

#: What the textbook assumes about the occluder, stated whenever no geometry is given.
TEXTBOOK_OCCLUDER = ("the occluder hides only the sun (not the bright sky around it; "
                     "describe it in the regions file's geometry, docs/physics.md)")

#: The rungs a user can ask for; ``auto`` uses what the scene supplies.
MODELS = ("auto", "textbook", "incidence", "sky_view")


@dataclass(frozen=True)
class SceneInputs:
    """What the user and the regions file say about the scene; None means "not given".

    Attributes
    ----------
    model : {'auto', 'textbook', 'incidence', 'sky_view'}
        The rung asked for.
    sun_zenith_rad : float or None
        Sun zenith angle (from ``--sun-zenith`` or ``--sun-elevation``). [rad]
    sun_azimuth_rad : float or None
        Sun azimuth east of north, for a tilted surface. [rad]
    surface_tilt_rad, surface_azimuth_rad : float
        Tilt of the measured surface from horizontal and the azimuth it faces. [rad]
    sky_view_lit, sky_view_shadow : float or None
        Sky view factors. [unitless]
    utc_offset : datetime.tzinfo or None
        Time zone of the photo's EXIF time (for the sun's position).
    geometry : dict or None
        The regions file's ``geometry`` entry (walls, canyons, boxes, plates, poles).
    sky : str
        ``uniform`` (default), ``clear`` or ``cie:N``: the sky the geometry's fractions use.
    """

    model: str = "auto"
    sun_zenith_rad: float | None = None
    sun_azimuth_rad: float | None = None
    surface_tilt_rad: float = 0.0
    surface_azimuth_rad: float = 0.0
    sky_view_lit: float | None = None
    sky_view_shadow: float | None = None
    utc_offset: object = None
    geometry: dict | None = None
    sky: str = "uniform"
    footprint: float | None = None  # footprint mode: the shadow region grown by this [px]


@dataclass(frozen=True)
class SceneModel:
    """The scene parameters used by the solver and why.

    Attributes
    ----------
    name : str
        Rung name: ``textbook``, ``incidence`` or ``sky_view``.
    reason : str
        One sentence a user can read.
    incidence_rad : float
        Sun incidence angle on the surface. [rad]
    sky_view_lit, sky_view_shadow : float
        Sky view factors. [unitless]
    incidence_source, view_source : str
        Where the incidence and the view factors came from (``assumed`` when
        the textbook value stands).
    """

    name: str
    reason: str
    incidence_rad: float = 0.0
    sky_view_lit: float = 1.0
    sky_view_shadow: float = 1.0
    incidence_source: str = "assumed"
    view_source: str = "assumed"
    sky: str = "uniform sky"
    view_factor_lit: float | None = None   # V beside the F above, when a geometry gave both
    view_factor_shadow: float | None = None
    alternatives: tuple = ()               # (F_lit, F_shadow) of the other skies the interval spans
    occluder_view: float = 0.0             # 1 - V_shadow from a geometry: what the occluder fills
    occluder_albedo: float | None = None   # its albedo when the geometry gives one
    fraction_spread: tuple = (0.0, 0.0)    # F's range across the lit and shadow patches
    shadow_sunlit: bool = False            # the geometry does not hide the sun from the shadow

    def to_dict(self):
        d = asdict(self)
        d["incidence_deg"] = math.degrees(d.pop("incidence_rad"))
        return d


def choose_scene_model(incidence_rad=None, sky_view_lit=None, sky_view_shadow=None,
                       incidence_source="the user", view_source="given", note=""):
    """Pick the lowest rung that holds the parameters the scene supplies.

    Parameters
    ----------
    incidence_rad : float or None
        Sun incidence angle, None when unknown (zenith assumed). [rad]
    sky_view_lit, sky_view_shadow : float or None
        Sky view factors, None for open sky. [unitless]
    incidence_source : str
        Where the incidence came from, for the reason text.
    view_source : str
        Where the view factors came from.
    note : str
        Appended to the reason (e.g. why a rung was not used).
    """
    inc = 0.0 if incidence_rad is None else float(incidence_rad)
    vl = 1.0 if sky_view_lit is None else float(sky_view_lit)
    vs = 1.0 if sky_view_shadow is None else float(sky_view_shadow)
    # validate once, with the solver's own messages
    rad.no_signal_ratio(vl, vs)
    rad.sun_solid_angle(10.0 * vl / vs + 1.0, 1.0, inc, vl, vs)
    tail = f"; {note}" if note else ""
    if vl != 1.0 or vs != 1.0:
        reason = (f"sky view factors V_lit={vl:.3g}, V_shadow={vs:.3g} ({view_source})"
                  + (f"; sun incidence {math.degrees(inc):.4g} deg from {incidence_source}"
                     if inc else "; sun at zenith assumed"))
        return SceneModel("sky_view", reason + tail, inc, vl, vs,
                          incidence_source if inc else "assumed", view_source)
    if inc != 0.0:
        return SceneModel("incidence",
                          f"sun incidence {math.degrees(inc):.4g} deg from {incidence_source}; "
                          f"open sky assumed; {TEXTBOOK_OCCLUDER}" + tail, inc,
                          incidence_source=incidence_source)
    return SceneModel("textbook",
                      "no sun angle or sky view factors given: sun at zenith, open sky, "
                      f"horizontal surface assumed; {TEXTBOOK_OCCLUDER}" + tail)


@dataclass(frozen=True)
class SolidAngleEstimate:
    """Sun solid angle solved from a ratio, with its interval and model.

    Attributes
    ----------
    solid_angle_sr : float
        Estimated solid angle of the sun. [sr]
    solid_angle_ci_sr : (float, float) or None
        Interval propagated from the ratio and K intervals. [sr]
    angular_diameter_rad : float
        Angular diameter of a disk of that solid angle. [rad]
    ratio : float
        Lit/shadow ratio used. [unitless]
    ratio_ci : (float, float) or None
    luminance_ratio : float
        Sun/sky luminance ratio K. [unitless]
    luminance_ratio_ci : (float, float) or None
    model : SceneModel
    real_sun : RealSun or None
        The real sun on the photo's day (:func:`estimator.scene.sun.real_sun`); None is
        the mean sun. Every comparison with the real sun uses it.
    """

    solid_angle_sr: float
    solid_angle_ci_sr: tuple | None
    angular_diameter_rad: float
    ratio: float
    ratio_ci: tuple | None
    luminance_ratio: float
    luminance_ratio_ci: tuple | None
    model: SceneModel
    real_sun: object = None

    @property
    def sun(self):
        """The real sun compared with (the mean sun unless the day is known)."""
        return self.real_sun if self.real_sun is not None else MEAN_SUN

    @property
    def real_sun_luminance_ratio(self):
        """K that the real sun on the day implies with this ratio: pi (r V_s - V_l) / (Omega cos i)."""
        return self._k_for(self.ratio, self.sun.solid_angle_sr)

    @property
    def real_sun_luminance_ratio_ci(self):
        """Its interval from the ratio's interval and the real sun's (the day's, or the year's)."""
        m = self.model
        rci = self.ratio_ci if self.ratio_ci is not None else (self.ratio, self.ratio)
        if not all(math.isfinite(v) for v in rci):
            return None
        return rad.luminance_ratio_interval(rci, self.sun.solid_angle_ci_sr, m.incidence_rad,
                                            m.sky_view_lit, m.sky_view_shadow)

    def _k_for(self, ratio, omega):
        m = self.model
        return rad.luminance_ratio_from(ratio, omega, m.incidence_rad, m.sky_view_lit,
                                        m.sky_view_shadow)

    @property
    def angular_diameter_ci_rad(self):
        if self.solid_angle_ci_sr is None:
            return None
        return tuple(rad.angular_diameter_from_solid_angle(v) for v in self.solid_angle_ci_sr)

    @property
    def relative_to_sun(self):
        """Estimate over the real sun's solid angle on the day (6.79e-5 sr for the mean sun). [unitless]"""
        return self.solid_angle_sr / self.sun.solid_angle_sr

    def to_dict(self):
        ci_deg = self.angular_diameter_ci_rad
        return {
            "solid_angle_sr": self.solid_angle_sr,
            "solid_angle_ci_sr": list(self.solid_angle_ci_sr) if self.solid_angle_ci_sr else None,
            "angular_diameter_deg": math.degrees(self.angular_diameter_rad),
            "angular_diameter_ci_deg": [math.degrees(v) for v in ci_deg] if ci_deg else None,
            "ratio": self.ratio,
            "ratio_ci": list(self.ratio_ci) if self.ratio_ci else None,
            "luminance_ratio": self.luminance_ratio,
            "luminance_ratio_ci": list(self.luminance_ratio_ci) if self.luminance_ratio_ci else None,
            "relative_to_sun": self.relative_to_sun,
            **self.sun.to_dict(),
            "shadow_depth_stops": rad.shadow_depth_stops(self.ratio),
            "sun_share_of_lit": rad.sun_share_of_lit(self.ratio, self.model.sky_view_lit,
                                                     self.model.sky_view_shadow),
            "real_sun_luminance_ratio": self.real_sun_luminance_ratio,
            "mean_sun_luminance_ratio": self._k_for(self.ratio, MEAN_SUN.solid_angle_sr),
            "real_sun_luminance_ratio_ci": (list(self.real_sun_luminance_ratio_ci)
                                            if self.real_sun_luminance_ratio_ci else None),
            "model": self.model.name,
            "model_reason": self.model.reason,
            "sun_incidence_deg": math.degrees(self.model.incidence_rad),
            "sky_view_lit": self.model.sky_view_lit,
            "sky_view_shadow": self.model.sky_view_shadow,
            "sky": self.model.sky,
            "view_factor_lit": self.model.view_factor_lit,
            "view_factor_shadow": self.model.view_factor_shadow,
        }


def solve(ratio, luminance_ratio=TEXTBOOK_LUMINANCE_RATIO, *, ratio_ci=None,
          luminance_ratio_ci=None, model=None, real_sun=None):
    """Solve the sun's solid angle from a ratio under a scene model.

    Parameters
    ----------
    ratio : float
        Lit/shadow ratio. [unitless]
    luminance_ratio : float
        Sun/sky luminance ratio K (default 300,000). [unitless]
    ratio_ci, luminance_ratio_ci : (float, float), optional
        Intervals to propagate. [unitless]
    model : SceneModel, optional
        Defaults to the textbook rung.
    real_sun : RealSun, optional
        The real sun on the photo's day; default the mean sun.

    Returns
    -------
    SolidAngleEstimate
    """
    model = model or choose_scene_model()
    for name, value, ci in (("ratio", ratio, ratio_ci), ("K", luminance_ratio, luminance_ratio_ci)):
        if ci is not None and not ci[0] <= value <= ci[1]:
            raise InputValueError(f"{name} {value:.6g} lies outside its own interval "
                                  f"[{ci[0]:.6g}, {ci[1]:.6g}]: give an interval that holds it")
    args = (model.incidence_rad, model.sky_view_lit, model.sky_view_shadow)
    omega = rad.sun_solid_angle(ratio, luminance_ratio, *args)
    ci = None
    if ratio_ci is not None or luminance_ratio_ci is not None:
        rci = ratio_ci if ratio_ci is not None else (ratio, ratio)
        kci = luminance_ratio_ci if luminance_ratio_ci is not None else (luminance_ratio,) * 2
        ci = rad.solid_angle_interval(rci, kci, *args)
        for fl, fs in model.alternatives:  # the sky's systematic: the interval spans each sky
            lo, hi = rad.solid_angle_interval(rci, kci, model.incidence_rad, fl, fs)
            ci = (min(ci[0], lo), max(ci[1], hi))
    if not max(omega, ci[1] if ci else 0.0) <= 2.0 * math.pi:
        raise InputValueError(_too_big(ratio, ratio_ci, luminance_ratio, luminance_ratio_ci, model,
                                       max(omega, ci[1] if ci else 0.0)))
    return SolidAngleEstimate(
        solid_angle_sr=float(omega),
        solid_angle_ci_sr=ci,
        angular_diameter_rad=float(rad.angular_diameter_from_solid_angle(omega)),
        ratio=float(ratio),
        ratio_ci=tuple(float(v) for v in ratio_ci) if ratio_ci is not None else None,
        luminance_ratio=float(luminance_ratio),
        luminance_ratio_ci=(tuple(float(v) for v in luminance_ratio_ci)
                            if luminance_ratio_ci is not None else None),
        model=model,
        real_sun=real_sun,
    )


def _too_big(ratio, ratio_ci, k, k_ci, model, omega):
    """A sun larger than the sky, named in the inputs at fault (not in the cap's bound)."""
    r = f"ratio {ratio:.6g}" + (f" (interval to {ratio_ci[1]:.6g})" if ratio_ci else "")
    k = f"K {k:.6g}" + (f" (interval from {k_ci[0]:.6g})" if k_ci else "")
    inc = model.incidence_rad or 0.0
    at = f" with the sun {math.degrees(inc):.10g} deg from the zenith" if inc else ""
    fault = (f"the sun's angle (cos {math.cos(inc):.2g}: the sun grazes the surface)"
             if math.cos(inc) < 0.1 else "the ratio (the regions) and K")
    return (f"{r} and {k}{at} mean a sun of {omega:.4g} sr, more than the whole sky (2*pi sr): "
            f"check {fault}")


def _incidence(image, scene):
    """(incidence or None, its source, a note) from the user's angles or the photo's EXIF."""
    if scene.sun_zenith_rad is not None:
        if not scene.surface_tilt_rad:
            return scene.sun_zenith_rad, "the user", ""
        if scene.sun_azimuth_rad is None:
            raise EstimatorError("a tilted surface needs the sun's azimuth too: give "
                                 "--sun-azimuth")
        inc = incidence_angle(scene.sun_zenith_rad, scene.sun_azimuth_rad,
                              scene.surface_tilt_rad, scene.surface_azimuth_rad)
        return inc, (f"the user's sun position on a surface tilted "
                     f"{math.degrees(scene.surface_tilt_rad):.3g} deg"), ""
    try:
        pos, source = _photo_sun(image, scene)
    except EstimatorError as exc:
        if scene.model == "incidence":
            raise
        return None, "the user", f"sun angle not computed ({exc})"
    if pos is None:
        return None, "the user", ""
    inc = incidence_angle(pos.zenith_rad, pos.azimuth_rad, scene.surface_tilt_rad,
                          scene.surface_azimuth_rad)
    return inc, source, ""


def _view_factors(scene, image):
    """(F_lit, F_shadow, source, fractions or None) from the user, else from the geometry."""
    if scene.sky_view_lit is not None or scene.sky_view_shadow is not None:
        return scene.sky_view_lit, scene.sky_view_shadow, "given", None
    geometry = scene.geometry or {}
    if not ("lit" in geometry or "shadow" in geometry):
        if scene.sky != "uniform" and scene.footprint is None:
            raise EstimatorError(f"--sky {scene.sky} matters only with an occluder geometry in "
                                 "the regions file (what the occluder hides of that sky); add "
                                 "one (docs/physics.md) or drop --sky")
        return None, None, "given", None
    zs, az = _sun_for_geometry(image, scene)
    from .fractions import geometry_fractions  # optional feature: only with a geometry (~5 ms)
    fr = geometry_fractions(geometry, scene.sky, zs, az)
    return fr.fraction_lit, fr.fraction_shadow, fr.source, fr


def _sun_for_geometry(image, scene):
    """(zenith, azimuth) of the sun for the occluders: the user's, else the photo's; None unknown."""
    if scene.sun_zenith_rad is not None:
        return scene.sun_zenith_rad, scene.sun_azimuth_rad
    try:
        pos, _ = _photo_sun(image, scene)
    except EstimatorError:
        return None, None
    return (None, None) if pos is None else (pos.zenith_rad, pos.azimuth_rad)


def _photo_sun(image, scene):
    """(SunPosition, source) from the photo's capture time and GPS, (None, None) without them.

    The user's --utc-offset wins over the photo's; EstimatorError when SPA cannot say."""
    md = image.metadata if image is not None else None
    if md is None or not md.capture_time or md.gps_latitude_deg is None:
        return None, None
    tz = scene.utc_offset
    if tz is None and md.utc_offset:
        tz = parse_utc_offset(md.utc_offset)
    return sun_from_metadata(md, tz)


def resolve_scene_model(image=None, scene=SceneInputs()):
    """Choose the scene-model rung from what the user and the photo supply.

    ``auto`` uses every parameter the scene supplies and nothing else: the
    sun's angle from the user, else from the photo's time and GPS (pvlib);
    view factors from the user, else from the regions file's geometry.
    ``textbook``, ``incidence`` and ``sky_view`` force a rung and fail clearly
    when its parameters are missing.

    Parameters
    ----------
    image : LinearImage or None
        The photo (its metadata give the sun's position).
    scene : SceneInputs

    Returns
    -------
    SceneModel
    """
    if scene.model not in MODELS:
        raise EstimatorError(f"unknown model {scene.model!r}; use one of {', '.join(MODELS)}")
    if scene.model == "textbook":
        if (scene.sun_zenith_rad is not None or scene.sky_view_lit is not None
                or scene.sky_view_shadow is not None or scene.surface_tilt_rad):
            raise EstimatorError("--model textbook assumes the sun at zenith and open sky: "
                                 "drop the sun angle / view factor options, or use --model auto")
        return choose_scene_model()
    inc, inc_src, note = _incidence(image, scene)
    if scene.surface_tilt_rad and inc is None:
        raise EstimatorError("a tilted surface needs the sun's position: give --sun-zenith (or "
                             "--sun-elevation) and --sun-azimuth, or a photo with time and GPS")
    if scene.model == "incidence" and inc is None:
        raise EstimatorError("--model incidence needs the sun's angle: give --sun-zenith or "
                             "--sun-elevation, or a photo with capture time and GPS")
    vl, vs, v_src, fr = _view_factors(scene, image)
    if scene.model == "sky_view" and vl is None and vs is None:
        raise EstimatorError("--model sky_view needs view factors: give --sky-view-lit/"
                             "--sky-view-shadow or a geometry entry in the regions file")
    m = choose_scene_model(inc, vl, vs, inc_src, v_src, note)
    if fr is not None:
        reason = m.reason if fr.sky == "uniform sky" else m.reason.replace(
            "sky view factors V_lit", "sky fractions F_lit").replace("V_shadow=", "F_shadow=")
        m = replace(m, reason=reason, sky=fr.sky, view_factor_lit=fr.view_lit,
                    view_factor_shadow=fr.view_shadow, alternatives=fr.alternatives,
                    occluder_view=fr.occluder_view, occluder_albedo=fr.occluder_albedo,
                    fraction_spread=fr.spread, shadow_sunlit=fr.shadow_sunlit)
    return m

"""Where the sun is: solar position from time and place, and incidence on a tilted surface.

The solar position is NREL's SPA as implemented by pvlib (an optional extra:
``pip install 'sunangle[sun]'``). Times must carry a time zone: EXIF
capture times are local camera time, so the caller states the UTC offset.

References
----------
.. [1] I. Reda and A. Andreas, "Solar position algorithm for solar radiation
   applications," *Solar Energy*, vol. 76, no. 5, pp. 577-589, 2004,
   doi:10.1016/j.solener.2003.12.003 (the 2003-10-17 Golden, CO example).
.. [2] W. F. Holmgren, C. W. Hansen and M. A. Mikofski, "pvlib python: a python
   package for modeling solar energy systems," *J. Open Source Softw.*, vol. 3,
   no. 29, p. 884, 2018, doi:10.21105/joss.00884.
.. [3] *The Astronomical Almanac*, U.S. Naval Observatory and HM Nautical Almanac
   Office, section C "Low precision formulas for the Sun" (the Earth-Sun distance
   ``R = 1.00014 - 0.01671 cos g - 0.00014 cos 2g`` au, g the mean anomaly).
.. [4] A. Prsa et al., "Nominal values for selected solar and planetary quantities:
   IAU 2015 Resolution B3," *Astron. J.* 152(2), 41, 2016,
   doi:10.3847/0004-6256/152/2/41 (the nominal solar radius 695,700 km).
"""

from __future__ import annotations

import datetime as _dt
import math
import re
from dataclasses import dataclass

from ..errors import EstimatorError, InputValueError

__all__ = ["SunPosition", "sun_position", "incidence_angle", "parse_utc_offset",
           "sun_from_metadata", "RealSun", "earth_sun_distance_au", "real_sun",
           "real_sun_from_metadata", "MEAN_SUN"]

#: IAU 2015 nominal solar radius [4]_ and the astronomical unit. [km]
SUN_RADIUS_KM = 695_700.0
AU_KM = 149_597_870.7
#: The Earth-Sun distance over a year: perihelion (early January) and aphelion (early
#: July), 1 -/+ e with e = 0.01671, rounded outwards. [au]
YEAR_DISTANCE_RANGE_AU = (0.9832, 1.0168)
#: Largest error of the low-precision distance formula against NREL SPA's (pvlib's
#: ``nrel_earthsun_distance``), 1950-2100 weekly: 1.05e-4 au; rounded up. [au]
DISTANCE_FORMULA_ERROR_AU = 1.2e-4
#: Fastest change of the distance, 0.01671 * 2 pi / 365.25 d: an unknown time zone
#: (+-14 h) moves it by at most this much. [au per day]
DISTANCE_RATE_AU_PER_DAY = 2.9e-4


@dataclass(frozen=True)
class SunPosition:
    """Topocentric sun position.

    Attributes
    ----------
    zenith_rad : float
        Apparent (refraction-corrected) zenith angle. [rad]
    azimuth_rad : float
        Azimuth east of north. [rad]
    """

    zenith_rad: float
    azimuth_rad: float


def _pvlib():
    try:
        import pvlib  # noqa: F401
        from pvlib import solarposition
    except ImportError:
        raise EstimatorError("the sun's position from time and place needs pvlib: "
                             "pip install 'sunangle[sun]' (or give --sun-zenith)") from None
    return solarposition


def sun_position(time, latitude_deg, longitude_deg, altitude_m=0.0, *, pressure_pa=101325.0,
                 temperature_c=12.0, delta_t_s=67.0):
    """Solar position by NREL's SPA [1]_ (through pvlib [2]_).

    Parameters
    ----------
    time : datetime.datetime
        Time of the photo, time-zone aware.
    latitude_deg, longitude_deg : float
        North and east positive. [deg]
    altitude_m : float
        Height above sea level. [m]
    pressure_pa, temperature_c : float
        For the refraction correction. [Pa], [deg C]
    delta_t_s : float
        TT - UT. [s]

    Returns
    -------
    SunPosition
    """
    if not isinstance(time, _dt.datetime) or time.tzinfo is None:
        raise InputValueError(f"the capture time {time!s} has no time zone; give the UTC "
                              "offset (--utc-offset +02:00): EXIF times are local camera time")
    if not -90 <= latitude_deg <= 90 or not -180 <= longitude_deg <= 360:
        raise InputValueError(f"latitude must be in [-90, 90] and longitude in [-180, 360], "
                              f"got {latitude_deg}, {longitude_deg}")
    import pandas as pd

    solarposition = _pvlib()
    idx = pd.DatetimeIndex([pd.Timestamp(time)])
    sp = solarposition.spa_python(idx, latitude_deg, longitude_deg, altitude=altitude_m,
                                  pressure=pressure_pa, temperature=temperature_c,
                                  delta_t=delta_t_s)
    return SunPosition(math.radians(float(sp["apparent_zenith"].iloc[0])),
                       math.radians(float(sp["azimuth"].iloc[0])))


def incidence_angle(sun_zenith_rad, sun_azimuth_rad, surface_tilt_rad=0.0,
                    surface_azimuth_rad=0.0):
    """Angle between the sun and the normal of a tilted surface.

    ``cos(theta_i) = cos(Z)cos(beta) + sin(Z)sin(beta)cos(A - A_s)``; equal to the
    zenith angle for horizontal ground (beta = 0). [rad]
    """
    c = (math.cos(sun_zenith_rad) * math.cos(surface_tilt_rad)
         + math.sin(sun_zenith_rad) * math.sin(surface_tilt_rad)
         * math.cos(sun_azimuth_rad - surface_azimuth_rad))
    return math.acos(max(-1.0, min(1.0, c)))


_OFFSET = re.compile(r"^(?:UTC)?([+-])(\d{1,2})(?::?(\d{2}))?$")


def parse_utc_offset(text):
    """'+02:00', '-0700', 'UTC+5' -> datetime.timezone; 'Z' or 'UTC' -> UTC."""
    t = str(text).strip().upper()
    if t in ("Z", "UTC", "GMT", "+00:00"):
        return _dt.timezone.utc
    m = _OFFSET.match(t)
    if not m:
        raise InputValueError(f"UTC offset must look like +02:00 or -0700, got {text!r}")
    sign = 1 if m.group(1) == "+" else -1
    hours, minutes = int(m.group(2)), int(m.group(3) or 0)
    if hours > 14 or minutes >= 60:
        raise InputValueError(f"UTC offset out of range: {text!r}")
    return _dt.timezone(sign * _dt.timedelta(hours=hours, minutes=minutes))


def sun_from_metadata(metadata, utc_offset=None):
    """Sun position for a photo from its capture time and GPS position.

    Parameters
    ----------
    metadata : Metadata
    utc_offset : datetime.tzinfo, optional
        Needed unless the file records its own offset.

    Returns
    -------
    (SunPosition, str)
        The position and where it came from (a phrase: the time, the position, SPA).

    Raises
    ------
    EstimatorError
        When time, position, time zone or pvlib is missing.
    """
    missing = [name for name, v in (("capture time", metadata.capture_time),
                                    ("GPS latitude", metadata.gps_latitude_deg),
                                    ("GPS longitude", metadata.gps_longitude_deg)) if v is None]
    if missing:
        raise EstimatorError(f"the photo has no {' or '.join(missing)}, so the sun's position "
                             "cannot be computed: give --sun-zenith or --sun-elevation")
    t = _dt.datetime.fromisoformat(metadata.capture_time)
    if t.tzinfo is None:
        if utc_offset is None:
            raise EstimatorError(f"the capture time {metadata.capture_time} has no time zone "
                                 "(EXIF times are local camera time): give --utc-offset, "
                                 "e.g. --utc-offset +02:00")
        t = t.replace(tzinfo=utc_offset)
    pos = sun_position(t, metadata.gps_latitude_deg, metadata.gps_longitude_deg,
                       metadata.gps_altitude_m or 0.0)
    source = (f"the photo's time {t.isoformat()} and GPS position "
              f"({metadata.gps_latitude_deg:.4f}, {metadata.gps_longitude_deg:.4f}) by NREL SPA")
    return pos, source


# ------------------------------------------------------------- the real sun on the day
def earth_sun_distance_au(time):
    """Earth-Sun distance by the Astronomical Almanac's low-precision formula [3]_. [au]

    ``R = 1.00014 - 0.01671 cos g - 0.00014 cos 2g``, ``g = 357.528 + 0.9856003 n`` deg,
    ``n`` days from J2000.0 (2000-01-01 12:00 UT). Within 1.05e-4 au of NREL SPA's
    distance over 1950-2100 (``tests/test_real_sun.py`` checks it against pvlib), i.e.
    2e-4 in the sun's solid angle; pure Python, so ``measure`` does not load pvlib.

    Parameters
    ----------
    time : datetime.datetime or datetime.date
        A naive time is taken as UTC.
    """
    if isinstance(time, _dt.datetime):
        if time.tzinfo is not None:
            time = time.astimezone(_dt.timezone.utc).replace(tzinfo=None)
    elif isinstance(time, _dt.date):
        time = _dt.datetime(time.year, time.month, time.day, 12)
    else:
        raise InputValueError(f"a capture time must be a date or datetime, got {time!r}")
    n = (time - _dt.datetime(2000, 1, 1, 12)).total_seconds() / 86400.0
    g = math.radians((357.528 + 0.9856003 * n) % 360.0)
    return 1.00014 - 0.01671 * math.cos(g) - 0.00014 * math.cos(2.0 * g)


def _cap(distance_au):
    """(angular radius [rad], solid angle [sr]) of the sun at a distance."""
    a = math.asin(SUN_RADIUS_KM / (distance_au * AU_KM))
    # the form of constants.SUN_SOLID_ANGLE_SR, so the mean sun is that constant to the bit
    return a, 2.0 * math.pi * (1.0 - math.cos(a))


@dataclass(frozen=True)
class RealSun:
    """The real sun's size as seen on the photo's day, or over the year when no day is known.

    Attributes
    ----------
    distance_au : float
        Earth-Sun distance used (1 au for the mean sun). [au]
    distance_range_au : (float, float)
        What the distance may be: the formula's error (and an unknown time zone) on a
        known day; perihelion to aphelion for the mean sun. [au]
    source : str
        Where the distance came from, for people.
    day : str or None
        The capture date (ISO), None for the mean sun.
    """

    distance_au: float
    distance_range_au: tuple
    source: str
    day: str | None = None

    @property
    def angular_radius_rad(self):
        return _cap(self.distance_au)[0]

    @property
    def angular_diameter_rad(self):
        return 2.0 * self.angular_radius_rad

    @property
    def solid_angle_sr(self):
        return _cap(self.distance_au)[1]

    @property
    def solid_angle_ci_sr(self):
        """(low, high): the far distance gives the small sun. [sr]"""
        return (_cap(self.distance_range_au[1])[1], _cap(self.distance_range_au[0])[1])

    @property
    def angular_diameter_ci_rad(self):
        return (2.0 * _cap(self.distance_range_au[1])[0], 2.0 * _cap(self.distance_range_au[0])[0])

    @property
    def when(self):
        """'on 2026-06-21', or 'mean; 0.5241-0.5420 deg over the year', for people."""
        if self.day:
            return f"on {self.day}"
        lo, hi = (math.degrees(v) for v in self.angular_diameter_ci_rad)
        return f"mean; {lo:.4f}-{hi:.4f} deg over the year"

    def to_dict(self):
        return {"real_sun_solid_angle_sr": self.solid_angle_sr,
                "real_sun_solid_angle_ci_sr": list(self.solid_angle_ci_sr),
                "real_sun_angular_diameter_deg": math.degrees(self.angular_diameter_rad),
                "real_sun_angular_diameter_ci_deg": [math.degrees(v) for v in
                                                     self.angular_diameter_ci_rad],
                "real_sun_distance_au": self.distance_au,
                "real_sun_day": self.day, "real_sun_source": self.source}


#: The mean sun (1 au), with the year's range as its interval.
MEAN_SUN = RealSun(1.0, YEAR_DISTANCE_RANGE_AU, "the mean sun (1 au; the interval spans the "
                   "year, perihelion to aphelion): no capture date")


def real_sun(time=None, *, time_zone_known=True):
    """The real sun on a day: its distance from the date, else :data:`MEAN_SUN`.

    Parameters
    ----------
    time : datetime.datetime, datetime.date or None
        The capture time. A naive datetime is UTC when `time_zone_known`, else local
        time with any offset up to +-14 h (the interval covers it).
    time_zone_known : bool
    """
    if time is None:
        return MEAN_SUN
    d = earth_sun_distance_au(time)
    slack = DISTANCE_FORMULA_ERROR_AU
    exact_time = isinstance(time, _dt.datetime) and time_zone_known
    if not exact_time:  # a date alone, or a local time in an unknown zone: +-14 h
        slack += DISTANCE_RATE_AU_PER_DAY * (14.0 if isinstance(time, _dt.datetime) else 26.0) / 24.0
    day = time.date().isoformat() if isinstance(time, _dt.datetime) else time.isoformat()
    return RealSun(d, (d - slack, d + slack),
                   f"the Earth-Sun distance on {day} ({d:.5f} au, Astronomical Almanac)", day)


def real_sun_from_metadata(metadata, utc_offset=None):
    """The real sun for a photo: from its capture time when it has one, else the mean sun.

    The time zone matters little (the distance changes by at most 3e-4 au a day): a
    local time without an offset is used with a wider interval.
    """
    text = getattr(metadata, "capture_time", None) if metadata is not None else None
    if not text:
        return MEAN_SUN
    try:
        t = _dt.datetime.fromisoformat(str(text))
    except ValueError:
        return MEAN_SUN
    if t.tzinfo is None and utc_offset is not None:
        t = t.replace(tzinfo=utc_offset)
    if t.tzinfo is None and getattr(metadata, "utc_offset", None):
        try:
            t = t.replace(tzinfo=parse_utc_offset(metadata.utc_offset))
        except InputValueError:
            pass
    return real_sun(t, time_zone_known=t.tzinfo is not None)

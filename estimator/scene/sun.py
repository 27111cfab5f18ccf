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
"""

from __future__ import annotations

import datetime as _dt
import math
import re
from dataclasses import dataclass

from ..errors import EstimatorError, InputValueError

__all__ = ["SunPosition", "sun_position", "incidence_angle", "parse_utc_offset",
           "sun_from_metadata"]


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

"""Metadata through python-exiv2: written into synthetic DNGs, read back, real RAWs read."""

import datetime as dt
import math

import numpy as np
import pytest
from conftest import REALDATA

exiv2 = pytest.importorskip("exiv2")

from estimator.io import exif  # noqa: E402
from estimator.synth.scenes import CameraSpec, dng_bytes  # noqa: E402

RAW_EXTENSIONS = {".kdc", ".dcr", ".cr2", ".cr3", ".crw", ".nef", ".nrw", ".arw", ".srf",
                  ".sr2", ".raf", ".orf", ".rw2", ".pef", ".dng", ".srw", ".3fr", ".iiq",
                  ".erf", ".mrw", ".x3f", ".rwl"}
REAL_RAWS = sorted(p for p in REALDATA.glob("*") if p.suffix.lower() in RAW_EXTENSIONS) \
    if REALDATA.is_dir() else []
KODAK = REALDATA / "kodak_dc50_outdoor.kdc"

LENS_TAGS = dict(make="Canon", model="Canon EOS 600D", lens_make="Canon",
                 lens_model="EF-S18-55mm f/3.5-5.6 IS", focal_length_mm=18.0, f_number=5.6,
                 focus_distance_m=3.5, exposure_time_s=1 / 250, iso=200,
                 focal_length_35mm_mm=29)
PLACES = [  # (time, offset, lat, lon, alt): every sign of latitude, longitude, offset, altitude
    ("2026-06-21T12:34:56", "-07:00", 36.4614, -116.8669, -86.0),      # Badwater Basin
    ("2026-12-21T09:15:00", "-03:00", -33.4489, -70.6693, 570.0),      # Santiago
    ("2026-03-20T16:05:30", "+05:45", 27.7172, 85.3240, 1400.0),       # Kathmandu
    ("2026-09-23T07:45:10", "+10:00", -33.8688, 151.2093, 0.0),        # Sydney
    ("2026-06-21T00:10:00", "-09:30", -9.7833, -139.0333, 12.5),       # Marquesas
]


def _dng(path, counts=None):
    if counts is None:
        counts = (300 + (np.arange(64 * 96).reshape(64, 96) * 3700) // (64 * 96)).astype(np.uint16)
    path.write_bytes(dng_bytes(counts, CameraSpec()))
    return counts


@pytest.mark.parametrize("when, offset, lat, lon, alt", PLACES)
def test_written_gps_time_offset_and_lens_tags_read_back(tmp_path, when, offset, lat, lon, alt):
    path = tmp_path / "scene.dng"
    _dng(path)
    exif.write_metadata(path, dict(capture_time=when, utc_offset=offset, gps_latitude_deg=lat,
                                   gps_longitude_deg=lon, gps_altitude_m=alt, **LENS_TAGS))
    d = exif.read_metadata(path)
    assert d["capture_time"] == when and d["utc_offset"] == offset
    assert d["gps_latitude_deg"] == pytest.approx(lat, abs=1e-9)
    assert d["gps_longitude_deg"] == pytest.approx(lon, abs=1e-9)
    assert d["gps_altitude_m"] == pytest.approx(alt, abs=1e-3)
    for k, v in LENS_TAGS.items():
        assert d[k] == pytest.approx(v) if isinstance(v, (int, float)) else d[k] == v, k
    assert d["orientation"] == 1
    assert d["sources"]["utc_offset"] == "Exif.Photo.OffsetTimeOriginal"
    assert d["sources"]["capture_time"] == "Exif.Photo.DateTimeOriginal"
    assert set(exif.FIELDS) <= set(d)


def test_the_dng_decodes_to_the_same_counts_after_writing(tmp_path):
    rawpy = pytest.importorskip("rawpy")
    path = tmp_path / "scene.dng"
    counts = _dng(path)
    with rawpy.imread(str(path)) as raw:
        before = (raw.black_level_per_channel, raw.white_level, raw.raw_pattern.tolist())
    when, offset, lat, lon, alt = PLACES[1]
    exif.write_metadata(path, dict(capture_time=when, utc_offset=offset, gps_latitude_deg=lat,
                                   gps_longitude_deg=lon, gps_altitude_m=alt, **LENS_TAGS))
    with rawpy.imread(str(path)) as raw:
        assert np.array_equal(raw.raw_image_visible, counts)
        assert (raw.black_level_per_channel, raw.white_level,
                raw.raw_pattern.tolist()) == before


@pytest.mark.parametrize("when, offset, lat, lon, alt", PLACES)
def test_sun_from_the_written_tags_is_spa_for_the_same_values(
        tmp_path, when, offset, lat, lon, alt):
    pytest.importorskip("pvlib")
    from estimator.io.image import Metadata
    from estimator.scene.sun import parse_utc_offset, sun_from_metadata, sun_position

    path = tmp_path / "scene.dng"
    _dng(path)
    exif.write_metadata(path, dict(capture_time=when, utc_offset=offset, gps_latitude_deg=lat,
                                   gps_longitude_deg=lon, gps_altitude_m=alt))
    d = exif.read_metadata(path)
    truth = sun_position(dt.datetime.fromisoformat(when).replace(tzinfo=parse_utc_offset(offset)),
                         lat, lon, alt)
    t = dt.datetime.fromisoformat(d["capture_time"]).replace(
        tzinfo=parse_utc_offset(d["utc_offset"]))
    got = sun_position(t, d["gps_latitude_deg"], d["gps_longitude_deg"], d["gps_altitude_m"])
    assert got.zenith_rad == pytest.approx(truth.zenith_rad, abs=1e-9)
    assert got.azimuth_rad == pytest.approx(truth.azimuth_rad, abs=1e-9)
    # the same through the package's Metadata -> sun path
    md = Metadata(**{k: d[k] for k in ("capture_time", "gps_latitude_deg", "gps_longitude_deg",
                                       "gps_altitude_m", "utc_offset")})
    pos, _ = sun_from_metadata(md, utc_offset=parse_utc_offset(d["utc_offset"]))
    assert pos.zenith_rad == pytest.approx(truth.zenith_rad, abs=1e-9)


def test_a_zone_aware_time_writes_its_offset_and_none_removes_a_tag(tmp_path):
    path = tmp_path / "scene.dng"
    _dng(path)
    tz = dt.timezone(-dt.timedelta(hours=3, minutes=30))
    exif.write_metadata(path, dict(capture_time=dt.datetime(2026, 7, 1, 10, 0, tzinfo=tz),
                                   lens_model="A lens", focus_distance_m=math.inf))
    d = exif.read_metadata(path)
    assert (d["capture_time"], d["utc_offset"]) == ("2026-07-01T10:00:00", "-03:30")
    assert d["focus_distance_m"] == math.inf and d["lens_model"] == "A lens"
    exif.write_metadata(path, dict(lens_model=None))
    assert exif.read_metadata(path)["lens_model"] is None


def test_a_broken_tag_costs_only_its_own_field(tmp_path):
    path = tmp_path / "scene.dng"
    _dng(path)
    exif.write_metadata(path, dict(capture_time="2026-06-21T12:00:00", gps_longitude_deg=10.0,
                                   f_number=4.0))
    image = exiv2.ImageFactory.open(str(path))
    image.readMetadata()
    data = image.exifData()
    data["Exif.Photo.OffsetTimeOriginal"] = "noon-ish"
    data["Exif.GPSInfo.GPSLatitude"] = "1/0 0/0 0/0"
    data["Exif.Photo.FocalLength"] = "0/0"
    data["Exif.Photo.DateTimeOriginal"] = "0000:00:00 00:00:00"
    image.writeMetadata()
    d = exif.read_metadata(path)
    assert d["gps_latitude_deg"] is None and d["focal_length_mm"] is None
    assert d["utc_offset"] is None
    # the broken DateTimeOriginal falls through to the TIFF/EP copy pidng wrote in IFD0
    assert d["capture_time"] == "2026-06-21T12:00:00"
    assert d["gps_longitude_deg"] == 10.0 and d["f_number"] == 4.0


def test_files_exiv2_cannot_open_give_an_empty_dict(tmp_path):
    (tmp_path / "notes.txt").write_text("not an image")
    assert exif.read_metadata(tmp_path / "notes.txt") == {}
    assert exif.read_metadata(tmp_path / "missing.dng") == {}


def test_writing_checks_fields_and_values(tmp_path):
    path = tmp_path / "scene.dng"
    _dng(path)
    with pytest.raises(ValueError, match="cannot write"):
        exif.write_metadata(path, {"shutter": 1})
    with pytest.raises(ValueError, match="utc_offset"):
        exif.write_metadata(path, {"utc_offset": "two hours"})
    with pytest.raises(ValueError, match="gps_latitude_deg"):
        exif.write_metadata(path, {"gps_latitude_deg": 91.0})
    with pytest.raises(OSError):
        exif.write_metadata(tmp_path / "missing.dng", {"make": "x"})


def test_writes_into_a_plain_tiff_too(tmp_path):
    tifffile = pytest.importorskip("tifffile")
    path = tmp_path / "frame.tif"
    tifffile.imwrite(path, np.full((16, 16), 1000, np.uint16))
    exif.write_metadata(path, dict(gps_latitude_deg=-12.5, gps_longitude_deg=-45.25,
                                   capture_time="2026-01-02T03:04:05", utc_offset="-02:00"))
    d = exif.read_metadata(path)
    assert (d["gps_latitude_deg"], d["gps_longitude_deg"]) == (-12.5, -45.25)
    assert (d["capture_time"], d["utc_offset"]) == ("2026-01-02T03:04:05", "-02:00")
    assert np.array_equal(tifffile.imread(path), np.full((16, 16), 1000, np.uint16))


class _FakeTags:
    """Maker-note offsets without a camera file: numbers() of a dict."""

    def __init__(self, values):
        self.values = values

    def numbers(self, key):
        return self.values.get(key)


@pytest.mark.parametrize("values, expected", [
    ({"Exif.CanonTi.TimeZone": [60], "Exif.CanonTi.DaylightSavings": [60]}, "+02:00"),
    ({"Exif.CanonTi.TimeZone": [-480], "Exif.CanonTi.DaylightSavings": [0]}, "-08:00"),
    ({"Exif.NikonWt.Timezone": [-300], "Exif.NikonWt.DaylightSavings": [1]}, "-04:00"),
    ({"Exif.NikonWt.Timezone": [330]}, "+05:30"),
    ({}, None),
])
def test_maker_note_time_zones(values, expected):
    assert exif._maker_offset(_FakeTags(values))[0] == expected


# ----------------------------------------------------------------- real RAWs
@pytest.mark.skipif(not KODAK.exists(), reason=f"real camera RAW not found at {KODAK}")
def test_kodak_dc50_kdc_metadata():
    d = exif.read_metadata(KODAK)
    assert d["make"] == "Eastman Kodak Company"
    assert d["model"] == "Kodak Digital Science DC50 Zoom Camera"
    assert d["capture_time"] == "1997-04-23T08:00:47"
    assert d["focal_length_mm"] == pytest.approx(37.0)
    assert d["f_number"] == pytest.approx(6.2)
    assert d["exposure_time_s"] == pytest.approx(0.00435)
    assert d["focus_distance_m"] == pytest.approx(8.2)
    assert d["sources"]["focus_distance_m"] == "Exif.Image.SubjectDistance"
    assert d["gps_latitude_deg"] is None and d["utc_offset"] is None


@pytest.mark.skipif(not REAL_RAWS, reason=f"no real camera RAWs in {REALDATA}")
@pytest.mark.parametrize("path", REAL_RAWS, ids=lambda p: p.name)
def test_every_real_raw_gives_camera_and_exposure(path):
    d = exif.read_metadata(path)
    assert d, f"exiv2 could not read {path.name}"
    assert d["make"] and d["model"]
    assert d["capture_time"] is None or dt.datetime.fromisoformat(d["capture_time"])
    assert d["exposure_time_s"] is None or 0 < d["exposure_time_s"] < 3600
    assert d["f_number"] is None or 0.5 < d["f_number"] < 128


def test_an_xmp_time_with_its_offset_is_read_when_exif_has_none(tmp_path):
    path = tmp_path / "scene.dng"
    _dng(path)
    exif.write_metadata(path, {"capture_time": None})  # also removes pidng's IFD0 copy
    image = exiv2.ImageFactory.open(str(path))
    image.readMetadata()
    image.xmpData()["Xmp.exif.DateTimeOriginal"] = "2026-05-01T10:20:30+02:00"
    image.writeMetadata()
    d = exif.read_metadata(path)
    assert (d["capture_time"], d["utc_offset"]) == ("2026-05-01T10:20:30", "+02:00")
    assert d["sources"]["utc_offset"] == "Xmp.exif.DateTimeOriginal"

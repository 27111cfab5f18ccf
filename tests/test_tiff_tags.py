"""estimator.io.tiff_tags reads the decoder's tags as tifffile does, on every TIFF-based file."""

import struct
from pathlib import Path

import numpy as np
import pytest
from conftest import REALDATA

from estimator.io.decode import load_linear
from estimator.io.tiff_tags import GPS_NAMES, TAG_NAMES, NotClassicTiff, read_tiff_tags
from estimator.synth.scenes import CameraSpec, dng_bytes

tifffile = pytest.importorskip("tifffile")
SAMPLES = sorted((Path(__file__).resolve().parents[1] / "sample_data").glob("*.dng"))
PLACES = [(-33.4489, -70.6693, 570.0, "2026-12-21T09:15:00", "-03:00"),   # S and W
          (36.4614, -116.8669, -86.0, "2026-06-21T12:34:56", "-07:00"),   # below sea level
          (27.7172, 85.3240, 1400.0, "2026-03-20T16:05:30", "+05:45")]


def _tifffile_tags(path):
    """The same selection of tags through tifffile."""
    with tifffile.TiffFile(path) as tif:
        tags = {t.name: t.value for t in tif.pages[0].tags.values()}
    out = {k: v for k, v in tags.items() if k in TAG_NAMES.values()}
    for key, names in (("ExifTag", TAG_NAMES), ("GPSTag", GPS_NAMES)):
        if isinstance(out.get(key), dict):
            out[key] = {k: v for k, v in out[key].items() if k in names.values()}
    return out


def _tagged_dng(path, place):
    exif = pytest.importorskip("estimator.io.exif")
    pytest.importorskip("exiv2")
    lat, lon, alt, when, offset = place
    counts = (300 + np.arange(64 * 96).reshape(64, 96) % 3000).astype(np.uint16)
    path.write_bytes(dng_bytes(counts, CameraSpec()))
    exif.write_metadata(path, dict(capture_time=when, utc_offset=offset, gps_latitude_deg=lat,
                                   gps_longitude_deg=lon, gps_altitude_m=alt, make="Canon",
                                   model="Canon EOS 600D", f_number=5.6, exposure_time_s=1 / 250,
                                   iso=200))
    return path


@pytest.mark.parametrize("path", SAMPLES + ([REALDATA / "kodak_dc50_outdoor.kdc"]
                                            if (REALDATA / "kodak_dc50_outdoor.kdc").exists()
                                            else []), ids=lambda p: p.name)
def test_bundled_and_real_files_read_as_tifffile_reads_them(path):
    mine = read_tiff_tags(path)
    assert mine == _tifffile_tags(path)
    assert mine["Make"]  # the comparison saw real tags, not two empty dicts


@pytest.mark.parametrize("place", PLACES, ids=["santiago", "badwater", "kathmandu"])
def test_exif_and_gps_sub_ifds_with_every_sign(tmp_path, place):
    path = _tagged_dng(tmp_path / "t.dng", place)
    mine = read_tiff_tags(path)
    assert mine == _tifffile_tags(path)
    assert mine["GPSTag"]["GPSLatitudeRef"] == ("S" if place[0] < 0 else "N")
    meta = load_linear(str(path)).metadata
    assert meta.gps_latitude_deg == pytest.approx(place[0], abs=1e-6)
    assert meta.gps_longitude_deg == pytest.approx(place[1], abs=1e-6)
    assert meta.gps_altitude_m == pytest.approx(place[2], abs=1e-3)
    assert meta.capture_time == place[3] and meta.utc_offset == place[4]


def test_big_endian_files_read_the_same(tmp_path):
    """A hand-made MM file: one ASCII, one SHORT, one RATIONAL in the first IFD."""
    entries = [(271, 2, 6, b"Nikon\x00"), (34855, 3, 1, struct.pack(">H", 400) + b"\0\0"),
               (33434, 5, 1, struct.pack(">II", 1, 125))]
    head = b"MM" + struct.pack(">HI", 42, 8)
    ifd_len = 2 + 12 * len(entries) + 4
    blob, extra = b"", b""
    for tag, typ, count, data in entries:
        if len(data) <= 4:
            blob += struct.pack(">HHI", tag, typ, count) + data.ljust(4, b"\0")
        else:
            blob += struct.pack(">HHII", tag, typ, count, 8 + ifd_len + len(extra))
            extra += data
    path = tmp_path / "mm.tif"
    path.write_bytes(head + struct.pack(">H", len(entries)) + blob + b"\0" * 4 + extra)
    assert read_tiff_tags(path) == {"Make": "Nikon", "ISOSpeedRatings": 400,
                                    "ExposureTime": (1, 125)}


def test_what_it_does_not_read_is_said(tmp_path):
    big = tmp_path / "big.tif"
    big.write_bytes(b"II+\x00" + b"\0" * 12)  # BigTIFF: tifffile's job
    with pytest.raises(NotClassicTiff):
        read_tiff_tags(big)
    cut = tmp_path / "cut.dng"
    cut.write_bytes(SAMPLES[0].read_bytes()[:64])  # header and a pointer past the end
    with pytest.raises(ValueError):
        read_tiff_tags(cut)

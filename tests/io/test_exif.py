"""sunshade.io.exif.read_metadata: the fast TIFF reader first, exifread where it gives up.

read_metadata never raises, falls back when the fast reader fails, and on a DNG never imports
exifread.
"""

from __future__ import annotations

import subprocess
import sys

from sunshade.io import tifftags
from sunshade.io.exif import read_metadata
from sunshade.io.tifftags import read_tags
from tests.conftest import ROOT
from tests.io.conftest import seed_dng, small_mosaic


def test_read_metadata_on_a_dng_does_not_import_exifread(tmp_path):
    from sunshade.synthetic.camera import DEFAULT_EXPOSURE, get_camera
    from sunshade.synthetic.writers import write_dng

    p = write_dng(tmp_path / "x.dng", small_mosaic(), get_camera("nikon-d3"), DEFAULT_EXPOSURE,
                  gps={"latitude": 1.0, "longitude": 2.0})
    code = ("import sys; from sunshade.io.decode import read_metadata; "
            f"t = read_metadata({str(p)!r}); assert t['Image Make'] == 'NIKON CORPORATION', t; "
            "print('exifread' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True,
                         check=True)
    assert out.stdout.strip() == "False", out.stdout + out.stderr


def test_a_failing_fast_reader_falls_back(tmp_path, monkeypatch):
    seed = seed_dng(tmp_path)

    def boom(self):
        raise RuntimeError("a bug in the fast reader")

    monkeypatch.setattr(tifftags._Reader, "run", boom)
    assert read_tags(seed) is None
    tags = read_metadata(seed)
    assert tags["Image Make"] == "Canon" and "Image Software" in tags  # exifread's full dict


def test_missing_empty_and_tiny_files(tmp_path):
    assert read_tags(tmp_path / "absent.dng") is None
    assert read_metadata(tmp_path / "absent.dng") == {}
    for data in (b"", b"II", b"II*\0", b"II*\0\0\0\0\0", b"MM\0*\0\0\0\x08"):
        p = tmp_path / "tiny.dng"
        p.write_bytes(data)
        assert isinstance(read_metadata(p), dict)
        assert read_tags(p) in (None, {})


def test_gps_time_stamps():
    """GPSDateStamp + GPSTimeStamp → the receiver's UTC; GPSTimeStamp alone → seconds of the day;
    unset or impossible stamps are left out rather than guessed."""
    from sunshade.io.exif import capture_metadata

    place = {"GPS GPSLatitude": [34, 3, 0], "GPS GPSLatitudeRef": "N",
             "GPS GPSLongitude": [118, 14, 0], "GPS GPSLongitudeRef": "W"}

    def meta(**tags):
        return capture_metadata({**place, **{f"GPS {k}": v for k, v in tags.items()}})

    m = meta(GPSTimeStamp=[17, 30, 12.5], GPSDate="2024:06:21")
    assert m["gps_time_utc"] == "2024-06-21T17:30:12.500000+00:00" and m["gps_time_of_day_s"] == 63012.5
    assert meta(GPSTimeStamp=[0, 5, 0], GPSDate="2024-12-31")["gps_time_utc"] == "2024-12-31T00:05:00+00:00"
    for date in (None, "0000:00:00", "    :  :  "):
        m = meta(GPSTimeStamp=[17, 30, 0], **({} if date is None else {"GPSDate": date}))
        assert "gps_time_utc" not in m and m["gps_time_of_day_s"] == 63000
    for bad in ([25, 0, 0], [12, 61, 0], [12.5, 0, 0], [12, 0]):
        assert not {"gps_time_utc", "gps_time_of_day_s"} & set(meta(GPSTimeStamp=bad, GPSDate="2024:06:21"))

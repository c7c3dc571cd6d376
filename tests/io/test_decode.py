"""sunshade.io.decode: RAW and image decoding of the real samples (skipped where
../shared/samples is absent) and LibRaw's buffer read in place.
"""

from __future__ import annotations

import numpy as np
import pytest

from tests.conftest import sample


@pytest.mark.samples
def test_gopro_dng_decodes_linear_with_dng_matrix():
    from sunshade.io.decode import read_image

    img = read_image(sample("gopro-hero6-walkway.dng"))
    assert img.kind == "raw" and img.unit == 2
    assert img.mosaic.shape == (3000, 4000) and img.mosaic.dtype == np.uint16
    assert img.white == 16383 and np.all(img.black == 0)
    assert img.matrix_source == "DNG ColorMatrix"  # rawpy's rgb_xyz_matrix is all zeros here
    assert sorted(img.pattern.ravel().tolist()) == [0, 1, 1, 2]
    # D65 white in camera space must map back to a white of luminance 1 (up to the matrix scale):
    # the Y row of camera->XYZ weights green most, and is positive overall.
    y_row = img.camera_to_xyz[1]
    assert y_row[1] > 0 and y_row.sum() > 0
    e = img.exposure
    assert (e.exposure_time_s, e.f_number, e.iso) == (pytest.approx(1 / 455), pytest.approx(2.8), 100)
    assert img.metadata["gps_altitude_below_sea_level"] is True


@pytest.mark.samples
def test_gopro_matrix_agrees_with_libraw_color_matrix():
    """The brief's trap: rawpy's color_matrix with the daylight multipliers must give the same
    luminance weights (up to scale) as the DNG's own ColorMatrix interpolated to D65."""
    import rawpy

    from sunshade.image.colorimetry import SRGB_TO_XYZ
    from sunshade.io.decode import read_image

    img = read_image(sample("gopro-hero6-walkway.dng"))
    with rawpy.imread(str(sample("gopro-hero6-walkway.dng"))) as raw:
        cm = np.asarray(raw.color_matrix)[:3, :3]
        dwb = np.asarray(raw.daylight_whitebalance)[:3]
    lib = (SRGB_TO_XYZ @ cm @ np.diag(dwb))[1]
    ours = img.camera_to_xyz[1]
    np.testing.assert_allclose(lib / lib.sum(), ours / ours.sum(), atol=0.03)


@pytest.mark.samples
def test_mipmapped_exr_reads_level_zero():
    from sunshade.io.decode import read_image

    img = read_image(sample("kerner-parking-latlong.exr"))
    assert (img.width, img.height) == (1024, 512) and img.rgb.shape == (512, 1024, 3)
    assert img.kind == "linear" and img.clip_level is None


@pytest.mark.samples
def test_exr_header_location_is_kept():
    from sunshade.io.decode import read_image

    img = read_image(sample("mt-tam-west.exr"))
    assert img.metadata["exr_latitude"] == pytest.approx(37.929, abs=1e-3)
    assert img.metadata["exr_longitude"] == pytest.approx(-122.579, abs=1e-3)


def test_decoded_mosaic_is_read_in_place(scenes):
    """No copy of raw_image_visible: the mosaic is LibRaw's buffer, kept alive by its base."""
    import gc

    from sunshade.io.decode import read_image

    img = read_image(scenes / "pair" / "lit.dng")
    assert not img.mosaic.flags.owndata
    before = int(img.mosaic.sum(dtype=np.int64))
    gc.collect()
    assert int(img.mosaic.sum(dtype=np.int64)) == before
    img.release()
    assert img.mosaic is None

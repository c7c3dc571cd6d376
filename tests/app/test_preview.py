"""sunshade.app.preview: a photo's relative luminance and clipping for picking regions, the
orientation step, and the statistics grid whose rectangle means equal solve's ROI means."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from sunshade import synthetic
from sunshade.app.config import merge_settings
from sunshade.app.preview import (
    ROI_COORDINATES,
    PreviewRequest,
    frame_luminance,
    preview,
    rect_stats,
    roi_plane,
    stats_grid,
    to_roi_coordinates,
)
from sunshade.app.solve import solve
from sunshade.errors import UsageError
from sunshade.image.colorimetry import camera_to_luminance
from sunshade.image.orient import to_viewer
from sunshade.image.samples import samples
from sunshade.io.decode import read_image


@pytest.fixture(scope="module")
def frame_dir(tmp_path_factory):
    """A single frame with a cast shadow (DNG and 16-bit TIFF), exposed so that some lit samples clip."""
    d = tmp_path_factory.mktemp("frame")
    synthetic.make_single(d, formats="dng,tiff", seed=5, size=(300, 220), noise="iso",
                          exposure={"exposure_time_s": 1 / 125, "f_number": 8, "iso": 100},
                          texture_amplitude=0.3)
    return d


def test_frame_luminance_is_solves_per_sample_luminance(frame_dir):
    path = frame_dir / "frame.dng"
    f = frame_luminance(path)
    img = read_image(path)
    s = samples(img, None, clip_threshold=0.98)
    y = camera_to_luminance(s.rgb, img.camera_to_xyz.astype(np.float32)) * np.float32(img.exposure.scale)
    img.release()
    assert f.coordinates == "sensor" and f.orientation == 1 and f.unit == 2 and f.kind == "raw"
    assert (f.width_px, f.height_px) == (300, 220) and f.luminance.shape == (110, 150)
    np.testing.assert_array_equal(f.clipped, s.clipped)
    np.testing.assert_allclose(f.luminance[f.used], y[f.used], rtol=1e-6)
    assert 0 < f.clipped.mean() < 0.5  # the fixture clips some lit samples, not all
    assert f.info["file"] == "frame.dng" and f.info["exposure"] == "1/125 s, f/8, ISO 100"
    # Exposure-normalised: the same scene a stop darker gives the same relative luminance.
    dark = frame_dir.parent / "dark"
    synthetic.make_single(dark, seed=5, size=(300, 220), noise="none",
                          exposure={"exposure_time_s": 1 / 1000, "f_number": 8, "iso": 100}, texture_amplitude=0.3)
    bright = frame_dir.parent / "bright"
    synthetic.make_single(bright, seed=5, size=(300, 220), noise="none",
                          exposure={"exposure_time_s": 1 / 500, "f_number": 8, "iso": 100}, texture_amplitude=0.3)
    a, b = frame_luminance(dark / "frame.dng"), frame_luminance(bright / "frame.dng")
    both = a.used & b.used
    ratio = np.median(b.luminance[both] / a.luminance[both])
    assert ratio == pytest.approx(1.0, abs=2e-3)


def test_planes_are_turned_to_the_viewer_for_all_eight_orientations(frame_dir):
    """The one orientation step (roi_plane) gives the coordinates the ROI flags read by default, a
    viewer's: every plane is turned by the EXIF Orientation, and the note says so."""
    f = frame_luminance(frame_dir / "frame.dng")
    assert ROI_COORDINATES == "viewer"
    g = to_roi_coordinates(f)
    assert g.coordinates == "viewer" and "sensor and viewer coordinates are the same" in g.orientation_note
    for o in range(1, 9):
        h = to_roi_coordinates(dataclasses.replace(f, orientation=o))
        for name in ("luminance", "clipped", "excluded"):
            np.testing.assert_array_equal(getattr(h, name), to_viewer(getattr(f, name), o))
        assert (h.width_px, h.height_px) == ((220, 300) if o >= 5 else (300, 220))
        assert ("EXIF Orientation 1: sensor" if o == 1 else f"EXIF Orientation {o} applied") in h.orientation_note
    for bad in (0, 9):
        with pytest.raises(ValueError, match="EXIF Orientation 1-8"):
            roi_plane(f.luminance, bad)
    with pytest.raises(ValueError):
        to_roi_coordinates(dataclasses.replace(f, coordinates="viewer"))


@pytest.mark.parametrize("orientation", [2, 6, 7])
def test_grid_rectangles_of_a_turned_photo_are_solves_viewer_rois(tmp_path, orientation):
    """A photo stored turned (the GoPro's mirror, a portrait): a rectangle picked on the page is the
    region solve measures for the same --lit-roi, which reads viewer coordinates."""
    synthetic.make_single(tmp_path, seed=6, size=(300, 220), noise="iso", orientation=orientation,
                          texture_amplitude=0.3)
    path = tmp_path / "frame.dng"
    pv = preview(path, PreviewRequest(stats_max_cells=30))
    g, f = pv.grid, pv.frame
    assert f.orientation == orientation and f.coordinates == "viewer"
    assert (g.width_px, g.height_px) == ((220, 300) if orientation >= 5 else (300, 220))
    c = g.cell_px
    lit, shadow = (0, 0, 4 * c, 3 * c), (2 * c, 5 * c, 3 * c, 4 * c)
    st = merge_settings(flags={"lit_roi": ",".join(map(str, lit)), "shadow_roi": ",".join(map(str, shadow)),
                               "bootstrap": 0, "sun_zenith": 0.0, "max_clipped_fraction": 1.0})
    out = solve(path, None, st).to_dict()
    for key, roi in (("lit", lit), ("shadow", shadow)):
        r = rect_stats(g, roi)
        assert out[key]["mean_relative_luminance"] == pytest.approx(r.mean_luminance, rel=1e-5)
        assert out[key]["samples_used"] == r.used


@pytest.mark.parametrize("name", ["frame.dng", "frame.tif"])
def test_grid_rectangles_equal_solves_roi_statistics(frame_dir, name):
    """For cell-aligned rectangles the grid's mean is solve's mean_relative_luminance (same samples,
    same exclusions) and its clipped fraction solve's clipped count over the region's samples."""
    path = frame_dir / name
    pv = preview(path, PreviewRequest(stats_max_cells=30))
    g, f = pv.grid, pv.frame
    c = g.cell_px
    assert g.shape == (-(-f.luminance.shape[0] // g.cell_samples), -(-f.luminance.shape[1] // g.cell_samples))
    assert int(g.total.sum()) == f.luminance.size and int(g.used.sum()) == int(f.used.sum())
    rects = [(0, 0, 4 * c, 3 * c), (5 * c, 2 * c, 6 * c, 4 * c),
             (g.width_px - 3 * c - (g.width_px % c), g.height_px - 2 * c - (g.height_px % c),
              3 * c + g.width_px % c, 2 * c + g.height_px % c)]  # the frame's last, partial cells
    for roi in rects:
        r = rect_stats(g, roi)
        x, y, w, h = roi
        u = f.unit
        sl = np.s_[y // u:(y + h) // u, x // u:(x + w) // u]
        assert r.total == f.luminance[sl].size
        assert r.clipped_fraction == pytest.approx(f.clipped[sl].mean(), abs=1e-12)
        if r.used == 0:
            continue
        assert r.mean_luminance == pytest.approx(f.luminance[sl][f.used[sl]].mean(), rel=1e-6)
        st = merge_settings(flags={"lit_roi": ",".join(map(str, roi)), "shadow_roi": ",".join(map(str, rects[0])),
                                   "bootstrap": 0, "sun_zenith": 0.0, "max_clipped_fraction": 1.0})
        lit = solve(path, None, st).to_dict()["lit"]
        assert lit["mean_relative_luminance"] == pytest.approx(r.mean_luminance, rel=1e-5)
        assert lit["samples_used"] == r.used
        assert lit["samples_excluded"].get("clipped", 0) == round(r.clipped_fraction * r.total)


def test_rect_stats_refuses_rectangles_off_the_grid(frame_dir):
    g = stats_grid(frame_luminance(frame_dir / "frame.dng"), max_cells=20)
    c = g.cell_px
    with pytest.raises(UsageError, match="cell grid"):
        rect_stats(g, (1, 0, c, c))
    with pytest.raises(UsageError, match="not inside"):
        rect_stats(g, (0, 0, g.width_px + c, c))
    assert rect_stats(g, (0, 0, g.width_px, g.height_px)).total == g.total.sum()
    with pytest.raises(ValueError):
        stats_grid(frame_luminance(frame_dir / "frame.dng"), max_cells=0)


def test_negative_float_pixels_are_excluded_as_solve_excludes_them(tmp_path):
    """A float file's negative luminances are no radiance: the page leaves them out of its means, as solve does."""
    from tests.cli.test_hostile import write_exr

    rgb = np.ones((48, 64, 3), np.float32)
    rgb[:, :32] = 5.0
    rgb[:10, :10] = -3.0                    # 100 samples of negative luminance
    rgb[20:22, 0:2] = (-0.1, 1.0, 1.0)      # out of gamut, positive luminance: kept
    f = frame_luminance(write_exr(tmp_path / "neg.exr", rgb))
    assert int(f.excluded.sum()) == 100 and not f.clipped.any()
    assert int(f.used[:, :32].sum()) == 32 * 48 - 100

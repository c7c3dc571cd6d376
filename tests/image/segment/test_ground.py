"""sunshade.image.segment.ground: a fisheye's image circle and the sky are not ground."""

from __future__ import annotations

import numpy as np
import pytest

from sunshade.image.colorimetry import camera_to_luminance
from sunshade.image.samples import cell_samples
from sunshade.image.segment.core import segment
from tests.image.conftest import scene_image


def _cells(img):
    s = cell_samples(img, 1)
    y = camera_to_luminance(s.rgb, img.camera_to_xyz.astype(np.float32))
    return s, y, ~(s.clipped | s.floor | s.nonfinite)


def test_image_circle_is_found_where_the_scene_put_it():
    from sunshade.image.segment.ground import image_circle

    img, res = scene_image(7, size=(640, 480), occluder="blob", image_circle=0.9)
    _, y, used = _cells(img)
    circle, outside = image_circle(y, used, 2.0)
    assert circle is not None
    cx, cy, r = circle
    assert abs(cx - 320) < 6 and abs(cy - 240) < 6
    assert abs(r - 0.9 * 240) < 0.03 * 240, circle
    # Everything outside the circle is excluded, with a margin inside it for the lens's falloff.
    assert outside[0, 0] and outside[-1, -1] and not outside[120, 160]


def test_no_image_circle_in_an_ordinary_frame():
    from sunshade.image.segment.ground import image_circle

    img, _ = scene_image(7, size=(640, 480), occluder="blob")
    _, y, used = _cells(img)
    circle, outside = image_circle(y, used, 2.0)
    assert circle is None and not outside.any()


def test_the_sky_band_is_excluded_from_the_ground():
    img, res = scene_image(8, size=(640, 480), occluder="blob", sky_fraction=0.3, texture_amplitude=0.12)
    seg, _ = segment(img)
    g = seg.ground
    assert g.circle is None
    # The top rows (inside the frame border, 4 cells) are sky, the bottom ones ground; no
    # measured band is in the sky.
    assert g.sky[4:30, 4:-4].mean() > 0.9 and not g.sky[-60:].any()
    assert not (seg.lit_band & g.sky).any() and not (seg.shadow_band & g.sky).any()
    assert seg.excluded["sky"] > 0


#: A fisheye frame at ISO 1600 whose dark ring is mostly noise, a straight shadow edge
#: across the disc (from the benchmark's fisheye_circle family).
_NOISY_FISHEYE = {"texture_amplitude": 0.05, "albedo_gradient": 0.12, "albedo": 0.29, "sun_zenith_deg": 51.1,
                  "occluder": "edge", "penumbra_px": 6.3, "image_circle": 0.876}


def test_image_circle_is_found_in_a_noisy_ring():
    from sunshade.image.segment.ground import image_circle

    img, res = scene_image(1408, size=(640, 480), noise="iso", iso=1600.0, **_NOISY_FISHEYE)
    _, y, used = _cells(img)
    circle, outside = image_circle(y, used, 2.0)
    assert circle is not None
    truth = res.truth["traps"]["image_circle"]
    assert abs(circle[0] - 320) < 2 and abs(circle[1] - 240) < 2
    assert abs(circle[2] - truth["radius_px"]) < 2, (circle, truth)
    # The margin inside the rim: 1.5 % of the radius and two cells.
    r_cells = np.hypot(*(np.argwhere(~outside) - [119.5, 159.5]).T).max()
    assert 2.0 * r_cells < truth["radius_px"] - 0.015 * truth["radius_px"] - 2


def test_a_shadow_in_a_noisy_fisheye_is_measured_inside_the_circle():
    from tests.image.segment.conftest import omega_from_k, segment_pairs

    img, res = scene_image(1408, size=(640, 480), noise="iso", iso=1600.0, **_NOISY_FISHEYE)
    seg, _, pairs = segment_pairs(img, sun_zenith_deg=_NOISY_FISHEYE["sun_zenith_deg"])
    cx, cy, r = seg.ground.circle
    ev = seg.evidence
    assert ev.counts().get("accepted", 0) >= 6, ev.counts()
    # No class edge along the rim (the shadow's edge runs on outside it: rejected there), no
    # band outside it.
    rad = np.hypot(ev.centres_px[:, 0] - cx, ev.centres_px[:, 1] - cy)
    assert (rad < 0.9 * r)[ev.accepted].all()
    assert (np.asarray(ev.reasons)[rad > r] == "not_ground").all()
    assert not ((seg.lit_band | seg.shadow_band) & seg.ground.outside_circle).any()
    # The ring taken for the shadow gave Omega 10x the sun (issue 14); what is left here is
    # the ISO-1600 statistics of 30-odd pairs.
    err = omega_from_k(pairs.ratio, res.truth) / res.truth["sun_solid_angle_sr"] - 1
    assert abs(err) < 0.05, err


@pytest.mark.parametrize("seed,opts,horizon_edge", [
    # ISO 1600: the ground's texture is mostly noise, the sky's is all noise (a fixed
    # fraction of the ground's texture misses the sky).
    # The shadow meets the horizon: the sky against shade is a class edge, to be rejected.
    (1408, {"texture_amplitude": 0.05, "albedo_gradient": 0.21, "albedo": 0.11, "sun_zenith_deg": 44.3,
            "occluder": "edge", "penumbra_px": 10.6, "sky_fraction": 0.221}, True),
    # A blob's shadow below the horizon (sky against sunlit ground: no class edge there).
    (1420, {"texture_amplitude": 0.05, "albedo_gradient": 0.1, "albedo": 0.2, "sun_zenith_deg": 30.0,
            "occluder": "blob", "penumbra_px": 8.0, "sky_fraction": 0.3}, False),
])
def test_the_sky_is_found_in_noisy_frames_and_its_edges_rejected(seed, opts, horizon_edge):
    img, res = scene_image(seed, size=(640, 480), noise="iso", iso=1600.0, **opts)
    seg, _ = segment(img, sun_zenith_deg=opts["sun_zenith_deg"])
    true_sky = (res.frame.material == 3)[::2, ::2]
    g = seg.ground
    inner = np.zeros_like(true_sky)
    inner[4:-4, 4:-4] = True
    assert (g.sky & true_sky).sum() > 0.9 * (true_sky & inner).sum()
    # Ground taken for sky: only the horizon's mixed cells, within the sky's growth to its edge.
    from scipy import ndimage

    from sunshade.image.segment.ground import SKY_EDGE_CELLS

    assert not (g.sky & ~ndimage.binary_dilation(true_sky, iterations=SKY_EDGE_CELLS)).any()
    assert (g.sky & ~true_sky).sum() < 0.02 * true_sky.sum()
    # No band in the sky but for a few of the horizon's mixed cells.
    bands = seg.lit_band | seg.shadow_band
    assert (bands & true_sky).sum() <= 0.01 * bands.sum()
    # The horizon's segments (sky 16 px above, away from the cast shadow's edge) are rejected
    # as sky/ground edges; the accepted ones are the shadow's.
    ev = seg.evidence
    c = np.asarray(ev.centres_px)
    umbra, sky_px = res.umbra_mask, res.frame.material == 3
    # The cast shadow's own edge: umbra against the ground (not against the sky).
    shadow_edge = ndimage.binary_dilation(umbra, iterations=2) & ~umbra & ~sky_px
    d_shadow = ndimage.distance_transform_edt(~shadow_edge)
    x, y = np.clip(c[:, 0].astype(int), 0, 639), np.clip(c[:, 1].astype(int), 0, 479)
    near_horizon = true_sky[np.clip(y // 2 - 8, 0, 239), x // 2] & (d_shadow[y, x] > opts["penumbra_px"] + 16)
    assert not (ev.accepted & near_horizon).any()
    if horizon_edge:
        assert near_horizon.sum() >= 5
        assert (np.asarray(ev.reasons)[near_horizon] == "not_ground").mean() > 0.5, ev.counts()


def test_the_outside_of_the_circle_is_counted_as_such():
    img, _ = scene_image(1408, size=(640, 480), noise="iso", iso=1600.0, **_NOISY_FISHEYE)
    seg, _ = segment(img, sun_zenith_deg=_NOISY_FISHEYE["sun_zenith_deg"])
    out = seg.ground.outside_circle
    assert seg.excluded["outside_image_circle"] == int(out.sum()) * 1
    # The frame border counts only the border cells inside the circle.
    assert seg.excluded["border"] < 0.1 * seg.excluded["outside_image_circle"]

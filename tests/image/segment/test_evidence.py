"""sunshade.image.segment.evidence: the tests of a cast shadow on one surface, and the refusal.

The colour signature from the sun's and the sky's spectra, the plausibility bound, and the
synthetic traps with known answers: paint stripes (grey, and of another hue) with and without a
cast shadow, a fisheye's dark ring, a sky band, an object standing in the frame.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from sunshade.errors import RegionError
from sunshade.image.segment.classes import NoShadowError
from sunshade.image.segment.core import segment
from sunshade.image.segment.evidence import (
    REASONS,
    NoCastShadowError,
    daylight_signatures,
    max_sun_to_sky,
    signature_test,
)
from sunshade.physics.radiometry import true_sun_solid_angle
from tests.image.conftest import scene_image
from tests.image.segment.conftest import omega_from_k, segment_pairs


def _camera_to_xyz():
    from sunshade.synthetic.camera import get_camera

    return np.linalg.inv(get_camera("canon-eos-5d-mark-ii").matrix)


def test_daylight_signature_makes_the_shadow_side_bluer():
    nominal, grid = daylight_signatures(_camera_to_xyz())
    # Sun + sky over sky alone: red gains more than green, blue less (the shadow is bluer).
    assert nominal[0] > 1.0 > nominal[2]
    assert np.all(grid[:, 0] > grid[:, 2])
    # Luminance-weighted, tau averages to 1 by construction (Y of the ratio is k).
    y = _camera_to_xyz()[1]
    assert abs(float(y @ nominal) / float(y @ np.ones(3)) - 1) < 0.2


def test_signature_test_names_flat_lit_bluer_and_daylight():
    _, grid = daylight_signatures(_camera_to_xyz())
    assert signature_test([1.0, 1.0, 1.0], 0.005, grid)[0] == "flat"
    assert signature_test([0.8, 1.0, 1.3], 0.005, grid)[0] == "lit_bluer"
    assert signature_test(grid[len(grid) // 2], 0.005, grid)[0] is None
    assert signature_test([3.0, 1.0, 0.2], 0.005, grid)[0] == "not_daylight"


def test_plausibility_bound_is_rho_max_times_the_true_sun():
    b0 = max_sun_to_sky(0.0)
    assert math.isclose(b0, 1e6 * float(true_sun_solid_angle()) / math.pi, rel_tol=1e-12)
    assert 20 < b0 < 23
    assert math.isclose(max_sun_to_sky(60.0), 0.5 * b0, rel_tol=1e-9)


@pytest.mark.parametrize("opts,reason", [
    (dict(stripes=3, stripe_albedo_factor=0.4), "flat"),
    (dict(stripes=3, stripe_albedo_factor=0.4, stripe_tint=(1.2, 0.7)), "lit_bluer"),
])
def test_scenes_without_a_cast_shadow_are_refused_with_the_reason(opts, reason):
    img, res = scene_image(7, size=(640, 480), occluder="none", **opts)
    assert not res.truth["cast_shadow"]
    with pytest.raises(NoCastShadowError, match="no verified cast shadow found") as info:
        segment(img)
    ev = info.value.evidence
    counts = ev.counts()
    assert "accepted" not in counts
    assert max(counts, key=counts.get) == reason, counts
    assert REASONS[reason] in str(info.value)
    # The refusal carries a segmentation for --plot, with no bands.
    assert info.value.segmentation is not None and not info.value.segmentation.lit_band.any()


@pytest.mark.parametrize("seed,iso", [(7, 100.0), (8, 1600.0)])
def test_a_fisheyes_dark_ring_alone_is_no_shadow(seed, iso):
    # The circle is found before the classes, so the ring makes no class edge: what is
    # left is plain ground, and the frame is refused as showing no sun/shade split.
    img, res = scene_image(seed, size=(640, 480), occluder="none", image_circle=0.9, noise="iso", iso=iso)
    assert not res.truth["cast_shadow"]
    with pytest.raises(NoShadowError, match="no shadow found automatically"):
        segment(img)


def test_plain_ground_is_refused():
    img, _ = scene_image(7, size=(640, 480), occluder="none")
    with pytest.raises(RegionError):
        segment(img)


def test_implausibly_large_k_is_refused():
    # rho = 3e6: k - 1 = rho Omega / pi ~ 65, beyond any real clear sky with the true sun.
    from sunshade.image.exposure import Exposure
    from sunshade.synthetic.camera import get_camera
    from sunshade.synthetic.scene import SceneParams, render_single
    from tests.image.conftest import as_image

    cam = get_camera("canon-eos-5d-mark-ii")
    # A tenth of the usual exposure, so the brighter sun does not clip.
    exp = Exposure(exposure_time_s=1 / 5000, f_number=8.0, iso=100.0)
    res = render_single(SceneParams(size=(640, 480), occluder="blob", sun_sky_luminance_ratio=3e6), cam,
                        np.random.default_rng(7), exposure=exp, noise="low")
    img = as_image(res.frame.mosaic, cam, res.frame.exposure)
    assert res.truth["ratio_lit_shadow"] > 50
    with pytest.raises(NoCastShadowError) as info:
        segment(img)
    assert "implausible" in info.value.evidence.counts()


@pytest.mark.parametrize("trap", [
    dict(occluder="blob", stripes=2, stripe_albedo_factor=0.2),
    dict(occluder="blob", stripes=2, stripe_albedo_factor=0.25, stripe_tint=(1.15, 0.8)),
    dict(occluder="blob", sky_fraction=0.3),
    dict(occluder="blob", image_circle=0.9),
    dict(occluder="pole", standing_object=True),
])
def test_the_cast_shadow_is_chosen_among_the_traps(trap):
    img, res = scene_image(7, size=(640, 480), texture_amplitude=0.05, **trap)
    seg, _, pairs = segment_pairs(img)
    ev = seg.evidence
    counts = ev.counts()
    assert counts["accepted"] >= 6, counts
    err = omega_from_k(pairs.ratio, res.truth) / res.truth["sun_solid_angle_sr"] - 1
    assert abs(err) < 0.02, (trap, err, counts)
    # The accepted group's signature is daylight's, within what the test allows.
    g = ev.accepted_group
    assert g.tau[0] > 1.0 > g.tau[2] and g.daylight_distance < 0.06 + 3 * g.tau_sd
    d = ev.as_dict()
    assert d["accepted_segments"] == counts["accepted"]
    assert set(d["rejected_segments"]) <= set(REASONS)
    if trap.get("stripes") or trap.get("sky_fraction"):
        # The stripes' and the sky's edges are in the dark class's boundary, and rejected.
        assert sum(counts.get(r, 0) for r in ("flat", "lit_bluer", "not_daylight", "not_ground")) > 0, counts
    if trap.get("image_circle"):
        # The ring is out of the classes: no edge segment lies along the rim, none outside it.
        cx, cy, r = seg.ground.circle
        assert abs(r - trap["image_circle"] * 240) < 3, seg.ground.circle
        rad = np.hypot(ev.centres_px[:, 0] - cx, ev.centres_px[:, 1] - cy)
        assert rad.max() < 0.9 * r, rad.max()


def test_bimodal_region_finds_a_region_partly_lit():
    from sunshade.image.segment.evidence import bimodal_region

    rng = np.random.default_rng(0)
    one = 100 * np.exp(0.1 * rng.standard_normal(4000))
    assert bimodal_region(one) is None
    two = np.concatenate([one, 6 * one[:1500]])
    assert 5 < bimodal_region(two) < 7


def test_bimodal_region_contrast_is_the_two_parts_medians_bit_for_bit():
    """One partition gives the medians of the parts below and above the split exactly."""
    from sunshade.image.robust import median, percentile
    from sunshade.image.segment.evidence import bimodal_region

    rng = np.random.default_rng(3)
    for n in (64, 65, 999, 1000, 4001):
        for sep in (1.0, 2.0, 6.0):
            y = 100 * np.exp(0.2 * rng.standard_normal(n))
            y[: n // 3] *= sep
            v = np.log10(y)
            p5, p95 = percentile(v, [5, 95])
            t = 0.5 * float(p5 + p95)
            contrast = float(10 ** (median(v[v >= t]) - median(v[v < t])))
            got = bimodal_region(y, min_contrast=0.0, max_valley=np.inf, min_fraction=0.0)
            assert got == contrast, (n, sep)


def test_pair_signature_tells_a_material_pair_from_sun_and_shade():
    from sunshade.image.segment.evidence import pair_signature

    m = _camera_to_xyz()
    nominal, _ = daylight_signatures(m)
    shadow = np.array([200.0, 300.0, 250.0])
    k = 5.0
    # Sun + sky over sky: r_c = 1 + (k - 1) tau_c (V = 1), scaled so Y of the ratio is k.
    lit = shadow * (1 + (k - 1) * nominal)
    assert pair_signature(lit, shadow, m)[0] is None
    assert pair_signature(shadow * 3.0, shadow, m)[0] == "flat"
    assert pair_signature(shadow * 0.9, shadow, m)[0] == "no_direct_sun"

"""measure_auto's answers pinned on seeded small scenes, so that work on its speed cannot change them.

The numbers were recorded from main at b3ed89c (before the speed work of issue 14, item 7) with
the scenes below, and sky_band's again at 84a1b78 (the sky is now grown to its edge and the horizon
rejected as not_ground: issue 14, item 1).  A change meant to change the statistics (the margins,
the pairs, the edge tests) records them again; a change meant only to make it faster must leave
them as they are (up to float noise: k and the margins to 1e-9 relative, the counts exactly).
"""

from __future__ import annotations

import pytest

from sunshade import synthetic
from sunshade.app.auto import AutoRequest, _read, measure_auto
from sunshade.app.config import Settings
from sunshade.errors import RegionError

#: Scene options of :func:`sunshade.synthetic.make_single` (640 x 480, ISO noise).
SCENES = {
    "blob": {"seed": 0},
    "pole_widening": {"seed": 1, "occluder": "pole", "penumbra_px": 4, "penumbra_end_px": 20},
    "stripes_and_shadow": {"seed": 2, "stripes": 3, "texture_amplitude": 0.15},
    "erf_tail": {"seed": 3, "penumbra_px": 0, "penumbra_sigma_px": 8, "texture_amplitude": 0.05},
    "stripes_no_shadow": {"seed": 4, "occluder": "none", "stripes": 4},
    "sky_band": {"seed": 5, "sky_fraction": 0.25, "occluder": "edge"},
}

PINNED = {
    "blob": {"k": 7.369635561039141, "margin_lit_px": 8.520121542195188,
             "margin_shadow_px": 6.185334395346693, "pairs": 60,
             "counts": {"accepted": 32, "no_direct_sun": 6, "too_thin": 1}},
    "pole_widening": {"k": 7.523785645607093, "margin_lit_px": 15.33896487133871,
                      "margin_shadow_px": 12.76701457654234, "pairs": 51,
                      "counts": {"accepted": 33, "no_direct_sun": 4, "too_thin": 3}},
    "stripes_and_shadow": {"k": 7.359399897990056, "margin_lit_px": 8.713641281616958,
                           "margin_shadow_px": 6.063234515095225, "pairs": 63,
                           "counts": {"accepted": 35, "no_direct_sun": 3, "too_thin": 1}},
    "erf_tail": {"k": 7.569990932773699, "margin_lit_px": 34.13192492188456,
                 "margin_shadow_px": 29.20347496768703, "pairs": 56,
                 "counts": {"accepted": 34, "no_direct_sun": 2}},
    "stripes_no_shadow": {"refused": "NoCastShadowError",
                          "counts": {"flat": 116, "no_direct_sun": 3, "too_thin": 5, "lit_bluer": 1}},
    "sky_band": {"k": 7.478938125743967, "margin_lit_px": 21.89362434971465,
                 "margin_shadow_px": 18.909041657275626, "pairs": 24,
                 "counts": {"not_ground": 8, "accepted": 15, "no_direct_sun": 2}},
}


@pytest.mark.parametrize("name", list(SCENES))
def test_measure_auto_gives_the_pinned_answer(tmp_path, name):
    synthetic.make_single(tmp_path, size=(640, 480), noise="iso", save_visibility=False, **SCENES[name])
    req = AutoRequest.from_settings(Settings(sun_zenith_deg=30.0, bootstrap=200))
    img = _read(tmp_path / "frame.dng", req)
    want = PINNED[name]
    if "refused" in want:
        with pytest.raises(RegionError) as info:
            measure_auto(img, req)
        assert type(info.value).__name__ == want["refused"]
        assert info.value.evidence.counts() == want["counts"]
        return
    _, _, sun, seg, pairs, _, _ = measure_auto(img, req)
    assert sun.ratio_lit_shadow == pytest.approx(want["k"], rel=1e-9)
    assert seg.margin_px == pytest.approx(want["margin_lit_px"], rel=1e-9)
    assert seg.shadow_margin_px == pytest.approx(want["margin_shadow_px"], rel=1e-9)
    assert pairs.n == want["pairs"]
    assert seg.evidence.counts() == want["counts"]

"""measure_auto's answers pinned on seeded small scenes, so that work on its speed cannot change them.

The numbers were recorded from main at b3ed89c (before the speed work of issue 14, item 7) with
the scenes below, and sky_band's again at 84a1b78 (the sky is now grown to its edge and the horizon
rejected as not_ground: issue 14, item 1), and all again when the margins were cross-fitted (chosen on
one fold of the edge tiles, measured on the other: the truth is k 7.488 in every scene; erf_tail 1.09 ->
0.79 % from it, stripes 1.72 -> 1.59 %, pole 0.48 -> 0.68 %, blob 1.58 -> 2.07 %, sky_band 0.12 -> 3.1 %,
each inside its 95 % interval: single 640 x 480 frames, whose error the texture sets).  A change meant to change the statistics (the margins,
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
    "blob": {"k": 7.3331462138651355, "margin_lit_px": 9.344257012819684,
             "margin_shadow_px": 6.848140543820791, "pairs": 60,
             "counts": {"accepted": 32, "no_direct_sun": 6, "too_thin": 1}},
    "pole_widening": {"k": 7.538734956672549, "margin_lit_px": 17.132489630245047,
                      "margin_shadow_px": 15.825052851552353, "pairs": 52,
                      "counts": {"accepted": 33, "no_direct_sun": 4, "too_thin": 3}},
    "stripes_and_shadow": {"k": 7.368841531243278, "margin_lit_px": 8.810582066106091,
                           "margin_shadow_px": 6.24851556903592, "pairs": 64,
                           "counts": {"accepted": 35, "no_direct_sun": 3, "too_thin": 1}},
    "erf_tail": {"k": 7.547356963963069, "margin_lit_px": 30.256125967561236,
                 "margin_shadow_px": 26.078495087075744, "pairs": 58,
                 "counts": {"accepted": 34, "no_direct_sun": 2}},
    "stripes_no_shadow": {"refused": "NoCastShadowError",
                          "counts": {"flat": 116, "no_direct_sun": 3, "too_thin": 5, "lit_bluer": 1}},
    "sky_band": {"k": 7.720657414451921, "margin_lit_px": 12.227866330215289,
                 "margin_shadow_px": 10.120343659606684, "pairs": 24,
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

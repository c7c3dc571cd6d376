"""sunshade.app.auto: solving with automatic regions (one frame, or a pair), its intervals, every
input format, and the real walkway photo.
"""

from __future__ import annotations

import pytest

from sunshade.app.auto import solve_auto
from sunshade.app.config import Settings
from tests.conftest import SAMPLES


def test_solve_auto_reports_data_and_rho_intervals(single_dng):

    out, truth = single_dng
    st = Settings(bootstrap=400, sun_sky_ratio_sigma=0.2)
    sol = solve_auto(out / "frame.dng", st, truth=truth)
    s = sol.sun
    assert s.sun_solid_angle_ci_sr[0] < s.sun_solid_angle_sr < s.sun_solid_angle_ci_sr[1]
    lo_r, hi_r = s.sun_solid_angle_ci_rho_sr
    # A 20 % sigma on rho dwarfs the data's interval; the combined one holds both.
    assert hi_r - lo_r > 3 * (s.sun_solid_angle_ci_sr[1] - s.sun_solid_angle_ci_sr[0])
    total = s.sun_solid_angle_ci_total_sr[1] - s.sun_solid_angle_ci_total_sr[0]
    # Both are 400-draw Monte Carlo percentiles: equal up to their sampling error.
    assert total > s.sun_solid_angle_ci_sr[1] - s.sun_solid_angle_ci_sr[0]
    assert total >= 0.97 * (hi_r - lo_r)
    assert "paired block bootstrap" in s.interval_method
    assert abs(sol.truth["sun_solid_angle_error_percent"]) < 2.0
    seg = sol.extra["segmentation"]
    assert seg["pairs"] >= 20 and seg["segment_scale"] == 1
    assert set(seg["samples_excluded"]) >= {"border", "specular", "clipped", "floor", "nonfinite", "penumbra"}
    # lit/shadow statistics are the pair-weighted means: their ratio is k.
    assert sol.lit.mean_luminance / sol.shadow.mean_luminance == pytest.approx(s.ratio_lit_shadow)


@pytest.mark.parametrize("fmt,tol", [("exr", 0.02), ("tif", 0.02), ("jpg", 0.15)])
def test_every_input_format_works(single_dng, fmt, tol):

    out, truth = single_dng
    sol = solve_auto(out / f"frame.{fmt}", Settings(bootstrap=200), truth=truth)
    assert abs(sol.truth["sun_solid_angle_error_percent"]) < 100 * tol
    assert sol.kinds[0] == ("display" if fmt == "jpg" else "linear")
    if fmt == "jpg":
        assert any("JPEG" in w or "display" in w or "sRGB" in w for w in sol.warnings)


def test_pair_with_auto_regions_and_its_plot(tmp_path):
    from sunshade import synthetic
    from sunshade.app.solve import solve
    from sunshade.report.plots import plot_solution

    truth = synthetic.make_pair(tmp_path, seed=2, noise="low", size=(320, 240))
    sol = solve(tmp_path / "lit.dng", tmp_path / "shadow.dng", Settings(auto_regions=True, bootstrap=200),
                truth=truth)
    assert "whole frame less border" in sol.extra["auto_regions"]["lit"]
    assert sol.lit.n_used < 160 * 120  # border and hot spots left out
    assert abs(sol.truth["ratio_lit_shadow_error_percent"]) < 3
    plot_solution(sol, tmp_path / "pair.png")
    assert (tmp_path / "pair.png").stat().st_size > 20_000


@pytest.mark.samples
def test_real_walkway_photo_is_measured_with_honest_warnings():
    p = SAMPLES / "gopro-hero6-walkway.dng"
    if not p.is_file():
        pytest.skip("../shared/samples/gopro-hero6-walkway.dng is not present")
    from sunshade.app.config import merge_settings

    # The EXIF clock is wrong (sun below the horizon), so the zenith is given as a flag.
    sol = solve_auto(p, merge_settings(flags={"sun_zenith": 30.0, "bootstrap": 200,
                                                      "segment_scale": 2}))
    seg = sol.extra["segmentation"]
    assert seg["class_contrast"] > 2 and seg["pairs"] >= 2
    # Mural, gravel and paving edges are not one surface in sun and shade: they are rejected by
    # their colour ratio, and the roof's cast shadows are what is measured.
    ev = sol.extra["shadow_evidence"]
    rej = ev["rejected_segments"]
    assert ev["accepted_segments"] > 50
    assert sum(rej.get(r, 0) for r in ("flat", "lit_bluer", "not_daylight")) > ev["accepted_segments"]

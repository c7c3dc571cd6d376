"""sunshade.report.plots and masks: the plot text, the picture of an ROI solution and its masks."""

from __future__ import annotations

import pytest

from sunshade import synthetic
from sunshade.app.config import Settings
from sunshade.errors import UsageError
from tests.conftest import solve_with_settings

SMALL = (128, 96)


def test_colours_reach_the_plot_text(tmp_path):
    from sunshade.report.plots import summary_lines

    synthetic.make_pair(tmp_path, seed=1, size=SMALL, noise="low", sun_cct_k=5200.0, sky_cct_k=14000.0)
    sol = solve_with_settings(tmp_path, colour=True)
    text = "\n".join(summary_lines(sol))
    cct = {name: sol.extra["colours"][name]["cct_k"] for name in ("sun", "sky")}
    assert abs(cct["sun"] - 5200) < 100 and abs(cct["sky"] - 14000) < 100
    assert f"sun {cct['sun']:.0f} K" in text and f"sky {cct['sky']:.0f} K" in text
    assert "sun warmer than sky" in text


def test_plot_of_an_roi_solution(single_dng, tmp_path):
    from sunshade.app.solve import solve
    from sunshade.report.masks import save_masks
    from sunshade.report.plots import plot_solution

    out, _ = single_dng
    sol = solve(out / "frame.dng", None, Settings(lit_roi=(10, 10, 100, 80), shadow_roi=(300, 220, 40, 40),
                                                   bootstrap=100))
    plot_solution(sol, tmp_path / "roi.png")
    assert (tmp_path / "roi.png").stat().st_size > 20_000
    files = save_masks(sol, tmp_path / "m")
    assert sorted(p.name for p in files) == ["lit_measured.png", "shadow_measured.png"]
    with pytest.raises(UsageError, match="ending in .png"):
        plot_solution(sol, tmp_path / "roi.jpg")

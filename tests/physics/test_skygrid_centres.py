"""sunshade.physics.skygrid: the one-point (pixel-centre) grid of a zenith-looking lens, compiled.

``fisheye_grid(..., nodes=1)`` of an untilted camera (a large RAW bracket's grid) fills the pixels
inside the circle in one compiled pass; its sums are pinned to those of the numpy pass it replaced
(same formulas: the centres bit for bit, the rim's sums in another order, equisolid cosine weights
to the rounding of cos θ).
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from sunshade.physics.skygrid import fisheye_grid, lens_directions

#: (fisheye_grid arguments, sums of solid angle, upper solid angle, cosine weight [sr]) as the
#: numpy pass gave them before the compiled one (commit a5d51f0), nodes=1, edge_subdivisions=8.
CASES = {
    "bench 24 MP tiles": (dict(height=2000, width=3000, projection="equisolid", fov_deg=180.0,
                               circle=(1500.1667954272266, 1000.1675589373823, 1000.0144516573318)),
                          (6.283175487839545, 6.283175487839545, 3.1415936817898484)),
    "equidistant 190": (dict(height=300, width=410, projection="equidistant", fov_deg=190.0,
                             circle=(200.3, 150.7, 140.2), rotate_deg=33.0),
                        (6.830821253201646, 6.2828119999442045, 3.1415927494860103)),
    "stereographic 200": (dict(height=301, width=300, projection="stereographic", fov_deg=200.0, rotate_deg=-20.0),
                          (7.374285056483634, 6.2836244559694645, 3.1415932360723993)),
    "rectilinear 100": (dict(height=200, width=300, projection="rectilinear", fov_deg=100.0, rotate_deg=400.0),
                        (2.9290379846802006, 2.9290379846802006, 2.2291690678556764)),
    "equisolid off the frame": (dict(height=160, width=100, projection="equisolid", fov_deg=150.0,
                                     circle=(-10.5, 60.0, 90.0)),
                                (1.7856255910127516, 1.7856255910127516, 1.1238328879124875)),
}


def _grid(case, threads=1):
    return fisheye_grid(**CASES[case][0], nodes=1, edge_subdivisions=8, threads=threads)


@pytest.mark.parametrize("case", list(CASES))
def test_sums_are_the_numpy_pass_ones(case):
    g = _grid(case)
    got = [float(a.sum()) for a in (g.solid_angle, g.upper_solid_angle, g.cosine_weight)]
    assert got == pytest.approx(list(CASES[case][1]), rel=1e-12, abs=0)


@pytest.mark.parametrize("case", list(CASES))
def test_a_pixel_inside_is_its_centre(case):
    kw = CASES[case][0]
    g = _grid(case)
    h, w = g.shape
    cx, cy, R = kw.get("circle") or (w / 2.0, h / 2.0, min(h, w) / 2.0)
    x = np.arange(w) + 0.5 - cx
    y = np.arange(h) + 0.5 - cy
    half = math.radians(kw["fov_deg"]) / 2
    theta, zen, az, jac = lens_directions(x[None, :], y[:, None], kw["projection"], R, half,
                                          math.radians(kw.get("rotate_deg", 0.0)), None)
    jac = np.broadcast_to(jac, g.shape)
    if kw["projection"] == "rectilinear":
        full = np.ones(g.shape, dtype=bool)
    else:
        full = np.square(np.abs(x) + 0.5)[None, :] + np.square(np.abs(y) + 0.5)[:, None] <= R * R
    seen = np.isfinite(g.zenith)
    rect = kw["projection"] == "rectilinear"
    assert full.sum() > 1000 and ((seen & ~full).sum() == 0 if rect else (seen & ~full).sum() > 100)
    # Directions bit for bit, for the pixels inside and those the rim cuts (their centres clamped to it).
    np.testing.assert_array_equal(g.zenith[seen], zen[seen])
    np.testing.assert_array_equal(g.azimuth[seen], az[seen])
    np.testing.assert_array_equal(g.solid_angle[full], jac[full])
    above = full & (zen < np.pi / 2)
    np.testing.assert_array_equal(g.upper_solid_angle[full], np.where(above, jac, 0.0)[full])
    np.testing.assert_allclose(g.cosine_weight[above], (np.cos(zen) * jac)[above], rtol=1e-12, atol=0)
    # Outside what the circle touches: nothing; a cut pixel holds a lit part of its area.
    assert not g.solid_angle[~seen].any() and np.isnan(g.azimuth[~seen]).all()
    cut = seen & ~full
    share = g.solid_angle[cut] / jac[cut]
    if kw["projection"] == "equisolid":  # equal-area: the share is the lit sub-points, in 64ths
        assert ((share >= 0) & (share <= 1 + 1e-12)).all() and share.mean() > 0.3


def test_two_threads_give_the_same_arrays():
    a, b = _grid("equidistant 190"), _grid("equidistant 190", threads=2)
    for name in ("zenith", "azimuth", "solid_angle", "upper_solid_angle", "cosine_weight"):
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name))


def test_a_180_degree_equisolid_circle_is_the_hemisphere():
    g = fisheye_grid(1200, 1800, projection="equisolid", fov_deg=180.0, nodes=1, edge_subdivisions=8)
    # 2π and π up to the rim's 8 x 8 midpoint sums (a sixth of a pixel's ring, about 1e-6).
    assert g.solid_angle.sum() == pytest.approx(2 * np.pi, rel=1e-5)
    assert g.upper_solid_angle.sum() == pytest.approx(2 * np.pi, rel=1e-5)
    assert g.cosine_weight.sum() == pytest.approx(np.pi, rel=1e-5)


@pytest.mark.parametrize("case", ["equidistant 190", "stereographic 200", "equisolid off the frame"])
def test_a_pixel_the_rim_cuts_sums_its_sub_points_inside(case):
    kw = CASES[case][0]
    g = _grid(case)
    h, w = g.shape
    cx, cy, R = kw.get("circle") or (w / 2.0, h / 2.0, min(h, w) / 2.0)
    x = np.arange(w) + 0.5 - cx
    y = np.arange(h) + 0.5 - cy
    full = np.square(np.abs(x) + 0.5)[None, :] + np.square(np.abs(y) + 0.5)[:, None] <= R * R
    ii, jj = np.nonzero(np.isfinite(g.zenith) & ~full)
    mid = (np.arange(8) + 0.5) / 8 - 0.5
    px = x[jj][:, None, None] + mid[None, :, None]
    py = y[ii][:, None, None] + mid[None, None, :]
    _, zen, _, jac = lens_directions(px, py, kw["projection"], R, math.radians(kw["fov_deg"]) / 2, 0.0, None)
    wt = np.where(np.square(px) + np.square(py) <= R * R, jac / 64, 0.0)
    above = zen < np.pi / 2
    scale = g.solid_angle[ii, jj].max()
    for got, want in ((g.solid_angle, wt), (g.upper_solid_angle, np.where(above, wt, 0.0)),
                      (g.cosine_weight, np.where(above, wt * np.cos(zen), 0.0))):
        np.testing.assert_allclose(got[ii, jj], want.sum(axis=(1, 2)), rtol=0, atol=1e-13 * scale)

"""``sunshade sky --colour``: the CCT of the sun's and the sky's light, panoramas and RAW brackets.

One implementation (:func:`sunshade.app.sky.sun_and_sky_colours`) for both.
The synthetic camera's sensor responds exactly by the DNG's ColorMatrix, so
the camera model itself adds no colour error: noise-free, the bracket gives
the sun's CCT to 0.003 mired and the sky's to 0.12 mired (the sun's skirt
beyond its region, a warm 0.1 % of the sky's light, counted as sky).  With
shot and read noise the sun's colour rests on the few hundred sites of the
ND frame's sun: over seeds it scatters by up to 1.7 mired, hence 3 mired
(a little over half the ~5.5 mired of a just-noticeable colour difference).
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from sunshade.app.sky import measure_sky
from sunshade.app.skyraw import BracketRequest, measure_bracket
from sunshade.image.colorimetry import SRGB_TO_XYZ
from sunshade.synthetic.skybracket import SkyBracketSpec, render_sky_bracket
from tests.conftest import synthetic_panorama


def _mired_error(measured_k, true_k):
    return 1e6 / measured_k - 1e6 / true_k


def _cct_of_rgb(rgb):
    import colour

    xy = colour.XYZ_to_xy(SRGB_TO_XYZ @ np.asarray(rgb, dtype=np.float64))
    return float(colour.temperature.uv_to_CCT(colour.xy_to_UCS_uv(xy), method="Ohno 2013")[0])


def test_panorama_colours_are_its_sky_and_sun_rgb():
    painted, _, grid, _ = synthetic_panorama(128)
    m = measure_sky(painted, grid, colour=True)
    c = m.to_dict()["colours"]
    # conftest paints the sky sRGB (0.8, 1, 1.3) and the sun (1.1, 1, 0.85).
    assert c["sky"]["cct_k"] == pytest.approx(_cct_of_rgb([0.8, 1.0, 1.3]), rel=1e-3)
    assert c["sun"]["cct_k"] == pytest.approx(_cct_of_rgb([1.1, 1.0, 0.85]), rel=1e-3)
    assert c["sun_warmer_than_sky"] is True and c["warnings"] == []
    # Without --colour nothing is computed.
    assert measure_sky(painted, grid).colours is None


def test_luminance_only_panorama_has_no_colours():
    painted, _, grid, _ = synthetic_panorama(64)
    m = measure_sky(painted @ SRGB_TO_XYZ[1], grid, colour=True)
    assert m.colours["sun"] is None and m.colours["sky"] is None
    assert "no colour channels" in m.colours["warnings"][0]


@pytest.mark.parametrize("zenith, sky_type, sun_k, sky_k, noise, sun_tol, sky_tol", [
    (15.0, 12, 6000.0, 20000.0, "none", 0.05, 0.3),
    (30.0, 12, 5000.0, 15000.0, "iso", 3.0, 0.5),
    (60.0, 5, 4500.0, 9000.0, "iso", 3.0, 0.5),
])
def test_bracket_colours_from_the_merged_cfa_sites(tmp_path, zenith, sky_type, sun_k, sky_k, noise, sun_tol,
                                                   sky_tol):
    spec = SkyBracketSpec(width=576, height=384, sun_zenith_deg=zenith, sky_type=sky_type, sun_cct_k=sun_k,
                          sky_cct_k=sky_k, noise=noise, seed=int(zenith))
    paths, truth = render_sky_bracket(spec, tmp_path)
    assert truth["sun_cct_k"] == sun_k and truth["sky_cct_k"] == sky_k
    m = measure_bracket(paths, BracketRequest(nd_stops=truth["nd"], colour=True))
    c = m.colours
    assert abs(_mired_error(c["sun"]["cct_k"], sun_k)) < sun_tol
    assert abs(_mired_error(c["sky"]["cct_k"], sky_k)) < sky_tol
    assert c["sun_warmer_than_sky"] is True
    assert m.to_dict()["colours"]["sun"]["xy"] == pytest.approx(c["sun"]["xy"])


def test_a_clipped_sun_has_no_colour(tmp_path):
    # The longest frame alone: the sun is clipped, its channels hold the white level.
    spec = SkyBracketSpec(width=480, height=320, frames=2, sun_cct_k=5500.0, sky_cct_k=12000.0)
    paths, _ = render_sky_bracket(spec, tmp_path)
    m = measure_bracket(paths[:1], BracketRequest(colour=True))
    assert m.sun_clipped
    assert m.colours["sun"] is None and "clipped" in m.colours["warnings"][0]
    assert abs(_mired_error(m.colours["sky"]["cct_k"], 12000.0)) < 1.0


def test_colour_science_loads_only_for_colour(tmp_path):
    from tests.conftest import run_cli

    paths, truth = render_sky_bracket(SkyBracketSpec(width=384, height=256, frames=2), tmp_path)
    nd = [f"--nd={k}={v:g}" for k, v in truth["nd"].items()]
    base = ["sky", *paths, "--projection", "equisolid", *nd, "--json"]
    code, out, err, mods = run_cli(*base)
    assert code == 0, err
    assert "colour" not in mods and "colours" not in json.loads(out)
    code, out, err, mods = run_cli(*base, "--colour")
    assert code == 0, err
    assert "colour" in mods and json.loads(out)["colours"]["sky"]["cct_k"] > 6500

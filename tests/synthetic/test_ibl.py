"""sunshade.synthetic.ibl: image-based lighting — visibility of the sky past walls, poles and boxes,
the sun's disc, the scene configs, the render's energy and the render → solve closed loop.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from sunshade.app.sky import measure_sky
from sunshade.errors import ConfigError
from sunshade.physics.skygrid import (
    latlong_grid,
)
from tests.conftest import OMEGA_SUN, ROOT, sample, synthetic_panorama


def test_visibility_wall_matches_the_view_factor():
    """Next to a long wall, V of a horizontal point is (1 + d/√(d² + h²))/2."""
    from sunshade.synthetic.ibl import Occluder, sky_blocks, visibility

    rows = 256
    grid = latlong_grid(rows, 2 * rows)
    blocks = sky_blocks(np.ones((rows, 2 * rows, 3)), grid, np.zeros(grid.shape, bool), rows=64)
    wall = Occluder(kind="wall", x=0.0, y=0.0, height=2.0, length=2000.0, width=0.1, yaw_deg=0.0)
    for d in (0.5, 2.0, 6.0):
        vis = visibility(np.array([0.0]), np.array([-d - 0.05]), blocks["directions"], [wall])
        v = float(vis[0] @ blocks["cosine_weight"] / blocks["cosine_weight"].sum())
        assert v == pytest.approx(0.5 * (1 + d / math.hypot(d, 2.0)), abs=0.01)


def test_pole_and_box_block_the_expected_rays():
    from sunshade.synthetic.ibl import Occluder, visibility

    up45 = np.array([[0.0, math.sqrt(0.5), math.sqrt(0.5)]])  # toward north, 45° up
    pole = Occluder(kind="pole", x=0.0, y=2.0, height=3.0, radius=0.2)
    assert not visibility(np.array([0.0]), np.array([0.0]), up45, [pole])[0, 0]  # hits at 2 m, 2 m up
    assert visibility(np.array([0.0]), np.array([-1.5]), up45, [pole])[0, 0]      # passes over it
    assert visibility(np.array([0.5]), np.array([0.0]), up45, [pole])[0, 0]       # passes beside it
    box = Occluder(kind="box", x=0.0, y=2.0, height=1.0, length=1.0, width=1.0, yaw_deg=45.0)
    assert not visibility(np.array([0.0]), np.array([0.8]), up45, [box])[0, 0]
    assert visibility(np.array([0.0]), np.array([0.0]), up45, [box])[0, 0]


def test_sun_disc_samples_are_equal_area():
    from sunshade.synthetic.ibl import sun_disc_directions

    d = np.array([0.3, 0.4, math.sqrt(1 - 0.25)])
    s = sun_disc_directions(d, OMEGA_SUN, 61)
    cos_alpha = 1 - OMEGA_SUN / (2 * np.pi)
    assert np.all(s @ d >= cos_alpha - 1e-15)
    assert np.allclose(np.linalg.norm(s, axis=1), 1)
    assert np.linalg.norm(s.mean(axis=0) / np.linalg.norm(s.mean(axis=0)) - d) < 1e-4


def test_ibl_configs_load_and_reject_unknown_keys(tmp_path):
    from sunshade.synthetic.ibl import load_ibl_config

    kinds = set()
    for name in ("ibl-box.toml", "ibl-wall.toml", "ibl-pole.toml"):
        scene = load_ibl_config(ROOT / "configs" / name)
        kinds |= {o.kind for o in scene.occluders}
    assert kinds == {"box", "wall", "pole"}
    bad = tmp_path / "bad.toml"
    bad.write_text("[scene]\nsize_px = [64, 64]\nalbeedo = 0.3\n")
    with pytest.raises(ConfigError, match="albeedo"):
        load_ibl_config(bad)
    bad.write_text("[[occluder]]\nkind = 'tree'\n")
    with pytest.raises(ConfigError, match="occluder"):
        load_ibl_config(bad)


def _small_scene(**kw):
    from sunshade.synthetic.ibl import IBLScene, Occluder

    opts = dict(occluders=(Occluder(kind="box", height=1.5, length=2.0, width=2.0),),
                size_px=(96, 96), ground_size_m=(16.0, 16.0), sky_rows=16, sun_samples=37,
                roi_max_px=16)
    opts.update(kw)
    return IBLScene(**opts)


def test_ibl_render_energy_and_truth(tmp_path):
    """Unoccluded ground gets exactly the panorama's E_sky plus the disc's E_sun."""
    from sunshade.synthetic.ibl import render_ibl, write_ibl

    pano, _, grid, _ = synthetic_panorama(rows=128, sun_zenith_deg=55.0)
    m = measure_sky(pano, grid, keep_arrays=True)
    r = render_ibl(pano, grid, m, _small_scene())
    assert r.sky_irradiance == pytest.approx(m.sky_irradiance_horizontal, rel=1e-12)
    # E_sun,h = E_sun,n cos θz for the energy centroid (exact up to the disc's curvature).
    assert r.sun_irradiance == pytest.approx(m.sun_irradiance_horizontal, rel=1e-3)
    far = r.irradiance_y[2, 2]
    assert far == pytest.approx(r.sky_irradiance * r.sky_view_factor[2, 2] + r.sun_irradiance, rel=1e-9)
    truth = write_ibl(tmp_path, r, measurement=m)
    assert (tmp_path / "render.dng").is_file() and (tmp_path / "truth.json").is_file()
    assert truth["shadow_sun_visibility"] == 0.0 and truth["lit_sun_visibility"] == 1.0
    assert 0 < truth["sky_view_factor"] < truth["lit_sky_view_factor"] <= 1
    # The shadowed point loses more of this sky than a uniform sky's share: the
    # box hides the bright circumsolar sky.
    assert truth["sky_view_factor"] < truth["sky_view_factor_geometric"]
    assert truth["omega_from_render_sr"] == pytest.approx(OMEGA_SUN, rel=0.01)


def test_closed_loop_synthetic_sky(tmp_path):
    """Render → DNG → solve with ρ from sky recovers Ω within 2 % (no samples needed)."""
    from sunshade.synthetic.ibl import closed_loop
    from sunshade.synthetic.writers import write_exr

    pano, _, _, _ = synthetic_panorama(rows=128, sun_zenith_deg=50.0, sun_azimuth_deg=210.0)
    path = tmp_path / "clear.exr"
    write_exr(path, pano.astype(np.float32))
    r = closed_loop(path, tmp_path / "out", scene=_small_scene(), bootstrap=50)
    dist = r["models"]["sky_distribution"]
    assert abs(dist["error_percent"]) < 2.0
    assert abs(r["models"]["uniform_sky"]["error_percent"]) > abs(dist["error_percent"])


@pytest.mark.samples
@pytest.mark.parametrize("name", ["rooitou-park-sky-1k.hdr", "kerner-parking-latlong.exr"])
def test_closed_loop_real_sky(tmp_path, name):
    from sunshade.synthetic.ibl import closed_loop

    r = closed_loop(sample(name), tmp_path, scene=_small_scene(size_px=(128, 128)), bootstrap=50)
    assert abs(r["models"]["sky_distribution"]["error_percent"]) < 2.0
    # Under a real sky the uniform-sky model is far off; say so by a margin.
    assert abs(r["models"]["uniform_sky"]["error_percent"]) > 10.0

"""``sunshade sky`` and the IBL closed loop (issue 9).

Exact integrals of uniform and analytic skies, sun recovery from a synthetic
panorama, clipping and the measured-illuminance fill, the real sample
panoramas, the CLI, and the render → solve closed loop.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest
from conftest import ROOT, sample
from hypothesis import given, settings
from hypothesis import strategies as st

from sunshade.app.sky import JSON_KEYS, measure_panorama, measure_sky
from sunshade.errors import EXIT_UNREADABLE, EXIT_USAGE, ConfigError, PhysicsError
from sunshade.physics.radiometry import true_sun_solid_angle
from sunshade.physics.skygrid import (
    fisheye_grid,
    latlong_band_edges,
    latlong_cosine_weights,
    latlong_grid,
    latlong_solid_angles,
)
from sunshade.physics.skymodel import cie_relative_luminance

OMEGA_SUN = float(true_sun_solid_angle())


# --------------------------------------------------------------------------- exact geometry


@pytest.mark.parametrize("rows", [8, 9, 16, 17, 1024])
def test_latlong_uniform_sky_is_exact(rows):
    h, w = rows, 2 * rows
    om = latlong_solid_angles(h, w)
    up = latlong_solid_angles(h, w, upper_only=True)
    cw = latlong_cosine_weights(h, w)
    assert om.sum() * w == pytest.approx(4 * np.pi, rel=1e-12, abs=0)
    assert up.sum() * w == pytest.approx(2 * np.pi, rel=1e-12, abs=0)
    assert cw.sum() * w == pytest.approx(np.pi, rel=1e-12, abs=0)
    grid = latlong_grid(h, w)
    m = measure_sky(np.full((h, w), 2.5), grid)
    assert not m.sun_found
    assert m.total_irradiance_horizontal == pytest.approx(2.5 * np.pi, rel=1e-12, abs=0)
    assert m.sky_mean_luminance == pytest.approx(2.5, rel=1e-12, abs=0)
    assert m.sky_equivalent_luminance == pytest.approx(2.5, rel=1e-12, abs=0)


@settings(max_examples=60, deadline=None)
@given(h=st.integers(1, 20000), w=st.integers(1, 64))
def test_any_resolution_is_exact(h, w):
    assert latlong_solid_angles(h, w).sum() * w == pytest.approx(4 * np.pi, rel=1e-12, abs=0)
    assert latlong_solid_angles(h, w, upper_only=True).sum() * w == pytest.approx(
        2 * np.pi, rel=1e-12, abs=0)
    assert latlong_cosine_weights(h, w).sum() * w == pytest.approx(np.pi, rel=1e-12, abs=0)


def test_endpoint_and_midpoint_grids_are_not_exact_at_16_rows():
    """The exactness above is not a property of any grid: the usual shortcuts miss."""
    h = 16
    # Endpoint grid: pixel centres on the poles (the OpenEXR envmap layout).
    t = np.arange(h) * np.pi / (h - 1)
    endpoint = 2 * np.pi * np.sum((np.cos(t) * np.sin(t))[t < np.pi / 2]) * np.pi / (h - 1)
    # Midpoint rule: cos θ sin θ Δθ Δφ at the pixel centre.
    tc = (np.arange(h // 2) + 0.5) * np.pi / h
    midpoint = 2 * np.pi * np.sum(np.cos(tc) * np.sin(tc)) * np.pi / h
    ours = latlong_cosine_weights(h, 2 * h).sum() * 2 * h
    assert abs(endpoint / np.pi - 1) > 1e-3
    assert abs(midpoint / np.pi - 1) > 1e-3
    assert abs(ours / np.pi - 1) < 1e-13


def test_thin_bands_do_not_cancel():
    # Rows a millionth of a radian tall: the product form keeps full precision.
    om = latlong_solid_angles(3_000_000, 2)
    assert om[0] > 0 and np.all(np.isfinite(om))
    assert om.sum() * 2 == pytest.approx(4 * np.pi, rel=1e-11)


@pytest.mark.parametrize("rows", [8, 16, 1024])
def test_cosine_sky_flux_exact_and_irradiance_second_order(rows):
    """L = L0 cos θ stored as band averages: the flux πL0 is exact; E converges as h²."""
    L0 = 3.0
    edges = latlong_band_edges(rows)
    t, b = np.minimum(edges[:-1], np.pi / 2), np.minimum(edges[1:], np.pi / 2)
    with np.errstate(invalid="ignore", divide="ignore"):
        avg = np.where(b > t, L0 * 0.5 * (np.sin(b) ** 2 - np.sin(t) ** 2) / (np.cos(t) - np.cos(b)), 0.0)
    img = np.broadcast_to(avg[:, None], (rows, 2 * rows)).copy()
    m = measure_sky(img, latlong_grid(rows, 2 * rows))
    assert m.sky_mean_luminance * 2 * np.pi == pytest.approx(np.pi * L0, rel=1e-12)
    err = m.total_irradiance_horizontal / (2 * np.pi * L0 / 3) - 1
    if rows < 1024:
        # The same image on a 4x finer grid (values repeated): the exact weights
        # of the sub-bands add up to the coarse ones, so the answer is unchanged.
        fine = np.repeat(np.repeat(img, 4, axis=0), 4, axis=1)
        m4 = measure_sky(fine, latlong_grid(4 * rows, 8 * rows))
        assert m4.total_irradiance_horizontal == pytest.approx(m.total_irradiance_horizontal, rel=1e-12)
    assert abs(err) < 2.0 / rows ** 2


CIE_CLEAR = 12  # CIE S 011 type 12: the standard clear sky


def _cie_reference(sun_zenith, sun_azimuth):
    from scipy import integrate

    def f(th, ph):
        lum = float(cie_relative_luminance(th, ph, sun_zenith, sun_azimuth, CIE_CLEAR))
        return lum * math.cos(th) * math.sin(th)

    val, _ = integrate.dblquad(f, sun_azimuth - math.pi, sun_azimuth + math.pi, 0, math.pi / 2,
                               epsabs=1e-11, epsrel=1e-11)
    return val


def _cie_image(rows, sun_zenith, sun_azimuth):
    g = latlong_grid(rows, 2 * rows)
    return cie_relative_luminance(g.zenith, g.azimuth, sun_zenith, sun_azimuth, CIE_CLEAR), g


@pytest.mark.slow
def test_cie_clear_sky_converges_at_second_order():
    sz, saz = math.radians(50), math.radians(100)
    ref = _cie_reference(sz, saz)
    errs = []
    for rows in (64, 256, 1024):
        img, g = _cie_image(rows, sz, saz)
        m = measure_sky(img, g, threshold=1e6)
        errs.append(abs(m.total_irradiance_horizontal / ref - 1))
    assert errs[-1] < 1e-6
    assert errs[0] / errs[1] > 8 and errs[1] / errs[2] > 8


@pytest.mark.parametrize("projection", ["equidistant", "equisolid", "stereographic"])
@pytest.mark.parametrize("n", [63, 128])
def test_fisheye_solid_angles(projection, n):
    g = fisheye_grid(n, n, projection=projection, fov_deg=180)
    assert g.upper_solid_angle.sum() == pytest.approx(2 * np.pi, rel=3e-5)
    assert g.cosine_weight.sum() == pytest.approx(np.pi, rel=1e-6)
    m = measure_sky(np.ones((n, n)), g)
    assert m.total_irradiance_horizontal == pytest.approx(np.pi, rel=1e-6)
    # Centre pixel looks at the zenith; the top edge of the circle at azimuth 0.
    assert g.zenith[n // 2, n // 2] < np.deg2rad(180 / n * 1.5)
    assert g.azimuth[1, n // 2] == pytest.approx(0.0, abs=0.05) or \
        g.azimuth[1, n // 2] == pytest.approx(2 * np.pi, abs=0.05)


def test_fisheye_narrow_field_reports_coverage():
    g = fisheye_grid(64, 96, projection="equisolid", fov_deg=120)
    assert g.solid_angle.sum() == pytest.approx(2 * np.pi * (1 - math.cos(math.radians(60))), rel=3e-5)
    m = measure_sky(np.ones(g.shape), g)
    assert m.hemisphere_coverage == pytest.approx(0.5, rel=1e-4)
    assert any("covers" in w for w in m.warnings)


# --------------------------------------------------------------------------- sun recovery


def _synthetic_panorama(rows=256, *, sun_zenith_deg=40.0, sun_azimuth_deg=120.0, omega=OMEGA_SUN,
                        sun_over_zenith=2e5, rotate_deg=0.0):
    from sunshade.synthetic.ibl import paint_sun

    sz, saz = math.radians(sun_zenith_deg), math.radians(sun_azimuth_deg)
    grid = latlong_grid(rows, 2 * rows, rotate_deg=rotate_deg)
    lum = cie_relative_luminance(grid.zenith, grid.azimuth, sz, saz, CIE_CLEAR)  # zenith luminance 1
    lum = np.where(grid.zenith < np.pi / 2, lum, 0.05)  # a dark ground below the horizon
    colour = np.array([0.8, 1.0, 1.3])
    rgb = lum[..., None] * colour / (colour @ _srgb_y())
    sun_rgb = np.array([1.1, 1.0, 0.85])
    sun_rgb = sun_rgb / (sun_rgb @ _srgb_y()) * sun_over_zenith
    painted = paint_sun(rgb, grid, zenith_deg=sun_zenith_deg, azimuth_deg=sun_azimuth_deg,
                        solid_angle_sr=omega, luminance=sun_rgb)
    return painted, rgb, grid, sun_over_zenith


def _srgb_y():
    from sunshade.image.colorimetry import SRGB_TO_XYZ

    return SRGB_TO_XYZ[1]


def test_synthetic_sun_recovered():
    pano, sky_only, grid, l_sun = _synthetic_panorama()
    m = measure_sky(pano, grid, keep_arrays=True)
    assert m.sun_found and not m.sun_clipped
    pitch = 180 / grid.shape[0]
    assert m.sun_zenith_deg == pytest.approx(40.0, abs=pitch / 2)
    assert m.sun_azimuth_deg == pytest.approx(120.0, abs=pitch)
    # The sun's flux normal to it is L Ω (the sky under the sun's pixels adds ~1e-4).
    assert m.sun_irradiance_normal == pytest.approx(l_sun * OMEGA_SUN, rel=1e-3)
    assert m.sun_luminance == pytest.approx(l_sun, rel=1e-3)
    # The sky's mean luminance without the sun, from the unpainted sky and the same mask.
    y = sky_only @ _srgb_y()
    keep = (grid.upper_solid_angle > 0) & ~m.sun_mask
    l_sky = np.sum((y * grid.upper_solid_angle)[keep]) / np.sum(grid.upper_solid_angle[keep])
    assert m.sky_mean_luminance == pytest.approx(l_sky, rel=1e-9)
    assert m.sun_sky_luminance_ratio == pytest.approx(l_sun / l_sky, rel=1e-3)
    # The apparent disc is at least a pixel, so rho with it is lower.
    assert m.sun_apparent_solid_angle_sr >= OMEGA_SUN
    assert m.sun_sky_luminance_ratio_apparent < m.sun_sky_luminance_ratio
    assert m.sun_irradiance_horizontal + m.sky_irradiance_horizontal == pytest.approx(
        m.total_irradiance_horizontal, rel=1e-12)
    e_sky = np.sum((y * grid.cosine_weight)[keep])
    assert m.sky_irradiance_horizontal == pytest.approx(e_sky, rel=1e-9)


def test_large_sun_apparent_solid_angle_is_an_upper_bound_that_tightens():
    omega = 3e-3  # a 3.5° disc, several pixels across
    excess = []
    for rows in (256, 512):
        pano, _, grid, l_sun = _synthetic_panorama(rows=rows, omega=omega, sun_over_zenith=1e4)
        m = measure_sky(pano, grid, threshold=100)
        assert m.sun_apparent_solid_angle_sr >= omega
        assert m.sun_irradiance_normal == pytest.approx(l_sun * omega, rel=2e-3)
        excess.append(m.sun_apparent_solid_angle_sr - omega)
    # The excess is the ring of pixels the edge cuts: it shrinks with the pixel size.
    assert excess[1] < 0.7 * excess[0]


def test_sun_across_the_seam_and_rotation():
    pano, _, grid, _ = _synthetic_panorama(sun_azimuth_deg=180.0, rotate_deg=0.0)
    m = measure_sky(pano, grid)
    assert m.sun_found
    assert min(abs(m.sun_azimuth_deg - 180.0), abs(m.sun_azimuth_deg + 180.0)) < 1.0
    # Rotating the azimuth origin moves the answer, not the pixels' meaning.
    pano2, _, grid2, _ = _synthetic_panorama(sun_azimuth_deg=200.0, rotate_deg=30.0)
    m2 = measure_sky(pano2, grid2)
    assert m2.sun_azimuth_deg == pytest.approx(200.0, abs=1.0)
    assert m2.sun_centroid_px[0] == pytest.approx((200 - 30 + 180) / 360 * grid2.shape[1], abs=1.0)


def test_clipped_sun_detected_and_filled():
    pano, _, grid, _ = _synthetic_panorama(sun_over_zenith=2e5)
    truth = measure_sky(pano, grid)
    peak = pano.max()
    clipped = np.minimum(pano, 0.02 * peak)
    m = measure_sky(clipped, grid)
    assert m.sun_clipped and any("flat top" in r for r in m.clip_reasons)
    assert m.sun_irradiance_horizontal < truth.sun_irradiance_horizontal
    assert any("measured-illuminance" in w for w in m.warnings)
    filled = measure_sky(clipped, grid, measured_illuminance=truth.total_irradiance_horizontal)
    assert filled.total_irradiance_horizontal == pytest.approx(truth.total_irradiance_horizontal, rel=1e-12)
    assert filled.sun_irradiance_horizontal == pytest.approx(truth.sun_irradiance_horizontal, rel=1e-9)
    assert filled.sun_fill_factor > 1
    with pytest.raises(PhysicsError, match="below what the panorama"):
        measure_sky(clipped, grid, measured_illuminance=1e-3 * truth.sky_irradiance_horizontal)


def test_clip_at_format_maximum():
    pano, _, grid, _ = _synthetic_panorama()
    top = float(pano.max())
    m = measure_sky(pano, grid, format_max=top)
    assert m.sun_clipped and any("file's maximum" in r for r in m.clip_reasons)


def test_dark_panorama_is_a_physics_error():
    with pytest.raises(PhysicsError, match="black"):
        measure_sky(np.zeros((8, 16)), latlong_grid(8, 16))


def test_no_compact_sun_is_reported():
    # A bright band across the sky is not a sun, however bright.
    img = np.ones((64, 128))
    img[10:14, :] = 1e5
    m = measure_sky(img, latlong_grid(64, 128))
    assert not m.sun_found and m.sun_sky_luminance_ratio is None
    assert any("not compact" in w for w in m.warnings)


# --------------------------------------------------------------------------- real panoramas


@pytest.mark.samples
@pytest.mark.parametrize("name, elevation", [("rooitou-park-sky-1k.hdr", (5, 20)),
                                             ("kerner-parking-latlong.exr", (10, 35))])
def test_real_panoramas(name, elevation):
    m = measure_panorama(sample(name))
    assert m.shape == (512, 1024)  # the EXR's MIP level 0, not a reduced level
    assert m.sun_found
    assert elevation[0] < 90 - m.sun_zenith_deg < elevation[1]
    assert abs(m.energy_budget_residual) < 1e-9
    assert m.sun_irradiance_horizontal + m.sky_irradiance_horizontal == pytest.approx(
        m.total_irradiance_horizontal, rel=1e-9)
    assert 0 < m.sun_fraction < 1
    assert m.sun_sky_luminance_ratio > m.sun_sky_luminance_ratio_apparent > 0
    assert m.sun_apparent_solid_angle_sr > OMEGA_SUN


@pytest.mark.samples
def test_kerner_sun_core_is_flagged_and_up_direction_read():
    m = measure_panorama(sample("kerner-parking-latlong.exr"))
    assert m.up == "y"  # from the file's oiio:updirection
    assert m.sun_clipped and any("desaturated" in r for r in m.clip_reasons)
    mz = measure_panorama(sample("kerner-parking-latlong.exr"), up="z")
    x, y, z = m.sun_direction_file
    assert mz.sun_direction_file == pytest.approx((x, -z, y))
    # y-up: the sun is above the horizon, so +y.
    assert y == pytest.approx(math.cos(math.radians(m.sun_zenith_deg)))


@pytest.mark.samples
def test_rooitou_unclipped():
    m = measure_panorama(sample("rooitou-park-sky-1k.hdr"))
    assert not m.sun_clipped


@pytest.mark.samples
def test_cli_json_and_plot(tmp_path, capsys):
    from sunshade.cli import run

    out = tmp_path / "sky.png"
    code = run(["sky", str(sample("rooitou-park-sky-1k.hdr")), "--json", "--plot", str(out)])
    assert code == 0
    d = json.loads(capsys.readouterr().out)
    for key in JSON_KEYS:
        assert key in d
    assert d["sun_sky_luminance_ratio"] > 1e4
    assert out.stat().st_size > 10_000
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    code = run(["sky", str(sample("rooitou-park-sky-1k.hdr")), "--rotate", "90"])
    assert code == 0
    assert "azimuth" in capsys.readouterr().out


def test_cli_errors(tmp_path, capsys):
    from sunshade.cli import run

    assert run(["sky", str(tmp_path / "missing.hdr")]) == EXIT_UNREADABLE
    assert "not found" in capsys.readouterr().err
    assert run(["sky", "x.hdr", "--projection", "equisolid", "--fov", "400"]) == EXIT_USAGE
    assert run(["sky", "x.hdr", "--threshold", "0.5"]) == EXIT_USAGE
    assert run(["sky", "x.hdr", "--plot", "out.jpg"]) == EXIT_USAGE
    capsys.readouterr()


def test_fisheye_cli_on_written_file(tmp_path, capsys):
    """A fisheye written to disk goes through the reader and the projection flags."""
    from sunshade.cli import run
    from sunshade.synthetic.writers import write_exr

    n = 96
    g = fisheye_grid(n, n, projection="equidistant", fov_deg=180)
    img = np.where(np.isfinite(g.zenith), 1.0, 0.0)
    sz = math.radians(30)
    centre = np.argmin(np.where(np.isfinite(g.zenith), np.abs(g.zenith - sz) + np.abs(
        np.mod(g.azimuth - math.radians(90) + np.pi, 2 * np.pi) - np.pi), np.inf))
    img.flat[centre] = 1e6
    path = tmp_path / "fish.exr"
    write_exr(path, np.repeat(img[..., None], 3, axis=2).astype(np.float32))
    plot = tmp_path / "fish.png"
    assert run(["sky", str(path), "--projection", "equidistant", "--fov", "180", "--json",
                "--plot", str(plot)]) == 0
    assert plot.stat().st_size > 5_000
    d = json.loads(capsys.readouterr().out)
    assert d["sun_found"]
    assert d["sun_zenith_deg"] == pytest.approx(30, abs=2.5)
    assert d["sun_azimuth_deg"] == pytest.approx(90, abs=4)
    assert d["total_irradiance_horizontal"] == pytest.approx(
        np.pi + 1e6 * float(g.cosine_weight.flat[centre]) - float(g.cosine_weight.flat[centre]), rel=1e-5)


def test_import_stays_light():
    code = ("import sys, sunshade.app.sky, sunshade.cli; heavy = [m for m in ('OpenImageIO', 'colour', "
            "'matplotlib', 'rawpy', 'skimage') if m in sys.modules]; print(heavy)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT,
                         check=True).stdout.strip()
    assert out == "[]"


# --------------------------------------------------------------------------- IBL render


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

    pano, _, grid, _ = _synthetic_panorama(rows=128, sun_zenith_deg=55.0)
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

    pano, _, _, _ = _synthetic_panorama(rows=128, sun_zenith_deg=50.0, sun_azimuth_deg=210.0)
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

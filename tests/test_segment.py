"""Automatic lit/shadow regions (sunshade.app.auto) and the picture (sunshade.report.plots).

Most scenes are rendered in memory (sunshade.synthetic.scene.render_single) and wrapped
as a decoded RAW image, so a hundred scenes cost no file I/O; the CLI and the
file formats are exercised through real files written by synthetic.make_single.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sunshade.app.auto import _global_ratio, solve_auto
from sunshade.app.config import Settings
from sunshade.errors import RegionError, UsageError
from sunshade.image.segment.bands import albedo_trend, paired_bands
from sunshade.image.segment.core import segment
from sunshade.image.segment.edges import edt_near_edges
from sunshade.image.segment.stats import bootstrap_pairs, ratio_replicates

ROOT = Path(__file__).resolve().parent.parent
SAMPLES = ROOT.parent / "shared" / "samples"


# --------------------------------------------------------------------------- helpers

def _as_image(mosaic, camera, exposure, name="scene.dng"):
    """A decoded-RAW :class:`Image` of a synthetic mosaic."""
    from sunshade.io.decode import Image

    return Image(path=Path(name), kind="raw", format="dng", width=mosaic.shape[1], height=mosaic.shape[0],
                 unit=2, camera_to_xyz=np.linalg.inv(camera.matrix), matrix_source="synthetic",
                 exposure=exposure,
                 mosaic=mosaic, pattern=np.array(camera.site_channels).reshape(2, 2),
                 black=np.array(camera.black_per_site, dtype=float).reshape(2, 2),
                 white=float(camera.white_level))


def _scene(seed, *, bits=14, noise="low", iso=100.0, camera="canon-eos-5d-mark-ii", **params):
    """(image, render) of one single-frame scene; the exposure keeps the DN level fixed across ISO."""
    from sunshade.image.exposure import Exposure
    from sunshade.synthetic.camera import get_camera
    from sunshade.synthetic.scene import SceneParams, render_single

    cam = get_camera(camera).with_options(bits=bits)
    exp = Exposure(exposure_time_s=(1 / 500) * 100 / iso, f_number=8.0, iso=iso)
    res = render_single(SceneParams(**params), cam, np.random.default_rng(seed), exposure=exp, noise=noise)
    return _as_image(res.frame.mosaic, cam, res.frame.exposure), res


def _omega(k, truth):
    return (k * truth["sky_view_factor"] - 1) * np.pi / (
        truth["sun_sky_luminance_ratio"] * np.cos(np.deg2rad(truth["sun_zenith_deg"])))


def _pairs(img, **opts):

    seg, smp = segment(img, **opts)
    return seg, smp, paired_bands(seg, smp, img.camera_to_xyz)


@pytest.fixture(scope="module")
def single_dng(tmp_path_factory):
    """One low-noise single frame on disk (DNG, EXR, TIFF, JPEG) with its truth."""
    from sunshade import synthetic

    out = tmp_path_factory.mktemp("single")
    truth = synthetic.make_single(out, formats=("dng", "exr", "tiff", "jpeg"), seed=5, noise="low",
                                  texture_amplitude=0.03, penumbra_px=6)
    return out, truth


# --------------------------------------------------------------------------- accuracy

#: Low-noise scenes: every occluder, penumbrae 2-40 px, 12 and 14 bit, slow gradients, mild texture.
LOW_NOISE = [
    dict(occluder="blob", penumbra_px=2, bits=14, albedo_gradient=0.1),
    dict(occluder="blob", penumbra_px=20, bits=12, albedo_gradient=0.3),
    dict(occluder="blob", penumbra_px=40, bits=14, albedo_gradient=0.2),
    dict(occluder="pole", penumbra_px=8, bits=12, albedo_gradient=0.1),
    dict(occluder="pole", penumbra_px=40, bits=14, albedo_gradient=0.3),
    dict(occluder="edge", penumbra_px=2, bits=12, albedo_gradient=0.3),
    dict(occluder="edge", penumbra_px=20, bits=14, albedo_gradient=0.1),
    dict(occluder="edge", penumbra_px=40, bits=12, albedo_gradient=0.2),
]


@pytest.mark.parametrize("i,case", list(enumerate(LOW_NOISE)))
def test_omega_within_2_percent_on_low_noise_scenes(i, case):
    img, res = _scene(200 + i, size=(640, 480), texture_amplitude=0.02, **case)
    seg, _, pairs = _pairs(img)
    om = _omega(pairs.ratio, res.truth)
    err = om / res.truth["sun_solid_angle_sr"] - 1
    assert abs(err) < 0.02, f"{case}: Omega off by {100 * err:+.2f} % (margin {seg.margin_px:.1f} px)"
    # The margin clears the penumbra: no measured sample sees a partial sun.
    vis = res.frame.sun_visibility
    vis_s = vis.reshape(vis.shape[0] // 2, 2, vis.shape[1] // 2, 2)
    assert vis_s.min(axis=(1, 3))[seg.lit_band].min() == 1.0
    assert vis_s.max(axis=(1, 3))[seg.shadow_band].max() == 0.0


def test_measured_penumbra_width_follows_the_disc_profile():
    widths = {}
    for pen in (8, 20, 40):
        img, _ = _scene(31, occluder="blob", size=(480, 360), penumbra_px=pen, texture_amplitude=0.02)
        seg, _, _ = _pairs(img)
        widths[pen] = seg.penumbra_width_px
        # 10-90 % of a disc's edge is 0.69 of its width; the profile is sampled at 2 px.
        assert abs(seg.penumbra_width_px - 0.69 * pen) <= 2.0 + 0.1 * pen, widths
        assert seg.margin_px > seg.shadow_margin_px  # the detected edge sits in the dark half
    assert widths[8] < widths[20] < widths[40]


def test_paired_bands_beat_global_means_under_an_albedo_gradient():

    img, res = _scene(7, occluder="edge", size=(640, 480), albedo_gradient=0.6, texture_amplitude=0.02,
                      penumbra_px=4)
    seg, smp, pairs = _pairs(img)
    k_true = res.truth["ratio_lit_shadow"]
    paired = pairs.ratio / k_true - 1
    global_ = _global_ratio(seg, smp, img.camera_to_xyz) / k_true - 1
    plain = paired_bands(seg, smp, img.camera_to_xyz, detrend=False).ratio / k_true - 1
    assert abs(paired) < 0.02, paired
    assert abs(plain) < 0.03, plain
    assert abs(global_) > 10 * abs(paired), (paired, global_)


def test_darker_material_is_not_read_as_darker_shadow():
    img, res = _scene(11, occluder="blob", size=(640, 480), patch_albedo_factor=0.5, texture_amplitude=0.02)
    seg, smp, pairs = _pairs(img)

    k_true = res.truth["ratio_lit_shadow"]
    assert abs(pairs.ratio / k_true - 1) < 0.02
    assert abs(_global_ratio(seg, smp, img.camera_to_xyz) / k_true - 1) > 0.03


def test_coarse_segmentation_scale_measures_on_cells():
    from sunshade.image.samples import samples

    img, res = _scene(3, occluder="blob", size=(640, 480), texture_amplitude=0.02)
    k_true = res.truth["ratio_lit_shadow"]
    full = samples(img).rgb.astype(np.float64)
    for scale in (1, 2, 4):
        seg, smp, pairs = _pairs(img, scale=scale)
        assert seg.shadow.shape == (240 // scale, 320 // scale) == smp.shape
        assert seg.scale == scale and seg.unit == 2 * scale
        # Each cell is the exact mean of its samples.
        ref = full.reshape(240 // scale, scale, 320 // scale, scale, 3).mean(axis=(1, 3))
        np.testing.assert_allclose(smp.rgb, ref, rtol=1e-6, atol=1e-3)
        assert abs(pairs.ratio / k_true - 1) < 0.02, (scale, pairs.ratio / k_true)


# --------------------------------------------------------------------------- masks

@pytest.mark.parametrize("occluder,penumbra", [("blob", 8), ("pole", 20), ("edge", 40)])
def test_masks_match_the_known_shadow_map_away_from_the_penumbra(occluder, penumbra):
    from scipy import ndimage

    img, res = _scene(17, occluder=occluder, size=(480, 360), penumbra_px=penumbra, noise="iso", iso=800)
    seg, _, _ = _pairs(img)
    vis = res.frame.sun_visibility.reshape(180, 2, 240, 2)
    partial = (vis.max(axis=(1, 3)) > 0) & (vis.min(axis=(1, 3)) < 1)
    away = ~ndimage.binary_dilation(partial, iterations=2)
    truth_shadow = vis.max(axis=(1, 3)) == 0
    det = seg.shadow & away
    ref = truth_shadow & away
    iou = (det & ref).sum() / (det | ref).sum()
    assert iou >= 0.95, iou
    lit_ref = ~truth_shadow & away
    lit_iou = (seg.lit & lit_ref).sum() / ((seg.lit & away) | lit_ref).sum()
    assert lit_iou >= 0.95, lit_iou


# --------------------------------------------------------------------------- failures

def _pair_frames(seed=0):
    from sunshade.synthetic.camera import get_camera
    from sunshade.synthetic.scene import SceneParams, render_pair

    cam = get_camera("canon-eos-5d-mark-ii")
    res = render_pair(SceneParams(size=(320, 240), albedo_gradient=0.3), cam, seed, noise="low")
    return (_as_image(res.lit.mosaic, cam, res.lit.exposure, "all_lit.dng"),
            _as_image(res.shadow.mosaic, cam, res.shadow.exposure, "all_shadow.dng"))


@pytest.mark.parametrize("which", ["lit", "shadow"])
def test_frames_without_a_shadow_edge_fail_clearly(which):

    lit, shadow = _pair_frames()
    img = lit if which == "lit" else shadow
    with pytest.raises(RegionError) as info:
        segment(img)
    msg = str(info.value)
    assert msg.startswith(f"all_{which}.dng: no shadow found automatically")
    assert "all lit or all shadow" in msg and "--" not in msg  # the flags are the app's to name
    assert info.value.exit_code == 5 and isinstance(info.value, ValueError)


def test_shadow_too_small_for_the_margin_fails_clearly():

    img, _ = _scene(4, occluder="pole", size=(320, 240), penumbra_px=2)
    with pytest.raises(RegionError, match="too small or too thin for the margin"):
        segment(img, penumbra_margin_px=60)


def test_bad_segmentation_options_are_value_errors():

    img, _ = _scene(4, occluder="blob", size=(320, 240))
    with pytest.raises(ValueError, match="segment scale must be an integer >= 1"):
        segment(img, scale=0)
    with pytest.raises(ValueError, match="segment scale 64 leaves a 2x1 grid"):
        segment(img, scale=64)
    with pytest.raises(ValueError, match="penumbra margin must be >= 0"):
        segment(img, penumbra_margin_px=-1)


def test_rejections_are_counted():

    img, _ = _scene(9, occluder="blob", size=(480, 360), texture_amplitude=0.02)
    m = img.mosaic.copy()
    # A specular hot spot on the lit ground and a clipped blob, both away from the shadow.
    m[20:36, 20:36] = np.minimum(m[20:36, 20:36].astype(np.int64) * 6, 15600).astype(np.uint16)
    m[300:312, 400:412] = 15600
    img.mosaic = m
    seg, _ = segment(img)
    ex = seg.excluded
    assert ex["specular"] > 0 and ex["border"] > 0 and ex["penumbra"] > 0
    rim = int(np.ceil(seg.border_px / seg.unit))
    assert not (seg.lit_band & (np.arange(seg.lit.shape[0])[:, None] < rim)).any()
    hot = np.zeros(seg.lit.shape, dtype=bool)
    hot[10:18, 10:18] = True
    assert not (seg.lit_band & hot).any() and not (seg.lit_far & hot).any()


# --------------------------------------------------------------------------- uncertainty

@pytest.mark.slow
def test_interval_coverage_is_calibrated():
    """160 small noisy scenes (ISO 400-6400): the 95 % interval of k (hence of Omega, a
    monotonic function of k) covers the truth 90-99 % of the time."""

    hits, n = 0, 0
    for seed in range(160):
        occ = ("blob", "pole", "edge")[seed % 3]
        iso = (400, 1600, 3200, 6400)[seed % 4]
        img, res = _scene(5000 + seed, occluder=occ, noise="iso", iso=iso, size=(320, 240),
                          texture_amplitude=0.02, penumbra_px=(2, 6, 12)[seed % 3],
                          albedo_gradient=0.2)
        seg, smp, pairs = _pairs(img)
        boot, _ = ratio_replicates(seg, smp, img.camera_to_xyz, pairs, 300,
                                           np.random.default_rng(seed))
        lo, hi = np.percentile(boot, [2.5, 97.5])
        hits += bool(lo <= res.truth["ratio_lit_shadow"] <= hi)
        n += 1
    coverage = hits / n
    print(f"coverage of the 95 % interval over {n} scenes: {100 * coverage:.1f} %")
    assert 0.90 <= coverage <= 0.99, coverage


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


def test_texture_correlated_between_pairs_widens_the_interval():

    factors = {}
    for tex in (0.0, 0.12):
        img, _ = _scene(23, occluder="blob", size=(480, 360), texture_amplitude=tex)
        seg, smp, pairs = _pairs(img)
        _, info = ratio_replicates(seg, smp, img.camera_to_xyz, pairs, 300, np.random.default_rng(0))
        factors[tex] = info["inflation"]
    assert factors[0.0] < 1.15 and factors[0.12] > 1.5, factors


def test_noisier_scene_gives_a_wider_interval():

    widths = []
    for iso in (100, 6400):
        img, _ = _scene(21, occluder="blob", noise="iso", iso=iso, size=(480, 360), texture_amplitude=0.02)
        _, _, pairs = _pairs(img)
        b = bootstrap_pairs(pairs, 400, np.random.default_rng(0))
        widths.append(np.subtract(*np.percentile(b, [97.5, 2.5])) / pairs.ratio)
    assert widths[1] > 2 * widths[0], widths


# --------------------------------------------------------------------------- CLI, formats, plot

def test_cli_single_frame_plot_masks_and_json(single_dng, tmp_path, capsys):
    import matplotlib.image as mpimg

    from sunshade.cli import run

    out, truth = single_dng
    png = tmp_path / "out.png"
    masks = tmp_path / "masks"
    code = run(["solve", str(out / "frame.dng"), "--plot", str(png), "--save-masks", str(masks), "--json",
                "--truth", str(out / "truth.json"), "--bootstrap", "300", "--penumbra-margin", "10",
                "--segment-scale", "2"])
    assert code == 0
    d = json.loads(capsys.readouterr().out)
    seg = d["segmentation"]
    assert seg["penumbra_margin_px"] == 10 and seg["penumbra_margin_source"] == "flag"
    assert seg["segment_scale"] == 2
    assert abs(d["truth"]["sun_solid_angle_error_percent"]) < 2.5
    picture = mpimg.imread(png)
    assert picture.ndim == 3 and picture.shape[0] > 600 and picture.shape[1] > 1000
    # The picture is not blank: the false-colour panel spans many colours.
    assert np.unique((picture[..., :3] * 255).astype(np.uint8).reshape(-1, 3), axis=0).shape[0] > 500
    h, w = truth["image_size"]["height"], truth["image_size"]["width"]
    for name in ("shadow", "lit", "shadow_measured", "lit_measured"):
        m = mpimg.imread(masks / f"{name}.png")
        assert m.shape[:2] == (h, w), name
    shadow = mpimg.imread(masks / "shadow.png")[..., 0] > 0.5
    umbra = np.load(out / "umbra_mask.npy")
    assert (shadow & umbra).sum() / (shadow | umbra).sum() > 0.9
    assert not list(tmp_path.glob(".*.tmp"))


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


def test_heavy_imports_stay_lazy():
    code = ("import sys, sunshade.app.auto, sunshade.report.plots, sunshade.cli; "
            "print(sorted(m for m in sys.modules if m.split('.')[0] in "
            "('skimage', 'matplotlib', 'rawpy', 'OpenImageIO', 'colour') or m == 'scipy.ndimage'))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True, cwd=ROOT)
    assert out.stdout.strip() == "[]"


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
    # Mural, gravel and paving edges are not one surface in sun and shade: the tool says so.
    assert any("material edges" in w or "disagree" in w for w in sol.warnings)


@pytest.mark.parametrize("scale", [1, 2])
def test_albedo_trend_equals_least_squares_on_the_cells(scale):
    """The marginal-sum normal equations give the least-squares plane (to 1e-10)."""
    from sunshade.image.colorimetry import camera_to_luminance

    img, _ = _scene(6, occluder="edge", size=(640, 480), texture_amplitude=0.05, albedo_gradient=0.6)
    seg, smp, _ = _pairs(img, scale=scale)
    g = albedo_trend(seg, smp, img.camera_to_xyz)
    used = ~(smp.clipped | smp.floor | smp.nonfinite)
    y = camera_to_luminance(smp.rgb, np.asarray(img.camera_to_xyz, dtype=np.float32))
    rows, cols = np.nonzero((seg.lit_far | seg.shadow_far) & used & (y > 0))
    xs, ys = (cols + 0.5) * seg.unit, (rows + 0.5) * seg.unit
    a = np.column_stack([np.ones_like(xs), xs - xs.mean(), ys - ys.mean(),
                         seg.shadow_far[rows, cols].astype(float)])
    ref = np.linalg.lstsq(a, np.log(y[rows, cols].astype(float)), rcond=None)[0][1:3]
    assert abs(ref[0]) > 1e-4  # the scene has a gradient to find
    np.testing.assert_allclose(g, ref, rtol=1e-10)


@pytest.mark.parametrize("shape", ["blob", "stripe", "none", "all"])
def test_edt_near_edges_equals_the_whole_frame_transform(shape):
    """The boundary-box transform gives the whole-grid distances, and valid nearest cells."""
    from sunshade.image import ndi

    rng = np.random.default_rng(5)
    yy, xx = np.mgrid[:300, :400]
    mask = {"blob": (yy - 150) ** 2 + (xx - 220) ** 2 > 60 ** 2,
            "stripe": np.abs(xx - 100) > 12,
            "none": np.ones((300, 400), dtype=bool),
            "all": np.zeros((300, 400), dtype=bool)}[shape]
    if shape == "blob":
        mask &= rng.random(mask.shape) > 0.001  # specks far from the edge grow the box
    for unit, max_px in ((1.0, 20.0), (8.0, 136.0)):
        d, idx = edt_near_edges(mask, unit, max_px)
        ref, ref_idx = ndi.distance_transform(mask, sampling=unit, max_distance=max_px, return_indices=True)
        np.testing.assert_array_equal(d, ref)
        np.testing.assert_array_equal(idx[:, ~mask], ref_idx[:, ~mask])  # a False cell: itself
        np.testing.assert_array_equal(idx[:, ~np.isfinite(d)], -1)
        fin = np.isfinite(d) & mask
        r, c = idx[0][fin], idx[1][fin]
        assert not mask[r, c].any()
        rr, cc = np.nonzero(fin)
        np.testing.assert_allclose(np.hypot((rr - r) * unit, (cc - c) * unit), d[fin], rtol=1e-12)


def test_clipped_fraction_is_of_samples_not_cells():
    """Sparse glints: a cell with one clipped sample is excluded whole, but the clipped
    fraction the refusal rule judges is of samples (0.4 % here, under the 2 % limit)."""
    from sunshade.image.regions import measure_samples
    from sunshade.image.samples import cell_samples

    img, _ = _scene(3, occluder="blob", size=(640, 480))
    mos = img.mosaic.copy()
    rng = np.random.default_rng(1)
    rows, cols = rng.integers(0, 240, 300) * 2, rng.integers(0, 320, 300) * 2
    mos[rows, cols] = int(img.white)  # one R site in ~0.4 % of the samples
    img.mosaic = mos
    cells = cell_samples(img, 4)
    assert cells.clipped.mean() > 0.02  # as a fraction of cells it would be refused
    r = measure_samples(img, cells, name="lit", max_clipped_fraction=0.02)
    n_clip = cells.count("clipped", np.ones(cells.shape, dtype=bool))
    assert n_clip == len(set(zip(rows.tolist(), cols.tolist())))
    assert r.n_used == int((~cells.clipped).sum())

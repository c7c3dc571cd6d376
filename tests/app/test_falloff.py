"""Done-when of issue 15, item 2: lens falloff corrected by the DNG's GainMaps (phone-style: four
maps, one per CFA site, pitch 2) and by a flat-field frame, Ω within 1 %; without a correction the
shadow near a corner reads ~50 % high and a warning says why."""

from __future__ import annotations

import struct

import numpy as np
import pytest

from sunshade import synthetic
from sunshade.app.config import Settings, settings_from_keywords
from sunshade.app.solve import solve
from sunshade.errors import MetadataError, UsageError
from sunshade.synthetic import writers
from sunshade.synthetic.camera import DEFAULT_EXPOSURE, get_camera
from sunshade.synthetic.lens import phone_gain_maps, relative_illumination
from sunshade.synthetic.make import DEFAULT_CAMERA

SIZE = (320, 240)
CORNER = 0.55  # the lens passes 55 % of the centre's light to the corners
SCENE = dict(noise="none", seed=7, size=SIZE, occluder="edge", sun_zenith_deg=30.0, albedo_gradient=0.0,
             texture_amplitude=0.0)


def nearest_window(mask, side, target):
    """An X,Y,W,H square wholly inside ``mask``, the one nearest ``target`` (row, column)."""
    c = np.pad(np.cumsum(np.cumsum(mask.astype(np.int64), 0), 1), ((1, 0), (1, 0)))
    full = (c[side:, side:] - c[:-side, side:] - c[side:, :-side] + c[:-side, :-side]) == side * side
    ys, xs = np.nonzero(full)
    k = np.argmin((ys + side / 2 - target[0]) ** 2 + (xs + side / 2 - target[1]) ** 2)
    return int(xs[k]), int(ys[k]), side, side


def centre_and_corner_rois(d):
    """A lit window nearest the frame centre and a shadow window nearest the shadow's corner."""
    lit, umbra = np.load(d / "lit_mask.npy"), np.load(d / "umbra_mask.npy")
    h, w = lit.shape
    corner = max(((0, 0), (0, w), (h, 0), (h, w)), key=lambda p: umbra[min(p[0], h - 1), min(p[1], w - 1)])
    return nearest_window(lit, 24, (h / 2, w / 2)), nearest_window(umbra, 24, corner)


@pytest.fixture(scope="module")
def vignetted(tmp_path_factory):
    d = tmp_path_factory.mktemp("gainmap")
    truth = synthetic.make_single(d, falloff_corner=CORNER, **SCENE)
    return d, truth


def test_gainmap_dng_gives_omega_within_1_percent(vignetted):
    d, truth = vignetted
    lit_roi, sh_roi = centre_and_corner_rois(d)
    # Where the shadow sits the lens passes about 0.65 of the centre's light.
    x, y, w, h = sh_roi
    v = relative_illumination((SIZE[1], SIZE[0]), CORNER, rows=[y + h / 2], cols=[x + w / 2])[0, 0]
    assert 0.6 < v < 0.7
    st = Settings(lit_roi=lit_roi, shadow_roi=sh_roi, sun_zenith_deg=30.0, bootstrap=0)
    sol = solve(d / "frame.dng", settings=st, truth=truth)
    assert abs(sol.truth["sun_solid_angle_error_percent"]) < 1.0, sol.truth
    j = sol.to_dict()
    assert j["lit"]["falloff_source"] == j["shadow"]["falloff_source"] == "gainmap"
    assert j["shadow"]["falloff_gain"] == pytest.approx(1 / v, rel=0.03)
    assert j["falloff"]["lit"]["opcodes"]["applied"] == ["OpcodeList2 GainMap x4 (gains 1.000-1.818)"]
    off = solve(d / "frame.dng", settings=Settings(lit_roi=lit_roi, shadow_roi=sh_roi, sun_zenith_deg=30.0,
                                                   bootstrap=0, gainmap=False), truth=truth)
    assert off.truth["sun_solid_angle_error_percent"] > 40  # the issue's +51 %
    assert any("GainMap (not applied: --no-gainmap) would change k by" in w for w in off.warnings)
    assert off.to_dict()["lit"]["falloff_gain"] == 1.0


def test_gainmap_corrects_the_automatic_regions(vignetted):
    d, truth = vignetted
    sol = solve(d / "frame.dng", settings=Settings(sun_zenith_deg=30.0, bootstrap=0), truth=truth)
    ref = synthetic.make_single(d.parent / "plain", **SCENE)
    base = solve(d.parent / "plain" / "frame.dng", settings=Settings(sun_zenith_deg=30.0, bootstrap=0), truth=ref)
    assert sol.sun.sun_solid_angle_sr == pytest.approx(base.sun.sun_solid_angle_sr, rel=0.01)
    assert sol.lit.falloff_source == "gainmap"


def test_no_correction_warns_from_the_positions(tmp_path):
    truth = synthetic.make_single(tmp_path, falloff_corner=CORNER, gainmap=False, **SCENE)
    lit_roi, sh_roi = centre_and_corner_rois(tmp_path)
    sol = solve(tmp_path / "frame.dng", settings=Settings(lit_roi=lit_roi, shadow_roi=sh_roi, bootstrap=0,
                                                          sun_zenith_deg=30.0), truth=truth)
    assert any(w.startswith("lens falloff is not corrected: the lit region sits at r = ") for w in sol.warnings)
    assert sol.to_dict()["falloff"]["source"] == "none"


def flat_dng(path, shape, camera, level=0.45, corner=CORNER):
    """A flat field through the same lens: every site at ``level`` of full scale times the falloff."""
    h, w = shape
    v = relative_illumination(shape, corner)
    span = camera.white_level - max(camera.black_per_site)
    colour = {0: 0.8, 1: 1.0, 2: 0.6}  # an overcast sky is not grey: each site is normalised on its own
    mosaic = np.empty(shape, dtype=np.uint16)
    for site, ch in enumerate(camera.site_channels):
        dy, dx = divmod(site, 2)
        vals = camera.black_per_site[site] + level * colour[ch] * span * v[dy::2, dx::2]
        mosaic[dy::2, dx::2] = np.rint(vals).astype(np.uint16)
    return writers.write_dng(path, mosaic, camera, DEFAULT_EXPOSURE)


def test_flat_field_gives_omega_within_1_percent(tmp_path):
    truth = synthetic.make_single(tmp_path, falloff_corner=CORNER, gainmap=False, **SCENE)
    flat = flat_dng(tmp_path / "flat.dng", (SIZE[1], SIZE[0]), get_camera(DEFAULT_CAMERA))
    lit_roi, sh_roi = centre_and_corner_rois(tmp_path)
    st = settings_from_keywords(dict(lit_roi=lit_roi, shadow_roi=sh_roi, sun_zenith_deg=30.0, bootstrap=0,
                                     flat=str(flat)))
    sol = solve(tmp_path / "frame.dng", settings=st, truth=truth)
    assert abs(sol.truth["sun_solid_angle_error_percent"]) < 1.0, sol.truth
    j = sol.to_dict()
    assert j["shadow"]["falloff_source"] == "flat" and j["shadow"]["falloff_gain"] > 1.4
    assert j["falloff"]["lit"]["flat"]["clipped_fraction"] == 0.0
    assert not any("lens falloff is not corrected" in w for w in sol.warnings)


def test_flat_field_is_checked(tmp_path):
    synthetic.make_single(tmp_path, **SCENE)
    cam = get_camera(DEFAULT_CAMERA)
    base = dict(lit_roi=(10, 10, 20, 20), shadow_roi=(200, 200, 20, 20), sun_zenith_deg=30.0, bootstrap=0)
    for name, kw, msg in (("clipped.dng", dict(level=1.2), "clipped"), ("dark.dng", dict(level=0.005),
                                                                          "of full scale")):
        flat = flat_dng(tmp_path / name, (SIZE[1], SIZE[0]), cam, **kw)
        with pytest.raises(UsageError, match=msg):
            solve(tmp_path / "frame.dng", settings=settings_from_keywords(dict(base, flat=str(flat))))
    small = flat_dng(tmp_path / "small.dng", (120, 160), cam)
    with pytest.raises(UsageError, match="cannot correct"):
        solve(tmp_path / "frame.dng", settings=settings_from_keywords(dict(base, flat=str(small))))
    with pytest.raises(UsageError, match="one of --flat and --lens-profile"):
        solve(tmp_path / "frame.dng", settings=settings_from_keywords(dict(base, flat=str(small),
                                                                           lens_profile="auto")))


def opcode(opid, params, optional=True):
    return struct.pack(">4I", opid, 0x01030000, int(optional), len(params)) + params


def test_opcodes_listed_ignored_or_warned(tmp_path):
    truth = synthetic.make_single(tmp_path, **SCENE)
    cam = get_camera(DEFAULT_CAMERA)
    import rawpy

    with rawpy.imread(str(tmp_path / "frame.dng")) as raw:
        mosaic = raw.raw_image_visible.copy()
    gm = writers.gain_map_opcodes(phone_gain_maps(mosaic.shape, 1.0))  # unity gains
    body = gm[4:] + opcode(4, struct.pack(">2I", 0, 0)) + opcode(8, struct.pack(">8I", 0, 0, 0, 0, 0, 1, 1, 1)
                                                                   + struct.pack(">I2d", 1, 0.0, 1.0))
    lst = struct.pack(">I", 6) + body
    p = writers.write_dng(tmp_path / "ops.dng", mosaic, cam, DEFAULT_EXPOSURE, opcode_lists={2: lst, 3: gm})
    sol = solve(p, settings=Settings(sun_zenith_deg=30.0, bootstrap=0), truth=truth)
    ops = sol.to_dict()["falloff"]["lit"]["opcodes"]
    assert ops["ignored"] == ["OpcodeList2 FixBadPixelsConstant"]
    assert ops["not_applied"] == ["OpcodeList2 MapPolynomial"]
    assert ops["applied"] == ["OpcodeList2 GainMap x4 (gains 1.000-1.000)", "OpcodeList3 GainMap x4 (gains 1.000-1.000)"]
    assert any("OpcodeList2 MapPolynomial is not applied" in w for w in sol.warnings)


def test_gopro_gainmaps_before_and_after(samples_dir):
    path = samples_dir / "gopro-hero6-walkway.dng"
    base = dict(lit_roi=(1900, 1400, 200, 200), shadow_roi=(0, 0, 200, 200), sun_zenith_deg=30.0,
                bootstrap=0)
    on = solve(path, settings=settings_from_keywords(base), parallel_decode=False)
    off = solve(path, settings=settings_from_keywords(dict(base, gainmap=False)), parallel_decode=False)
    # The viewer's top-left corner is the sensor's top-right (mirrored): the map's corner gain is
    # 1.95 and its mean over the 200 px box less (notes: 1.61 over the sensor's top-left box).
    assert 1.6 < on.shadow.falloff_gain < 1.95
    assert on.lit.falloff_gain == pytest.approx(1.0, abs=0.002)
    assert on.sun.ratio_lit_shadow / off.sun.ratio_lit_shadow == pytest.approx(1 / on.shadow.falloff_gain,
                                                                               rel=0.01)


def test_gopro_separable_sums_equal_the_per_pixel_gain(samples_dir, monkeypatch):
    """The region sums from the separable GainMap (no gain per pixel) equal those from the gain of
    every pixel on the GoPro's four per-site maps: whole frame, and viewer ROIs at odd offsets on
    the mirrored frame; mean, falloff gain and every bootstrap block to float64 rounding."""
    from sunshade.image.falloff import GainField
    from sunshade.image.regions import measure
    from sunshade.io.decode import read_image

    img = read_image(samples_dir / "gopro-hero6-walkway.dng")
    img.falloff = img.opcodes.field
    assert img.orientation == 2 and len(img.falloff.components) == 4
    cases = [{}, {"roi": (101, 201, 301, 299)}, {"roi": (2001, 1501, 401, 399)},
             {"roi": (3, 2001, 2501, 801), "block_size": 7}]
    fast = [measure(img, name="r", coords="viewer", **c) for c in cases]
    monkeypatch.setattr(GainField, "_separable_parts", lambda *a: None)
    slow = [measure(img, name="r", coords="viewer", **c) for c in cases]
    for a, b in zip(fast, slow):
        assert a.mean_value == pytest.approx(b.mean_value, rel=1e-13)
        assert a.falloff_gain == pytest.approx(b.falloff_gain, rel=1e-13) and a.falloff_gain > 1.005
        np.testing.assert_allclose(a.block_sums, b.block_sums, rtol=1e-12)
        assert np.array_equal(a.block_counts, b.block_counts)


def test_lens_profile_is_strict(tmp_path):
    pytest.importorskip("lensfunpy")
    from types import SimpleNamespace

    from sunshade.io.lensprofile import lens_gain_field

    def image(**md):
        return SimpleNamespace(metadata=md, exposure=SimpleNamespace(f_number=4.0), path=tmp_path / "x.dng",
                               height=400, width=600, kind="raw")

    with pytest.raises(MetadataError, match="lensfun has no camera 'GoPro' / 'HERO6 Black'"):
        lens_gain_field(image(make="GoPro", model="HERO6 Black", lens_model="x", focal_length_mm=3.0))
    cam = dict(make="Canon", model="Canon EOS 5D Mark III", focal_length_mm=24.0)
    with pytest.raises(MetadataError, match="no LensModel"):
        lens_gain_field(image(**cam))
    with pytest.raises(MetadataError, match="no vignetting calibration"):
        lens_gain_field(image(**dict(cam, model="Canon EOS 80D")), "EF-S18-135mm f/3.5-5.6 IS USM")
    fld, info = lens_gain_field(image(**cam, lens_model="EF24-70mm f/2.8L II USM"))
    assert info["lens"] == "Canon EF 24-70mm f/2.8L II USM" and info["focal_length_mm"] == 24.0
    # lensfun's own modifier on an array of ones gives the same gain.
    import lensfunpy

    db = lensfunpy.Database()
    c = db.find_cameras("Canon", "Canon EOS 5D Mark III")[0]
    lens = db.find_lenses(c, None, "EF24-70mm f/2.8L II USM")[0]
    mod = lensfunpy.Modifier(lens, c.crop_factor, 600, 400)
    mod.initialize(24.0, 4.0, 1000.0, pixel_format=np.float32, flags=lensfunpy.ModifyFlags.VIGNETTING)
    ones = np.ones((400, 600, 3), np.float32)
    mod.apply_color_modification(ones)
    ours = fld.gain(np.arange(400), np.arange(600))
    assert np.max(np.abs(ours - ones[..., 1])) < 2e-4 and ones[0, 0, 1] > 3


def test_lens_profile_corrects_a_raw_frame(tmp_path, monkeypatch):
    """--lens-profile NAME: a frame vignetted by lensfun's own modifier is corrected to Ω within 1 %."""
    lensfunpy = pytest.importorskip("lensfunpy")
    import rawpy

    import sunshade.app.solve as solve_module

    truth = synthetic.make_single(tmp_path, **SCENE)
    with rawpy.imread(str(tmp_path / "frame.dng")) as raw:
        mosaic = raw.raw_image_visible.astype(np.float64)
    cam = get_camera(DEFAULT_CAMERA)
    h, w = mosaic.shape
    exif = dict(make="Canon", model="Canon EOS 5D Mark III", lens_model="EF24-70mm f/2.8L II USM",
                focal_length_mm=24.0)
    db = lensfunpy.Database()
    c = db.find_cameras(exif["make"], exif["model"])[0]
    lens = db.find_lenses(c, None, exif["lens_model"])[0]
    mod = lensfunpy.Modifier(lens, c.crop_factor, w, h)
    mod.initialize(24.0, DEFAULT_EXPOSURE.f_number, 1000.0, pixel_format=np.float32,
                   flags=lensfunpy.ModifyFlags.VIGNETTING)
    ones = np.ones((h, w, 3), np.float32)
    mod.apply_color_modification(ones)  # lensfun's correction gain at every pixel
    black = np.empty(mosaic.shape)
    for site in range(4):
        black[site // 2::2, site % 2::2] = cam.black_per_site[site]
    stored = np.rint(black + (mosaic - black) / ones[..., 1]).astype(np.uint16)
    path = writers.write_dng(tmp_path / "vignetted.dng", stored, cam, DEFAULT_EXPOSURE)
    read = solve_module.read_image

    def read_with_lens_exif(p, **kw):  # the synthetic writer has no EXIF IFD for LensModel/FocalLength
        img = read(p, **kw)
        img.metadata.update(exif)
        return img

    monkeypatch.setattr(solve_module, "read_image", read_with_lens_exif)
    lit_roi, sh_roi = centre_and_corner_rois(tmp_path)
    # full_decode: the lens EXIF is patched into read_image's result (a partial read would bypass it).
    base = dict(lit_roi=lit_roi, shadow_roi=sh_roi, sun_zenith_deg=30.0, bootstrap=0, full_decode=True)
    plain = solve(path, settings=settings_from_keywords(base), truth=truth)
    assert plain.truth["sun_solid_angle_error_percent"] > 10
    sol = solve(path, settings=settings_from_keywords(dict(base, lens_profile="EF24-70mm f/2.8L II USM")),
                truth=truth)
    assert abs(sol.truth["sun_solid_angle_error_percent"]) < 1.0, sol.truth
    j = sol.to_dict()
    assert j["shadow"]["falloff_source"] == "lensfun" and j["shadow"]["falloff_gain"] > 1.1
    assert j["falloff"]["lit"]["lens"]["lens"] == "Canon EF 24-70mm f/2.8L II USM"
    assert any("lensfun profile of the Canon EF 24-70mm f/2.8L II USM" in v for _, v in sol.extra_rows)

"""The raw-domain bracket merge: unbiased, noise-optimal, clipped and near-black samples handled."""

from __future__ import annotations

import numpy as np
import pytest

from sunshade.image.bracket import BracketFrame, FrameNoise, merge_bracket, typical_noise

WHITE, BLACK = 16000, 1000
NOISE = FrameNoise(shot_dn=0.5, read_var_dn2=4.0)


def _frames(x, ks, *, rng=None, floor=6.0):
    """Frames of a scene of radiance x [DN per unit k] at exposures ks, noisy with rng."""
    out = []
    for k in ks:
        d = x * k
        if rng is not None:
            d = rng.poisson(np.clip(d / NOISE.shot_dn, 0, None)) * NOISE.shot_dn \
                + rng.normal(0, np.sqrt(NOISE.read_var_dn2), d.shape)
        raw = np.clip(np.rint(d + BLACK), 0, WHITE).astype(np.uint16)
        out.append(BracketFrame(samples=raw, black=(BLACK,), clip=(BLACK + 0.98 * (WHITE - BLACK),),
                                exposure=k, noise=NOISE, floor_dn=floor))
    return out


def test_noiseless_bracket_recovers_every_level_exactly():
    x = np.geomspace(1.0, 1e6, 400).reshape(20, 20)  # 20 stops
    merged = merge_bracket(_frames(x, [8.0, 1.0, 1 / 8, 1 / 64, 1 / 512]))
    got = merged.planes[0]
    # Rounding to whole DN is the only error: half a DN per frame used; with shot-noise
    # weights (w ∝ k) that is at most n · 0.5 / Σk over the unclipped frames.
    ks = np.array([8.0, 1.0, 1 / 8, 1 / 64, 1 / 512])
    unclipped = ks[None, None, :] * x[..., None] < 0.98 * (WHITE - BLACK)
    bound = 0.5 * unclipped.sum(axis=-1) / (unclipped * ks).sum(axis=-1)
    assert np.all(np.abs(got - x) <= bound * 1.001 + 1e-6 * x)
    assert not merged.clipped_all[0].any()
    assert sum(u.energy_share for u in merged.usage) == pytest.approx(1.0, rel=1e-6)


def test_merge_is_unbiased_and_beats_the_best_single_frame():
    rng = np.random.default_rng(3)
    x = np.full((200, 200), 300.0)
    ks = [4.0, 1.0, 0.25]
    merged = merge_bracket(_frames(x, ks, rng=rng))
    est = merged.planes[0]
    assert float(est.mean()) == pytest.approx(300.0, rel=2e-3)
    # Inverse-variance weighting: no worse than the longest unclipped frame alone.
    single = merge_bracket(_frames(x, ks[:1], rng=np.random.default_rng(3))).planes[0]
    assert est.std() <= single.std() * 1.02


def test_clipped_everywhere_keeps_the_tightest_lower_bound_and_flags_it():
    x = np.full((4, 4), 1e7)
    frames = _frames(x, [1.0, 0.01])
    merged = merge_bracket(frames)
    assert merged.clipped_all[0].all()
    # The shortest frame's clip level over its exposure: the largest floor the data allow.
    assert float(merged.planes[0][0, 0]) == pytest.approx(0.98 * (WHITE - BLACK) / 0.01, rel=1e-6)
    assert merged.usage[1].clipped_fraction == 1.0


def test_near_black_is_decided_from_the_predicted_signal_not_the_sample():
    rng = np.random.default_rng(5)
    x = np.full((300, 300), 2.0)  # 2 DN/k: the long frame reads 64 DN, the short one 0.25 DN
    merged = merge_bracket(_frames(x, [32.0, 0.125], rng=rng))
    # A noise spike in the short frame above the floor must not be taken as signal.
    assert float(np.max(merged.planes[0])) < 10.0
    assert float(merged.planes[0].mean()) == pytest.approx(2.0, rel=0.02)
    assert merged.usage[1].near_black_fraction == 1.0


def test_dark_everywhere_is_merged_unbiased():
    rng = np.random.default_rng(7)
    x = np.full((300, 300), 0.05)
    merged = merge_bracket(_frames(x, [20.0, 10.0], rng=rng))
    assert merged.dark_all[0].mean() > 0.99
    assert float(merged.planes[0].mean()) == pytest.approx(0.05, abs=0.01)


def test_gains_and_inside_mask():
    x = np.full((4, 4), 100.0)
    inside = np.zeros((4, 4), bool)
    inside[:2] = True
    merged = merge_bracket(_frames(x, [1.0]), gains=[np.full((4, 4), 2.0)], inside=inside)
    assert np.allclose(merged.planes[0], 200.0)
    assert merged.usage[0].used_fraction == 1.0


def test_bad_brackets_are_value_errors():
    with pytest.raises(ValueError, match="at least one"):
        merge_bracket([])
    a = _frames(np.ones((4, 4)), [1.0])[0]
    b = _frames(np.ones((4, 6)), [1.0])[0]
    with pytest.raises(ValueError, match="same planes"):
        merge_bracket([a, b])


def test_rgb_per_tile_is_the_mean_of_each_colours_sites():
    # One frame, noiseless: R = 1, G = 2 and 4 (mean 3), B = 8 DN per unit k; the B site of
    # the tiles on the diagonal is clipped, so those tiles are flagged and hold its lower bound.
    tile = np.array([[1.0, 2.0], [4.0, 8.0]])
    raw = np.tile(tile * 100 + BLACK, (2, 2))
    raw[1, 1] = raw[3, 3] = WHITE
    frame = BracketFrame(samples=raw.astype(np.uint16), tile=(2, 2), black=(BLACK,) * 4,
                         clip=(BLACK + 0.98 * (WHITE - BLACK),) * 4, exposure=100.0, noise=NOISE, floor_dn=6.0)
    merged = merge_bracket([frame], colours=(0, 1, 1, 2), planes=False)
    assert merged.planes == () and merged.clipped_all == ()
    assert merged.rgb[0, 1].tolist() == [1.0, 3.0, 8.0]
    assert merged.rgb[0, 0, 2] == pytest.approx(0.98 * (WHITE - BLACK) / 100.0)
    assert merged.clipped_tiles.tolist() == [[True, False], [False, True]]
    with pytest.raises(ValueError, match="cover"):
        merge_bracket([frame], colours=(0, 1, 1, 1))
    with pytest.raises(ValueError, match="keeps"):
        merge_bracket([frame], planes=False)


def test_typical_noise_scales_with_iso():
    lo, hi = typical_noise(15000, 100), typical_noise(15000, 1600)
    assert hi.shot_dn == pytest.approx(16 * lo.shot_dn)
    assert hi.read_var_dn2 == pytest.approx(256 * lo.read_var_dn2)


def test_a_gap_in_the_bracket_is_counted():
    # 2e3 DN/k: clipped at k = 8, 2 DN (near black) at k = 1/1000: no frame measures it.
    x = np.full((10, 10), 2000.0)
    x[:5] = 100.0  # 800 DN in the long frame: measured
    merged = merge_bracket(_frames(x, [8.0, 1e-3]))
    assert merged.gap_fraction == pytest.approx(0.5)
    assert merge_bracket(_frames(x, [8.0, 1.0])).gap_fraction == 0.0


def test_a_bayer_mosaic_merges_per_site_and_tiles_in_the_same_pass():
    # A 2x2 RGGB mosaic whose sites have their own black levels and radiances: each site is
    # merged with its own constants, and the RGB per tile is the mean of each colour's sites.
    rng = np.random.default_rng(11)
    x = np.array([[40.0, 100.0], [120.0, 20.0]])  # R, G1 / G2, B [DN per unit k]
    black = (1000.0, 1010.0, 990.0, 1005.0)
    ks = [4.0, 1.0]
    frames = []
    for k in ks:
        d = np.tile(x * k, (16, 24)) + rng.normal(0, 2.0, (32, 48))
        raw = np.clip(np.rint(d + np.tile(np.reshape(black, (2, 2)), (16, 24))), 0, WHITE).astype(np.uint16)
        frames.append(BracketFrame(samples=raw, tile=(2, 2), black=black,
                                   clip=tuple(b + 0.98 * (WHITE - b) for b in black), exposure=k,
                                   noise=NOISE, floor_dn=6.0))
    merged = merge_bracket(frames, colours=(0, 1, 1, 2), scale=(2.0, 2.0, 2.0, 2.0), threads=2)
    for plane, want in zip(merged.planes, x.ravel()):
        assert plane.shape == (16, 24)
        assert float(plane.mean()) == pytest.approx(2.0 * want, rel=0.01)
    # The tile's RGB is the mean of its colour's merged sites, exactly as the float32 planes add.
    pl = merged.planes
    assert np.array_equal(merged.rgb, np.stack([pl[0], (pl[1] + pl[2]) / np.float32(2), pl[3]], axis=-1))
    assert np.array_equal(merged.clipped_tiles, pl[0] != pl[0])
    assert float(merged.rgb[..., 1].mean()) == pytest.approx(2.0 * 110.0, rel=0.01)
    # Bands on two threads and on one give the same values, and so does a merge without planes;
    # the energy shares are float64 sums in another order.
    one = merge_bracket(frames, colours=(0, 1, 1, 2), scale=(2.0, 2.0, 2.0, 2.0), threads=1, planes=False)
    assert np.array_equal(one.rgb, merged.rgb) and np.array_equal(one.clipped_tiles, merged.clipped_tiles)
    for a, b in zip(one.usage, merged.usage):
        assert a.as_dict() == pytest.approx(b.as_dict(), rel=1e-12)


def test_frame_noise_refuses_a_zero_read_variance():
    # a zero variance would weight a dark site infinitely: NaN in the merge, not a number
    with pytest.raises(ValueError, match="read_var_dn2 > 0"):
        FrameNoise(shot_dn=0.5, read_var_dn2=0.0)
    with pytest.raises(ValueError, match="shot_dn >= 0"):
        FrameNoise(shot_dn=float("nan"), read_var_dn2=1.0)


def test_only_inside_merges_the_inside_tiles_alone():
    # A 2-frame Bayer bracket and a disc of tiles: the tiles inside get the full merge's RGB
    # bit for bit, the others 0 and unclipped, and the statistics are those over the disc.
    rng = np.random.default_rng(13)
    x = rng.uniform(5.0, 80000.0, (40, 60))
    frames = []
    for k in (4.0, 0.25):
        raw = np.clip(np.rint(x * k + BLACK + rng.normal(0, 2.0, x.shape)), 0, WHITE).astype(np.uint16)
        frames.append(BracketFrame(samples=raw, tile=(2, 2), black=(BLACK,) * 4,
                                   clip=(BLACK + 0.98 * (WHITE - BLACK),) * 4, exposure=k, noise=NOISE, floor_dn=6.0))
    yy, xx = np.mgrid[0:20, 0:30]
    disc = (yy - 9.5) ** 2 + (xx - 14.5) ** 2 < 81
    full = merge_bracket(frames, inside=disc, colours=(0, 1, 1, 2))
    only = merge_bracket(frames, inside=disc, colours=(0, 1, 1, 2), planes=False, only_inside=True, threads=2)
    assert np.array_equal(only.rgb[disc], full.rgb[disc]) and not only.rgb[~disc].any()
    assert np.array_equal(only.clipped_tiles[disc], full.clipped_tiles[disc]) and not only.clipped_tiles[~disc].any()
    assert full.clipped_tiles[disc].any()  # both frames clip above 58800 DN per unit k
    for a, b in zip(only.usage, full.usage):
        assert a.as_dict() == pytest.approx(b.as_dict(), rel=1e-12)
    assert only.gap_fraction == full.gap_fraction
    with pytest.raises(ValueError, match="only_inside"):
        merge_bracket(frames, inside=disc, colours=(0, 1, 1, 2), only_inside=True)


def test_read_only_and_writable_frames_merge_alike():
    """A caller's read-only mosaic beside writable ones (numba types them apart) merges as all writable."""
    rng = np.random.default_rng(5)
    x = np.geomspace(5.0, 5e4, 64 * 48).reshape(64, 48)
    frames = _frames(x, [4.0, 1.0, 0.25], rng=rng)
    want = merge_bracket(frames)
    frames[1].samples.flags.writeable = False
    got = merge_bracket(frames)
    assert np.array_equal(got.planes[0], want.planes[0])
    assert np.array_equal(got.clipped_all[0], want.clipped_all[0])


@pytest.mark.parametrize("name", ["sunshade.image.bracket:_kernel", "sunshade.physics.skygrid:_centre_kernel"])
def test_the_first_kernel_call_from_several_threads_at_once(name):
    """A process's first merges (or grid bands) call the compiler on several threads at once:
    the helpers are jitted once, under a lock (numba refuses to jit a jitted function)."""
    import subprocess
    import sys

    mod, fn = name.split(":")
    code = ("import sys, threading, importlib\nsys.setswitchinterval(1e-6)\n"
            f"f = getattr(importlib.import_module({mod!r}), {fn!r})\nerrs = []\n"
            "def run():\n    try:\n        f()\n    except Exception as e:\n        errs.append(repr(e))\n"
            "ts = [threading.Thread(target=run) for _ in range(4)]\n"
            "[t.start() for t in ts]\n[t.join() for t in ts]\nprint(errs)\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.strip() == "[]"

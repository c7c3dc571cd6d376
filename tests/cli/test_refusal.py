"""``sunshade solve PHOTO`` with automatic regions: a verified cast shadow or a refusal (exit 5).

Synthetic frames with no cast shadow (paint stripes, a fisheye's dark ring) are refused with one
line that says what was rejected and what to do, ``--plot`` still draws the rejected edges, and
a frame with a cast shadow reports its ``shadow_evidence`` in the JSON.  The real samples are
tried as a user would (skipped where ``../shared/samples`` is absent).
"""

from __future__ import annotations

import json

import pytest

from sunshade import synthetic
from sunshade.cli import run
from sunshade.errors import EXIT_REGION
from sunshade.physics.radiometry import true_sun_solid_angle
from tests.conftest import sample


def test_a_fisheyes_dark_ring_alone_is_exit_5_no_shadow(tmp_path, capsys):
    # The image circle is left out before the classes: inside it is plain ground.
    synthetic.make_single(tmp_path, seed=7, size=(640, 480), noise="low", occluder="none", image_circle=0.9)
    assert run(["solve", str(tmp_path / "frame.dng")]) == EXIT_REGION == 5
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no shadow found automatically" in err[0] and "--lit-roi" in err[0], err


@pytest.mark.parametrize("scene", [dict(occluder="none", stripes=3, stripe_albedo_factor=0.4)])
def test_no_cast_shadow_is_exit_5_with_one_line_and_a_plot(tmp_path, capsys, scene):
    synthetic.make_single(tmp_path, seed=7, size=(640, 480), noise="low", **scene)
    png = tmp_path / "refused.png"
    code = run(["solve", str(tmp_path / "frame.dng"), "--plot", str(png)])
    assert code == EXIT_REGION == 5
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    line = err[0]
    assert "no verified cast shadow found" in line and "rejected" in line
    assert "--lit-roi" in line and "--shadow-roi" in line and "--plot" in line
    assert "Traceback" not in line
    assert png.stat().st_size > 10_000


def test_a_cast_shadow_reports_its_evidence_in_the_json(tmp_path, capsys):
    synthetic.make_single(tmp_path, seed=7, size=(640, 480), noise="low", occluder="blob", stripes=2,
                          stripe_albedo_factor=0.2, texture_amplitude=0.05)
    code = run(["solve", str(tmp_path / "frame.dng"), "--json", "--bootstrap", "300",
                "--truth", str(tmp_path / "truth.json")])
    assert code == 0
    d = json.loads(capsys.readouterr().out)
    ev = d["shadow_evidence"]
    assert ev["accepted_segments"] >= 6 and not ev["weak"]
    sig = ev["signature"]
    assert sig["measured_tau_rgb"][0] > 1 > sig["measured_tau_rgb"][2]
    assert len(sig["expected_tau_rgb"]) == 3 and sig["daylight_distance"] < 0.1
    assert sum(ev["rejected_segments"].values()) > 0
    assert d["sun_resolved"] is True
    assert abs(d["truth"]["sun_solid_angle_error_percent"]) < 2
    mg = d["segmentation"]["penumbra_margins"]
    assert mg["source"] == "converged" and mg["sd_ln_k"] >= 0
    assert d["segmentation"]["interval_margin_sd_ln_k"] == mg["sd_ln_k"]


@pytest.mark.samples
def test_a_landscape_is_refused(capsys):
    # Sunlit rock and shade on many slopes: the edge pairs that pass disagree.
    assert run(["solve", str(sample("mt-tam-west.exr"))]) == 5
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no verified cast shadow found" in err[0], err


@pytest.mark.samples
def test_a_lake_shore_under_cloud_is_refused_with_the_sky_excluded(capsys, tmp_path):
    # Overcast: no cast shadow.  The sky, and the lake that mirrors it, are not ground, so the
    # trees against them and the far shore are rejected as sky/ground edges; nothing passes.
    png = tmp_path / "lake.png"
    assert run(["solve", str(sample("blackmagic-pocket4k-lake.dng")), "--json", "--plot", str(png)]) == 5
    out = capsys.readouterr()
    assert out.out == ""
    err = out.err.strip().splitlines()
    assert len(err) == 1 and "no verified cast shadow found" in err[0], err
    assert "as sky/ground or outside the image circle" in err[0]
    assert "--lit-roi" in err[0] and "--plot" in err[0]
    assert png.stat().st_size > 10_000


@pytest.mark.samples
def test_gopro_walkway_finds_the_roof_shadow(capsys):
    # The EXIF clock is wrong (the sun would be below the horizon): the zenith is given.
    path = sample("gopro-hero6-walkway.dng")
    assert run(["solve", str(path), "--sun-zenith", "30", "--json", "--bootstrap", "300"]) == 0
    d = json.loads(capsys.readouterr().out)
    assert d["shadow_evidence"]["accepted_segments"] > 50
    assert 0.8 < d["sun_solid_angle_sr"] / float(true_sun_solid_angle()) < 1.5


def test_roi_mode_warns_of_a_region_partly_lit_and_of_a_material_pair(tmp_path, capsys):
    synthetic.make_single(tmp_path, seed=7, size=(320, 240), noise="low", occluder="edge")
    frame = str(tmp_path / "frame.dng")
    # The whole frame as the lit region: half of it is in shade.
    assert run(["solve", frame, "--lit-roi", "0,0,320,240", "--shadow-roi", "0,0,320,240",
                "--allow-no-sun"]) in (0, 6)
    out = capsys.readouterr()
    assert "the lit region's luminance has two modes" in out.out + out.err

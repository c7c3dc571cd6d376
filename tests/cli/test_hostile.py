"""Hostile and broken input (issue 8): every failure is one line with a stable
exit code, nothing the C decoders can be made to do reaches the user as a
traceback, frames are refused before allocation, and in a batch a bad file costs its row.

Inputs are generated at test time from the fuzzer's seeds (64x48 px); only
the fuzz regression files are committed (tests/data/fuzz-regressions/).  The fuzzer
itself is tools/fuzz.py, outside the package; the tests of its machinery are here too.
Atomic outputs are tests/io/test_atomic.py's.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sunshade import cli
from sunshade.app.batch.worker import CRASH_HOOK_ENV
from sunshade.errors import (
    EXIT_INTERNAL,
    EXIT_INTERRUPTED,
    EXIT_PHYSICS,
    EXIT_REGION,
    EXIT_UNREADABLE,
    EXIT_USAGE,
)
from sunshade.io.rows import read_rows
from tests.conftest import ROOT, fuzz_module

fuzz = fuzz_module()  # tools/fuzz.py: the seeds and the structure-aware file patching

REGRESSIONS = ROOT / "tests" / "data" / "fuzz-regressions"


def sunshade(capsys, *argv) -> tuple[int, str, str]:
    """Run the CLI in-process; returns (exit code, stdout, stderr)."""
    code = cli.run([str(a) for a in argv])
    cap = capsys.readouterr()
    return code, cap.out, cap.err


def assert_one_line_error(err: str, *must_contain: str) -> None:
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("sunshade: error: "), err
    for text in must_contain:
        assert text in lines[0], (text, err)


def write_exr(path: Path, rgb: np.ndarray) -> Path:
    """Float32 RGB through OpenImageIO; the format follows the extension."""
    import OpenImageIO as oiio

    spec = oiio.ImageSpec(rgb.shape[1], rgb.shape[0], 3, oiio.FLOAT)
    out = oiio.ImageOutput.create(str(path))
    assert out.open(str(path), spec) and out.write_image(np.ascontiguousarray(rgb, np.float32))
    out.close()
    return path


HALF = ("--lit-roi", "0,0,32,48", "--shadow-roi", "32,0,32,48", "--bootstrap", "20")


# --------------------------------------------------------------------------- usage and config (2)


@pytest.mark.parametrize("argv, names", [
    (["solve", "a.dng", "--sun-zenith", "90"], "--sun-zenith"),
    (["solve", "a.dng", "--sun-zenith", "-1"], "--sun-zenith"),
    (["solve", "a.dng", "--sun-sky-ratio", "-300000"], "--sun-sky-ratio"),
    (["solve", "a.dng", "--sun-sky-ratio", "nan"], "--sun-sky-ratio"),
    (["solve", "a.dng", "--sky-view-factor", "0"], "--sky-view-factor"),
    (["solve", "a.dng", "--lit-roi", "0,0,0,10", "--shadow-roi", "0,0,4,4"], "--lit-roi"),
    (["solve", "a.dng", "--lit-roi", "0,0,4", "--shadow-roi", "0,0,4,4"], "--lit-roi"),
    (["solve", "a.dng", "--max-megapixels", "0"], "--max-megapixels"),
    # found by fuzzing: N²/(t·S) overflowed to an infinite luminance, reported as "not above black"
    (["solve", "a.dng", "--shadow-iso", "1e-300"], "--shadow-iso must be in [0.001, 1e+09]"),
    (["solve", "a.dng", "--lit-exposure-time", "1e-300"], "--lit-exposure-time"),
    (["solve", "a.dng", "--bootstrap", "many"], "--bootstrap"),
    (["solve", "a.dng", "--no-such-flag"], "--no-such-flag"),
    (["solve", "a.dng", "b.dng", "c.dng"], "one or two images"),
    (["nosuchcommand"], "nosuchcommand"),
])
def test_bad_flags_are_usage_errors_naming_the_flag(capsys, argv, names):
    code, out, err = sunshade(capsys, *argv)
    assert code == EXIT_USAGE
    assert_one_line_error(err, names)


@pytest.mark.parametrize("text, names", [
    (b"sun_zenit = 30\n", "did you mean 'sun_zenith'"),
    (b"[solve]\nsun-zenith = 90\n", "'sun_zenith'"),
    (b"sun_sky_ratio = -1\n", "'sun_sky_ratio'"),
    (b"sun_sky_ratio = \"300000\"\n", "'sun_sky_ratio' must be a number"),
    (b"bootstrap = 2.5\n", "'bootstrap' must be an integer"),
    (b"exposure_time = 1e-300\n", "'exposure_time' must be in [1e-09, 1e+06]"),
    (b"lit_roi = \"10,10,0,5\"\n", "'lit_roi'"),
    (b"shadow_roi = [1, 2, 3]\n", "'shadow_roi'"),
    (b"sky_view_factor = true\n", "'sky_view_factor'"),
    (b"sun_zenith = nan\n", "'sun_zenith'"),
    (b"sun_zenith = 30\nsun_zenith = 40\n", "not valid TOML"),
    (b"\xff\xfe = 1\n", "not valid TOML"),
])
def test_bad_config_is_a_config_error_naming_file_and_key(tmp_path, capsys, text, names):
    cfg = tmp_path / "my settings é.toml"
    cfg.write_bytes(text)
    code, out, err = sunshade(capsys, "solve", "a.dng", "--config", cfg)
    assert code == EXIT_USAGE
    assert_one_line_error(err, str(cfg), names)


def test_nul_bytes_in_paths(capsys):
    """Found by the command-line fuzzer: Path.exists() raised ValueError (exit 70)."""
    code, out, err = sunshade(capsys, "solve", "lit\0.dng", "shadow.dng")
    assert code == EXIT_UNREADABLE
    assert_one_line_error(err, "lit\\0.dng", "NUL byte")
    code, out, err = sunshade(capsys, "solve", "lit.dng", "--config", "my\0.toml")
    assert code == EXIT_USAGE
    assert_one_line_error(err, "my\\0.toml", "NUL byte")


def test_missing_config_names_it(tmp_path, capsys):
    code, out, err = sunshade(capsys, "solve", "a.dng", "--config", tmp_path / "nope.toml")
    assert code == EXIT_USAGE
    assert_one_line_error(err, "nope.toml", "not found")


def test_paths_with_spaces_and_non_ascii_names(tmp_path, capsys, seeds):
    d = tmp_path / "SD card copy" / "Été ☀ 2024"
    d.mkdir(parents=True)
    img = d / "lit und schatten ü.dng"
    shutil.copy(seeds["dng"], img)
    cfg = d / "réglages.toml"
    cfg.write_text("[solve]\nbootstrap = 20\nsun_zenith = 10\n", encoding="utf-8")
    code, out, err = sunshade(capsys, "solve", img, "--lit-roi", "0,0,32,48",
                              "--shadow-roi", "32,0,32,48", "--config", cfg, "--json",
                              "--allow-no-sun")  # a flat seed: the paths are the subject here
    assert code == 0, err
    result = json.loads(out)
    assert result["lit"]["path"] == str(img)
    code, out, err = sunshade(capsys, "solve", d / "fehlt ü.dng", d / "fehlt ü.dng")
    assert code == EXIT_UNREADABLE
    assert_one_line_error(err, "fehlt ü.dng", "not found")


# --------------------------------------------------------------------------- unreadable (3)


def _unreadable_cases(tmp: Path, seeds: dict) -> list[tuple[Path, str]]:
    dng = seeds["dng"]
    cases = []

    def patched(name, changes):
        return fuzz.patch_fields(dng, tmp / f"{name}.dng", changes)

    cases.append((tmp / "absent.dng", "file not found"))
    (tmp / "empty.dng").write_bytes(b"")
    cases.append((tmp / "empty.dng", "empty (0 bytes)"))
    (tmp / "folder.dng").mkdir()
    cases.append((tmp / "folder.dng", "is a folder"))
    (tmp / "notes.txt").write_text("hello")
    cases.append((tmp / "notes.txt", "unsupported file type '.txt'"))
    (tmp / "half-copied.dng").write_bytes(dng.read_bytes()[:3000])
    cases.append((tmp / "half-copied.dng", "truncated"))
    shutil.copy(seeds["jpg"], tmp / "renamed-jpeg.dng")
    cases.append((tmp / "renamed-jpeg.dng", "not a RAW file LibRaw can read"))
    shutil.copy(dng, tmp / "renamed-dng.exr")
    cases.append((tmp / "renamed-dng.exr", "rename it to .dng"))
    shutil.copy(dng, tmp / "renamed-dng.tif")
    cases.append((tmp / "renamed-dng.tif", "camera RAW data"))
    cases.append((patched("black-is-white", {"BlackLevel": [15600]}), "not below the white level"))
    cases.append((patched("white-below-black", {"WhiteLevel": [1000]}), "not below the white level"))
    cases.append((patched("cmyg", {"CFAPattern": [3, 4, 5, 3]}), "does not name exactly red, green"))
    cases.append((patched("no-blue", {"CFAPattern": [0, 1, 1, 0]}), "does not name exactly red, green"))
    cases.append((patched("all-green", {"CFAPattern": [1, 1, 1, 1]}), "does not name exactly red, green"))
    cases.append((patched("32-bit", {"BitsPerSample": [32]}), "header is inconsistent"))
    cases.append((patched("relabelled-12-bit", {"BitsPerSample": [12]}), "at 12 bits needs 4608 bytes"))
    cases.append((patched("zero-bits", {"BitsPerSample": [0]}), "declares 0 bits per sample"))
    cases.append((patched("short-strip", {"StripByteCounts": [3000]}), "the strips hold 3000"))
    cases.append((patched("zero-width", {"ImageWidth": [0]}), "0x48 at 16 bits needs 0 bytes"))
    exr = tmp / "truncated.exr"
    exr.write_bytes(seeds["exr"].read_bytes()[:600])
    cases.append((exr, "cannot"))
    jpg = tmp / "truncated.jpg"
    jpg.write_bytes(seeds["jpg"].read_bytes()[:400])
    cases.append((jpg, "cannot"))
    return cases


def test_unreadable_files_exit_3_naming_the_file(tmp_path, capsys, seeds):
    for path, text in _unreadable_cases(tmp_path, seeds):
        code, out, err = sunshade(capsys, "solve", path, path)
        assert code == EXIT_UNREADABLE, (path.name, err)
        assert_one_line_error(err, str(path), text)


def test_display_content_under_a_linear_name_is_flagged(tmp_path, capsys, seeds):
    renamed = tmp_path / "actually a jpeg.tif"
    shutil.copy(seeds["jpg"], renamed)
    code, out, err = sunshade(capsys, "solve", renamed, *HALF, "--json", "--allow-no-sun")
    assert code == 0, err
    assert any("display-referred" in w for w in json.loads(out)["warnings"])


def test_unreadable_exit_code_through_the_real_executable(tmp_path, seeds):
    bad = tmp_path / "half copied.dng"
    bad.write_bytes(seeds["dng"].read_bytes()[:3000])
    exe = Path(sys.executable).with_name("sunshade")
    argv = [str(exe)] if exe.exists() else [sys.executable, "-m", "sunshade"]
    r = subprocess.run(argv + ["solve", str(bad), str(bad)], capture_output=True, text=True,
                       timeout=120)
    assert r.returncode == EXIT_UNREADABLE
    assert_one_line_error(r.stderr, str(bad))
    assert r.stdout == ""


# VmHWM (this process image's own peak) rather than ru_maxrss: on Linux the
# latter carries the parent's resident size over fork and exec, so a pytest
# worker that had grown to 500 MB made a small child read as 500 MB.
_PEAK_RSS = """
import resource, sys
from sunshade.cli import run
code = run(sys.argv[1:])
try:
    with open("/proc/self/status") as fh:
        peak = next(int(l.split()[1]) for l in fh if l.startswith("VmHWM:")) // 1024
except (OSError, StopIteration):
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss // 1024
print(code, peak)
"""


def test_billion_pixel_frames_refused_without_allocating(tmp_path, seeds):
    """40000x25000 declared in a few-KB DNG, TIFF and EXR header: exit 3, and the
    process never grows anywhere near the 2-12 GB the frame would take."""
    crafted = [
        # Consistent strip size, so LibRaw parses it and the megapixel limit refuses it ...
        fuzz.patch_fields(seeds["dng"], tmp_path / "huge.dng",
                          {"ImageWidth": [40000], "ImageLength": [25000],
                           "StripByteCounts": [2_000_000_000]}),
        # ... and as a half-edited header, refused before LibRaw sees it.
        fuzz.patch_fields(seeds["dng"], tmp_path / "huge-inconsistent.dng",
                          {"ImageWidth": [40000], "ImageLength": [25000]}),
        fuzz.patch_fields(seeds["tif"], tmp_path / "huge.tif",
                          {"ImageWidth": [40000], "ImageLength": [25000]}),
        fuzz.patch_fields(seeds["exr"], tmp_path / "huge.exr",
                          {"dataWindow:box2i": [0, 0, 39999, 24999],
                           "displayWindow:box2i": [0, 0, 39999, 24999]}),
    ]
    for path in crafted:
        assert path.stat().st_size < 100_000
        r = subprocess.run([sys.executable, "-c", _PEAK_RSS, "solve", str(path), str(path)],
                           capture_output=True, text=True, timeout=120)
        code, peak_mb = map(int, r.stdout.split())
        assert code == EXIT_UNREADABLE, r.stderr
        assert_one_line_error(r.stderr, str(path))
        assert "40000x25000" in r.stderr or "MB image" in r.stderr, r.stderr
        if path.name == "huge.dng":
            assert "over the 400 MP limit" in r.stderr
        assert peak_mb < 400, (path.name, peak_mb)


def test_max_megapixels_flag_refuses_before_decoding(capsys, seeds):
    for key in ("dng", "exr", "tif", "jpg"):
        path = seeds[key]
        code, out, err = sunshade(capsys, "solve", path, path, "--max-megapixels", "0.001")
        assert code == EXIT_UNREADABLE
        assert_one_line_error(err, str(path), "64x48", "over the 0.001 MP limit", "--max-megapixels")


# --------------------------------------------------------------------------- region (5)


def test_region_errors_exit_5(tmp_path, capsys, seeds):
    dng = seeds["dng"]
    code, out, err = sunshade(capsys, "solve", dng, "--lit-roi", "40,0,32,48", "--shadow-roi", "0,0,8,8")
    assert code == EXIT_REGION
    assert_one_line_error(err, str(dng), "outside the 64x48 frame")
    code, out, err = sunshade(capsys, "solve", dng, "--lit-roi", "1,1,1,1", "--shadow-roi", "0,0,8,8")
    assert code == EXIT_REGION
    assert_one_line_error(err, str(dng), "smaller than one 2x2 CFA tile")
    clipped = fuzz.patch_fields(dng, tmp_path / "clipped.dng", {"WhiteLevel": [2000]})
    code, out, err = sunshade(capsys, "solve", clipped, clipped)
    assert code == EXIT_REGION
    assert_one_line_error(err, str(clipped), "clipped", "less exposure")


@pytest.mark.parametrize("ext", [".exr", ".tif"])
def test_non_finite_pixels_are_excluded_and_counted(tmp_path, capsys, ext):
    rgb = np.full((48, 64, 3), 0.5, np.float32)
    rgb[:, 32:] = 0.1
    rgb[0:4, 0:5] = np.nan
    rgb[10, 0:3] = np.inf
    rgb[20, 1, 2] = -np.inf  # one channel is enough to make a pixel unusable
    path = write_exr(tmp_path / f"nan{ext}", rgb)  # float32 TIFF for .tif
    code, out, err = sunshade(capsys, "solve", path, *HALF, "--json")
    assert code == 0, err
    lit = json.loads(out)["lit"]
    assert lit["samples_excluded"]["nonfinite"] == 4 * 5 + 3 + 1
    assert lit["samples_used"] == 32 * 48 - 24
    assert np.isfinite(lit["mean_relative_luminance"])


def test_all_non_finite_region_is_a_region_error(tmp_path, capsys):
    rgb = np.full((48, 64, 3), 0.5, np.float32)
    rgb[:, 32:] = np.nan
    path = write_exr(tmp_path / "half nan.exr", rgb)
    code, out, err = sunshade(capsys, "solve", path, *HALF)
    assert code == EXIT_REGION
    assert_one_line_error(err, str(path), "shadow region", "no usable samples", "1536 nonfinite",
                          "choose a region of finite")


# --------------------------------------------------------------------------- physics (6)


def test_black_shadow_is_a_physics_error(tmp_path, capsys):
    rgb = np.full((48, 64, 3), 0.5, np.float32)
    rgb[:, 32:] = 0.0
    path = write_exr(tmp_path / "black shadow.exr", rgb)
    code, out, err = sunshade(capsys, "solve", path, *HALF)
    assert code == EXIT_PHYSICS
    assert_one_line_error(err, "shadow region", "not above black", "expose the shadow longer")


# --------------------------------------------------------------------------- internal (70), interrupt (130)


def test_internal_error_is_one_line_and_debug_shows_the_traceback(monkeypatch, capsys, seeds):
    def broken(*a, **k):
        raise ZeroDivisionError("float division by zero")

    monkeypatch.setattr("sunshade.cli.solve.solve", broken)
    code, out, err = sunshade(capsys, "solve", seeds["dng"], seeds["dng"])
    assert code == EXIT_INTERNAL
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert "internal error: ZeroDivisionError" in err and "--debug" in err
    with pytest.raises(ZeroDivisionError):
        cli.run(["solve", str(seeds["dng"]), str(seeds["dng"]), "--debug"])


def test_interrupt_exits_130(monkeypatch, capsys, seeds):
    def interrupted(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr("sunshade.cli.solve.solve", interrupted)
    code, out, err = sunshade(capsys, "solve", seeds["dng"], seeds["dng"])
    assert code == EXIT_INTERRUPTED
    assert err.strip() == "sunshade: interrupted"


# --------------------------------------------------------------------------- fuzzing


def test_seed_header_fields_are_found(seeds):
    """The structure-aware mutators need the real offsets of the fields they corrupt."""
    data = seeds["dng"].read_bytes()
    fields = {f.name: f for f in fuzz.tiff_fields(seeds["dng"])}
    for name in ("ImageWidth", "ImageLength", "BitsPerSample", "CFAPattern", "BlackLevel",
                 "WhiteLevel", "ExposureTime"):
        assert name in fields, name
    w = fields["ImageWidth"]
    assert int.from_bytes(data[w.offset:w.offset + w.size], "little") == 64
    assert data[fields["CFAPattern"].offset:fields["CFAPattern"].offset + 4] == bytes([0, 1, 1, 2])
    exr = seeds["exr"].read_bytes()
    dw = {f.name: f for f in fuzz.exr_fields(exr)}["dataWindow:box2i"]
    assert np.frombuffer(exr[dw.offset:dw.offset + 16], "<i4").tolist() == [0, 0, 63, 47]
    jpg = {f.name: f for f in fuzz.jpeg_fields(seeds["jpg"].read_bytes())}
    raw = seeds["jpg"].read_bytes()
    assert int.from_bytes(raw[jpg["width"].offset:jpg["width"].offset + 2], "big") == 64


def test_fork_server_survives_a_crashing_and_a_hanging_child(tmp_path, monkeypatch):
    """A decoder that segfaults or hangs costs one input, classified, not the fuzzer."""
    monkeypatch.setenv("SUNSHADE_FUZZ_TEST_HOOKS", "1")
    ok = tmp_path / "ok.toml"
    ok.write_text("bootstrap = 20\n")
    with fuzz.ForkServer(timeout_s=3.0, preload=False) as server:
        assert server.run(ok, "config").status == "ok"
        crash = server.run(tmp_path / "segv.toml", "test-segv")
        assert (crash.status, crash.signature) == ("crash", "signal:SIGSEGV")
        hang = server.run(tmp_path / "hang.toml", "test-hang")
        assert hang.status == "hang"
        big = server.run(tmp_path / "alloc.toml", "test-alloc")
        assert big.status == "bug" and "MemoryError" in big.detail
        assert server.run(ok, "config").status == "ok"


def test_fuzz_smoke(tmp_path):
    """Forty mutants over every seed kind: no bug, crash or hang.

    Bounded by count, not by time, so a loaded machine makes it slower, never different
    (the fuzzer's own time limit per input still catches a hang).
    """
    summary = fuzz.fuzz(seconds=600.0, max_inputs=40, seed=int(os.environ.get("SUNSHADE_FUZZ_SEED", "8")),
                        out=tmp_path / "failures")
    assert summary.tried == 40, summary.line()
    assert summary.counts.get("error", 0) > 0 and summary.counts.get("ok", 0) > 0, summary.line()
    assert not summary.failures, "\n".join(
        f"{o.status}: {o.detail} ({desc}) saved as {p}" for p, o, desc in summary.failures)


def test_fuzz_regressions_stay_fixed():
    manifest = json.loads((REGRESSIONS / "manifest.json").read_text())
    files = sorted(p for p in REGRESSIONS.iterdir() if p.name not in ("manifest.json", "README.md"))
    assert sorted(p.name for p in files) == sorted(manifest), "every regression file needs an entry"
    for path, outcome in fuzz.replay(files):
        want = manifest[path.name]
        assert outcome.status == want["expect"], (path.name, outcome)
        if "exit_code" in want:
            assert outcome.exit_code == want["exit_code"], (path.name, outcome)


# --------------------------------------------------------------------------- batch


def test_hostile_files_and_a_decoder_crash_in_batch_cost_only_their_rows(tmp_path, seeds):
    """One folder as it comes off a bad SD card: a good pair, a pair whose decoder
    dies from a signal (batch's crash hook, standing in for LibRaw segfaulting), a
    1e9-pixel header, a DNG renamed .exr and the fuzz regression EXR."""
    from sunshade import synthetic

    shot = tmp_path / "shot"
    synthetic.make_pair(shot, seed=3, size=(128, 96), sun_zenith_deg=30.0)
    card = tmp_path / "DCIM 100"
    card.mkdir()
    for side in ("lit", "shadow"):
        shutil.copy(shot / f"{side}.dng", card / f"good_{side}.dng")
        shutil.copy(shot / f"{side}.dng", card / f"crashme_{side}.dng")
        fuzz.patch_fields(seeds["dng"], card / f"huge_{side}.dng",
                          {"ImageWidth": [40000], "ImageLength": [25000]})
        shutil.copy(seeds["dng"], card / f"renamed_{side}.exr")
        shutil.copy(REGRESSIONS / "exr-undecodable-channel-name.exr", card / f"fuzzed_{side}.exr")
    out = tmp_path / "rows.jsonl"
    env = dict(os.environ, **{CRASH_HOOK_ENV: "crashme"})
    r = subprocess.run([sys.executable, "-m", "sunshade", "batch", str(card), "--out", str(out),
                        "--jobs", "2", "-q", "--sun-zenith", "30", "--bootstrap", "50"],
                       capture_output=True, text=True, env=env, timeout=300, cwd=ROOT)
    assert r.returncode == 1, r.stderr
    assert "Traceback" not in r.stderr
    rows = {Path(row["input"]).name.split("_")[0]: row for row in read_rows(out)}
    assert sorted(rows) == ["crashme", "fuzzed", "good", "huge", "renamed"]
    assert rows["good"]["ok"] and rows["good"]["sun_solid_angle_sr"] > 0
    assert rows["crashme"]["error_kind"] == "crashed" and "SIGSEGV" in rows["crashme"]["error"]
    for name in ("huge", "renamed", "fuzzed"):
        row = rows[name]
        assert not row["ok"] and row["exit_code"] == EXIT_UNREADABLE, row
        assert row["error"].startswith(row["input"]) and "\n" not in row["error"]
    assert "40000x25000" in rows["huge"]["error"]
    assert "rename it to .dng" in rows["renamed"]["error"]

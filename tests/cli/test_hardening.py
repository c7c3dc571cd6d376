"""Hardening, second round (issue 16): the nine defects a hostile pass found, each through the CLI.

1. a closed or full progress stream stops the printing, never the batch;
2. file names that are not UTF-8 (and names with a newline) in rows, keys, messages and --resume;
3. impossible solid angles and a sun at the horizon are refused (exit 6), without numpy warnings;
4. one image with one ROI is a usage error;
5. configs: unknown tables, deep nesting, huge values;
6. summarize keeps the newer row of a re-solved file;
7. user mistakes that were internal errors (--seed -1, --response, --truth, sky on RAW, stdout full);
8. manifests: no rows, empty lit cells, an unterminated quote;
9. messages: LibRaw's own stderr, the file named, negative float pixels, --resume's damage notes,
   --plot after failed rows.

The property-based test of every flag and config key is tests/cli/test_properties.py.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from sunshade import cli, synthetic
from sunshade.errors import (
    EXIT_OK,
    EXIT_PHYSICS,
    EXIT_REGION,
    EXIT_ROWS_FAILED,
    EXIT_UNREADABLE,
    EXIT_USAGE,
)
from sunshade.io.rows import read_rows
from tests.cli.test_hostile import assert_one_line_error, write_exr
from tests.conftest import ROOT

SIZE = (128, 96)
FAST = ("--bootstrap", "50")
N_PAIRS = 6


def sunshade(capsys, *argv) -> tuple[int, str, str]:
    """The CLI in-process: (exit code, stdout, stderr)."""
    code = cli.run([str(a) for a in argv])
    cap = capsys.readouterr()
    return code, cap.out, cap.err


def _subprocess(*args, **kw) -> subprocess.CompletedProcess:
    if "stdout" not in kw and "stderr" not in kw:
        kw["capture_output"] = True
    return subprocess.run([sys.executable, "-m", "sunshade", *map(str, args)], check=False, cwd=ROOT,
                          text=True, timeout=180, **kw)


@pytest.fixture(scope="module")
def pairs(tmp_path_factory) -> Path:
    """Six small synthetic pairs in sub-folders (the layout of 'sunshade synth')."""
    root = tmp_path_factory.mktemp("hardening") / "shots"
    for i in range(N_PAIRS):
        synthetic.make_pair(root / f"p{i}", seed=10 + i, size=SIZE)
    return root


@pytest.fixture()
def pair(pairs) -> tuple[Path, Path]:
    return pairs / "p0" / "lit.dng", pairs / "p0" / "shadow.dng"


# --------------------------------------------------------------------------- 1. closed streams


def test_closed_progress_pipe_finishes_the_batch(pairs, tmp_path):
    """`batch ... 2>&1 | head -1` used to stop after 1-4 of 26 rows with exit 0."""
    out = tmp_path / "bp.jsonl"
    proc = subprocess.Popen([sys.executable, "-m", "sunshade", "batch", str(pairs), "--out", str(out),
                             "--jobs", "2", *FAST], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT)
    first = proc.stdout.readline()  # head -1
    proc.stdout.close()
    assert proc.wait(180) == EXIT_OK, first
    assert first.startswith(b"batch: [")
    rows = read_rows(out)
    assert len(rows) == N_PAIRS and all(r["ok"] for r in rows)


def test_progress_on_a_full_device_finishes_the_batch_with_the_rows_status(pairs, tmp_path):
    shots = tmp_path / "shots"
    shutil.copytree(pairs, shots)
    (shots / "broken").mkdir()
    (shots / "broken" / "x.dng").write_text("not a photograph\n")
    out = tmp_path / "full.jsonl"
    with open("/dev/full", "w") as full:
        r = _subprocess("batch", shots, "--out", out, "--jobs", "2", *FAST, stderr=full,
                        stdout=subprocess.PIPE)
    assert r.returncode == EXIT_ROWS_FAILED  # the rows' status, not 0 and not 70
    rows = read_rows(out)
    assert len(rows) == N_PAIRS + 1 and sum(not r["ok"] for r in rows) == 1


def test_stdout_full_is_a_one_line_usage_error_and_a_closed_reader_is_not(pair):
    with open("/dev/full", "w") as full:
        r = _subprocess("solve", *pair, *FAST, stdout=full, stderr=subprocess.PIPE)
    assert r.returncode == EXIT_USAGE
    assert_one_line_error(r.stderr, "cannot write to standard output", "No space left on device")
    # `| head -1`: the reader chose to stop; the command's own status stands, nothing on stderr.
    proc = subprocess.Popen([sys.executable, "-m", "sunshade", "solve", *map(str, pair), *FAST, "--json"],
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.readline()
    proc.stdout.close()
    assert proc.wait(60) == EXIT_OK
    assert proc.stderr.read() == b""


# --------------------------------------------------------------------------- 2. names that are bytes


@pytest.fixture()
def bytes_named(pairs, tmp_path) -> Path:
    """A folder with a pair and a single file whose names are not UTF-8, and a good pair."""
    d = tmp_path / "names"
    d.mkdir()
    bad = os.fsdecode(b"bad\xffname")
    shutil.copy(pairs / "p1" / "lit.dng", d / f"{bad}_lit.dng")
    shutil.copy(pairs / "p1" / "shadow.dng", d / f"{bad}_shadow.dng")
    shutil.copytree(pairs / "p2", d / "p2")
    return d


@pytest.mark.parametrize("ext", [".csv", ".jsonl"])
def test_a_name_that_is_not_utf8_is_written_escaped_and_resumes(bytes_named, tmp_path, capsys, ext):
    """One such name used to stop a CSV batch for good (exit 70, header only, every --resume)."""
    out = tmp_path / f"r{ext}"
    code, _, err = sunshade(capsys, "batch", bytes_named, "--out", out, "-q", *FAST)
    assert code == EXIT_OK, err
    out.read_bytes().decode("utf-8")  # valid UTF-8, which the lone surrogate was not
    rows = read_rows(out)
    assert len(rows) == 2 and all(r["ok"] for r in rows)
    assert {Path(r["input"]).name for r in rows} == {"bad\\xffname_lit.dng", "lit.dng"}
    code, _, err = sunshade(capsys, "batch", bytes_named, "--out", out, "--resume", "-q", *FAST)
    assert code == EXIT_OK and "nothing left to do" in err
    assert len(read_rows(out)) == 2  # the escaped key matched: nothing redone


def test_two_files_whose_escaped_names_coincide_are_two_inputs(pairs, tmp_path, capsys):
    """'bad\\xffname.dng' (a backslash) and 'bad<0xff>name.dng' are written alike but are two files."""
    d = tmp_path / "twins"
    synthetic.make_single(tmp_path / "one", seed=5, size=(160, 120), save_visibility=False)
    d.mkdir()
    src = tmp_path / "one" / "frame.dng"
    for name in (os.fsdecode(b"bad\xffname.dng"), "bad\\xffname.dng"):
        shutil.copy(src, d / name)
        os.utime(d / name, ns=(1_700_000_000_000_000_000,) * 2)  # same size and time: same key but the name
    out = tmp_path / "t.jsonl"
    code, _, err = sunshade(capsys, "batch", d, "--out", out, "-q", *FAST)
    assert code == EXIT_OK, err
    assert "named more than once" not in err
    assert len(read_rows(out)) == 2


def test_solve_reads_a_file_whose_name_is_not_utf8(bytes_named, capsys):
    lit = bytes_named / os.fsdecode(b"bad\xffname_lit.dng")
    code, out, err = sunshade(capsys, "solve", lit, str(lit).replace("_lit", "_shadow"), *FAST, "--json")
    assert code == EXIT_OK, err
    assert "bad\\xffname_lit.dng" in json.loads(out)["lit"]["path"]
    # An error names it escaped, on one line.
    missing = bytes_named / os.fsdecode(b"gone\xff.dng")
    code, _, err = sunshade(capsys, "solve", missing, *FAST)
    assert code == EXIT_UNREADABLE
    assert_one_line_error(err, "gone\\xff.dng", "not found")


def test_a_newline_in_a_file_name_stays_on_one_line(pair, tmp_path, capsys):
    data = pair[0].read_bytes()
    bad = tmp_path / "a\nb.dng"
    bad.write_bytes(data[: len(data) // 3])
    code, _, err = sunshade(capsys, "solve", bad, pair[1], *FAST)
    assert code == EXIT_UNREADABLE
    assert_one_line_error(err, "a\\nb.dng")
    out = tmp_path / "nl.csv"
    code, _, err = sunshade(capsys, "batch", bad, "--out", out, *FAST)
    assert code == EXIT_ROWS_FAILED
    assert len(out.read_text().splitlines()) == 2  # the header and one row: one line each
    assert all("a\nb" not in line for line in err.splitlines())


# --------------------------------------------------------------------------- 3. impossible suns


@pytest.mark.parametrize("flags, says", [
    (("--sun-zenith", "89.9999999999"), "part of the sun's disc below the horizon"),
    (("--sun-zenith", "89.8"), "zenith <= 89.729°"),
    (("--sun-sky-ratio", "1"), "larger than the sky above the horizon"),
    (("--sun-sky-ratio", "1e-308"), "an infinite Omega"),
    (("--sun-sky-ratio", "1e-5", "--sun-sky-ratio-sigma", "10"), "larger than the sky"),
    (("--sun-zenith", "89"), "holds at most"),
])
def test_impossible_solid_angles_are_refused(pair, capsys, flags, says):
    """They were printed as results: 3.9e7 sr at zenith 89.9999999999, 20.4 sr with rho = 1."""
    code, out, err = sunshade(capsys, "solve", *pair, *FAST, *flags)
    assert code == EXIT_PHYSICS
    assert_one_line_error(err, "lit.dng", says)  # and no numpy overflow warning before it
    assert out == ""


def test_a_low_sun_is_a_result_with_its_sensitivity(pair, capsys):
    code, out, err = sunshade(capsys, "solve", *pair, *FAST, "--sun-zenith", "85", "--json")
    assert code == EXIT_OK and err == ""
    res = json.loads(out)
    assert 0 < res["sun_solid_angle_sr"] < 2 * np.pi
    assert any("the sun is low" in w and "2.0 %" in w for w in res["warnings"])


# --------------------------------------------------------------------------- 4. a lone ROI


@pytest.mark.parametrize("given, missing", [("--lit-roi", "--shadow-roi"), ("--shadow-roi", "--lit-roi")])
def test_one_image_with_one_roi_is_a_usage_error(pair, capsys, given, missing):
    """It used to run the automatic mode as if the ROI had not been given."""
    code, out, err = sunshade(capsys, "solve", pair[0], given, "0,0,32,32", *FAST)
    assert code == EXIT_USAGE and out == ""
    assert_one_line_error(err, f"{given} without {missing}", "lit.dng")


def test_auto_regions_with_an_roi_is_a_usage_error(pair, capsys):
    code, _, err = sunshade(capsys, "solve", *pair, "--auto-regions", "--lit-roi", "0,0,32,32", *FAST)
    assert code == EXIT_USAGE
    assert_one_line_error(err, "--auto-regions", "--lit-roi")


def test_a_lone_roi_in_a_batch_is_a_usage_row(pairs, tmp_path, capsys):
    shot = tmp_path / "single" / "frame.dng"
    shot.parent.mkdir()
    shutil.copy(pairs / "p0" / "lit.dng", shot)
    out = tmp_path / "r.jsonl"
    code, _, _ = sunshade(capsys, "batch", shot, "--out", out, "--lit-roi", "0,0,32,32", "-q", *FAST)
    assert code == EXIT_ROWS_FAILED
    (row,) = read_rows(out)
    assert row["error_kind"] == "usage" and "--lit-roi without --shadow-roi" in row["error"]


# --------------------------------------------------------------------------- 5. configs


@pytest.mark.parametrize("text, says", [
    ("[solv]\nsun_zenith = 30\n", "unknown table [solv]; did you mean [solve]?"),
    ("[other]\nx = 1\n", "unknown table [other]"),
    ("[scene]\nsize_px = [64, 64]\n", "[scene] is an IBL scene's"),
    ("[[solve]]\nsun_zenith = 1\n", "'solve' must be a table"),
    ("sun_zenith = {deg = 30}\n", "'sun_zenith' must be a number"),
    ("x = " + "[" * 5000 + "]" * 5000 + "\n", "nested too deeply"),
    ("seed = " + "1" * 5000 + "\n", "4300 digits"),
    ("seed = -1\n", "'seed' must be in [0, inf)"),
])
def test_config_mistakes_are_config_errors(tmp_path, capsys, text, says):
    cfg = tmp_path / "c.toml"
    cfg.write_text(text)
    code, _, err = sunshade(capsys, "solve", "a.dng", "--config", cfg)
    assert code == EXIT_USAGE
    assert_one_line_error(err, "c.toml", says)


def test_the_other_tables_sunshade_reads_stay_valid(tmp_path):
    """The IBL configs are read by their own loader; every solve config in configs/ still loads."""
    from sunshade.app.config import load_config
    from sunshade.synthetic.ibl import load_ibl_config

    for path in sorted((ROOT / "configs").glob("*.toml")):
        if path.name.startswith("ibl-"):
            load_ibl_config(path)
        else:
            load_config(path)


@pytest.mark.parametrize("where", ["value", "key"])
def test_a_huge_config_value_is_cut_in_the_message(tmp_path, capsys, where):
    """A 10 MB value was echoed in a 15 MB 'one-line' error."""
    big = "x" * 10_000_000
    cfg = tmp_path / "big.toml"
    cfg.write_text(f'sun_zenith = "{big}"\n' if where == "value" else f"{big} = 1\n")
    code, _, err = sunshade(capsys, "solve", "a.dng", "--config", cfg)
    assert code == EXIT_USAGE
    assert_one_line_error(err, "big.toml", "characters)")
    assert len(err) < 1000


# --------------------------------------------------------------------------- 6. summarize


def test_summarize_counts_a_resolved_file_once(pairs, tmp_path, capsys):
    shots = tmp_path / "shots"
    shutil.copytree(pairs, shots)
    out = tmp_path / "s.jsonl"
    assert sunshade(capsys, "batch", shots, "--out", out, "-q", *FAST)[0] == EXIT_OK
    later = time.time() + 5
    os.utime(shots / "p3" / "lit.dng", (later, later))  # changed since: solved again by --resume
    code, _, err = sunshade(capsys, "batch", shots, "--out", out, "--resume", "-q", *FAST)
    assert code == EXIT_OK and "1 rows written" in err
    assert len(read_rows(out)) == N_PAIRS + 1
    code, text, _ = sunshade(capsys, "summarize", out, "--json")
    summary = json.loads(text)
    assert (summary["rows"], summary["ok"]) == (N_PAIRS, N_PAIRS)  # was 7 inputs for 6


# --------------------------------------------------------------------------- 7. not internal errors


def test_negative_seed_is_a_usage_error_everywhere(pair, tmp_path, capsys):
    code, _, err = sunshade(capsys, "synth", tmp_path / "scene", "--seed=-1")
    assert code == EXIT_USAGE
    assert_one_line_error(err, "--seed must be an integer >= 0, got -1")
    assert not (tmp_path / "scene").exists()
    code, _, err = sunshade(capsys, "solve", *pair, "--seed=-1")
    assert code == EXIT_USAGE
    assert_one_line_error(err, "--seed must be in [0, inf), got -1")
    man = tmp_path / "m.csv"
    man.write_text(f"lit,shadow,seed\n{pair[0]},{pair[1]},-1\n")
    code, _, err = sunshade(capsys, "batch", man, "--out", tmp_path / "r.jsonl")
    assert code == EXIT_USAGE
    assert_one_line_error(err, "m.csv row 2", "'seed' must be in [0, inf)")


@pytest.mark.parametrize("content, says", [
    (b"\x89PNG\r\n\x1a\n\x00\x00\xff\xfe", "is not a response table (not text)"),
    (b"code,linear\n0,-2\n1,-1\n", "linear values must be >= 0"),
    (b"0 0\n0.5 nan\n1 1\n", "finite and strictly increasing"),
    (b"hello\n", "at least two rows"),
])
def test_a_response_that_is_not_one_is_a_usage_error(pair, tmp_path, capsys, content, says):
    resp = tmp_path / "resp.txt"
    resp.write_bytes(content)
    code, _, err = sunshade(capsys, "solve", *pair, "--tone-curve", "response", "--response", resp)
    assert code == EXIT_USAGE
    assert_one_line_error(err, "resp.txt", says)


@pytest.mark.parametrize("content, says", [
    ("[1, 2]", "got a JSON list"),
    ("[" * 100_000 + "]" * 100_000, "nested too deeply"),
    ("{", "cannot read the truth file"),
])
def test_a_truth_that_is_not_an_object_is_a_usage_error(pair, tmp_path, capsys, content, says):
    truth = tmp_path / "truth.json"
    truth.write_text(content)
    code, _, err = sunshade(capsys, "solve", *pair, *FAST, "--truth", truth)
    assert code == EXIT_USAGE
    assert_one_line_error(err, "truth.json", says)


@pytest.mark.parametrize("content, says", [
    ('{"sun_solid_angle_sr": "abc"}', "'sun_solid_angle_sr' must be a finite number > 0, got 'abc'"),
    ('{"ratio_lit_shadow": [1]}', "'ratio_lit_shadow' must be a finite number > 0, got [1]"),
    ('{"sun_solid_angle_sr": NaN}', "got nan"),
    ('{"sun_solid_angle_sr": true}', "got True"),
    ('{"sun_solid_angle_sr": -1e-3}', "got -0.001"),
    ('{"sky_view_factor": "one"}', "'sky_view_factor' must be a finite number, got 'one'"),
])
def test_a_truth_object_with_values_that_are_not_numbers_is_a_usage_error(pair, tmp_path, capsys, content,
                                                                          says):
    """An object whose compared values are strings or lists was a TypeError (exit 70) in the comparison."""
    truth = tmp_path / "truth.json"
    truth.write_text(content)
    code, out, err = sunshade(capsys, "solve", *pair, *FAST, "--truth", truth)
    assert code == EXIT_USAGE and out == ""
    assert_one_line_error(err, "truth.json", says)


def test_a_bad_truth_beside_a_pair_is_its_rows_usage_error(pairs, tmp_path, capsys):
    shots = tmp_path / "shots"
    shutil.copytree(pairs / "p0", shots / "p0")
    (shots / "p0" / "truth.json").write_text("[1, 2]")
    out = tmp_path / "r.jsonl"
    assert sunshade(capsys, "batch", shots, "--out", out, "-q", *FAST)[0] == EXIT_ROWS_FAILED
    (row,) = read_rows(out)
    assert row["error_kind"] == "usage" and "got a JSON list" in row["error"]


def test_sky_on_a_raw_file_is_a_usage_error_not_an_index_error(pair, capsys):
    """A RAW file is a fisheye frame (issue 17): without its lens it cannot be measured."""
    code, _, err = sunshade(capsys, "sky", pair[0])
    assert code == EXIT_USAGE
    assert_one_line_error(err, "lit.dng", "not a panorama: give --projection")


# --------------------------------------------------------------------------- 8. manifests


@pytest.mark.parametrize("text, says", [
    ("lit,shadow\n", "a header but no rows"),
    ("lit,shadow\n,\n,\n", "a header but no rows"),
    ("lit\n   \n", "a header but no rows"),
    ("lit,label\n,hello\n", "row 2: empty 'lit' cell"),
    ('lit\n"{lit}\n', "row 2 (line 2): not valid CSV (unexpected end of data)"),
    ('lit,shadow\n{lit},{shadow}\n"{lit},{shadow}\n', "row 3 (line 3): not valid CSV"),
    ("lit,label\n{lit}," + "x" * 200_000 + "\n", "a cell holds at most 131072 characters"),
])
def test_manifest_without_inputs_or_with_an_open_quote(pair, tmp_path, capsys, text, says):
    """They ran 0 inputs with exit 0, or took an unterminated quote for a path."""
    man = tmp_path / "m.csv"
    man.write_text(text.format(lit=pair[0], shadow=pair[1]))
    code, _, err = sunshade(capsys, "batch", man, "--out", tmp_path / "r.jsonl", *FAST)
    assert code == EXIT_USAGE
    assert_one_line_error(err, "m.csv", says)
    assert not (tmp_path / "r.jsonl").exists()


# --------------------------------------------------------------------------- 9. messages


def test_libraw_own_message_joins_the_one_line(pair, tmp_path, capfd):
    """LibRaw printed 'x.dng: Unexpected end of file' as a second line on stderr (file descriptor 2)."""
    sample = ROOT.parent / "shared" / "samples" / "gopro-hero6-walkway.dng"
    cut = tmp_path / "cut.dng"
    if sample.is_file():
        cut.write_bytes(sample.read_bytes()[:300_000])
    else:  # pragma: no cover - without the samples: a synthetic DNG cut inside its strips
        data = pair[0].read_bytes()
        cut.write_bytes(data[: len(data) * 2 // 3])
    code = cli.run(["solve", str(cut), "--lit-roi", "0,0,64,64", "--shadow-roi", "64,0,64,64"])
    err = capfd.readouterr().err
    assert code == EXIT_UNREADABLE
    assert_one_line_error(err, "cut.dng")
    if sample.is_file():
        assert "LibRaw: Unexpected end of file" in err


def test_not_above_black_names_the_file(tmp_path, capsys):
    rgb = np.ones((48, 64, 3), np.float32)
    rgb[:, :32] = 0.0
    img = write_exr(tmp_path / "black.exr", rgb)
    code, _, err = sunshade(capsys, "solve", img, "--lit-roi", "0,0,32,48", "--shadow-roi", "32,0,32,48",
                            *FAST)
    assert code == EXIT_PHYSICS
    assert_one_line_error(err, "black.exr: lit region's mean luminance is 0")


def test_negative_float_pixels_are_excluded_counted_and_warned(tmp_path, capsys):
    rgb = np.ones((48, 64, 3), np.float32)
    rgb[:, :32] = 5.0
    rgb[:10, :10] = -3.0                    # 100 samples of negative luminance in the lit ROI
    rgb[20:22, 0:2] = (-0.1, 1.0, 1.0)      # out of gamut, positive luminance: kept
    img = write_exr(tmp_path / "neg.exr", rgb)
    code, out, err = sunshade(capsys, "solve", img, "--lit-roi", "0,0,32,48", "--shadow-roi",
                              "32,0,32,48", *FAST, "--allow-no-sun", "--json")
    assert code == EXIT_OK, err
    res = json.loads(out)
    assert res["lit"]["samples_excluded"]["negative"] == 100
    assert "negative" not in res["shadow"]["samples_excluded"]
    assert res["lit"]["samples_used"] == 32 * 48 - 100
    assert any("100 of the 1536 samples of the lit region" in w for w in res["warnings"])
    rgb[:] = -1.0
    img = write_exr(tmp_path / "allneg.exr", rgb)
    code, _, err = sunshade(capsys, "solve", img, "--lit-roi", "0,0,32,48", "--shadow-roi", "32,0,32,48")
    assert code == EXIT_REGION
    assert_one_line_error(err, "allneg.exr", "1536 negative")


def test_resume_says_what_it_did_with_damaged_lines(pairs, tmp_path, capsys):
    out = tmp_path / "r.jsonl"
    assert sunshade(capsys, "batch", pairs, "--out", out, "-q", *FAST)[0] == EXIT_OK
    lines = out.read_text().splitlines(keepends=True)
    # Damage in the middle (one row overwritten by garbage): left as it is, its input redone.
    out.write_text("".join(lines[:2] + ["garbage that is not a row\n"] + lines[3:]))
    code, _, err = sunshade(capsys, "batch", pairs, "--out", out, "--resume", *FAST)
    assert code == EXIT_OK
    assert "1 damaged line(s) that are not rows (line 3) left as they are" in err
    assert "torn last line" not in err and "dropped" not in err
    assert "1 rows written" in err
    # A torn last line: cut, and said so.
    data = out.read_bytes()
    out.write_bytes(data[:-20])
    code, _, err = sunshade(capsys, "batch", pairs, "--out", out, "--resume", *FAST)
    assert code == EXIT_OK and "cut a torn last line" in err


def test_plot_failure_after_failed_rows_keeps_exit_1(pairs, tmp_path, capsys):
    shots = tmp_path / "shots"
    shutil.copytree(pairs / "p0", shots / "p0")
    (shots / "x.dng").write_text("not a photograph\n")
    code, _, err = sunshade(capsys, "batch", shots, "--out", tmp_path / "a.jsonl", "-q", *FAST,
                            "--plot", "/proc/x.png")
    assert code == EXIT_ROWS_FAILED  # was 2, hiding the failed row
    assert "sunshade: warning: no plot: cannot write /proc/x.png" in err
    code, _, err = sunshade(capsys, "batch", shots / "p0", "--out", tmp_path / "b.jsonl", "-q", *FAST,
                            "--plot", "/proc/x.png")
    assert code == EXIT_USAGE  # every row fine: the plot's own failure is the status
    assert err.strip().splitlines()[-1].startswith("sunshade: error: cannot write /proc/x.png")


# --------------------------------------------------------------------------- a second hostile pass


@pytest.mark.parametrize("flags, says", [
    (("--tone-curve", "gamma:-2"), "exponent must be in [1, 5], got '-2'"),  # was read as gamma 2
    (("--tone-curve", "gamma:nan"), "exponent must be in [1, 5], got 'nan'"),
    (("--bootstrap", "1"), "--bootstrap must be 0 (no interval) or at least 20"),  # a 0-width "95 %"
])
def test_solve_flags_that_were_misread(pair, capsys, flags, says):
    code, out, err = sunshade(capsys, "solve", *pair, *flags)
    assert code == EXIT_USAGE and out == ""
    assert_one_line_error(err, says)


def test_the_gamma_spellings_still_read():
    from sunshade.physics.catalog import parse_tone_spec

    for spec, g in [("gamma:2.2", 2.2), ("gamma-2.4", 2.4), ("Gamma 1.8", 1.8), ("gamma2", 2.0),
                    ("gamma=+2.5", 2.5)]:
        assert parse_tone_spec(spec) == ("gamma", g)


@pytest.mark.parametrize("text", ["garbage\n", '{"ok": true}\n', "[" * 100_000 + "]" * 100_000 + "\n"])
def test_summarize_a_file_without_rows_is_unreadable(tmp_path, capsys, text):
    """Another program's JSON lines, or a line nested 100000 deep (a RecursionError, exit 70)."""
    res = tmp_path / "r.jsonl"
    res.write_text(text)
    code, out, err = sunshade(capsys, "summarize", res)
    assert code == EXIT_UNREADABLE and out == ""
    assert_one_line_error(err, "r.jsonl: not a sunshade batch results file: none of its 1 line(s) is a row")
    res.write_text("")
    assert sunshade(capsys, "summarize", res)[0] == EXIT_OK  # an empty file is a run of 0 rows


def test_resume_over_a_deeply_nested_line_skips_it(pairs, tmp_path, capsys):
    out = tmp_path / "r.jsonl"
    out.write_text("[" * 100_000 + "]" * 100_000 + "\n")
    code, _, err = sunshade(capsys, "batch", pairs / "p0", "--out", out, "--resume", *FAST)
    assert code == EXIT_OK, err
    assert "1 damaged line(s) that are not rows (line 1)" in err
    assert len(read_rows(out)) == 1


@pytest.fixture()
def panorama(tmp_path) -> Path:
    rgb = np.full((64, 128, 3), 0.2, np.float32)
    rgb[10:12, 30:32] = 5e4  # a small bright sun
    return write_exr(tmp_path / "pano.exr", rgb)


@pytest.mark.parametrize("flags, says", [
    (("--rotate", "nan"), "--rotate must be a finite number of degrees, got nan"),  # was "no sun found"
    (("--projection", "equisolid", "--fov", "1e-300"), "--fov must be in [1, 360) degrees"),  # numpy warnings
])
def test_sky_flags_out_of_range(panorama, capsys, flags, says):
    code, out, err = sunshade(capsys, "sky", panorama, *flags)
    assert code == EXIT_USAGE and out == ""
    assert_one_line_error(err, says)


@pytest.mark.parametrize("value, says", [(0.0, "is black: nothing"), (np.inf, "8192 non-finite pixels")])
def test_a_black_panorama_names_its_file(tmp_path, capsys, value, says):
    img = write_exr(tmp_path / "black.exr", np.full((64, 128, 3), value, np.float32))
    code, _, err = sunshade(capsys, "sky", img)
    assert code == EXIT_PHYSICS
    assert_one_line_error(err, "black.exr: the upper hemisphere of the panorama is black", says)


@pytest.mark.parametrize("argv, says", [
    (("sphere_area", "--param", "r=inf"), "sphere_area: r must be finite, got inf"),  # was exit 1
    (("sphere_area", "--param", "r=1e308"), "overflow a float"),  # was 70, OverflowError
    (("levoy_sun_solid_angle", "--param", "rho=1e308"), "no numerical solution"),  # was 70
    (("levoy_sun_solid_angle", "--param", "rho=1e-308"), "larger than the sky"),  # had numpy warnings
    (("plane_solid_angle", "--param", "h=1e308"), "a result is not a finite number"),
    (("--qmc-samples", "99999999999"), "--qmc-samples must be in [2, 4194304]"),  # was 70, MemoryError
])
def test_lab_parameters_past_the_floats(capsys, argv, says):
    code, out, err = sunshade(capsys, "lab", *argv)
    assert code == EXIT_USAGE and out == ""
    assert_one_line_error(err, says)


@pytest.mark.parametrize("flags, says", [
    (("--sun-sky-ratio", "1e308"), "the scene's light overflows a float"),  # was numpy warnings + Poisson's
    (("--sky-luminance", "1e308"), "the scene's light overflows a float"),
    (("--exposure-time", "1e308"), "--exposure-time must be in [1e-09, 1e+06]"),  # was 70 (struct.error)
    (("--shadow-iso", "1e-300"), "--shadow-iso must be in [0.001, 1e+09]"),
])
def test_synth_values_past_the_floats(tmp_path, capsys, flags, says):
    code, out, err = sunshade(capsys, "synth", tmp_path / "s", "--size", "64x48", *flags)
    assert code == EXIT_USAGE and out == ""
    assert_one_line_error(err, says)


def test_an_overexposed_synthetic_scene_is_written_clipped(tmp_path, capsys):
    """Expectations far over white used to overflow numpy's Poisson ('lam value too large')."""
    code, _, err = sunshade(capsys, "synth", tmp_path / "s", "--size", "64x48", "--sky-luminance", "1e20")
    assert code == EXIT_OK, err
    import rawpy

    with rawpy.imread(str(tmp_path / "s" / "lit.dng")) as raw:
        assert int(raw.raw_image_visible.max()) == int(raw.white_level)


def test_a_closed_stdout_or_stderr_is_no_traceback(pair, tmp_path):
    """`sunshade ... >&-` gave Python's sys.stdout None and the stream guard a traceback."""
    def closed(fd):
        return lambda: os.close(fd)

    r = subprocess.run([sys.executable, "-m", "sunshade", "lab", "sphere_area"], cwd=ROOT, check=False,
                       stderr=subprocess.PIPE, text=True, timeout=60, preexec_fn=closed(1))
    assert r.returncode == EXIT_USAGE
    assert_one_line_error(r.stderr, "cannot write to standard output (it is closed)")
    r = subprocess.run([sys.executable, "-m", "sunshade", "solve", str(tmp_path / "gone.dng")], cwd=ROOT,
                       check=False, stdout=subprocess.PIPE, text=True, timeout=60, preexec_fn=closed(2))
    assert r.returncode == EXIT_UNREADABLE and r.stdout == ""
    out = tmp_path / "c.jsonl"
    r = subprocess.run([sys.executable, "-m", "sunshade", "batch", str(pair[0].parent), "--out", str(out),
                        *FAST], cwd=ROOT, check=False, timeout=120, preexec_fn=closed(2))
    assert r.returncode == EXIT_OK and len(read_rows(out)) == 1


def test_a_batch_interrupted_before_its_first_row_does_not_say_nothing_was_left():
    from sunshade.app.batch.run import BatchSummary

    text = BatchSummary(total=26, interrupted=True, elapsed_s=10.0, output="int.jsonl").format()
    assert "nothing left to do" not in text
    assert "no rows written in 10.0 s" in text and "interrupted: 26 input(s) not done" in text
    assert "nothing left to do" in BatchSummary(total=26, skipped=26, ok=26, output="x.jsonl").format()

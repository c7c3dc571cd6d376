"""``sunshade batch`` end to end: many inputs, bad files, kills, resume, Dask, and their summary.

The 50-input folder is made once per module from small (128x96) synthetic
pairs with known answers, plus four broken inputs: a truncated DNG, a text
file named .dng, a clipped pair and a "shadow" image that is lit.
"""

from __future__ import annotations

import importlib.util
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from sunshade.app.batch.worker import CRASH_HOOK_ENV, DELAY_HOOK_ENV
from sunshade.cli import run as cli
from sunshade.io.rows import CSV_COLUMNS, key_string, read_rows
from tests.conftest import ROOT

SIZE = (128, 96)
ZENITH = 30.0
N_GOOD = 46
# Single frames need automatic regions (pipeline/segment.py); until then the folder is all pairs.
N_SINGLE = 4 if importlib.util.find_spec("sunshade.app.auto") is not None else 0
BROKEN = {"broken_truncated": "unreadable", "broken_text": "unreadable", "broken_clipped": "region",
          "broken_noshadow": "physics"}
COMMON = ["--sun-zenith", str(ZENITH), "--bootstrap", "200"]


def _make_folder(root: Path, n_good: int, n_single: int = 0) -> Path:
    from sunshade import synthetic

    root.mkdir(parents=True, exist_ok=True)
    for i in range(n_good - n_single):
        # A different sun in every frame, so a row can only be right by measuring its own pair.
        synthetic.make_pair(root / f"frame_{i:03d}", seed=100 + i, size=SIZE, sun_zenith_deg=ZENITH,
                            sun_solid_angle_sr=5.0e-5 + 1.0e-6 * i,
                            datetime_original=f"2024-06-21 {9 + i // 60:02d}:{i % 60:02d}:00")
    for j in range(n_single):
        synthetic.make_single(root / f"single_{j}", seed=200 + j, size=(192, 144), sun_zenith_deg=ZENITH,
                              # (a pole's shadow in 192x144 spans too few edge segments to be verified)
                              occluder=("edge", "blob")[j % 2],
                              datetime_original=f"2024-06-21 15:{j:02d}:00")
    good = root / "frame_000"
    for name in BROKEN:
        (root / name).mkdir()
    data = (good / "lit.dng").read_bytes()
    (root / "broken_truncated" / "lit.dng").write_bytes(data[: len(data) * 2 // 5])
    shutil.copy(good / "shadow.dng", root / "broken_truncated" / "shadow.dng")
    (root / "broken_text" / "lit.dng").write_text("this is not a photograph\n")
    shutil.copy(good / "shadow.dng", root / "broken_text" / "shadow.dng")
    synthetic.make_pair(root / "broken_clipped", seed=7, size=SIZE, sun_zenith_deg=ZENITH,
                        exposure={"exposure_time_s": 0.05, "f_number": 8.0, "iso": 100.0})
    shutil.copy(good / "lit.dng", root / "broken_noshadow" / "lit.dng")
    shutil.copy(good / "lit.dng", root / "broken_noshadow" / "shadow.dng")
    return root


@pytest.fixture(scope="module")
def folder50(tmp_path_factory) -> Path:
    return _make_folder(tmp_path_factory.mktemp("batch50") / "shots", N_GOOD, N_SINGLE)


@pytest.fixture()
def small(folder50, tmp_path) -> Path:
    """Ten good pairs and the four broken inputs, copied (fresh keys) for one test."""
    out = tmp_path / "small"
    for name in [f"frame_{i:03d}" for i in range(10)] + list(BROKEN):
        shutil.copytree(folder50 / name, out / name)
    return out


def _sunshade(*args, env=None, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "sunshade", *map(str, args)], cwd=ROOT, capture_output=True,
                          text=True, env=env, timeout=120, **kw)


def _interactive_signals():
    # A shell starts background jobs with SIGINT ignored, and a child inherits that: a test
    # run from such a job would see Ctrl-C ignored. The batch is started as a terminal would.
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _start(*args, env=None) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "sunshade", *map(str, args)], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True, preexec_fn=_interactive_signals)


def _wait_rows(path: Path, n: int, proc: subprocess.Popen, limit: float = 60.0) -> int:
    deadline = time.monotonic() + limit
    while time.monotonic() < deadline:
        if path.exists():
            count = path.read_bytes().count(b"\n")
            if count >= n:
                return count
        if proc.poll() is not None:
            pytest.fail(f"batch ended early (exit {proc.returncode}): {proc.stderr.read()}")
        time.sleep(0.05)
    pytest.fail(f"fewer than {n} rows after {limit} s")


def _reap(proc: subprocess.Popen) -> None:
    """Kill whatever is left of a test's own process group (workers of a killed run)."""
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    proc.wait(10)


def _keys(rows) -> list[str]:
    return [key_string(r["key"]) for r in rows]


def _folder_of(row) -> str:
    return Path(row["input"]).parent.name


# --------------------------------------------------------------------------- the 50-input folder


def test_fifty_inputs_through_the_cli(folder50, tmp_path):
    out, plot = tmp_path / "results.jsonl", tmp_path / "series.png"
    proc = _sunshade("batch", folder50, "--out", out, "--jobs", 2, "--plot", plot, "--progress", "log", *COMMON)
    assert proc.returncode == 1, proc.stderr
    rows = read_rows(out)
    assert len(rows) == N_GOOD + len(BROKEN) == 50
    assert len(set(_keys(rows))) == 50
    good = [r for r in rows if r["ok"]]
    bad = {_folder_of(r): r for r in rows if not r["ok"]}
    assert len(good) == N_GOOD and set(bad) == set(BROKEN)
    pairs = [r for r in good if r["shadow_input"] is not None]
    singles = [r for r in good if r["shadow_input"] is None]
    assert len(pairs) == N_GOOD - N_SINGLE and len(singles) == N_SINGLE
    for r in good:
        truth = json.loads((Path(r["input"]).parent / "truth.json").read_text())
        assert r["truth"]["sun_solid_angle_sr"] == truth["sun_solid_angle_sr"]
        assert r["time"].startswith("2024-06-21T") and r["time"].endswith("+00:00")
        assert r["sun_zenith_deg"] == ZENITH and r["key"]["lit"]["size"] > 0
    for r in pairs:
        assert abs(r["sun_solid_angle_sr"] / r["truth"]["sun_solid_angle_sr"] - 1) < 0.01, r["input"]
        truth_k = json.loads((Path(r["input"]).parent / "truth.json").read_text())["ratio_lit_shadow"]
        assert abs(r["ratio_lit_shadow"] / truth_k - 1) < 0.002, r["input"]
    assert sum(r["truth"]["truth_inside_ci95"] for r in pairs) >= 0.85 * len(pairs)
    if singles:
        # Automatic regions are segment.py's to get right (its own tests); here a single frame
        # must come out of the batch exactly as 'sunshade solve IMAGE' gives it.
        from sunshade.app.config import merge_settings
        from sunshade.app.solve import solve

        flags = merge_settings(flags={"sun_zenith": ZENITH, "bootstrap": 200})
        for r in singles:
            direct = solve(r["input"], None, flags).to_dict()
            for k in ("sun_solid_angle_sr", "sun_solid_angle_ci95_sr", "ratio_lit_shadow", "lit", "shadow"):
                assert r[k] == direct[k], (r["input"], k)
    for name, kind in BROKEN.items():
        r = bad[name]
        assert r["error_kind"] == kind, (name, r["error"])
        assert r["error"].startswith(r["input"]) and "\n" not in r["error"]
        assert r["exit_code"] > 1 and "sun_solid_angle_sr" not in r
    assert "50 inputs" in proc.stderr and f"{N_GOOD} ok, 4 failed" in proc.stderr
    assert "2 unreadable" in proc.stderr and "1 region" in proc.stderr and "1 physics" in proc.stderr
    assert proc.stderr.count("files/s ETA") == 50  # one log line per input off a terminal
    assert plot.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    summ = _sunshade("summarize", out, "--json")
    assert summ.returncode == 0, summ.stderr
    s = json.loads(summ.stdout)
    assert (s["rows"], s["ok"], s["failed"]) == (50, N_GOOD, 4)
    assert s["failures_by_kind"] == {"unreadable": 2, "region": 1, "physics": 1}
    expected = sorted(r["sun_solid_angle_sr"] for r in good)
    assert s["sun_solid_angle_sr"]["median"] == pytest.approx((expected[22] + expected[23]) / 2, rel=1e-12)
    assert s["time_first"] == "2024-06-21T09:00:00+00:00"


def test_rows_equal_the_library_solve(folder50, tmp_path):
    from sunshade.app.config import merge_settings
    from sunshade.app.solve import solve

    out = tmp_path / "r.jsonl"
    pair = folder50 / "frame_005"
    assert cli(["batch", str(pair), "--out", str(out), "--jobs", "1", "-q", *COMMON]) == 0
    (row,) = read_rows(out)
    direct = solve(pair / "lit.dng", pair / "shadow.dng",
                   merge_settings(flags={"sun_zenith": ZENITH, "bootstrap": 200})).to_dict()
    for k in ("sun_solid_angle_sr", "sun_solid_angle_ci95_sr", "ratio_lit_shadow", "sun_fraction", "lit", "shadow"):
        assert row[k] == direct[k]


# --------------------------------------------------------------------------- crashes, kills, Ctrl-C


def test_a_worker_killed_by_a_signal_costs_one_row(small, tmp_path):
    out = tmp_path / "r.jsonl"
    env = dict(os.environ, **{CRASH_HOOK_ENV: "frame_003"})
    proc = _sunshade("batch", small, "--out", out, "--jobs", 2, "-q", *COMMON, env=env)
    assert proc.returncode == 1, proc.stderr
    rows = read_rows(out)
    assert len(rows) == 14 and len(set(_keys(rows))) == 14
    crashed = [r for r in rows if r.get("error_kind") == "crashed"]
    assert [_folder_of(r) for r in crashed] == ["frame_003"]
    assert "SIGSEGV" in crashed[0]["error"]
    assert sum(r["ok"] for r in rows) == 9  # the other nine good pairs
    assert "1 crashed" in proc.stderr


def test_timeout_gives_an_error_row_and_moves_on(folder50, tmp_path):
    out = tmp_path / "r.jsonl"
    env = dict(os.environ, **{DELAY_HOOK_ENV: "30"})
    proc = _sunshade("batch", folder50 / "frame_030", "--out", out, "--timeout", 1.5, "-q", *COMMON, env=env)
    assert proc.returncode == 1, proc.stderr
    (row,) = read_rows(out)
    assert row["error_kind"] == "timeout" and "--timeout" in row["error"]


def test_resume_after_sigkill_finishes_without_redoing(small, tmp_path):
    out = tmp_path / "r.jsonl"
    env = dict(os.environ, **{DELAY_HOOK_ENV: "0.25"})
    proc = _start("batch", small, "--out", out, "--jobs", 1, "-q", *COMMON, env=env)
    try:
        _wait_rows(out, 4, proc)
        os.kill(proc.pid, signal.SIGKILL)  # the parent only, as an OOM killer or a power cut would
        proc.wait(10)
    finally:
        _reap(proc)
    before = out.read_bytes()
    first = read_rows(out)
    assert 4 <= len(first) < 14
    again = _sunshade("batch", small, "--out", out, "--jobs", 2, "--resume", "-q", *COMMON)
    assert again.returncode == 1, again.stderr  # the broken inputs are error rows
    after = out.read_bytes()
    complete = before[: before.rfind(b"\n") + 1]
    assert after.startswith(complete)  # the killed run's rows are kept as they were, not redone
    rows = read_rows(out)
    assert len(rows) == 14 and len(set(_keys(rows))) == 14
    assert sum(r["ok"] for r in rows) == 10
    assert f"({len(complete.splitlines())} already there, skipped)" in again.stderr
    third = _sunshade("batch", small, "--out", out, "--resume", "-q", *COMMON)
    assert third.returncode == 1 and "nothing left to do" in third.stderr
    assert out.read_bytes() == after


def test_ctrl_c_stops_cleanly_with_rows_on_disk(small, tmp_path):
    out = tmp_path / "r.jsonl"
    env = dict(os.environ, **{DELAY_HOOK_ENV: "0.25"})
    proc = _start("batch", small, "--out", out, "--jobs", 2, "--progress", "log", *COMMON, env=env)
    try:
        _wait_rows(out, 3, proc)
        os.killpg(proc.pid, signal.SIGINT)  # a terminal's Ctrl-C goes to the whole group
        _, err = proc.communicate(timeout=20)
    finally:
        _reap(proc)
    assert proc.returncode == 130, err
    assert "interrupted" in err and "--resume" in err and "Traceback" not in err
    text = out.read_text()
    assert text.endswith("\n")
    n = len(read_rows(out))
    assert 3 <= n < 14 and n == len(text.splitlines())
    done = _sunshade("batch", small, "--out", out, "--resume", "-q", *COMMON)
    assert done.returncode == 1
    rows = read_rows(out)
    assert len(rows) == 14 and len(set(_keys(rows))) == 14


def test_sigterm_is_a_clean_stop_too(small, tmp_path):
    out = tmp_path / "r.jsonl"
    env = dict(os.environ, **{DELAY_HOOK_ENV: "0.25"})
    proc = _start("batch", small, "--out", out, "--jobs", 1, "-q", *COMMON, env=env)
    try:
        _wait_rows(out, 2, proc)
        os.kill(proc.pid, signal.SIGTERM)
        _, err = proc.communicate(timeout=20)
    finally:
        _reap(proc)
    assert proc.returncode == 130, err
    assert out.read_text().endswith("\n") and len(read_rows(out)) >= 2


# --------------------------------------------------------------------------- Dask


def test_dask_local_cluster_equals_the_process_pool(small, tmp_path):
    distributed = pytest.importorskip("distributed")
    import logging

    local, remote = tmp_path / "pool.jsonl", tmp_path / "dask.jsonl"
    assert cli(["batch", str(small), "--out", str(local), "--jobs", "2", "-q", *COMMON]) == 1
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None,
                                  silence_logs=logging.ERROR) as cluster:
        code = cli(["batch", str(small), "--out", str(remote), "--scheduler", cluster.scheduler_address,
                    "-q", *COMMON])
    assert code == 1

    def by_key(path):
        return {key_string(r["key"]): r for r in read_rows(path)}

    a, b = by_key(local), by_key(remote)
    assert len(a) == 14 and a.keys() == b.keys()
    for k, ra in a.items():
        rb = b[k]
        drop = {"elapsed_s", "index"}
        assert {f: v for f, v in ra.items() if f not in drop} == {f: v for f, v in rb.items() if f not in drop}


def test_dask_decoder_crash_costs_one_row(folder50, tmp_path, monkeypatch):
    distributed = pytest.importorskip("distributed")
    import logging

    inputs = [str(folder50 / f"frame_{i:03d}") for i in (20, 21, 22)]
    out = tmp_path / "dask.jsonl"
    monkeypatch.setenv(CRASH_HOOK_ENV, "frame_021")  # the nannies start workers with this environment
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None,
                                  silence_logs=logging.CRITICAL) as cluster:
        before = set(cluster.scheduler_info["workers"])
        code = cli(["batch", *inputs, "--out", str(out), "--scheduler", cluster.scheduler_address, "-q", *COMMON])
        # The crash took down a helper process, not the Dask worker (a restarted one has a new address).
        assert set(cluster.scheduler_info["workers"]) == before
    assert code == 1
    rows = {_folder_of(r): r for r in read_rows(out)}
    assert len(rows) == 3 and rows["frame_020"]["ok"] and rows["frame_022"]["ok"]
    assert rows["frame_021"]["error_kind"] == "crashed" and "SIGSEGV" in rows["frame_021"]["error"]


# --------------------------------------------------------------------------- inputs


def test_manifest_columns_win_over_flags(folder50, tmp_path):
    a, b = folder50 / "frame_001", folder50 / "frame_002"
    man = tmp_path / "pairs.csv"
    man.write_text("lit,shadow,sun_zenith,lit_roi,label\n"
                   f"{a / 'lit.dng'},{a / 'shadow.dng'},30,,zenith from the row\n"
                   f"{a / 'lit.dng'},{a / 'shadow.dng'},0,\"8,8,64,48\",row zenith and ROI\n"
                   f"{b / 'lit.dng'},{b / 'shadow.dng'},,,zenith from the flag\n")
    out = tmp_path / "r.jsonl"
    assert cli(["batch", str(man), "--out", str(out), "--sun-zenith", "45", "--bootstrap", "100", "-q"]) == 0
    rows = {r["label"]: r for r in read_rows(out)}
    assert len(rows) == 3
    r30, r0, r45 = rows["zenith from the row"], rows["row zenith and ROI"], rows["zenith from the flag"]
    assert (r30["sun_zenith_deg"], r0["sun_zenith_deg"], r45["sun_zenith_deg"]) == (30.0, 0.0, 45.0)
    assert r0["lit"]["roi"] == [8, 8, 64, 48] and r30["lit"]["roi"] is None
    assert r0["key"]["overrides"] == {"sun_zenith": 0.0, "lit_roi": [8, 8, 64, 48]}
    # Omega = (k V - 1) pi / (rho cos z): same pair, the zenith alone changes the answer.
    k30, k0 = r30["ratio_lit_shadow"], r0["ratio_lit_shadow"]
    assert r0["sun_solid_angle_sr"] / r30["sun_solid_angle_sr"] == pytest.approx(
        (k0 - 1) / (k30 - 1) * math.cos(math.radians(30)), rel=1e-9)


def test_manifest_mistakes_are_usage_errors(folder50, tmp_path, capsys):
    a = folder50 / "frame_001"
    man = tmp_path / "m.csv"
    man.write_text(f"lit,shadow,sun_zenit\n{a / 'lit.dng'},{a / 'shadow.dng'},30\n")
    assert cli(["batch", str(man), "--out", str(tmp_path / "r.jsonl")]) == 2
    err = capsys.readouterr().err
    assert "sun_zenit" in err and "did you mean 'sun_zenith'" in err and err.count("\n") == 1
    man.write_text(f"lit,shadow,sun_zenith\n{a / 'lit.dng'},{a / 'shadow.dng'},30\n"
                   f"{a / 'lit.dng'},{a / 'shadow.dng'},95\n")
    assert cli(["batch", str(man), "--out", str(tmp_path / "r.jsonl")]) == 2
    err = capsys.readouterr().err
    assert "row 3" in err and "sun_zenith" in err and "[0, 90)" in err
    assert not (tmp_path / "r.jsonl").exists()  # nothing is run or written before the plan is valid
    assert cli(["batch", str(tmp_path / "nope"), "--out", str(tmp_path / "r.jsonl")]) == 2
    assert "no such file" in capsys.readouterr().err


def test_existing_output_needs_resume_or_overwrite(folder50, tmp_path, capsys):
    out = tmp_path / "r.jsonl"
    pair = str(folder50 / "frame_004")
    assert cli(["batch", pair, "--out", str(out), "-j", "1", "-q", *COMMON]) == 0
    assert cli(["batch", pair, "--out", str(out), "-q", *COMMON]) == 2
    assert "--resume" in capsys.readouterr().err
    assert cli(["batch", pair, "--out", str(out), "--overwrite", "-j", "1", "-q", *COMMON]) == 0
    assert len(read_rows(out)) == 1
    assert cli(["batch", pair, "--out", pair + "/lit.dng", "--format", "jsonl", "-q"]) == 2  # never an input
    assert "input" in capsys.readouterr().err


def test_csv_output_and_resume_after_a_torn_last_row(small, tmp_path):
    out = tmp_path / "r.csv"
    assert cli(["batch", str(small), "--out", str(out), "-j", "2", "-q", *COMMON]) == 1
    rows = read_rows(out)
    assert len(rows) == 14 and sum(r["ok"] for r in rows) == 10
    assert all(isinstance(r["sun_solid_angle_sr"], float) for r in rows if r["ok"])
    assert {r["error_kind"] for r in rows if not r["ok"]} == set(BROKEN.values())
    data = out.read_bytes()
    out.write_bytes(data[:-15])  # a run killed in the middle of its last write
    last = rows[-1]["key"]
    assert cli(["batch", str(small), "--out", str(out), "--resume", "-q", *COMMON]) == 1
    again = read_rows(out)
    assert len(again) == 14 and sorted(r["key"] for r in again) == sorted(r["key"] for r in rows)
    assert again[-1]["key"] == last  # the torn row was dropped and its input redone
    assert out.read_text().splitlines()[0] == ",".join(CSV_COLUMNS)


def test_retry_failed_redoes_only_error_rows(small, tmp_path):
    out = tmp_path / "r.jsonl"
    env = dict(os.environ, **{CRASH_HOOK_ENV: "frame_002"})
    assert _sunshade("batch", small, "--out", out, "-j", 2, "-q", *COMMON, env=env).returncode == 1
    proc = _sunshade("batch", small, "--out", out, "--resume", "--retry-failed", "-q", *COMMON)
    rows = read_rows(out)
    assert len(rows) == 14 + 5  # the crashed pair and the four broken inputs, again
    latest = {key_string(r["key"]): r for r in rows}
    assert sum(r["ok"] for r in latest.values()) == 10 and proc.returncode == 1
    s = json.loads(_sunshade("summarize", out, "--json").stdout)
    assert (s["rows"], s["ok"], s["failed"]) == (14, 10, 4)


def test_all_good_rows_exit_zero_and_summary(folder50, tmp_path, capsys):
    out = tmp_path / "r.jsonl"
    inputs = [str(folder50 / f"frame_{i:03d}") for i in (10, 11, 12)]
    assert cli(["batch", *inputs, "--out", str(out), "-j", "2", "--progress", "none", *COMMON]) == 0
    err = capsys.readouterr().err
    assert "3 inputs" in err and "3 ok, 0 failed" in err


def test_time_and_solar_zenith_from_exif(tmp_path):
    import pandas as pd
    import pvlib

    from sunshade import synthetic

    synthetic.make_pair(tmp_path / "gps", seed=3, size=SIZE, datetime_original="2024-06-21 09:30:00",
                        offset_time="-07:00", gps={"latitude": 37.43, "longitude": -122.17, "altitude": 30.0})
    out = tmp_path / "r.jsonl"
    # The flag fixes the zenith the solve uses; the row still records where the sun was.
    assert cli(["batch", str(tmp_path / "gps"), "--out", str(out), "-j", "1", "-q", *COMMON]) == 0
    (row,) = read_rows(out)
    assert row["time"] == "2024-06-21T09:30:00-07:00" and row["sun_zenith_deg"] == ZENITH
    pos = pvlib.solarposition.get_solarposition(pd.DatetimeIndex([pd.Timestamp(row["time"])]), 37.43, -122.17,
                                                altitude=30.0)
    assert row["exif_solar_zenith_deg"] == pytest.approx(float(pos["apparent_zenith"].iloc[0]), abs=0.05)
    assert row["gps"]["latitude_deg"] == pytest.approx(37.43, abs=1e-4)


def test_row_time_is_the_resolved_capture_time(tmp_path):
    """The time column is the one the sun's position uses: the GPS UTC stamps, else the camera's
    clock in the zone of its GPS position (no OffsetTimeOriginal), and says where it came from."""
    import pandas as pd
    import pvlib

    from sunshade import synthetic

    gps = {"latitude": 37.43, "longitude": -122.17, "altitude": 30.0}
    synthetic.make_pair(tmp_path / "zone", seed=3, size=SIZE, datetime_original="2024-12-21 09:30:00",
                        offset_time=None, gps=gps)
    synthetic.make_pair(tmp_path / "gps", seed=3, size=SIZE, datetime_original="2024-12-21 09:37:00",
                        offset_time=None, gps=dict(gps, utc="2024-12-21 17:30:00"))
    for name, iso, source in (("zone", "2024-12-21T09:30:00-08:00", "exif+zone-from-gps (America/Los_Angeles)"),
                              ("gps", "2024-12-21T17:30:00+00:00", "gps-utc")):
        out = tmp_path / f"{name}.jsonl"
        assert cli(["batch", str(tmp_path / name), "--out", str(out), "-j", "1", "-q", *COMMON]) == 0
        (row,) = read_rows(out)
        assert (row["time"], row["time_source"]) == (iso, source)
        pos = pvlib.solarposition.get_solarposition(pd.DatetimeIndex([pd.Timestamp(iso)]), 37.43, -122.17,
                                                    altitude=30.0)
        assert row["exif_solar_zenith_deg"] == pytest.approx(float(pos["apparent_zenith"].iloc[0]), abs=1e-6)
    # With the flag's zenith (COMMON) the clocks do not matter, so no warning; placed by the file's
    # GPS time, the camera's clock 7 min ahead of it is a warning.
    assert not any("clock" in w for w in row["warnings"])
    out = tmp_path / "gps-solved.jsonl"
    assert cli(["batch", str(tmp_path / "gps"), "--out", str(out), "-j", "1", "-q", "--bootstrap", "200"]) == 0
    (row,) = read_rows(out)
    assert row["sun_position_source"] == "gps-utc" and row["time"] == "2024-12-21T17:30:00+00:00"
    assert any("7.0 min ahead of the GPS time" in w for w in row["warnings"])


@pytest.mark.samples
def test_exr_header_time_is_the_rows_time(tmp_path):
    """Mt Tam's OpenEXR header gives capDate and utcOffset (UTC-7) and the place: the row's time is the
    one the sun used, with its offset and source, not the bare local time the EXIF fields alone give."""
    from tests.conftest import sample

    out = tmp_path / "tam.jsonl"
    # Fixed regions: automatic ones are refused on this frame (its edge pairs disagree by 28 %).
    assert cli(["batch", str(sample("mt-tam-west.exr")), "--out", str(out), "-j", "1", "-q",
                "--bootstrap", "0", "--lit-roi", "900,600,40,40", "--shadow-roi", "300,600,40,40"]) == 0
    (row,) = read_rows(out)
    assert (row["time"], row["time_source"]) == ("2002-06-23T16:00:00-07:00", "header+offset")
    assert row["sun_position_source"] == "header+offset" and "gps" not in row
    assert row["exif_solar_zenith_deg"] == pytest.approx(row["sun_zenith_deg"], abs=1e-9)
    assert 30 < row["sun_zenith_deg"] < 45  # 16:00 PDT near midsummer at 37.9° N


def test_gps_below_sea_level_is_a_negative_altitude_in_the_row(tmp_path):
    """Regression: the row's GPS once dropped GPSAltitudeRef, so -12 m read as +12 m."""
    from sunshade import synthetic

    synthetic.make_pair(tmp_path / "dead-sea", seed=3, size=SIZE, datetime_original="2024-06-21 09:30:00",
                        offset_time="+03:00", gps={"latitude": 31.5, "longitude": 35.5, "altitude": -12.0})
    out = tmp_path / "r.jsonl"
    assert cli(["batch", str(tmp_path / "dead-sea"), "--out", str(out), "-j", "1", "-q", *COMMON]) == 0
    (row,) = read_rows(out)
    assert row["time"] == "2024-06-21T09:30:00+03:00"
    assert row["gps"] == {"latitude_deg": pytest.approx(31.5, abs=1e-6),
                          "longitude_deg": pytest.approx(35.5, abs=1e-6), "altitude_m": -12.0}



def test_fixed_roi_time_lapse_is_read_in_part_and_explained(tmp_path, capsys):
    """Issue 18: a fixed-ROI batch of tiled DNGs reads only the ROIs' tiles; --explain says how many."""
    import numpy as np

    from sunshade.image.exposure import Exposure
    from sunshade.synthetic.camera import get_camera
    from sunshade.synthetic.writers import write_dng

    rng = np.random.default_rng(2)
    cam = get_camera("canon-eos-5d-mark-ii")
    frames = tmp_path / "frames"
    frames.mkdir()
    for i in range(3):
        m = rng.integers(1500, 3000, (512, 768)).astype(np.uint16)
        m[:, 384:] = m[:, 384:] // 5 + 900
        write_dng(frames / f"f{i}.dng", m, cam, Exposure(exposure_time_s=0.01, f_number=8.0, iso=100.0),
                  tile=64, compression="jpeg" if i else None)
    rois = ["--lit-roi", "70,70,100,50", "--shadow-roi", "500,300,60,60", "--sun-zenith", "30"]
    assert cli(["batch", str(frames), *rois, "--explain"]) == 0
    text = capsys.readouterr().out
    assert text.count("reads 6 of 96 tiles (0.049 MB of 0.79 MB)") == 1  # the uncompressed frame
    assert text.count("reads 6 of 96 tiles (") == 3 and "lossless-JPEG tiles through imagecodecs" in text
    assert "read in part: 3 of 3 file(s)" in text
    assert cli(["batch", str(frames), *rois, "--explain", "--full-decode"]) == 0
    assert "read in part: 0 of 3 file(s)" in capsys.readouterr().out
    out = tmp_path / "r.jsonl"
    for extra, name in (([], "part"), (["--full-decode"], "full")):
        assert cli(["batch", str(frames), *rois, *extra, "-o", str(tmp_path / f"{name}.jsonl"), "-q",
                    "--jobs", "1", "--bootstrap", "0"]) == 0
    part = {r["input"]: r["ratio_lit_shadow"] for r in read_rows(tmp_path / "part.jsonl", "jsonl")}
    full = {r["input"]: r["ratio_lit_shadow"] for r in read_rows(tmp_path / "full.jsonl", "jsonl")}
    assert part == full and len(part) == 3
    assert not out.exists()

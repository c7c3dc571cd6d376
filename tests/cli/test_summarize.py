"""``sunshade summarize`` end to end: robust statistics of a results file and its outlier."""

from __future__ import annotations

import json

import pytest

from sunshade.cli import run as cli


def test_summarize_finds_the_outlier(tmp_path, capsys):
    import numpy as np

    # A spread of +-4 %, shuffled, and one wild frame.
    omegas = 6.8e-5 * (1 + 0.02 * np.random.default_rng(3).permutation(np.linspace(-2, 2, 30)))
    omegas[17] = 2.0e-4  # a frame with a cloud edge in it
    path = tmp_path / "r.jsonl"
    with path.open("w") as fh:
        for i, om in enumerate(omegas):
            key = {"lit": {"path": f"/x/{i}.dng", "size": 1, "mtime_ns": 1}, "shadow": None}
            fh.write(json.dumps({"input": f"/x/{i}.dng", "ok": True, "key": key, "index": i,
                                 "time": f"2024-06-21T12:{i:02d}:00+00:00", "sun_solid_angle_sr": om,
                                 "sun_solid_angle_ci95_sr": [om * 0.97, om * 1.03], "sun_fraction": 0.85,
                                 "ratio_lit_shadow": 6.6, "sun_zenith_deg": 30.0}) + "\n")
        fh.write('{"input": "/x/torn.dng", "ok": tr')
    assert cli(["summarize", str(path), "--json", "--plot", str(tmp_path / "p.png")]) == 0
    s = json.loads(capsys.readouterr().out)
    assert [o["input"] for o in s["outliers"]] == ["/x/17.dng"]
    assert s["sun_solid_angle_sr"]["median"] == pytest.approx(float(np.median(omegas)), rel=1e-12)
    mad = float(np.median(np.abs(omegas - np.median(omegas))))
    assert s["sun_solid_angle_sr"]["robust_sigma"] == pytest.approx(1.4826 * mad, rel=1e-12)
    assert s["damaged_lines"] == 1 and s["rows"] == 30
    assert (tmp_path / "p.png").stat().st_size > 1000
    assert cli(["summarize", str(path)]) == 0
    assert "outliers (1)" in capsys.readouterr().out

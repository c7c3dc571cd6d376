"""sunshade.app.batch.tasks: how a folder's files pair up into tasks."""

from __future__ import annotations

from sunshade.app.batch.tasks import pair_files


def test_pairing_convention(tmp_path):
    names = ["a_lit.dng", "a_shadow.dng", "b-lit.exr", "b-shadow.exr", "sunlit.dng", "c_lit.dng",
             "lit.dng", "shadow.dng", "x.LIT.tif", "x.SHADOW.tif"]
    (tmp_path / "truth.json").write_text("{}")
    (tmp_path / "a_truth.json").write_text("{}")
    paths = [tmp_path / n for n in names]
    got = {lit.name: (sh.name if sh else None, truth.name if truth else None, problem is not None)
           for lit, sh, truth, problem in pair_files(paths)}
    assert got == {"a_lit.dng": ("a_shadow.dng", "a_truth.json", False),
                   "b-lit.exr": ("b-shadow.exr", None, False),
                   "sunlit.dng": (None, None, False),  # a single frame: 'lit' is part of a word
                   "c_lit.dng": (None, None, True),  # no partner: an error row, not silence
                   "lit.dng": ("shadow.dng", "truth.json", False),
                   "x.LIT.tif": ("x.SHADOW.tif", None, False)}

"""sunshade.io.atomic: outputs are written atomically, with normal permissions, never over an input."""

from __future__ import annotations

import os
import shutil
import stat

import pytest


def test_atomic_write_keeps_the_old_file_on_failure(tmp_path):
    from sunshade.io.atomic import atomic_path

    out = tmp_path / "out" / "result.json"  # its folder is made
    with atomic_path(out) as tmp:
        tmp.write_text('{"omega": 6.8e-05}\n')
    assert out.read_text() == '{"omega": 6.8e-05}\n'
    with pytest.raises(RuntimeError):
        with atomic_path(out) as tmp:
            tmp.write_text('{"omeg')
            raise RuntimeError("killed half-way")
    assert out.read_text() == '{"omega": 6.8e-05}\n'
    assert sorted(p.name for p in out.parent.iterdir()) == ["result.json"]


def test_atomic_write_gives_normal_permissions(tmp_path):
    from sunshade.io.atomic import atomic_path

    old = os.umask(0o022)
    p = tmp_path / "mask.png"
    try:
        with atomic_path(p) as tmp:
            tmp.write_bytes(b"\x89PNG")
    finally:
        os.umask(old)
    assert stat.S_IMODE(p.stat().st_mode) == 0o644


def test_outputs_never_overwrite_an_input(tmp_path, seeds):
    from sunshade.errors import UsageError
    from sunshade.io.atomic import atomic_path, ensure_not_input

    img = tmp_path / "lit.dng"
    shutil.copy(seeds["dng"], img)
    before = img.read_bytes()
    link = tmp_path / "report.json"
    link.symlink_to(img)
    for target in (img, tmp_path / "." / "lit.dng", link):
        with pytest.raises(UsageError, match="one of the input files"):
            with atomic_path(target, inputs=[img]) as tmp:
                tmp.write_text("{}")
    assert img.read_bytes() == before
    assert ensure_not_input(tmp_path / "report2.json", [img, None]) == tmp_path / "report2.json"


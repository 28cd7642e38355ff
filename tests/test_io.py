"""Atomic writes: a failed write leaves the previous file intact and no temporary behind."""

import pytest

from meshtwin._io import atomic_write


def test_success_replaces(tmp_path):
    f = tmp_path / "sub" / "a.txt"
    with atomic_write(f) as fh:
        fh.write("one")
    assert f.read_text() == "one"
    with atomic_write(f, "wb") as fh:
        fh.write(b"two")
    assert f.read_bytes() == b"two"


def test_failure_keeps_old_content(tmp_path):
    f = tmp_path / "a.txt"
    f.write_text("old")
    with pytest.raises(RuntimeError), atomic_write(f) as fh:
        fh.write("half")
        raise RuntimeError("boom")
    assert f.read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt"]


def test_bad_mode(tmp_path):
    with pytest.raises(ValueError, match="mode"), atomic_write(tmp_path / "x", "a"):
        pass

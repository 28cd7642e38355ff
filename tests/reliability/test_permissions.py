"""Written files get the permissions the umask gives (``0666 & ~umask``, folders ``0777 &
~umask``), not the 0600 / 0700 of ``tempfile.mkstemp`` / ``mkdtemp`` they are staged through."""

import os
import stat
from contextlib import contextmanager

import pytest

from meshtwin._io import atomic_write, make_temp_dir, staged_folder, swap_in, umask
from meshtwin.cli import main


@contextmanager
def _umask(mask: int):
    old = os.umask(mask)
    try:
        yield
    finally:
        os.umask(old)


def _mode(path) -> int:
    return stat.S_IMODE(os.stat(path).st_mode)


def _modes(root) -> dict:
    """Mode of ``root`` and of everything under it, by relative path."""
    out = {".": _mode(root)}
    for p in root.rglob("*"):
        out[str(p.relative_to(root))] = _mode(p)
    return out


@pytest.mark.parametrize("mask", [0o022, 0o027, 0o077])
def test_the_helpers_follow_the_umask(tmp_path, mask):
    with _umask(mask):
        assert umask() == mask
        with atomic_write(tmp_path / "a.txt") as f:
            f.write("x")
        folder = make_temp_dir(".stage.", tmp_path)
        (folder / "b.bin").write_bytes(b"y")
        swap_in(folder, tmp_path / "final")
        with staged_folder(tmp_path / "new" / "staged") as stage:
            (stage / "c.txt").write_text("z")
    assert _mode(tmp_path / "a.txt") == 0o666 & ~mask
    assert _mode(tmp_path / "final") == 0o777 & ~mask
    assert _mode(tmp_path / "new" / "staged") == 0o777 & ~mask
    assert _mode(tmp_path / "new" / "staged" / "c.txt") == 0o666 & ~mask


def test_command_outputs_get_normal_permissions(tiny_dataset, tiny_file, tmp_path):
    """Before: twin folders were 0700 and twin.json, site.json, the CSV ... 0600."""
    with _umask(0o022):
        twin, sim, data = tmp_path / "twin", tmp_path / "sim", tmp_path / "data"
        assert main(["build", str(tiny_dataset), "--index", "1", "--out", str(twin)]) == 0
        assert main(["simulate", str(twin), "--out", str(sim)]) == 0
        argv = ["synth", str(tiny_file), "--samples", "1", "--workers", "1", "--out", str(data)]
        assert main(argv) == 0
    for root in (twin, sim, data):
        modes = _modes(root)
        wrong = {
            name: oct(mode)
            for name, mode in modes.items()
            if mode != (0o755 if (root / name).is_dir() else 0o644)
        }
        assert not wrong, (root.name, wrong)
    assert {"twin.json", "points.npz", "sionna"} <= set(_modes(twin))
    assert {"site.json", "tiny.csv", "fingerprint.json", ".records"} <= set(_modes(data))

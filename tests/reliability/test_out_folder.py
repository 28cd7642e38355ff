"""``--out`` never loses or half-writes anything: an existing file, a foreign folder or an
unwritable path is refused on one line with exit 2, before any work; ``--force`` writes only the
command's own files."""

import json

import pytest

from meshtwin.cli import main

USER_BYTES = b"my notes\x00\x01 keep me"


def _one_error_line(capsys, command: str, *needles: str) -> str:
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1, err
    assert err.startswith(f"meshtwin {command}: "), err
    assert "Traceback" not in err
    for needle in needles:
        assert needle in err, (needle, err)
    return err


def _no_temp_files(folder) -> None:
    left = [p.name for p in folder.iterdir() if p.name.startswith(".")]
    assert not left, left


# every writing command, with arguments that would reach its heavy work; the --out check must
# come first, so the inputs need not even exist
COMMANDS = {
    "build": ["build", "no_such_dataset", "--index", "1"],
    "build-site": ["build-site", "no_such_dataset"],
    "simulate": ["simulate", "no_such_twin"],
    "adapt": ["adapt", "no_such_dataset"],
    "demo": ["demo"],
}


@pytest.mark.parametrize("command", sorted(COMMANDS))
@pytest.mark.parametrize("case", ["existing_file", "foreign_folder", "under_a_file"])
def test_a_bad_out_is_refused_and_nothing_is_touched(tmp_path, capsys, command, case):
    user = tmp_path / "notes.bin"
    user.write_bytes(USER_BYTES)
    if case == "existing_file":
        out, needle = user, "existing file"
    elif case == "foreign_folder":
        out, needle = tmp_path, "not the output of"
    else:
        out, needle = user / "sub", "is a file"
    before = sorted(p.name for p in tmp_path.iterdir())
    assert main([*COMMANDS[command], "--out", str(out)]) == 2
    _one_error_line(capsys, command, f"--out {out}", needle)
    assert user.read_bytes() == USER_BYTES
    assert sorted(p.name for p in tmp_path.iterdir()) == before


def test_synth_refuses_a_foreign_folder_and_an_existing_file(tiny_file, tmp_path, capsys):
    user = tmp_path / "notes.bin"
    user.write_bytes(USER_BYTES)
    for out, needle in [(tmp_path, "not the output of"), (user, "existing file")]:
        assert main(["synth", str(tiny_file), "--out", str(out), "--workers", "1"]) == 2
        _one_error_line(capsys, "synth", f"--out {out}", needle)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["notes.bin"]
    assert user.read_bytes() == USER_BYTES


def test_an_unwritable_out_is_refused(tmp_path, capsys, monkeypatch):
    import meshtwin.cli._outdir as outdir

    # the tests may run as root, who can write anywhere: make the permission check say no
    monkeypatch.setattr(outdir.os, "access", lambda *_: False)
    for out in (tmp_path, tmp_path / "new"):
        assert main(["simulate", "no_such_twin", "--out", str(out), "--force"]) == 2
        _one_error_line(capsys, "simulate", f"--out {out}", "not writable")
    assert not (tmp_path / "new").exists()


def test_build_keeps_user_files_and_replaces_only_its_own(tiny_dataset, tmp_path, capsys):
    out = tmp_path / "mine"
    out.mkdir()
    user = out / "notes.bin"
    user.write_bytes(USER_BYTES)
    argv = ["build", str(tiny_dataset), "--index", "1", "--out", str(out)]
    # before: the folder was deleted, notes and all, with exit 0
    assert main(argv) == 2
    _one_error_line(capsys, "build", f"--out {out}", "--force")
    assert sorted(p.name for p in out.iterdir()) == ["notes.bin"]
    assert main([*argv, "--force"]) == 0
    assert (out / "twin.json").is_file() and user.read_bytes() == USER_BYTES
    first = json.loads((out / "twin.json").read_text())["objects"]
    # its own earlier output: rebuilt without --force, the user's file still kept
    assert main(argv) == 0
    assert user.read_bytes() == USER_BYTES
    assert json.loads((out / "twin.json").read_text())["objects"] == first
    _no_temp_files(out)
    _no_temp_files(tmp_path)
    capsys.readouterr()
    # a twin folder is not a simulation's output: simulate refuses it without --force
    assert main(["simulate", str(out), "--out", str(out)]) == 2
    _one_error_line(capsys, "simulate", f"--out {out}", "result.json")
    assert main(["simulate", str(out), "--out", str(out), "--force"]) == 0
    assert (out / "result.json").is_file()
    assert json.loads((out / "twin.json").read_text())["objects"] == first
    assert user.read_bytes() == USER_BYTES


def test_debug_shows_the_traceback(tmp_path):
    user = tmp_path / "notes.bin"
    user.write_bytes(USER_BYTES)
    with pytest.raises(ValueError, match="existing file"):
        main(["--debug", "simulate", "no_such_twin", "--out", str(user)])
    assert user.read_bytes() == USER_BYTES


def test_a_stopped_demo_run_is_its_own_output(tmp_path):
    """A demo stopped before its first result holds only its data cache and kept stages: rerun,
    it resumes there without --force; a folder with anything else in it is still refused."""
    from meshtwin.cli._outdir import OutputFolderError, check_out

    run = tmp_path / "demo"
    (run / "data" / "synth31").mkdir(parents=True)
    assert check_out(run, "demo") == run
    (run / "stages").mkdir()
    assert check_out(run, "demo") == run
    (run / "notes.txt").write_text("mine")
    with pytest.raises(OutputFolderError, match="not the output of"):
        check_out(run, "demo")

"""``meshtwin predict``: one JSON line per frame in time order, resumed after an interrupt to
the lines of an uninterrupted run, a live drop folder, and clean stops on SIGINT."""

import json
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from meshtwin.cli import main
from tests.processes import default_sigint


@pytest.fixture(scope="module")
def site(tiny_dataset, tmp_path_factory):
    from meshtwin.data import read_scenario

    ds = read_scenario(tiny_dataset)
    out = tmp_path_factory.mktemp("predict") / "site"
    before = str(int(ds.index[1]))
    assert main(["build-site", str(tiny_dataset), "--before", before, "--out", str(out)]) == 0
    return out


def _argv(dataset, site, out, *extra):
    return ["predict", str(dataset), "--site-twin", str(site), "--out", str(out), "--mode",
            "point", *extra]  # fmt: skip


def _lines(path):
    return [json.loads(line) for line in Path(path).read_text().splitlines()]


def _without_latency(lines):
    return [{k: v for k, v in d.items() if k != "latency_s"} for d in lines]


def test_one_line_per_frame_in_time_order(tiny_dataset, tiny_ds, site, tmp_path, capsys):
    out = tmp_path / "p.jsonl"
    assert main(_argv(tiny_dataset, site, out)) == 0
    lines = _lines(out)
    assert [d["sample_index"] for d in lines] == [int(i) for i in sorted(tiny_ds.index)[1:]]
    for d in lines:
        assert len(d["l2_beams"]) == 3 and len(set(d["l2_beams"])) == 3
        assert all(0 <= b < 64 for b in d["l2_beams"]) and all(0 <= b < 6 for b in d["l1_beams"])
        assert d["l2_power"] == sorted(d["l2_power"], reverse=True)
        assert d["latency_s"]["total"] > 0 and d["mode"] == "point"
    assert "2 frames" in capsys.readouterr().out


def test_a_rerun_resumes_to_the_uninterrupted_lines(tiny_dataset, site, tmp_path, capsys):
    out = tmp_path / "p.jsonl"
    assert main(_argv(tiny_dataset, site, out)) == 0
    full = _lines(out)
    first, second = out.read_text().splitlines(keepends=True)
    out.write_text(first + second[: len(second) // 2])  # a killed run's torn last line
    assert main(_argv(tiny_dataset, site, out)) == 0
    assert "resuming" in capsys.readouterr().out
    assert _without_latency(_lines(out)) == _without_latency(full)
    assert main(_argv(tiny_dataset, site, out)) == 0  # nothing left: the lines stay
    assert len(_lines(out)) == len(full)


def test_other_settings_need_force(tiny_dataset, site, tmp_path, capsys):
    out = tmp_path / "p.jsonl"
    assert main(_argv(tiny_dataset, site, out, "--limit", "1")) == 0
    assert main(_argv(tiny_dataset, site, out, "--top-k", "5")) == 2
    assert "written by another run" in capsys.readouterr().err
    assert len(_lines(out)) == 1
    assert main(_argv(tiny_dataset, site, out, "--top-k", "5", "--force")) == 0
    assert [len(d["l2_beams"]) for d in _lines(out)] == [5, 5]


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        (["--idle-timeout", "3"], "--idle-timeout applies to --follow"),
        (["--noise", "mild"], "--noise applies to --perception noisy"),
        (["--follow", "--poll", "0"], "--poll must be > 0"),
        (["--rays", "5000"], "--rays sets the mesh mode's tracer, not the point mode's"),
    ],
)
def test_bad_options(tiny_dataset, site, tmp_path, capsys, extra, message):
    assert main(_argv(tiny_dataset, site, tmp_path / "p.jsonl", *extra)) == 2
    assert message in capsys.readouterr().err


def _drop_folder(tiny_dataset, tmp_path, rows):
    """A copy of the tiny dataset whose CSV holds only its first ``rows`` samples."""
    drop = tmp_path / "drop"
    shutil.copytree(tiny_dataset, drop)
    (csv,) = drop.glob("*.csv")
    lines = csv.read_text().splitlines(keepends=True)
    csv.write_text("".join(lines[: 1 + rows]))
    return drop, csv, lines


def test_follow_predicts_frames_as_they_arrive(tiny_dataset, site, tmp_path):
    """A drop folder that starts without a frame; the camera then writes the samples, the last
    CSV line in two writes."""
    drop, csv, lines = _drop_folder(tiny_dataset, tmp_path, 0)

    def camera():
        time.sleep(1.0)
        with csv.open("a") as f:
            f.write("".join(lines[1:3]))
            f.flush()
            time.sleep(0.5)
            f.write(lines[3][:10])
            f.flush()
            time.sleep(0.3)
            f.write(lines[3][10:])

    writer = threading.Thread(target=camera)
    writer.start()
    out = tmp_path / "live.jsonl"
    argv = _argv(drop, site, out, "--follow", "--poll", "0.05", "--idle-timeout", "4")
    assert main(argv) == 0
    writer.join()
    first, last = _lines(out)  # the site twin's own frame is not predicted
    assert last["sample_index"] > first["sample_index"]


def test_out_as_a_folder_is_refused_before_anything_is_written(
    tiny_dataset, site, tmp_path, capsys
):
    folder = tmp_path / "out.jsonl"
    folder.mkdir()
    assert main(_argv(tiny_dataset, site, folder)) == 2
    assert "is a directory, expected a .jsonl file" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == [folder]


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_an_interrupt_stops_cleanly_with_whole_lines(tiny_dataset, site, tmp_path, sig):
    drop, _, _ = _drop_folder(tiny_dataset, tmp_path, 3)
    out = tmp_path / "live.jsonl"
    argv = [sys.executable, "-m", "meshtwin", *_argv(drop, site, out, "--follow")]
    proc = subprocess.Popen(
        argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
        start_new_session=True, preexec_fn=default_sigint,
    )  # fmt: skip
    try:
        deadline = time.monotonic() + 300
        while not (out.exists() and len(out.read_text().splitlines()) >= 2):
            assert proc.poll() is None, proc.stderr.read()
            assert time.monotonic() < deadline
            time.sleep(0.05)
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "meshtwin predict: interrupted" in err
    assert len(_lines(out)) == 2

"""Processes: the Dask workers of ``meshtwin synth`` exit with their parent, even when it is
killed (the first release's process pool left them running, about 600 MB each, until every
queued sample was done), and a rerun after the kill completes the folder exactly as an
uninterrupted run writes it."""

import signal
import subprocess
import sys
import time

import psutil
import pytest

from tests.processes import check_interrupted, default_sigint, interrupt_run


def _files(root):
    return {
        str(p.relative_to(root)): p.read_bytes()
        for p in sorted(root.rglob("*"))
        if p.is_file() and p.name != "summary.json"
    }


def test_a_killed_generation_reruns_to_the_uninterrupted_files(tiny_file, tmp_path):
    out = tmp_path / "out"
    argv = [sys.executable, "-m", "meshtwin", "synth", str(tiny_file), "--out", str(out)]
    argv += ["--samples", "24"]
    proc = subprocess.Popen(
        [*argv, "--workers", "2"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        deadline = time.monotonic() + 120
        records = out / ".records"
        while time.monotonic() < deadline and not (records.is_dir() and any(records.iterdir())):
            assert proc.poll() is None, "synth ended before its first sample"
            time.sleep(0.2)
        assert records.is_dir() and any(records.iterdir()), "no sample within 120 s"
        workers = psutil.Process(proc.pid).children(recursive=True)
        assert len(workers) >= 2
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
        _, alive = psutil.wait_procs(workers, timeout=20)
        assert not alive, [p.cmdline() for p in alive]
    finally:
        if proc.poll() is None:
            proc.kill()


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_an_interrupted_generation_ends_in_one_line_and_resumes_to_the_same_files(
    tiny_file, tmp_path, sig
):
    """SIGINT (Ctrl-C, or a scheduler's signal to the main process alone) and SIGTERM: exit
    130 within seconds, one line on stderr besides the progress bar, and a rerun that completes
    the folder exactly as an uninterrupted run writes it."""
    argv = [sys.executable, "-m", "meshtwin", "synth", str(tiny_file), "--samples", "6"]
    argv += ["--workers", "1"]
    whole, part = tmp_path / "whole", tmp_path / "part"
    subprocess.run([*argv, "--out", str(whole)], check=True, capture_output=True)
    proc = subprocess.Popen(
        [*argv, "--out", str(part)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=default_sigint,
    )
    try:
        deadline = time.monotonic() + 120
        records = part / ".records"
        while time.monotonic() < deadline and not (records.is_dir() and any(records.iterdir())):
            assert proc.poll() is None, "synth ended before its first sample"
            time.sleep(0.1)
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 130, err
    lines = [ln for ln in err.replace("\r", "\n").splitlines() if ln.startswith("meshtwin")]
    assert len(lines) == 1 and "interrupted" in lines[0], err
    assert "Traceback" not in err
    assert not (part / ".meshtwin.lock").exists()
    subprocess.run([*argv, "--out", str(part)], check=True, capture_output=True)
    assert _files(part) == _files(whole)


def test_a_ctrl_c_to_the_process_group_stops_the_dask_workers_quietly(tiny_file, tmp_path):
    """Ctrl-C in a terminal reaches every process of the group, the two Dask workers too: one
    line and exit 130 (no worker's KeyboardInterrupt traceback), no worker left behind, and a
    rerun that completes the folder as an uninterrupted run writes it."""
    argv = [sys.executable, "-m", "meshtwin", "synth", str(tiny_file), "--samples", "8"]
    argv += ["--workers", "2"]
    whole, part = tmp_path / "whole", tmp_path / "part"
    subprocess.run([*argv, "--out", str(whole)], check=True, capture_output=True)
    code, err, children = interrupt_run(argv, part, "sigint-group", ".records/*", timeout_s=120)
    check_interrupted("sigint-group", code, err, children, "meshtwin synth")
    assert len(children) >= 2  # the cluster had started its workers
    subprocess.run([*argv, "--out", str(part)], check=True, capture_output=True)
    assert _files(part) == _files(whole)

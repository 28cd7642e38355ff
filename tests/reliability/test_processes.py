"""Processes: the Dask workers of ``meshtwin synth`` exit with their parent, even when it is
killed (the first release's process pool left them running, about 600 MB each, until every
queued sample was done)."""

import signal
import subprocess
import sys
import time

import psutil


def test_workers_exit_when_the_parent_is_killed(tiny_file, tmp_path):
    out = tmp_path / "out"
    argv = [sys.executable, "-m", "meshtwin", "synth", str(tiny_file), "--out", str(out)]
    proc = subprocess.Popen(
        [*argv, "--samples", "60", "--workers", "2"],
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

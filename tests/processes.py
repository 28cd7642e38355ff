"""Helpers of the tests that start meshtwin processes and signal them."""

import os
import signal
import subprocess
import time
from pathlib import Path

import psutil


def default_sigint() -> None:
    """In the child before it runs (``subprocess.Popen(preexec_fn=...)``): SIGINT back to its
    default action. A process inherits an ignored SIGINT (a non-interactive shell starts its
    background jobs so, and pytest's children inherit it from such a pytest), and Python then
    leaves it ignored, as every Unix program does; the tests are of runs that Ctrl-C reaches."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


#: How each interrupt is sent: (signal, to the whole process group?).
INTERRUPTS = {
    "sigint-group": (signal.SIGINT, True),
    "sigint-main": (signal.SIGINT, False),
    "sigterm-group": (signal.SIGTERM, True),
    "sigterm-main": (signal.SIGTERM, False),
    "sigkill-main": (signal.SIGKILL, False),
}


def interrupt_run(argv, out: Path, how: str, after: str, timeout_s: float = 600) -> tuple:
    """Start the run, wait until a file matching ``after`` exists below ``out``, send the
    interrupt ``how`` (:data:`INTERRUPTS`), and return (exit status, stderr, the processes
    the run had started)."""
    sig, group = INTERRUPTS[how]
    proc = subprocess.Popen(
        [*argv, "--out", str(out)],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,  # its own process group, so that a group signal spares pytest
        preexec_fn=default_sigint,
    )
    try:
        deadline = time.monotonic() + timeout_s
        while not any(out.glob(after)):
            assert proc.poll() is None, f"the run ended before {after} appeared"
            assert time.monotonic() < deadline, f"no {after} within {timeout_s} s"
            time.sleep(0.05)
        assert proc.poll() is None, "the run ended before the interrupt"
        children = psutil.Process(proc.pid).children(recursive=True)
        if group:
            os.killpg(proc.pid, sig)
        else:
            proc.send_signal(sig)
        _, err = proc.communicate(timeout=90)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.communicate()
    return proc.returncode, err, children


def check_interrupted(how: str, code: int, err: str, children, prog: str) -> None:
    _, alive = psutil.wait_procs(children, timeout=30)
    assert not alive, [p.cmdline() for p in alive]
    if INTERRUPTS[how][0] == signal.SIGKILL:
        assert code == -signal.SIGKILL
        return
    assert code == 130, err[-2000:]
    assert "Traceback" not in err, err[-2000:]
    lines = [ln for ln in err.replace("\r", "\n").splitlines() if ln.startswith(prog)]
    assert len(lines) == 1 and "interrupted" in lines[0], err[-2000:]

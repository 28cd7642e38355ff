"""Helpers of the tests that start meshtwin processes and signal them."""

import signal


def default_sigint() -> None:
    """In the child before it runs (``subprocess.Popen(preexec_fn=...)``): SIGINT back to its
    default action. A process inherits an ignored SIGINT (a non-interactive shell starts its
    background jobs so, and pytest's children inherit it from such a pytest), and Python then
    leaves it ignored, as every Unix program does; the tests are of runs that Ctrl-C reaches."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)

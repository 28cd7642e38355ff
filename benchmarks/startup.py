"""Benchmark: what every process pays before its first piece of work.

Each figure is measured in a fresh Python process (so nothing is cached), median over repeats:

* ``import meshtwin.data``: the import that ``Site`` needs;
* ``Site(...)`` with the default (DeepSense-like) codebook, built from the shipped weights;
* the same codebook from the beam-width search (what a non-default codebook costs);
* ``meshtwin --help``: the command line's start-up.

    .venv/bin/python benchmarks/startup.py --repeats 5
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import subprocess
import sys
import time

_SNIPPETS = {
    "import meshtwin.data": "import meshtwin.data",
    "Site(...), default codebook": (
        "from meshtwin.data import Site\n"
        "t = time.perf_counter()\n"
        "Site('s', 33.42, -111.93, 4.0, 205.0)\n"
        "print(time.perf_counter() - t)"
    ),
    "beam-width search (non-default codebook)": (
        "from meshtwin.beams.hardware import _default_arguments, _search\n"
        "t = time.perf_counter()\n"
        "_search(*_default_arguments()[:-1])\n"
        "print(time.perf_counter() - t)"
    ),
}


def _timed(code: str) -> float:
    """Seconds: the snippet's own printed figure, or the whole process's wall time."""
    t0 = time.perf_counter()
    out = subprocess.run(
        [sys.executable, "-c", "import time\n" + code],
        check=True,
        capture_output=True,
        text=True,
    ).stdout.strip()
    wall = time.perf_counter() - t0
    return float(out.splitlines()[-1]) if out else wall


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=5, help="fresh processes per figure")
    args = parser.parse_args()
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores")
    for name, code in _SNIPPETS.items():
        runs = [_timed(code) for _ in range(args.repeats)]
        print(f"{name:45s} median {1e3 * statistics.median(runs):8.1f} ms")
    runs = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        subprocess.run(
            [sys.executable, "-m", "meshtwin", "--help"], check=True, capture_output=True
        )
        runs.append(time.perf_counter() - t0)
    print(f"{'meshtwin --help (whole process)':45s} median {1e3 * statistics.median(runs):8.1f} ms")


if __name__ == "__main__":
    main()

"""Shared by the benchmark scripts: generate a scenario with ``meshtwin synth`` in a subprocess,
so that the benchmarking process itself never loads Sionna."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path


def generate(scenario: Path, out: Path, samples: int, workers: int | None = None) -> Path:
    """Run ``meshtwin synth SCENARIO --out OUT --samples N [--workers K]``; returns ``out``."""
    cmd = [
        sys.executable,
        "-m",
        "meshtwin",
        "synth",
        str(scenario),
        "--out",
        str(out),
        "--samples",
        str(samples),
    ]
    if workers is not None:
        cmd += ["--workers", str(workers)]
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return out

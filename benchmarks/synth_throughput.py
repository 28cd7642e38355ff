"""Benchmark: synthetic-scenario generation throughput, time split and peak memory.

Generates ``--samples`` samples of a scenario at its full resolution (960x540 by default) with the
default worker processes into a temporary folder, polling the resident memory of the whole process
tree, and prints samples per minute, the per-sample split between ray tracing, rendering and I/O,
and the peak memory. With ``--blockage`` it also prints, for each scenario file given, the share of
samples whose line of sight is blocked (geometry only, every sample of the scenario).

    .venv/bin/python benchmarks/synth_throughput.py scenes/synth31.json --samples 60
    .venv/bin/python benchmarks/synth_throughput.py scenes/*.json --samples 0 --blockage
"""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
import threading
import time
from pathlib import Path


def _tree_rss_bytes(pid: int) -> int:
    """Resident memory of a process and all its descendants (Linux /proc)."""
    total, todo = 0, [pid]
    while todo:
        p = todo.pop()
        try:
            with open(f"/proc/{p}/status") as f:
                for line in f:
                    if line.startswith("VmRSS:"):
                        total += int(line.split()[1]) * 1024
            with open(f"/proc/{p}/task/{p}/children") as f:
                todo += [int(c) for c in f.read().split()]
        except (FileNotFoundError, ProcessLookupError):
            continue
    return total


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenarios", nargs="+", type=Path)
    parser.add_argument("--samples", type=int, default=60, help="samples to generate (0: none)")
    parser.add_argument("--workers", type=int, default=None)
    parser.add_argument("--blockage", action="store_true", help="report line-of-sight blockage")
    args = parser.parse_args()

    from meshtwin.parallel import ClusterConfig
    from meshtwin.synth.generate import generate_scenario
    from meshtwin.synth.los_report import line_of_sight_report
    from meshtwin.synth.scenario import load_scenario

    print(
        f"machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}"
    )
    for path in args.scenarios:
        scenario = load_scenario(path)
        if args.samples > 0:
            s = scenario.with_overrides(num_samples=args.samples)
            peak = [0]
            stop = threading.Event()

            def poll(peak=peak, stop=stop):
                while not stop.is_set():
                    peak[0] = max(peak[0], _tree_rss_bytes(os.getpid()))
                    time.sleep(0.2)

            thread = threading.Thread(target=poll, daemon=True)
            thread.start()
            with tempfile.TemporaryDirectory() as tmp:
                t0 = time.perf_counter()
                summary = generate_scenario(
                    s, Path(tmp) / s.name, cluster=ClusterConfig(workers=args.workers)
                )
                wall = time.perf_counter() - t0
            stop.set()
            thread.join()
            t = summary["mean_timings_s_per_sample"]
            work = sum(t.values())
            print(
                f"{s.name}: {s.num_samples} samples at {s.image.width_px}x{s.image.height_px} in "
                f"{wall:.1f} s = {60 * s.num_samples / wall:.1f} samples/min end to end "
                f"(incl. worker start-up); per sample in a worker: ray tracing "
                f"{t['ray_tracing']:.2f} s ({100 * t['ray_tracing'] / work:.0f} %), render "
                f"{t['render']:.2f} s ({100 * t['render'] / work:.0f} %), I/O {t['io']:.2f} s "
                f"({100 * t['io'] / work:.0f} %); peak memory {peak[0] / 2**30:.2f} GiB"
            )
        if args.blockage:
            rep = line_of_sight_report(scenario)
            print(
                f"{scenario.name}: line of sight blocked in {100 * rep['blocked_share']:.1f} % of "
                f"{rep['samples']} samples; blockers {rep['blocked_by_class']}"
            )


if __name__ == "__main__":
    main()

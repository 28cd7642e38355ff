"""Benchmark: ``meshtwin synth`` throughput on 1 and on K Dask workers, and a cost model.

Generates the same samples of one scenario three times into temporary folders: in this process on
one core (Dr.Jit limited to one thread), in this process as ``--workers 1`` runs (Dr.Jit on every
core), and on a LocalCluster of ``--workers K`` processes (one Dr.Jit thread each). Prints, for
each, the
end-to-end time (cluster start-up included), the steady-state rate (from the first finished sample
on), the peak resident memory of each worker process, the once-per-worker work (scenario context:
world build, ray-tracing scene, JIT of the first trace), the speed-up, and whether the two folders
are identical bit for bit. Then the cost model of docs/scaling.md for 8, 64 and 256 workers with
the measured figures.

    .venv/bin/python benchmarks/dask_scaling.py scenes/synth31.json --samples 24 --workers 2
"""

from __future__ import annotations

import argparse
import hashlib
import os
import platform
import tempfile
import threading
import time
from pathlib import Path


def _digest(root: Path) -> str:
    h = hashlib.sha256()
    for p in sorted(root.rglob("*")):
        if p.is_file() and p.name != "summary.json":
            h.update(str(p.relative_to(root)).encode())
            h.update(p.read_bytes())
    return h.hexdigest()


class _PeakRSS:
    """Polls the resident memory of this process's worker children [bytes], per process."""

    def __init__(self) -> None:
        import psutil

        self._me = psutil.Process()
        self.peak: dict[int, int] = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        import psutil

        while not self._stop.is_set():
            for p in self._me.children(recursive=True):
                try:
                    if "spawn_main" in " ".join(p.cmdline()):
                        self.peak[p.pid] = max(self.peak.get(p.pid, 0), p.memory_info().rss)
                except psutil.NoSuchProcess:
                    pass
            self.peak[0] = max(self.peak.get(0, 0), self._me.memory_info().rss)
            time.sleep(0.25)

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self._stop.set()
        self._thread.join()


def _run(scenario, root: Path, workers: int) -> dict:
    from meshtwin.parallel import ClusterConfig
    from meshtwin.synth.generate import generate_scenario

    stamps: list[float] = []
    t0 = time.perf_counter()
    with _PeakRSS() as rss:
        summary = generate_scenario(
            scenario,
            root,
            cluster=ClusterConfig(workers=workers),
            progress=lambda n: stamps.extend([time.perf_counter()] * n),
        )
    wall = time.perf_counter() - t0
    n = len(stamps)
    steady = 60.0 * (n - 1) / (stamps[-1] - stamps[0]) if n > 1 else float("nan")
    workers_rss = [v for k, v in rss.peak.items() if k != 0]
    return {
        "wall_s": wall,
        "first_s": stamps[0] - t0,
        "end_to_end_per_min": 60.0 * n / wall,
        "steady_per_min": steady,
        "per_sample_s": summary["mean_timings_s_per_sample"],
        "worker_rss_gib": [v / 2**30 for v in workers_rss] or [rss.peak.get(0, 0) / 2**30],
        "digest": _digest(root),
    }


def _once_per_worker_s(scenario) -> tuple[float, float, float]:
    """(context build, first sample, a later sample) [s] in a fresh state of this process."""
    from meshtwin.synth import generate as gen

    gen._CONTEXTS.clear()
    t0 = time.perf_counter()
    gen._context(scenario)
    t1 = time.perf_counter()
    gen.simulate_sample(scenario, 0)
    t2 = time.perf_counter()
    gen.simulate_sample(scenario, 1)
    t3 = time.perf_counter()
    return t1 - t0, t2 - t1, t3 - t2


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("scenario", type=Path)
    p.add_argument("--samples", type=int, default=24, help="samples per run (24)")
    p.add_argument("--workers", type=int, default=2, help="workers of the parallel run (2)")
    a = p.parse_args()

    from meshtwin.synth.scenario import load_scenario

    s = load_scenario(a.scenario).with_overrides(num_samples=a.samples)
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} cores, Python "
        f"{platform.python_version()}; {s.name}: {a.samples} samples at "
        f"{s.image.width_px}x{s.image.height_px}"
    )
    ctx_s, first_s, later_s = _once_per_worker_s(s)
    print(
        f"once per worker: scenario context (world, RT scene) {ctx_s:.2f} s; first sample "
        f"{first_s:.2f} s vs a later one {later_s:.2f} s (JIT {max(first_s - later_s, 0):.2f} s)"
    )
    from meshtwin._sionna import set_jit_threads

    runs = {}
    cores = os.cpu_count() or 1
    with tempfile.TemporaryDirectory() as tmp:
        # one worker on one core (Dr.Jit limited to one thread): the unit the cost model scales
        set_jit_threads(1)
        runs["core"] = _run(s, Path(tmp) / "core", 1)
        set_jit_threads(cores)
        for k in ("core", 1, a.workers):
            if k != "core":
                runs[k] = _run(s, Path(tmp) / f"w{k}", k)
            r = runs[k]
            t = r["per_sample_s"]
            name = "workers=1, one core" if k == "core" else f"workers={k}"
            print(
                f"{name}: {r['wall_s']:.1f} s end to end ({r['end_to_end_per_min']:.1f} "
                f"samples/min, first sample after {r['first_s']:.1f} s), steady "
                f"{r['steady_per_min']:.1f} samples/min; per sample ray tracing "
                f"{t['ray_tracing']:.2f} s, render {t['render']:.2f} s, I/O {t['io']:.2f} s; "
                f"peak memory per worker "
                + ", ".join(f"{g:.2f}" for g in r["worker_rss_gib"])
                + " GiB"
            )
    one, many, core = runs[1], runs[a.workers], runs["core"]
    for base, label in ((one, "1 worker (Dr.Jit on every core)"), (core, "1 worker on one core")):
        print(
            f"speed-up of {a.workers} workers vs {label}: end to end "
            f"{many['end_to_end_per_min'] / base['end_to_end_per_min']:.2f}x, steady "
            f"{many['steady_per_min'] / base['steady_per_min']:.2f}x"
        )
    print(f"files identical in all runs: {one['digest'] == many['digest'] == core['digest']}")
    per_sample = 60.0 / core["steady_per_min"]
    startup = many["first_s"] - per_sample
    print(
        f"cost model inputs: per-sample time on one core t = {per_sample:.2f} s, start-up of a "
        f"cluster and its workers s = {startup:.1f} s"
    )
    for n_workers in (8, 64, 256):
        for samples in (2400, 48_000):
            wall = startup + per_sample * -(-samples // n_workers)
            print(
                f"  {n_workers:>3} workers, {samples:>6} samples: about {wall / 60:.1f} min "
                f"({samples * per_sample / wall:.0f}x one worker; before scheduler and "
                f"filesystem limits)"
            )


if __name__ == "__main__":
    main()

"""Benchmark: twin creation from one 960x540 image with oracle perception.

Generates a few samples of a scenario with ``meshtwin synth`` in a subprocess (so this process
never loads Sionna), then builds the twin of each sample several times (with
``meshtwin.workflows.twin_for_sample``, what ``meshtwin build`` runs) and prints the time per
stage (median over repeats after one warm-up; the first, cold build includes importing open3d),
the objects and triangles, and this process's peak resident memory.

    .venv/bin/python benchmarks/twin_build.py scenes/synth32.json --samples 3 --repeats 5
"""

from __future__ import annotations

import argparse
import os
import platform
import tempfile
import time
from pathlib import Path

from _common import generate


def _peak_rss_gib() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) / 2**20
    return float("nan")


def time_builds(ds, row: int, repeats: int, config, scratch: Path):
    """Build the twin of dataset row ``row`` ``repeats + 1`` times as ``meshtwin build`` does
    (:func:`meshtwin.workflows.twin_for_sample`: the sample's last UE fix and its track).

    Returns
    -------
    (list of list of float, DigitalTwin)
        Per build: perception, reconstruction, meshing, exports and perception-to-twin seconds;
        and the last twin.
    """
    from meshtwin.perception.oracle import oracle_perception
    from meshtwin.workflows import twin_for_sample

    k = ds.site.camera.intrinsics
    rows = []
    for _ in range(repeats + 1):
        t0 = time.perf_counter()
        per = oracle_perception(ds.sidecar_paths[row], (k.height_px, k.width_px))
        t1 = time.perf_counter()
        twin = twin_for_sample(ds, row, meshing=config, perceived=per)
        t2 = time.perf_counter()
        twin.save(scratch / "twin")
        t3 = time.perf_counter()
        tim = twin.info["timings_s"]
        rows.append([t1 - t0, tim["reconstruction"], tim["meshing"], t3 - t2, t2 - t0])
    return rows, twin


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario", type=Path)
    parser.add_argument("--samples", type=int, default=3)
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--solid", action="store_true", help="closed solids instead of surfaces")
    args = parser.parse_args()

    with tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp) / "data"
        generate(args.scenario, data, args.samples, workers=1)
        import numpy as np

        from meshtwin.data import read_scenario
        from meshtwin.reconstruct.meshing import MeshingConfig

        ds = read_scenario(data)
        site = ds.site
        shape = (site.camera.intrinsics.height_px, site.camera.intrinsics.width_px)
        config = MeshingConfig(solid=args.solid)
        print(
            f"machine: {platform.machine()}, {os.cpu_count()} cores, Python "
            f"{platform.python_version()}; image {shape[1]}x{shape[0]}, oracle perception"
        )
        cold = None
        for row in range(len(ds)):
            rows, twin = time_builds(ds, row, args.repeats, config, Path(tmp))
            cold = rows[0][4] if cold is None else cold
            med = np.median(np.array(rows[1:]), axis=0)
            s = twin.summary()
            print(
                f"sample {int(ds.index[row])}: {s['objects']} objects, {s['triangles']} "
                f"triangles; perception {med[0]:.3f} s, reconstruction {med[1]:.3f} s, "
                f"meshing {med[2]:.3f} s -> twin in {med[4]:.2f} s; exports {med[3]:.3f} s"
            )
        print(
            f"first (cold) build incl. importing open3d: {cold:.2f} s; "
            f"peak memory {_peak_rss_gib():.2f} GiB"
        )


if __name__ == "__main__":
    main()

"""Benchmark: per-frame twins vs a site twin plus per-frame dynamics, in mesh mode.

Builds a site twin from the first ``--frames`` rows of a synthetic dataset (ground-truth
sidecars), then for ``--rows`` later rows (evenly spaced) ranks the L2 beams by the mesh mode's
powers three ways: the per-frame twin (:func:`meshtwin.workflows.twin_for_sample`), the site twin
plus the frame's dynamics with a rebuilt scene, and the same with the persistent scene edited
(:class:`meshtwin.sitetwin.scene.SiteScene`). Every twin is meshed like the benchmark's
``dt_mesh`` (amodal completion, the UE's car, the UE's direction from the image; ``--visible``:
the visible surfaces only). Prints DBA, top-1, top-3 and the median seconds per frame of the
perception (reading the sidecars, shared by the three ways and timed once), the twin (the
dynamic objects only, on a site twin) and the simulation (trace and beams), and the time to build
a site twin from ``--build-frames`` rows.

    .venv/bin/python benchmarks/site_twin.py data/synth31 --frames 30 --rows 15
"""

from __future__ import annotations

import argparse
import os
import platform
import time
from pathlib import Path

import numpy as np


def _rank(powers) -> np.ndarray:
    return np.argsort(-np.asarray(powers), axis=1)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dataset", type=Path)
    parser.add_argument("--frames", type=int, default=30, help="frames of the site twin")
    parser.add_argument("--rows", type=int, default=15, help="later rows to predict")
    parser.add_argument("--build-frames", type=int, default=50, help="frames of the timed build")
    parser.add_argument("--perception", default="oracle", choices=["oracle", "noisy"])
    parser.add_argument("--noise", default="mild")
    parser.add_argument("--quantile", type=float, default=0.8)
    parser.add_argument("--max-depth", type=int, default=2)
    parser.add_argument("--samples-per-src", type=int, default=50_000)
    parser.add_argument(
        "--visible", action="store_true", help="visible-surface twins (no completion steps)"
    )
    args = parser.parse_args()

    from meshtwin.data import read_scenario
    from meshtwin.metrics import best_beam, dba_score, top_k_accuracy
    from meshtwin.propagation.sionna_mesh import MeshSimConfig, MeshSimulator
    from meshtwin.reconstruct.meshing import MeshingConfig
    from meshtwin.sitetwin import rows_before, site_twin_for_dataset, twin_for_sample_with_site
    from meshtwin.sitetwin.scene import SiteScene
    from meshtwin.workflows import sample_perception, twin_for_sample

    ds = read_scenario(args.dataset)
    site, per, noise = ds.site, args.perception, args.noise
    k = site.camera.intrinsics
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} cores, load {os.getloadavg()[0]:.1f}; "
        f"{ds.name}: {len(ds)} rows, {k.width_px}x{k.height_px} px; perception {per}"
    )
    cfg = MeshSimConfig.of(max_depth=args.max_depth, samples_per_src=args.samples_per_src)
    meshing = MeshingConfig()
    if not args.visible:  # the benchmark's dt_mesh twin
        meshing = MeshingConfig(completion="amodal", ue_body=True, ue_from_image=True)
    print(f"meshing: {meshing}")
    st = site_twin_for_dataset(
        ds,
        rows_before(ds.index, num_frames=args.frames),
        per,
        noise,
        quantile=args.quantile,
        meshing=meshing,
    )
    s = st.summary()
    print(
        f"site twin: {s['frames']} frames, {s['objects']} objects {s['objects_per_class']}, "
        f"{100 * s['unknown_pixel_share']:.2f} % pixels unknown"
    )
    rows = np.linspace(args.frames, len(ds) - 1, args.rows).astype(int)
    true = best_beam(ds.powers[rows])
    scene = SiteScene(st, site.l2, site.l1, cfg)
    warm = twin_for_sample(ds, int(rows[0]), meshing=meshing)
    MeshSimulator(warm, site.l2, site.l1, cfg).simulate()  # warm-up (Dr.Jit compiles its kernels)
    ways = ("per-frame twin", "site twin, scene rebuilt", "site twin, scene edited")
    powers = {w: [] for w in ways}
    times = {w: [] for w in ways}
    perceive_s = []
    for r in rows:
        t0 = time.perf_counter()
        perceived = sample_perception(ds, int(r), per, noise, 0)
        perceive_s.append(time.perf_counter() - t0)
        for w in ways:
            t0 = time.perf_counter()
            if w == ways[0]:
                twin = twin_for_sample(ds, int(r), per, noise, 0, meshing, perceived=perceived)
            else:
                twin = twin_for_sample_with_site(
                    ds, int(r), st, per, noise, 0, meshing, perceived=perceived
                )
            t1 = time.perf_counter()
            if w == ways[2]:
                res = scene.simulate(twin)
            else:
                res = MeshSimulator(twin, site.l2, site.l1, cfg).simulate()
            powers[w].append(res.l2_powers)
            times[w].append((t1 - t0, time.perf_counter() - t1))
    print(f"perception (sidecars read, {per}): median {np.median(perceive_s):.3f} s per frame")
    for w in ways:
        rk = _rank(powers[w])
        t = np.median(np.array(times[w]), axis=0)
        print(
            f"{w:26s} DBA {dba_score(rk[:, :3], true):.3f}  top-1 {top_k_accuracy(rk, true):.3f}  "
            f"top-3 {top_k_accuracy(rk, true, 3):.3f}  median s/frame: twin {t[0]:.3f}, "
            f"simulation {t[1]:.3f}, twin + simulation {t.sum():.3f}"
        )
    t0 = time.perf_counter()
    big_rows = rows_before(ds.index, num_frames=args.build_frames)
    big = site_twin_for_dataset(ds, big_rows, per, noise, meshing=meshing)
    stages = ", ".join(f"{n} {v:.2f} s" for n, v in big.provenance["timings_s"].items())
    print(f"site twin from {args.build_frames} frames: {time.perf_counter() - t0:.2f} s ({stages})")


if __name__ == "__main__":
    main()

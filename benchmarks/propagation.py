"""Benchmark: the two simulators and the adaptation.

1. Point mode (the paper's Alg. 1) as the pipeline runs it: ``simulate_point`` on one twin per
   call (what ``meshtwin simulate``, ``adapt`` and the benchmark call), timed on the twins of
   step 2; beside it the batched kernel ``angular_profile`` on ``--point-samples`` UE positions
   with 10 reflectors each, which no command calls (an upper bound for batched use).
2. Mesh mode (Sionna RT on the twin, depth 2, diffuse scattering and diffraction) on twins built
   with oracle perception from ``--samples`` generated samples of a scenario: seconds per sample
   (a new twin per sample, so the scene build is included) and the ratio to the ground-truth
   generator's ray-tracing time per sample; and the share of samples whose best beam the mesh
   mode reproduces (exactly, and within one beam), with the point mode's share beside it.
3. Fitting the linear map M on 100 calibration profiles (SGD as the paper, and ridge).

    .venv/bin/python benchmarks/propagation.py scenes/synth31.json --samples 20
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
import time
from pathlib import Path

import numpy as np
from _common import generate

#: Calls of simulate_point per twin in the timing (its median over the twins is reported).
POINT_REPEATS = 200


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario", type=Path)
    parser.add_argument("--samples", type=int, default=20)
    parser.add_argument("--point-samples", type=int, default=100_000)
    args = parser.parse_args()
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}"
    )

    from meshtwin.adapt.linear import fit_linear
    from meshtwin.beams import unit_peak
    from meshtwin.propagation.point_reflector import angular_profile

    rng = np.random.default_rng(0)
    n = args.point_samples
    ue = rng.uniform([5, -25, -4], [40, 25, -2], (n, 3))
    refl = rng.uniform([3, -30, -5], [50, 30, 3], (n, 10, 3))
    gamma = rng.choice([0.3, 0.6, 1.0], (n, 10))
    angular_profile(ue[:100], refl[:100], gamma[:100])
    t0 = time.perf_counter()
    prof = angular_profile(ue, refl, gamma)
    dt = time.perf_counter() - t0
    print(
        f"point-mode kernel, batched (angular_profile; no command calls it): {n} samples x 10 "
        f"reflectors in {dt:.2f} s = {n / dt:,.0f} samples/s"
    )

    x = unit_peak(prof[:100])
    y = np.roll(x, 3, axis=1)
    for method in ("sgd", "ridge"):
        t0 = time.perf_counter()
        fit = fit_linear(x, y, method)
        print(
            f"fit M ({method}) on 100 samples: {time.perf_counter() - t0:.2f} s "
            f"(MSE {fit.summary['loss_identity']:.4f} -> {fit.summary['loss_final']:.5f})"
        )

    with tempfile.TemporaryDirectory() as tmp:
        data = Path(tmp) / "data"
        generate(args.scenario, data, args.samples)
        summary = json.loads((data / "summary.json").read_text())
        gt_rt = summary["mean_timings_s_per_sample"]["ray_tracing"]
        from meshtwin.data import read_scenario
        from meshtwin.propagation.point_reflector import simulate_point
        from meshtwin.propagation.sionna_mesh import MeshSimConfig, MeshSimulator
        from meshtwin.workflows import twin_for_sample

        ds = read_scenario(data)
        l2, l1 = ds.site.l2, ds.site.l1
        times, mesh_best, point_best, point_s, reflectors = [], [], [], [], []
        for row in range(len(ds)):
            twin = twin_for_sample(ds, row)
            t0 = time.perf_counter()
            res = MeshSimulator(twin, l2, l1, MeshSimConfig.of(max_depth=2)).simulate()
            times.append(time.perf_counter() - t0)
            mesh_best.append(int(np.argmax(res.l2_powers)))
            t0 = time.perf_counter()
            for _ in range(POINT_REPEATS):
                point = simulate_point(twin, l2.patterns, l1.patterns)
            point_s.append((time.perf_counter() - t0) / POINT_REPEATS)
            point_best.append(int(np.argmax(point.l2_powers)))
            reflectors.append(point.num_paths - 1)
        per = float(np.median(point_s))
        print(
            f"point mode as the pipeline runs it (simulate_point, one twin per call, median "
            f"{np.median(reflectors):.0f} reflectors): {per * 1e3:.3f} ms per sample = "
            f"{1 / per:,.0f} samples/s"
        )
        truth = ds.beam
        warm = np.median(times[1:]) if len(times) > 1 else times[0]
        print(
            f"mesh mode (depth 2, diffuse, diffraction): {warm:.2f} s per sample (median, new "
            f"twin each; first {times[0]:.2f} s incl. JIT); ground-truth ray tracing "
            f"{gt_rt:.2f} s per sample (depth 3) -> ratio {warm / gt_rt:.2f}"
        )
        for name, best in (("mesh", mesh_best), ("point", point_best)):
            best = np.array(best)
            print(
                f"{name} mode reproduces the true best beam in {np.mean(best == truth):.0%} of "
                f"{len(ds)} samples ({np.mean(np.abs(best - truth) <= 1):.0%} within one beam)"
            )


if __name__ == "__main__":
    main()

"""Benchmark: per-frame latency of the streaming beam predictor, by stage.

Builds a site twin from the first ``--site-frames`` frames of a synthetic scenario folder, then
streams the next ``--frames`` frames through :class:`meshtwin.predict.BeamPredictor`, one after
the other as a live camera would give them, in each ``--modes`` (mesh: Sionna RT on the
persistent site scene; point: the paper's reflectors). Prints p50 / p95 / p99 seconds per frame
of each stage (perception, track, dynamic meshing, scene edit, trace, ranking), of the whole
frame with and without perception, the first frame apart (it compiles Dr.Jit's kernels), and
the DBA of the streamed beams against the measured powers. With ``--reference-rays N`` the mesh
mode is also run with N rays per frame on the same frames, and the agreement of the two (DBA
difference, same best beam) is printed: what fewer rays cost.

    .venv/bin/python benchmarks/latency.py DATA/synth31 --frames 300
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import time
from pathlib import Path

import numpy as np


def _percentiles(values) -> str:
    v = np.asarray(values, dtype=np.float64) * 1e3
    return " / ".join(f"{np.percentile(v, q):7.1f}" for q in (50, 95, 99))


def _stream(predictor, frames):
    """Predict every frame; (predictions, wall seconds)."""
    t0 = time.perf_counter()
    preds = [predictor.predict(f) for f in frames]
    return preds, time.perf_counter() - t0


def _report(name, preds, ds):
    from meshtwin.metrics import best_beam, dba_score
    from meshtwin.predict import STAGES

    rows = [p.sample_index for p in preds]
    pos = {int(i): r for r, i in enumerate(ds.index)}
    true = best_beam(ds.powers[[pos[i] for i in rows]])
    top3 = np.stack([p.l2_beams[:3] for p in preds])
    steady = preds[1:]
    print(f"\n{name}: {len(preds)} frames, DBA {dba_score(top3, true):.3f}")
    print(f"  first frame (kernels compiled): {preds[0].latency_s['total']:.2f} s")
    print(f"  {'stage':24s} p50 / p95 / p99 [ms] over the {len(steady)} later frames")
    for stage in STAGES:
        print(f"  {stage:24s} {_percentiles([p.latency_s[stage] for p in steady])}")
    total = [p.latency_s["total"] for p in steady]
    no_per = [p.latency_s["total"] - p.latency_s["perception"] for p in steady]
    print(f"  {'total':24s} {_percentiles(total)}")
    print(f"  {'total, perception apart':24s} {_percentiles(no_per)}")
    fallbacks = sum(p.fallback is not None for p in preds)
    if fallbacks:
        print(f"  fallbacks to the point mode: {fallbacks}")
    return top3, true


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dataset", type=Path, help="synthetic scenario folder (960x540)")
    parser.add_argument("--site-frames", type=int, default=30, help="frames of the site twin")
    parser.add_argument("--frames", type=int, default=300, help="frames to stream")
    parser.add_argument("--modes", nargs="+", default=["mesh", "point"])
    parser.add_argument("--perception", default="noisy", choices=["oracle", "noisy"])
    parser.add_argument("--noise", default="mild")
    parser.add_argument("--rays", type=int, default=None, help="mesh mode: rays per frame")
    parser.add_argument("--max-depth", type=int, default=None, help="mesh mode: interactions")
    parser.add_argument("--no-diffuse", action="store_true", help="mesh mode: no diffuse paths")
    parser.add_argument("--no-diffraction", action="store_true", help="mesh mode: no diffraction")
    parser.add_argument(
        "--mesh-method", default=None, choices=["grid", "box"], help="the frame objects' meshes"
    )
    parser.add_argument(
        "--reference-rays",
        type=int,
        default=None,
        help="also run the benchmark's mesh settings with this many rays, and compare",
    )
    args = parser.parse_args()

    from meshtwin.benchmark.protocol import BenchmarkConfig
    from meshtwin.benchmark.twins import mesh_sim_config
    from meshtwin.data import read_scenario
    from meshtwin.metrics import dba_score
    from meshtwin.predict import BeamPredictor, dataset_frames
    from meshtwin.recipe import TwinRecipe
    from meshtwin.sitetwin import rows_before, site_twin_for_dataset

    ds = read_scenario(args.dataset)
    k = ds.site.camera.intrinsics
    print(
        f"machine: {platform.machine()}, {os.cpu_count()} cores, load "
        f"{os.getloadavg()[0]:.1f}; {ds.name}: {len(ds)} frames, {k.width_px}x{k.height_px} px; "
        f"perception {args.perception}" + (f":{args.noise}" if args.perception == "noisy" else "")
    )
    bench = BenchmarkConfig(scenarios=())
    recipe = dataclasses.replace(
        TwinRecipe.of_benchmark(bench), perception=args.perception, noise=args.noise
    )
    t0 = time.perf_counter()
    rows = rows_before(ds.index, num_frames=args.site_frames)
    st = site_twin_for_dataset(ds, rows, args.perception, args.noise, meshing=recipe.meshing)
    print(f"site twin from {len(rows)} frames: {time.perf_counter() - t0:.1f} s")
    start = int(ds.index[rows[-1]]) + 1
    frames = list(dataset_frames(ds, start, args.frames))

    def config(rays, fast=True):
        cfg = mesh_sim_config(bench)
        trace = {"samples_per_src": rays}
        if fast:
            trace |= {"max_depth": args.max_depth}
            trace |= {"diffuse": False} if args.no_diffuse else {}
            trace |= {"diffraction": False} if args.no_diffraction else {}
        trace = {k: v for k, v in trace.items() if v is not None}
        return dataclasses.replace(cfg, trace=dataclasses.replace(cfg.trace, **trace))

    fast_recipe = recipe
    if args.mesh_method:
        meshing = dataclasses.replace(recipe.meshing, method=args.mesh_method)
        fast_recipe = dataclasses.replace(recipe, meshing=meshing)

    results = {}
    for mode in args.modes:
        t0 = time.perf_counter()
        predictor = BeamPredictor(st, fast_recipe, mode=mode, sim_cfg=config(args.rays))
        for f in dataset_frames(ds, limit=None):  # the earlier frames' fixes, as in a live run
            if f.sample_index >= start:
                break
            predictor.observe(f)
        setup = time.perf_counter() - t0
        preds, wall = _stream(predictor, frames)
        tr = predictor.sim_cfg.trace
        name = f"{mode} mode" + (
            f", {tr.samples_per_src} rays, depth {tr.max_depth}, diffuse {tr.diffuse}, "
            f"diffraction {tr.diffraction}, meshes {fast_recipe.meshing.method}"
            if mode == "mesh"
            else ""
        )
        print(f"\n{name}: predictor set up in {setup:.2f} s; streamed in {wall:.1f} s")
        results[mode] = _report(name, preds, ds)
    if args.reference_rays and "mesh" in results:
        ref_cfg = config(args.reference_rays, fast=False)
        ref = BeamPredictor(st, recipe, mode="mesh", sim_cfg=ref_cfg)
        for f in dataset_frames(ds, limit=None):
            if f.sample_index >= start:
                break
            ref.observe(f)
        preds, _ = _stream(ref, frames)
        top3, true = _report(f"mesh mode, {args.reference_rays} rays (reference)", preds, ds)
        fast, _ = results["mesh"]
        print(
            f"\nagreement: DBA {dba_score(fast, true):.3f} against {dba_score(top3, true):.3f} "
            f"(difference {dba_score(fast, true) - dba_score(top3, true):+.3f}); same best beam "
            f"in {100 * np.mean(fast[:, 0] == top3[:, 0]):.1f} % of frames"
        )


if __name__ == "__main__":
    main()

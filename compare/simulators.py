"""Point mode vs mesh mode vs ground truth on the same samples, with ablations.

For each sample of a synthetic dataset, the twin is built (oracle perception unless an ablation
says otherwise) and simulated in both modes; the ground truth is the generator's true paths
(their profile: path powers at their arrival azimuths convolved with the same receiver response)
and its noise-free beam powers. Metrics per configuration:

* profile correlation (Pearson) and MSE of unit-peak profiles against the true profile,
* peak-azimuth error [deg],
* best-beam agreement with the measured best beam (exact, and within one beam),
* per-beam power error [dB] against the noise-free true beam powers (both normalised to their
  best beam; beams within 20 dB of the best),
* time per sample [s].

Ablations: mesh reflection depth (1, 2, 3), diffuse scattering off, meshing method (grid, box),
perception noise preset (clean, mild, harsh). Writes simulators.{md,csv,json} into --out.

    .venv/bin/python compare/simulators.py data/synth32 --samples 20 --out runs/simulators
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import time
from pathlib import Path

import numpy as np


def _true(ds, row):
    from meshtwin.propagation.base import profile_from_paths

    z = np.load(ds.sidecar_paths[row] / "paths.npz")
    meta = json.loads((ds.sidecar_paths[row] / "sample.json").read_text())
    prof = profile_from_paths(z["azimuth_deg"].astype(float), z["power"].astype(float))
    return prof, np.asarray(meta["noiseless_powers_mw"], dtype=float)


def _beam_error_db(pred, true):
    p, t = np.asarray(pred, float), np.asarray(true, float)
    p_db = 10 * np.log10(np.maximum(p / p.max(), 1e-12))
    t_db = 10 * np.log10(np.maximum(t / t.max(), 1e-12))
    sel = t_db > -20
    return float(np.mean(np.abs(p_db[sel] - t_db[sel])))


def evaluate_configuration(
    ds,
    rows,
    mode,
    perception="oracle",
    noise="mild",
    mesh_method="grid",
    max_depth=2,
    diffuse=True,
    rays=100_000,
) -> dict:
    """Metrics of one simulator configuration over ``rows`` of a dataset."""
    from meshtwin.beams import angle_grid_deg, unit_peak
    from meshtwin.propagation.point_reflector import simulate_point
    from meshtwin.propagation.sionna_mesh import MeshSimConfig, MeshSimulator, UEInsideMeshError
    from meshtwin.reconstruct.meshing import MeshingConfig
    from meshtwin.workflows import twin_for_sample

    l2, l1 = ds.site.l2, ds.site.l1
    grid = angle_grid_deg()
    m = {"corr": [], "mse": [], "peak_err": [], "best": [], "best1": [], "beam_db": [], "t": []}
    skipped = 0
    for row in rows:
        twin = twin_for_sample(
            ds, int(row), perception, noise, 0, MeshingConfig(method=mesh_method)
        )
        true_prof, true_beams = _true(ds, int(row))
        t0 = time.perf_counter()
        if mode == "point":
            res = simulate_point(twin, l2.patterns, l1.patterns)
        else:
            try:
                res = MeshSimulator(
                    twin,
                    l2,
                    l1,
                    MeshSimConfig.of(max_depth=max_depth, diffuse=diffuse, samples_per_src=rays),
                ).simulate()
            except UEInsideMeshError:
                skipped += 1
                continue
        m["t"].append(time.perf_counter() - t0)
        a, b = unit_peak(res.profile, axis=None), unit_peak(true_prof, axis=None)
        m["corr"].append(float(np.corrcoef(a, b)[0, 1]))
        m["mse"].append(float(np.mean((a - b) ** 2)))
        m["peak_err"].append(float(abs(grid[np.argmax(a)] - grid[np.argmax(b)])))
        best = int(np.argmax(res.l2_powers))
        m["best"].append(best == int(ds.beam[row]))
        m["best1"].append(abs(best - int(ds.beam[row])) <= 1)
        m["beam_db"].append(_beam_error_db(res.l2_powers, true_beams))
    out = {k: float(np.mean(v)) if v else float("nan") for k, v in m.items()}
    out["samples"] = len(m["t"])
    out["skipped_ue_inside_mesh"] = skipped
    return out


CONFIGURATIONS = [
    ("point (paper)", {"mode": "point"}),
    ("mesh, depth 1", {"mode": "mesh", "max_depth": 1}),
    ("mesh, depth 2 (default)", {"mode": "mesh", "max_depth": 2}),
    ("mesh, depth 3", {"mode": "mesh", "max_depth": 3}),
    ("mesh, depth 2, no diffuse", {"mode": "mesh", "max_depth": 2, "diffuse": False}),
    ("mesh, box meshes", {"mode": "mesh", "mesh_method": "box"}),
    ("point, noisy mild", {"mode": "point", "perception": "noisy", "noise": "mild"}),
    ("point, noisy harsh", {"mode": "point", "perception": "noisy", "noise": "harsh"}),
    ("mesh, noisy clean", {"mode": "mesh", "perception": "noisy", "noise": "clean"}),
    ("mesh, noisy mild", {"mode": "mesh", "perception": "noisy", "noise": "mild"}),
    ("mesh, noisy harsh", {"mode": "mesh", "perception": "noisy", "noise": "harsh"}),
]

_HEAD = [
    "configuration",
    "samples",
    "profile corr",
    "profile MSE",
    "peak error [deg]",
    "best beam",
    "best beam +-1",
    "beam power error [dB]",
    "time per sample [s]",
]


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("dataset", help="synthetic scenario folder (with ground-truth sidecars)")
    p.add_argument("--samples", type=int, default=20, help="samples evaluated (spread evenly)")
    p.add_argument("--rays", type=int, default=100_000, help="mesh-mode rays per UE")
    p.add_argument("--only", nargs="*", default=None, help="configuration names to run")
    p.add_argument("--out", required=True)
    a = p.parse_args(argv)
    from meshtwin._io import atomic_write
    from meshtwin.data import read_scenario

    ds = read_scenario(a.dataset)
    rows = np.unique(np.linspace(0, len(ds) - 1, min(a.samples, len(ds))).astype(int))
    table, raw = [], {}
    for name, kw in CONFIGURATIONS:
        if a.only is not None and name not in a.only:
            continue
        r = evaluate_configuration(ds, rows, rays=a.rays, **kw)
        raw[name] = r | {"configuration": kw}
        table.append(
            [
                name,
                str(r["samples"]),
                f"{r['corr']:.3f}",
                f"{r['mse']:.4f}",
                f"{r['peak_err']:.1f}",
                f"{r['best']:.0%}",
                f"{r['best1']:.0%}",
                f"{r['beam_db']:.2f}",
                f"{r['t']:.3f}",
            ]
        )
        print(
            f"simulators: {name}: "
            + ", ".join(f"{h} {v}" for h, v in zip(_HEAD[1:], table[-1][1:], strict=True)),
            flush=True,
        )
    out = Path(a.out)
    md = "\n".join(
        ["| " + " | ".join(_HEAD) + " |", "|" + "---|" * len(_HEAD)]
        + ["| " + " | ".join(r) + " |" for r in table]
    )
    with atomic_write(out / "simulators.md") as f:
        f.write(f"Dataset {a.dataset}, {len(rows)} samples.\n\n{md}\n")
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(_HEAD)
    w.writerows(table)
    with atomic_write(out / "simulators.csv") as f:
        f.write(buf.getvalue())
    with atomic_write(out / "simulators.json") as f:
        json.dump({"dataset": str(a.dataset), "rows": rows.tolist(), "results": raw}, f, indent=1)
    print(md)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

"""The paper's explainability figure for one sample (and a top-down map of the twin).

The camera image with each reflector marked at its azimuth, above the profiles on one axis
(measured, DT point, DT mesh, and adapted when --adaptation points to a fitted M); the map shows
the twin's objects, the BS, the UE and the strongest mesh-mode paths.

    .venv/bin/python compare/explain.py data/synth31 --index 120 --out runs/explain
    .venv/bin/python compare/explain.py data/synth31 --index 120 --adaptation fit/m/adaptation
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from PIL import Image


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("dataset", help="synthetic scenario folder")
    p.add_argument("--index", type=int, required=True, help="sample index (CSV 'index' column)")
    p.add_argument(
        "--adaptation", default=None, help="a fitted M (meshtwin adapt --out DIR/adaptation)"
    )
    p.add_argument("--perception", choices=["oracle", "noisy"], default="oracle")
    p.add_argument("--noise", default="mild")
    p.add_argument("--max-depth", type=int, default=2)
    p.add_argument("--out", required=True)
    a = p.parse_args(argv)
    from meshtwin.data import read_scenario
    from meshtwin.explain import explain_sample
    from meshtwin.propagation.point_reflector import simulate_point
    from meshtwin.propagation.sionna_mesh import MeshSimConfig, MeshSimulator
    from meshtwin.tasks import measured_profiles
    from meshtwin.workflows import twin_for_sample

    ds = read_scenario(a.dataset)
    rows = np.nonzero(ds.index == a.index)[0]
    if rows.size == 0:
        raise SystemExit(f"explain: {a.dataset} has no sample with index {a.index}")
    row = int(rows[0])
    twin = twin_for_sample(ds, row, a.perception, a.noise)
    l2, l1 = ds.site.l2, ds.site.l1
    point = simulate_point(twin, l2.patterns, l1.patterns)
    mesh = MeshSimulator(twin, l2, l1, MeshSimConfig.of(max_depth=a.max_depth)).simulate()
    profiles = {
        "measured (Eq. 1)": measured_profiles(ds.powers[row][None], l2.patterns)[0],
        "DT point": point.profile,
        "DT mesh": mesh.profile,
    }
    if a.adaptation:
        from meshtwin.adapt.linear import LinearAdaptation

        fit = LinearAdaptation.load(a.adaptation)
        mode_prof = point.profile if fit.config.get("mode") == "point" else mesh.profile
        profiles[f"DT-Adapt ({fit.config.get('mode', '?')})"] = fit.apply(mode_prof[None])[0]
    with Image.open(ds.image_paths[row][-1]) as im:
        rgb = np.asarray(im.convert("RGB"))
    paths = explain_sample(
        twin, rgb, profiles, a.out, mesh, title=f"{Path(a.dataset).name}, sample {a.index}"
    )
    print(f"explain: wrote {paths[0]} and {paths[1]}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())

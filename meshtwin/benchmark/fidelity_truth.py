"""The fidelity ladder's true-world rows: the generator's true scene re-traced with the mesh
twin's solver settings, its paths added as the generator does (coherently) or without their
phases (:mod:`meshtwin.benchmark.fidelity`). ``ctx`` is a
:class:`~meshtwin.benchmark.fidelity.FidelityContext`.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import NDArray

from meshtwin.benchmark.fidelity_inputs import FidelityError

__all__ = ["POSITION_TOLERANCE_M", "true_world_powers", "true_world_scenario"]

#: Largest difference [m] between the sidecar's UE position and object bounds and the re-traced
#: ones for a scenario to count as the dataset's own (a pure function of scenario and index).
POSITION_TOLERANCE_M = 1e-6


def true_world_scenario(ctx):
    """The scenario with its radio's solver settings replaced by the mesh mode's."""
    sim = ctx.mesh_sim_config()
    radio = dataclasses.replace(
        ctx.scenario.radio,
        max_depth=ctx.settings.max_depth,
        samples_per_src=ctx.settings.samples_per_src,
        **{k: getattr(sim, k) for k in ("diffuse", "diffraction", "refraction") if hasattr(sim, k)},
    )
    return dataclasses.replace(ctx.scenario, radio=radio)


def true_world_powers(ctx, rows: NDArray, combining: str = "coherent") -> NDArray:
    """Noise-free beam powers of the generator's true scene re-traced with the mesh mode's
    solver settings (:func:`true_world_scenario`) and the generator's per-sample ray seeds.

    The re-traced samples are kept in ``ctx.cache`` so that both combinings trace once.

    Parameters
    ----------
    combining : {"coherent", "incoherent"}
        ``"coherent"``: the generator's own noise-free powers; ``"incoherent"``: the sum over the
        true paths of each path's own beam power through the scenario's L2 codebook (linear, in
        the generator's coefficient units; only the ranking is used).

    Returns
    -------
    ndarray, shape (len(rows), 64)
        |w_k^H sqrt(P_tx) g h|^2 [mW] (``noiseless_powers_mw`` of the re-traced sample), or the
        incoherent sum.

    Raises
    ------
    FidelityError
        The re-traced UE position or objects differ from the sidecar's (the scenario is not the
        data's).
    """
    from meshtwin.propagation.sionna_mesh import MeshSimConfig, beam_powers_of_paths
    from meshtwin.synth.generate import simulate_sample

    scenario = true_world_scenario(ctx)
    cfg = MeshSimConfig(combining=combining)
    cache = ctx.cache.setdefault("true_world", {})
    out = []
    for r in rows:
        res = cache.get(int(r))
        if res is None:
            res = simulate_sample(scenario, int(ctx.ds.index[r]) - 1)
            why = _world_difference(ctx.sidecars[int(r)], res)
            if why:
                raise FidelityError(
                    f"the scenario does not reproduce {ctx.ds.root} (sample "
                    f"{int(ctx.ds.index[r])}: {why}): give the file the data were generated from"
                )
            cache[int(r)] = res
        if combining == "coherent":
            out.append(res.noiseless_powers_mw)
        else:
            paths = res.paths
            out.append(beam_powers_of_paths(ctx.ds.site.l2, paths.coefficients, paths.delay_s, cfg))
    return np.stack(out)


def _world_difference(sidecar: dict, result) -> str | None:
    """What differs between a sidecar's world and a re-traced sample's (None: the same UE
    position and the same objects, classes, materials and bounds within
    :data:`POSITION_TOLERANCE_M`)."""
    off = float(np.max(np.abs(result.ue_position_m - np.asarray(sidecar["ue_position_m"]))))
    if off > POSITION_TOLERANCE_M:
        return f"UE {off:.3g} m away from the ground truth"

    def parts(objects):
        return [
            (o["instance_id"], o["class"], p["name"], p["material"], p["bounds_m"])
            for o in objects
            for p in o["parts"]
        ]

    mine, theirs = parts(result.objects), parts(sidecar["objects"])
    if len(mine) != len(theirs):
        return f"{len(mine)} object parts, the ground truth has {len(theirs)}"
    for a, b in zip(mine, theirs, strict=True):
        if a[:4] != tuple(b[:4]) or not np.allclose(a[4], b[4], rtol=0, atol=POSITION_TOLERANCE_M):
            return f"object part {a[2]!r} ({a[1]}, {a[3]}) differs from the ground truth's {b[2]!r}"
    return None

"""How often a scenario's line of sight is blocked, by geometry alone (no ray tracing of the
channel): a quick check of a scenario's settings before generating it."""

from __future__ import annotations

import numpy as np

from meshtwin import _rt
from meshtwin.synth.generate import _context
from meshtwin.synth.scenario import Scenario
from meshtwin.synth.traffic import placements, plan_for_sample, ue_antennas

__all__ = ["line_of_sight_report"]


def line_of_sight_report(scenario: Scenario) -> dict:
    """Share of samples whose BS -> UE line of sight is blocked, by geometry alone.

    One ray per sample from the BS array centre to the UE antenna, cast against the true meshes
    (seconds per scenario); with refraction off, a blocked ray means no line-of-sight path.

    Returns
    -------
    dict
        ``{"samples": n, "blocked_share": x, "blocked_by_class": {class: count}}``.
    """
    ctx = _context(scenario)
    bs = ctx.site.bs.position_m
    names = {o.name: o.class_name for o in ctx.world.objects}
    names.update({p.name: p.class_name for p in ctx.pool})
    blocked_by: dict[str, int] = {}
    for i in range(scenario.num_samples):
        place, _ = placements(scenario, ctx.world, ctx.pool, ctx.plans, i)
        _rt.move_objects(
            ctx.rts, {pl.name: pl.base_centre_m + ctx.bbox_offsets_m[pl.name] for pl in place}
        )
        ue, _ = ue_antennas(scenario, ctx.world, ctx.pool, plan_for_sample(ctx.plans, i)[0], place)
        d = ue - bs
        length = float(np.linalg.norm(d))
        dist, idx, _ = _rt.ray_cast(ctx.rts, bs, (d / length)[None])
        if dist[0] < length - 0.05 and ctx.rts.names[idx[0]] != "ue":
            cls = names[ctx.rts.names[idx[0]]]
            blocked_by[cls] = blocked_by.get(cls, 0) + 1
    n_blocked = sum(blocked_by.values())
    return {
        "samples": scenario.num_samples,
        "blocked_share": n_blocked / scenario.num_samples,
        "blocked_by_class": dict(sorted(blocked_by.items())),
    }

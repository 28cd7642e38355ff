"""Twins of the fidelity ladder's rows: per frame or on a site twin of earlier frames, with
optional completion steps, ranked by their mesh-mode beam powers.

``ctx`` is the ladder's :class:`~meshtwin.benchmark.fidelity.FidelityContext` (dataset, settings,
counters, per-sample notes).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["SITE_TWIN_FRAMES", "exact_fix_latlon_deg", "mesh_twin_rankings", "without_road_users"]


#: Frames a site-twin row fuses per sample: the latest rows recorded before the sample.
SITE_TWIN_FRAMES = 30


def exact_fix_latlon_deg(ctx, row: int, antenna: str = "gps") -> NDArray:
    """An error-free GPS fix of the row (latitude, longitude) [deg], shape (2,), for the
    ladder's diagnosis rows only: ``antenna="gps"``, the true position of the UE's GPS antenna
    (sidecar ``ue_gps_antenna_m``, the roof's centre), what a perfect receiver would report;
    ``"radio"``, the true radio antenna (``ue_position_m``), which a roof-mounted offset may
    move from the GPS antenna. Sidecars without ``ue_gps_antenna_m`` have the two in one place.
    """
    from meshtwin.gps import enu_to_latlon

    side = ctx.sidecars[int(row)]
    key = "ue_gps_antenna_m" if antenna == "gps" and "ue_gps_antenna_m" in side else "ue_position_m"
    enu = np.asarray(side[key], dtype=np.float64)[:2]
    lat, lon, _ = enu_to_latlon(enu, *ctx.ds.site.bs_latlon_deg)
    return np.array([float(lat), float(lon)])


def without_road_users(twin):
    """The twin without its road users: every vehicle and person but the UE's own car (and the
    UE body standing for it) left out, parked or moving; the static classes stay. A diagnosis:
    what the frame's other vehicles and persons are worth to the twin."""
    import dataclasses

    from meshtwin.sitetwin.fusion import DYNAMIC_CLASSES

    keep = tuple(
        o for o in twin.objects if o.is_ue or o.ue_body or o.class_name not in DYNAMIC_CLASSES
    )
    return dataclasses.replace(twin, objects=keep)


def _frame_twin(
    ctx,
    row: int,
    perception: str,
    noise: str,
    meshing=None,
    recall_frames=0,
    track_fixes=1,
    ue_fix_latlon_deg=None,
):
    """The per-frame twin of one row (recalling missed static objects from earlier rows, its UE
    fitted through the latest ``track_fixes`` GPS fixes of its pass, or at ``ue_fix_latlon_deg``
    when given)."""
    from meshtwin.sample_twin import twin_for_sample

    return twin_for_sample(
        ctx.ds,
        row,
        perception,
        noise,
        ctx.settings.seed,
        meshing=meshing,
        ue_fix_latlon_deg=ue_fix_latlon_deg,
        recall_frames=recall_frames,
        gps_track_fixes=track_fixes,
    )


def _exact_gps_twin(
    ctx, row: int, perception: str, noise: str, meshing=None, recall_frames=0, track_fixes=1
):
    """The per-frame twin of one row built from an error-free GPS fix (no track fit)."""
    fix = exact_fix_latlon_deg(ctx, row)
    return _frame_twin(ctx, row, perception, noise, meshing, recall_frames, ue_fix_latlon_deg=fix)


def _site_frame_twin(
    ctx, row: int, perception: str, noise: str, meshing=None, recall_frames=0, track_fixes=1
):
    """The site twin of the :data:`SITE_TWIN_FRAMES` latest rows before ``row`` (no look-ahead)
    plus the row's own dynamic objects; the per-frame twin when no earlier row exists."""
    from meshtwin.sitetwin.combine import twin_for_sample_with_site
    from meshtwin.sitetwin.frames import rows_before, site_twin_for_dataset

    index = int(ctx.ds.index[row])
    earlier = []
    if np.any(ctx.ds.index < index):
        earlier = rows_before(ctx.ds.index, before=index, num_frames=SITE_TWIN_FRAMES, latest=True)
    if len(earlier) == 0:
        ctx.count("cold_start")
        return _frame_twin(ctx, row, perception, noise, meshing)
    site = site_twin_for_dataset(
        ctx.ds, earlier, perception, noise, ctx.settings.seed, meshing=meshing
    )
    return twin_for_sample_with_site(
        ctx.ds, row, site, perception, noise, ctx.settings.seed, meshing=meshing
    )


def mesh_twin_rankings(
    ctx,
    rows: NDArray,
    perception: str,
    noise: str = "mild",
    *,
    site: bool = False,
    exact_gps: bool = False,
    meshing=None,
    combining: str | None = None,
    ranking: str | None = None,
    recall_frames: int = 0,
    gps_track_fixes: int = 1,
    l2=None,
    road_users: bool = True,
) -> NDArray:
    """Beams of each row's twin ranked by its mesh-mode beam powers (point-mode fallback).

    ``site``: build the twin on a site twin of earlier frames; ``exact_gps``: build it from the
    true UE position instead of the GPS fix (a diagnosis: what the GPS error costs); ``meshing``: a
    :class:`~meshtwin.reconstruct.meshing.MeshingConfig` (completion steps); ``combining``: how
    the paths add up (default the benchmark's ``mesh_combining``); ``ranking``: one of
    :data:`~meshtwin.benchmark.twins.ALTERNATIVE_RANKINGS` instead of the beam powers' order;
    ``recall_frames``: recall missed static objects from that many earlier rows (per-frame twins
    only: a site twin fuses its static part from earlier frames anyway); ``gps_track_fixes``:
    place the UE at a fit through that many latest fixes of its pass (per-frame twins only);
    ``l2``: the L2 codebook the twin's beam powers are formed with (default: the site's);
    ``road_users=False``: the twin :func:`without_road_users`."""
    from meshtwin.benchmark.twins import mesh_ranks

    l2, l1 = ctx.ds.site.l2 if l2 is None else l2, ctx.ds.site.l1
    sim_cfg = ctx.mesh_sim_config(combining)
    if site and exact_gps:
        raise ValueError("mesh_twin_rankings: site and exact_gps do not combine")
    if site and (recall_frames or gps_track_fixes > 1):
        raise ValueError("mesh_twin_rankings: site and recall_frames or a GPS track do not combine")
    make = _site_frame_twin if site else _exact_gps_twin if exact_gps else _frame_twin
    flags = {"ue_inside_mesh": 0, "no_paths": 0}
    out = []
    for r in rows:
        twin = make(ctx, int(r), perception, noise, meshing, recall_frames, gps_track_fixes)
        if not road_users:
            twin = without_road_users(twin)
        ctx.notes.setdefault(int(r), {})[f"{ctx.current}_ue_seen"] = bool(twin.ue_seen)
        alt = {} if ranking is None else {ranking: None}
        rank = mesh_ranks(twin, l2, l1, sim_cfg, None, flags, alt)[1]
        out.append(rank if ranking is None else alt[ranking][0])
    for key, n in flags.items():
        for _ in range(n):
            ctx.count(key)
    return np.stack(out)

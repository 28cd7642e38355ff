"""The twin of one frame from a site twin: the frame's dynamic objects and UE on the static part.

:func:`twin_with_site` reconstructs only the frame's vehicles and persons (and identifies the UE
among them) with :func:`meshtwin.reconstruct.build.build_twin`, and joins them with the site
twin's static objects into one :class:`meshtwin.twin.DigitalTwin` that the simulators accept.

Rules, each recorded in ``twin.info["site_twin"]``:

* a parked vehicle of the site twin that the frame sees through (on most of its pixels the
  frame's range lies more than 10 % beyond it) has left and is left out;
* a frame vehicle that covers a **parked** vehicle of the site twin (at least ``parked_overlap``
  of its pixels on parked pixels, at a range within 10 %) is already in the static part and is
  left out; a parked vehicle under the UE's own object is left out instead (the UE is not a
  reflector of its own signal);
* a dynamic id equal to a static id is shifted by a multiple of 1000 above every static id;
* an object (static or dynamic, not the UE's own) whose closed mesh **encloses the UE antenna**
  is dropped with a warning (``twin.info["warnings"]`` and a :class:`TwinWarning`): no path could
  leave the antenna otherwise;
* with ``sample_index``, a site twin built from that sample or later ones raises
  :class:`LookAheadError` (no look-ahead: only earlier frames may be used).
"""

from __future__ import annotations

import dataclasses
import os
import time
import warnings

import numpy as np
from numpy.typing import ArrayLike

from meshtwin.classes import VEHICLE_CLASSES
from meshtwin.geometry import point_in_mesh
from meshtwin.perception.base import PerceptionResult
from meshtwin.sitetwin.fusion import DYNAMIC_CLASSES
from meshtwin.sitetwin.site_twin import SiteTwin, check_same_site
from meshtwin.twin import DigitalTwin, TwinObject, TwinWarning

__all__ = [
    "LookAheadError",
    "build_and_save_with_site",
    "twin_for_sample_with_site",
    "twin_with_site",
]

#: Relative range difference within which a frame vehicle lies on a parked vehicle.
PARKED_RANGE_TOL = 0.1


class LookAheadError(ValueError):
    """The site twin holds frames of the sample to predict or later ones."""


def dynamic_only(perception: PerceptionResult) -> PerceptionResult:
    """The perception restricted to its dynamic instances (:data:`DYNAMIC_CLASSES`); the depth
    is kept, other pixels get instance 0."""
    keep = tuple(i for i in perception.instances if i.class_name in DYNAMIC_CLASSES)
    ids = np.array([i.instance_id for i in keep], dtype=np.int32)
    inst = np.where(np.isin(perception.instance_id, ids), perception.instance_id, 0)
    return PerceptionResult(
        perception.depth_m, inst, keep, perception.depth_kind, perception.backend
    )


def _on_parked(site_twin: SiteTwin, mask, rng) -> tuple[float, set[int]]:
    """Share of a mask's pixels on parked pixels at a matching range, and the static ids there."""
    st = site_twin.static
    rows = np.flatnonzero(mask.any(axis=1))
    if rows.size == 0:
        return 0.0, set()
    rs = slice(rows[0], rows[-1] + 1)  # the mask's bounding rows: what follows is pixelwise
    rng_m, st_range_m = rng[rs], st.range_m[rs]
    good = mask[rs] & np.isfinite(rng_m)
    n = int(good.sum())
    if n == 0:
        return 0.0, set()
    with np.errstate(invalid="ignore"):
        near = np.abs(rng_m - st_range_m) <= PARKED_RANGE_TOL * st_range_m
        hit = good & st.parked[rs] & near
    ids = set(np.unique(st.instance_id[rs][hit]).tolist()) - {0}
    return float(hit.sum()) / n, ids


def _parked_gone(site_twin: SiteTwin, rng) -> set[int]:
    """Static vehicles the frame sees through: on most of their pixels with a range, the frame's
    range is more than :data:`PARKED_RANGE_TOL` beyond theirs (the vehicle has left)."""
    st = site_twin.static
    out = set()
    for o in site_twin.twin.objects:
        if o.class_name not in VEHICLE_CLASSES:
            continue
        mask = (st.instance_id == o.object_id) & np.isfinite(st.range_m)
        if not mask.any():
            continue
        r = np.where(np.isfinite(rng[mask]), rng[mask], np.inf)
        if np.mean(r > (1 + PARKED_RANGE_TOL) * st.range_m[mask]) >= 0.5:
            out.add(o.object_id)
    return out


def _encloses(o: TwinObject, p) -> bool:
    if o.mesh is None or o.is_ue:
        return False
    v = o.mesh.vertices_m
    if np.any(p < v.min(axis=0)) or np.any(p > v.max(axis=0)):
        return False
    return point_in_mesh(p, v, o.mesh.faces)


def _check_look_ahead(site_twin: SiteTwin, sample_index: int | None, where: str) -> None:
    frames = site_twin.frame_indices
    if sample_index is None or not frames:
        return
    late = [i for i in frames if i >= int(sample_index)]
    if late:
        raise LookAheadError(
            f"{where} uses {len(late)} frame(s) at or after sample {sample_index} (first "
            f"{min(late)}): no look-ahead; build it with 'meshtwin build-site --before "
            f"{sample_index}'"
        )


def _frame_objects(site_twin: SiteTwin, frame: DigitalTwin, perception, rng, parked_overlap):
    """The frame twin's objects to keep, the names of its vehicles that duplicate a parked one
    (left out), and the ids of the parked vehicles under the UE (the UE's car replaces them)."""
    dynamic, duplicates, under_ue = [], [], set()
    for o in frame.objects:
        share, ids = _on_parked(site_twin, perception.instance_id == o.object_id, rng)
        if o.is_ue:
            under_ue |= ids
        elif o.class_name in VEHICLE_CLASSES and share >= parked_overlap:
            duplicates.append(o.name)
            continue
        dynamic.append(o)
    return dynamic, duplicates, under_ue


def _renumber(objects: list[TwinObject], shift: int) -> list[TwinObject]:
    return [
        dataclasses.replace(
            o, object_id=o.object_id + shift, name=f"{o.class_name}_{o.object_id + shift}"
        )
        for o in objects
    ]


def twin_with_site(
    site_twin: SiteTwin,
    perception: PerceptionResult,
    site,
    ue_latlon_deg: ArrayLike,
    *,
    meshing=None,
    source: dict | None = None,
    sample_index: int | None = None,
    parked_overlap: float = 0.5,
    where: str = "the site twin",
    ue_track_latlon_deg: ArrayLike | None = None,
) -> DigitalTwin:
    """The digital twin of one frame: its vehicles, persons and UE on the site twin's static part.

    Parameters
    ----------
    site_twin : SiteTwin
        Built for the same site (BS pose and camera).
    perception : PerceptionResult
        The frame's perception, shape (H, W) of the site camera.
    site : meshtwin.data.site.Site
        The frame's site.
    ue_latlon_deg : array_like, shape (2,)
        UE GPS fix (latitude, longitude) [deg].
    meshing : MeshingConfig, optional
        Meshing of the dynamic objects.
    source : dict, optional
        Provenance recorded in the twin.
    sample_index : int, optional
        The frame's sample index; the site twin must hold only earlier frames.
    parked_overlap : float
        Share of a frame vehicle's pixels on a parked vehicle that makes it a duplicate.
    where : str
        How messages name the site twin (e.g. its folder).
    ue_track_latlon_deg : array_like, shape (k, 2), optional
        The UE's recent fixes, oldest first (the last one is ``ue_latlon_deg``): the UE's
        direction of motion for its body and its car's size on the image
        (:func:`meshtwin.reconstruct.build.build_twin`).

    Returns
    -------
    DigitalTwin
        Static objects first (their ids as in the site twin), then the dynamic ones; ``info``
        has ``site_twin`` (frames, left-out and dropped objects), ``timings_s`` and ``warnings``.

    Raises
    ------
    SiteMismatchError, LookAheadError, ValueError
    """
    from meshtwin.reconstruct.build import build_twin, range_image

    check_same_site(site_twin, site, where)
    _check_look_ahead(site_twin, sample_index, where)
    if perception.shape != site_twin.static.shape:
        h, w = site_twin.static.shape
        raise ValueError(
            f"the frame is {perception.shape[1]}x{perception.shape[0]} px, {where} {w}x{h} px"
        )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TwinWarning)
        frame = build_twin(
            dynamic_only(perception),
            site,
            ue_latlon_deg,
            meshing=meshing,
            source=source,
            ue_track_latlon_deg=ue_track_latlon_deg,
        )
    t1 = time.perf_counter()
    rng = range_image(perception, site.camera)
    dynamic, duplicates, under_ue = _frame_objects(
        site_twin, frame, perception, rng, parked_overlap
    )
    gone = _parked_gone(site_twin, rng)
    static = [o for o in site_twin.twin.objects if o.object_id not in under_ue | gone]
    static_ids = {o.object_id for o in static}
    shift = 0
    if static_ids & {o.object_id for o in dynamic}:
        shift = 1000 * int(np.ceil((max(static_ids) + 1) / 1000))
        dynamic = _renumber(dynamic, shift)
    ue = frame.ue_position_m
    enclosing = [o.name for o in static + dynamic if _encloses(o, ue)]
    notes = list(frame.info.get("warnings", []))
    if enclosing:
        notes.append(
            f"dropped {len(enclosing)} object(s) whose mesh encloses the UE antenna: "
            + ", ".join(enclosing[:8])
        )
    objects = tuple(o for o in static + dynamic if o.name not in set(enclosing))
    for n in notes:
        warnings.warn(n, TwinWarning, stacklevel=2)
    info = dict(frame.info)
    info["warnings"] = notes
    info["timings_s"] = dict(frame.info["timings_s"], combine=time.perf_counter() - t1)
    info["site_twin"] = {
        "frame_indices": site_twin.frame_indices,
        "num_frames": site_twin.static.num_frames,
        "perception": site_twin.provenance.get("perception"),
        "static_objects": len(static),
        "dynamic_objects": len(dynamic),
        "parked_duplicates_left_out": duplicates,
        "parked_under_ue_left_out": sorted(under_ue),
        "parked_gone_left_out": sorted(gone),
        "dynamic_id_shift": shift,
        "dropped_enclosing_ue": enclosing,
    }
    ue_id = frame.ue_object_id
    return dataclasses.replace(
        frame,
        objects=objects,
        ground=site_twin.twin.ground,
        ue_object_id=None if ue_id is None else ue_id + shift,
        info=info,
    )


def twin_for_sample_with_site(
    ds,
    row: int,
    site_twin: SiteTwin,
    perception: str = "oracle",
    noise: str = "mild",
    seed=0,
    meshing=None,
    *,
    perceived: PerceptionResult | None = None,
) -> DigitalTwin:
    """:func:`twin_with_site` for one dataset row (oracle or noisy perception of its sidecars, as
    :func:`meshtwin.sample_twin.twin_for_sample`, or ``perceived``: the row's perception already
    run); warnings are recorded in ``twin.info`` only.

    Raises :class:`LookAheadError` if the site twin holds this row's sample or later ones.
    """
    from meshtwin.sitetwin.frames import perceive_rows

    if perceived is None:
        (perceived,) = perceive_rows(ds, [row], perception, noise, seed)
    index = int(ds.index[row])
    track = np.asarray(ds.ue_latlon_deg[row]).reshape(-1, 2)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", TwinWarning)
        return twin_with_site(
            site_twin,
            perceived,
            ds.site,
            track[-1],
            meshing=meshing,
            sample_index=index,
            ue_track_latlon_deg=track,
            source={
                "dataset": str(ds.root),
                "index": index,
                "perception": perception,
                "site": ds.site.to_dict(),
            },
        )


def build_and_save_with_site(inputs, site_dir: str | os.PathLike[str], out_dir, meshing=None):
    """Like :func:`meshtwin.workflows.build_and_save`, on a saved site twin.

    Parameters
    ----------
    inputs : meshtwin.workflows.BuildInputs
        From :func:`meshtwin.workflows.perceive`; a dataset sample's index is checked for
        look-ahead.
    site_dir : path-like
        Folder written by :meth:`SiteTwin.save` (``meshtwin build-site``).
    out_dir : path-like
        Folder to write the twin to (replaced as a whole).
    meshing : MeshingConfig, optional

    Returns
    -------
    meshtwin.workflows.BuiltTwin
    """
    from meshtwin.workflows import BuiltTwin

    t0 = time.perf_counter()
    site_twin = SiteTwin.load(site_dir)
    t1 = time.perf_counter()
    source = dict(inputs.source, site_twin=str(site_dir))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", TwinWarning)
        twin = twin_with_site(
            site_twin,
            inputs.perception,
            inputs.site,
            inputs.ue_latlon_deg,
            meshing=meshing,
            source=source,
            sample_index=inputs.source.get("index"),
            where=f"site twin {str(site_dir)!r}",
            ue_track_latlon_deg=inputs.ue_track_latlon_deg,
        )
    t2 = time.perf_counter()
    twin.save(out_dir)
    t3 = time.perf_counter()
    summary = twin.summary()
    timings = dict(inputs.timings_s, site_twin_load=t1 - t0, **summary["timings_s"], export=t3 - t2)
    return BuiltTwin(twin, summary, tuple(str(w.message) for w in caught), timings)

"""From perception to a :class:`meshtwin.twin.DigitalTwin`: back-projection, point reflectors,
UE identification, meshes and materials (the paper's Section III-A, plus meshes).
"""

from __future__ import annotations

import dataclasses
import time
import warnings
from types import MappingProxyType
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike, NDArray

from meshtwin.camera import BSPose, Camera, in_image, pixels_to_points
from meshtwin.constants import REFLECTANCE_BY_CLASS, UE_VEHICLE_CLASSES, VEHICLE_SIZE_M
from meshtwin.gps import latlon_to_enu
from meshtwin.materials import material_for_class
from meshtwin.perception.base import PerceptionResult
from meshtwin.reconstruct import completion
from meshtwin.reconstruct.meshing import (
    DEFAULT_SMOOTH_SIGMA_PX,
    MeshingConfig,
    ReconstructedMesh,
    ground_plane,
    mesh_object,
)
from meshtwin.reconstruct.ue_direction import hidden_azimuth_ends
from meshtwin.reconstruct.ue_identify import (
    UE_ALONG_RAY_WEIGHT,
    UE_MATCH_RADIUS_M,
    UE_RAY_GATE_SIGMAS,
    UE_RAY_GATE_SLACK_M,
    identify_ue,
    ue_on_camera_ray,
    ue_ray_gate_m,
)
from meshtwin.twin import DigitalTwin, PointReflector, TwinObject, TwinWarning

if TYPE_CHECKING:
    from meshtwin.data.site import Site

__all__ = [
    "REFLECTOR_CLASS",
    "UE_ALONG_RAY_WEIGHT",
    "UE_MATCH_RADIUS_M",
    "UE_RAY_GATE_SIGMAS",
    "UE_RAY_GATE_SLACK_M",
    "build_twin",
    "identify_ue",
    "object_points",
    "point_reflector",
    "range_image",
    "ue_on_camera_ray",
    "ue_ray_gate_m",
]

#: Class whose paper reflectance (tree 0.3, car 1.0, pole 0.6) each detected class uses. The paper
#: names three classes; other vehicles reflect like cars and signs like poles (an extension).
#: Buildings, persons and the ground are not point reflectors, as in the paper.
REFLECTOR_CLASS = MappingProxyType(
    {
        "tree": "tree",
        "car": "car",
        "van": "car",
        "bus": "car",
        "truck": "car",
        "pole": "pole",
        "sign": "pole",
    }
)


def object_points(perception: PerceptionResult, camera: Camera) -> dict[int, NDArray]:
    """Back-project every instance's pixels with depth into world points.

    Returns
    -------
    dict of instance id -> ndarray, shape (num_pixels, 3) [m], ENU
    """
    if perception.shape != (camera.intrinsics.height_px, camera.intrinsics.width_px):
        raise ValueError(
            f"perception is {perception.shape[1]}x{perception.shape[0]} px but the camera is "
            f"{camera.intrinsics.width_px}x{camera.intrinsics.height_px} px"
        )
    depth, ids = perception.depth_m, perception.instance_id
    rows, cols = np.nonzero((ids > 0) & np.isfinite(depth) & (depth > 0))
    uv = np.stack([cols + 0.5, rows + 0.5], axis=-1)
    cam = pixels_to_points(uv, depth[rows, cols], camera.intrinsics, perception.depth_kind)
    pts = camera.camera_to_world(cam)
    keep = np.all(np.isfinite(pts), axis=-1)
    pts, pixel_ids = pts[keep], ids[rows, cols][keep]
    # a stable sort keeps each instance's pixels in row-major order
    order = np.argsort(pixel_ids, kind="stable")
    sorted_ids = pixel_ids[order]
    out = {}
    for inst in perception.instances:
        lo, hi = (
            np.searchsorted(sorted_ids, inst.instance_id, side="left"),
            np.searchsorted(sorted_ids, inst.instance_id, side="right"),
        )
        out[inst.instance_id] = pts[order[lo:hi]]
    return out


def point_reflector(points_m: NDArray, class_name: str, bs: BSPose) -> PointReflector | None:
    """The paper's point reflector: mean 3-D position of the object's pixels, its azimuth from the
    BS, and the reflectance of its class; None for classes that are not reflectors."""
    key = REFLECTOR_CLASS.get(class_name)
    if key is None or len(points_m) == 0:
        return None
    pos = points_m.mean(axis=0)
    return PointReflector(pos, float(bs.azimuth_deg(pos[None])[0]), REFLECTANCE_BY_CLASS[key])


def build_twin(
    perception: PerceptionResult,
    site: Site,
    ue_latlon_deg: ArrayLike,
    *,
    meshing: MeshingConfig | None = None,
    source: dict | None = None,
    ue_track_latlon_deg: ArrayLike | None = None,
) -> DigitalTwin:
    """Build the digital twin of one image.

    Parameters
    ----------
    perception : PerceptionResult
        Depth, instances and classes of the image; its shape (H, W) must be the site camera's.
    site : meshtwin.data.site.Site
        The BS site: its ``camera`` and ``bs`` poses, its GPS fix ``bs_latlon_deg`` (the world
        frame's origin, the ground below the BS) [deg] and the UE's ``ue_antenna_height_m`` above
        the ground [m]; its ``ue_gps_sigma_m`` sets the ray gate (:func:`ue_ray_gate_m`).
    ue_latlon_deg : array_like, shape (2,)
        UE GPS fix (latitude, longitude) [deg].
    meshing : MeshingConfig, optional
        Meshing parameters (defaults of :class:`MeshingConfig`).
    source : dict, optional
        Provenance recorded in the twin (dataset, sample index, perception backend).
    ue_track_latlon_deg : array_like, shape (num_fixes, 2), optional
        The UE's GPS fixes (latitude, longitude) [deg], oldest first (the last normally is
        ``ue_latlon_deg``); only the UE body (``meshing.ue_body``) uses them, for the direction
        of motion.

    Returns
    -------
    DigitalTwin
        Its ``info`` holds the time per stage [s], the objects skipped (too few pixels), and
        warnings (no instances; UE not seen; completions dropped, UE body shrunk or skipped);
        with ``meshing.completion == "amodal"`` or ``meshing.ue_body``, ``info["completion"]``
        lists the completed objects and the UE body's size and orientation rule.
    """
    meshing = meshing or MeshingConfig()
    camera, bs = site.camera, site.bs
    ref = np.asarray(site.bs_latlon_deg, dtype=np.float64)
    ue_ll = np.asarray(ue_latlon_deg, dtype=np.float64).reshape(-1)
    if ref.shape != (2,) or ue_ll.shape != (2,):
        raise ValueError("reference_latlon_deg and ue_latlon_deg must be (latitude, longitude)")
    timings = {}
    notes: list[str] = []
    t0 = time.perf_counter()
    points = object_points(perception, camera)
    ue_xyz = latlon_to_enu(ue_ll[0], ue_ll[1], ref[0], ref[1])
    ue_xyz = np.array([ue_xyz[0], ue_xyz[1], float(site.ue_antenna_height_m)])
    rng = range_image(perception, camera)
    track = _track_enu(ue_track_latlon_deg, ref)
    ue_id, ue_dist, on_ray = _locate_ue(perception, rng, points, ue_xyz, site, track, notes)
    if meshing.ue_from_image and ue_id is not None:
        ue_xyz = on_ray
    timings["reconstruction"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    objects, skipped = [], []
    if meshing.smooth_sigma_px is None:
        clean = perception.backend == "oracle" or perception.backend == "noisy:clean"
        meshing = dataclasses.replace(
            meshing, smooth_sigma_px=0.0 if clean else DEFAULT_SMOOTH_SIGMA_PX
        )
    for inst in perception.instances:
        name = f"{inst.class_name}_{inst.instance_id}"
        pts = points[inst.instance_id]
        is_ue = inst.instance_id == ue_id
        mesh: ReconstructedMesh | None = None
        if len(pts) and meshing.method != "none":
            mask = perception.instance_id == inst.instance_id
            mesh = mesh_object(mask, rng, camera, inst.class_name, meshing, name)
        if mesh is None and meshing.method != "none":
            skipped.append(name)
        objects.append(
            TwinObject(
                object_id=inst.instance_id,
                name=name,
                class_name=inst.class_name,
                score=float(inst.score),
                material=material_for_class(inst.class_name).name,
                points_m=pts.astype(np.float32),
                reflector=None if is_ue else point_reflector(pts, inst.class_name, bs),
                mesh=mesh,
                is_ue=is_ue,
            )
        )
    extra = None
    if meshing.completion == "amodal" or meshing.ue_body:
        objects, extra = _complete(objects, perception, rng, site, ue_xyz, track, meshing, notes)
    gv, gf = ground_plane(bs.heading_deg)
    timings["meshing"] = time.perf_counter() - t0
    if not perception.instances:
        notes.append("perception found no instances: the twin holds only the ground")
    if skipped:
        notes.append(f"{len(skipped)} object(s) too small to mesh: {', '.join(skipped[:8])}")
    for n in notes:
        warnings.warn(n, TwinWarning, stacklevel=2)
    info = {
        "source": dict(source or {}),
        "perception": perception.backend,
        "timings_s": timings,
        "skipped_meshes": skipped,
        "warnings": notes,
        "ue_match_distance_m": None if not np.isfinite(ue_dist) else ue_dist,
        "mesh_config": dataclasses.asdict(meshing),
    }
    if extra is not None:
        info["completion"] = extra
    return DigitalTwin(
        objects=tuple(objects),
        ground=ReconstructedMesh(gv, gf, "plane"),
        camera=camera,
        bs=bs,
        reference_latlon_deg=ref,
        ue_position_m=ue_xyz,
        ue_seen=ue_id is not None,
        ue_object_id=ue_id,
        info=info,
    )


def _car_like(points: dict[int, NDArray], perception: PerceptionResult) -> dict[int, NDArray]:
    """The objects whose class the UE's own vehicle can have (:data:`UE_VEHICLE_CLASSES`)."""
    classes = {inst.instance_id: inst.class_name for inst in perception.instances}
    return {k: p for k, p in points.items() if classes.get(k) in UE_VEHICLE_CLASSES}


def _middle_rays(
    perception: PerceptionResult,
    range_m: NDArray,
    points: dict[int, NDArray],
    fix_m: NDArray,
    site: Site,
    track_m: NDArray | None,
) -> dict[int, NDArray]:
    """:func:`_ue_from_image` of each object with a point within :data:`UE_MATCH_RADIUS_M` of
    the fix (3,) ENU [m]: id -> the antenna (3,) on its car's middle ray, ENU [m]."""
    out = {}
    for k, p in points.items():
        if len(p) and np.linalg.norm(p[:, :2] - fix_m[:2], axis=1).min() <= UE_MATCH_RADIUS_M:
            out[k] = _ue_from_image(perception, range_m, p, k, fix_m, site, track_m)
    return out


def _locate_ue(
    perception: PerceptionResult,
    range_m: NDArray,
    points: dict[int, NDArray],
    ue_xyz: NDArray,
    site: Site,
    track_m: NDArray | None,
    notes: list[str],
) -> tuple[int | None, float, NDArray | None]:
    """:func:`identify_ue` among the car-like objects (:func:`_car_like`), with the ray gate of
    the site's GPS accuracy (:func:`ue_ray_gate_m`) and the candidates' car-middle rays
    (:func:`_middle_rays`); appends to ``notes`` when the UE is not seen, or is seen with its fix
    outside the view (a fix off by metres puts a UE at the image's border outside it).

    Returns (instance id or None, match distance [m], the antenna (3,) on the UE car's middle
    ray at the fix's range, ENU [m], or None).
    """
    points = _car_like(points, perception)
    on_ray = _middle_rays(perception, range_m, points, ue_xyz, site, track_m)
    camera = site.camera
    gate = ue_ray_gate_m(site.ue_gps_sigma_m)
    ue_id, ue_dist = identify_ue(points, ue_xyz, camera.pose.position_m, gate, on_ray)
    uv, front = camera.project(ue_xyz[None])
    in_view = bool(front[0] and in_image(uv, camera.intrinsics)[0])
    if ue_id is None and not in_view:
        notes.append("the UE's GPS fix is outside the camera's view: UE not seen")
    elif ue_id is None:
        notes.append(
            f"no visible object within {UE_MATCH_RADIUS_M} m of the UE's GPS fix: UE not seen "
            "(occluded or not segmented)"
        )
    elif not in_view:
        notes.append(
            "the UE's GPS fix is outside the camera's view, but a vehicle seen at the image's "
            "border passes the match gates: taken as the UE"
        )
    return ue_id, ue_dist, None if ue_id is None else on_ray[ue_id]


def _ue_from_image(
    perception: PerceptionResult,
    range_m: NDArray,
    points_m: NDArray,
    ue_id: int,
    fix_m: NDArray,
    site: Site,
    track_m: NDArray | None,
) -> NDArray:
    """:func:`ue_on_camera_ray` for the identified UE car: its class's length and width, its
    length along the UE's motion (or the street), and the ends that its mask shows cut."""
    camera = site.camera
    cls = next(i.class_name for i in perception.instances if i.instance_id == ue_id)
    length, width, _ = VEHICLE_SIZE_M.get(cls, VEHICLE_SIZE_M["car"])
    axis, _ = completion.motion_axis(track_m, site.bs)
    mask = perception.instance_id == ue_id
    sides = completion.occluded_sides(mask, perception.instance_id, range_m, ue_id)
    hidden = hidden_azimuth_ends(camera, fix_m, *sides)
    return ue_on_camera_ray(
        points_m,
        fix_m,
        camera.pose.position_m,
        car_size_m=(length, width),
        car_axis=axis,
        hidden_ends=hidden,
        column_rad=1.0 / camera.intrinsics.fx_px,
    )


def _track_enu(track_latlon_deg: ArrayLike | None, ref_deg: NDArray) -> NDArray | None:
    """GPS fixes (k, 2) [deg] -> ENU (k, 3) [m] about the reference (2,) [deg]; None stays."""
    if track_latlon_deg is None:
        return None
    ll = np.asarray(track_latlon_deg, dtype=np.float64).reshape(-1, 2)
    return latlon_to_enu(ll[:, 0], ll[:, 1], ref_deg[0], ref_deg[1])


def _complete(
    objects: list[TwinObject],
    perception: PerceptionResult,
    range_m: NDArray,
    site: Site,
    ue_xyz: NDArray,
    track_m: NDArray | None,
    meshing: MeshingConfig,
    notes: list[str],
) -> tuple[list[TwinObject], dict]:
    """Amodal completion and the UE body (:mod:`meshtwin.reconstruct.completion`).

    Parameters: the twin's objects, the perception, its range image (H, W) [m], the site, the
    UE antenna (3,) ENU [m], the UE's fixes (k, 3) ENU [m] or None, the meshing config; the notes
    of the build are appended to. Returns the objects and ``info["completion"]``.
    """
    extra: dict = {"mode": meshing.completion, "completed": [], "ue_body": None}
    if meshing.completion == "amodal":
        keep_out = np.stack([ue_xyz, site.bs.position_m, site.camera.pose.position_m])
        seen = any(o.is_ue for o in objects)
        clear = np.stack([site.camera.pose.position_m, ue_xyz])[None] if seen else None
        objects, extra["completed"], dropped = completion.complete_objects(
            objects, perception.instance_id, range_m, site.camera, site.bs, keep_out, clear
        )
        notes.extend(dropped)
    if meshing.ue_body:
        next_id = max((o.object_id for o in objects), default=0) + 1
        body, body_notes, details = completion.ue_body_object(ue_xyz, next_id, site.bs, track_m)
        notes.extend(body_notes)
        if body is not None:
            objects = [*objects, body]
            extra["ue_body"] = {"name": body.name, "object_id": body.object_id, **details}
    return objects, extra


def range_image(perception: PerceptionResult, camera: Camera) -> NDArray:
    """Range depth (H, W) [m] of a perception result (converted when it holds z-depth)."""
    if perception.depth_kind == "range":
        return perception.depth_m
    pts = camera.depth_to_world(perception.depth_m, kind="z")
    return np.linalg.norm(pts - camera.pose.position_m, axis=-1)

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
from meshtwin.reconstruct.ue_direction import (
    azimuth_extent,
    centre_azimuth,
    hidden_azimuth_ends,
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

#: Percentile of the UE car's point azimuths taken as its image extent's ends (robust to a few
#: stray mask pixels) [%].
UE_EXTENT_PERCENTILE = 1.0

#: The UE is the object with a point within this horizontal distance of the GPS fix [m].
UE_MATCH_RADIUS_M = 3.0

#: A candidate is the UE only if the camera ray through its car's middle (:func:`ue_on_camera_ray`
#: with its class's size, as :func:`build_twin` places the antenna) passes within
#: :func:`ue_ray_gate_m` of the GPS fix horizontally: the UE's antenna is on its car's roof, so
#: the ray misses the fix by the GPS error's cross-ray part and the antenna's small offset from
#: the car's middle, while a car ahead of or behind the UE in its own lane, whose end comes within
#: :data:`UE_MATCH_RADIUS_M` of the fix, has its middle 5-7 m away. The gate adds in quadrature
#: this slack for the antenna's offset and the middle's error [m] (measured on 4 x 150 samples at
#: 960x540 with ``noisy:mild`` perception: samples whose UE azimuth from the BS is > 2 deg off
#: fell from 39 to 33 and > 4 deg from 22 to 16 on rows not used to choose it, against the 2.0 m
#: that the extent's middle, leaning by up to 2 m, had needed) ...
UE_RAY_GATE_SLACK_M = 0.5

#: ... and this many standard deviations of the GPS error per axis (the site's
#: ``ue_gps_sigma_m``): 1.6 m for a 0.5 m receiver, 3.0 m for a 1.0 m one.
UE_RAY_GATE_SIGMAS = 3.0

#: Weight of the along-ray part of a candidate's offset from the fix when the candidates are
#: ranked (:func:`identify_ue`): the visible points' median range lies up to about 2 m short of
#: the antenna's for a near car seen from above, while the cross-ray part is the car's middle
#: ray's, good to a fraction of a degree (chosen on 4 x 300 samples: mean UE azimuth error
#: 0.376 deg with weight 1, 0.365 deg with 0.5).
UE_ALONG_RAY_WEIGHT = 0.5

#: A candidate whose points near the fix are this much closer to the camera than the fix is an
#: occluder in front of the UE, not the UE [m] (a car's visible surfaces lie within about 2 m of
#: its roof antenna).
UE_OCCLUSION_M = 2.5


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


def ue_on_camera_ray(
    points_m: NDArray,
    fix_m: NDArray,
    eye_m: NDArray,
    *,
    car_size_m: tuple[float, float] | None = None,
    car_axis: ArrayLike | None = None,
    hidden_ends: tuple[bool, bool] = (False, False),
    column_rad: float | None = None,
) -> NDArray:
    """The UE antenna moved onto the camera ray through the middle of its car's image extent.

    The image fixes the car's direction from the camera to a fraction of a degree; a GPS fix is
    off by metres, degrees at street range. The antenna is placed on the horizontal ray from the
    camera through the middle of the car's horizontal angular extent (between the
    :data:`UE_EXTENT_PERCENTILE`-th and the opposite percentile of its visible points' azimuths
    from the camera), at the GPS fix's horizontal range from the camera and the fix's height.
    The azimuths are those of the pixels, whatever their depth, so depth noise does not move the
    ray; the centroid of the visible points did, and leaned towards the nearer end of the car
    (measured on 100 synth31 samples: median error 0.31 deg with noisy depth, 0.18 deg with the
    extent's middle).

    With the car's size and length axis (``car_size_m``, ``car_axis``) the ray goes through the
    car's middle instead of its extent's middle: seen obliquely, a car's extent leans towards the
    boresight (its two ends at different ranges, its end face visible), by about a degree beyond
    35 deg off the boresight, several where the image border cuts the car
    (:func:`meshtwin.reconstruct.ue_direction.centre_azimuth`, which also takes the one seen
    end where ``hidden_ends`` says the other is cut).

    Parameters
    ----------
    points_m : ndarray, shape (n, 3)
        The UE car's visible points, ENU [m].
    fix_m : ndarray, shape (3,)
        The UE antenna from the GPS fix, ENU [m].
    eye_m : ndarray, shape (3,)
        The camera centre, ENU [m].
    car_size_m : (float, float), optional
        The car's length and width [m] (its class's typical size).
    car_axis : array_like, shape (2,), optional
        Horizontal direction of the car's length (ENU).
    hidden_ends : (bool, bool)
        Whether the extent's low- and high-azimuth ends are cut (image border, nearer object).
    column_rad : float, optional
        Angular width of a pixel column [rad], for the extent's ends with the car's size
        (:func:`meshtwin.reconstruct.ue_direction.azimuth_extent`); required with it.

    Returns
    -------
    ndarray, shape (3,)

    Examples
    --------
    >>> p = np.array([[10.0, 1.0, 1.0], [12.0, -1.2, 1.0]])  # a car ahead (east), ends at +-5.7 deg
    >>> (ue_on_camera_ray(p, np.array([0.0, 10.0, 1.6]), np.zeros(3)).round(6) + 0.0).tolist()
    [10.0, 0.0, 1.6]
    """
    fix = np.asarray(fix_m, dtype=np.float64)
    eye = np.asarray(eye_m, dtype=np.float64)
    d = np.asarray(points_m, dtype=np.float64)[:, :2] - eye[:2]
    d = d[np.all(np.isfinite(d), axis=1) & (np.linalg.norm(d, axis=1) > 0)]
    if len(d) == 0:
        return fix
    azimuth = np.unwrap(np.arctan2(d[:, 1], d[:, 0]))
    rng = float(np.linalg.norm(fix[:2] - eye[:2]))
    if car_size_m is not None and car_axis is not None:
        if column_rad is None:
            raise ValueError("ue_on_camera_ray: car_size_m needs column_rad, a pixel's width")
        ends = azimuth_extent(azimuth, column_rad)
        middle = centre_azimuth(ends, rng, car_axis, *car_size_m, hidden=hidden_ends)
    else:
        lo, hi = np.percentile(azimuth, [UE_EXTENT_PERCENTILE, 100 - UE_EXTENT_PERCENTILE])
        middle = (lo + hi) / 2
    ray = np.array([np.cos(middle), np.sin(middle)])
    xy = eye[:2] + ray * rng
    return np.array([xy[0], xy[1], fix[2]])


def ue_ray_gate_m(gps_sigma_m: float) -> float:
    """The UE identification's ray gate [m] for GPS fixes with this error per axis [m]:
    :data:`UE_RAY_GATE_SLACK_M` and :data:`UE_RAY_GATE_SIGMAS` standard deviations added in
    quadrature (independent errors).

    >>> round(ue_ray_gate_m(0.5), 2)
    1.58
    >>> round(ue_ray_gate_m(1.0), 2), ue_ray_gate_m(0.0)
    (3.04, 0.5)
    """
    return float(np.hypot(UE_RAY_GATE_SLACK_M, UE_RAY_GATE_SIGMAS * float(gps_sigma_m)))


def identify_ue(
    points: dict[int, NDArray],
    ue_xyz_m: NDArray,
    eye_m: NDArray | None = None,
    ray_gate_m: float | None = None,
    on_ray_m: dict[int, NDArray] | None = None,
) -> tuple[int | None, float]:
    """The UE's own vehicle among the objects near the GPS fix.

    A candidate has a point within :data:`UE_MATCH_RADIUS_M` of the fix horizontally. Without
    ``eye_m`` the one with the nearest point is taken. With the camera centre ``eye_m``, the one
    whose position estimate lies nearest the fix: the point of its middle camera ray (``on_ray_m``)
    at its points' median horizontal range from the camera. Ranked by their nearest points, a big
    van beside the UE whose side comes closer to the fix than the UE's own small car won; ranked
    by this estimate, it loses (measured on 4 x 150 samples with ``noisy:mild`` perception: UE
    azimuths > 4 deg off fell from 22 to 16 with :data:`UE_RAY_GATE_SLACK_M`). The part of the
    offset along the ray counts :data:`UE_ALONG_RAY_WEIGHT`.

    Parameters
    ----------
    points : dict of id -> ndarray, shape (n, 3)
        Object points, ENU [m].
    ue_xyz_m : ndarray, shape (3,) or (2,)
        The UE's GPS fix (antenna), ENU [m].
    eye_m : ndarray, shape (3,), optional
        Camera centre. When given, a candidate whose points near the fix are more than
        :data:`UE_OCCLUSION_M` closer to the camera than the fix is taken as an occluder in
        front of a hidden UE and rejected.
    ray_gate_m : float, optional
        With ``eye_m``: reject a candidate whose middle camera ray passes farther than this from
        the fix horizontally [m] (e.g. :func:`ue_ray_gate_m`).
    on_ray_m : dict of id -> ndarray, shape (3,), optional
        With ``eye_m``: each candidate's antenna on its middle camera ray at the fix's range, ENU
        [m] (:func:`ue_on_camera_ray` with the class's size, as :func:`build_twin` computes it);
        a candidate missing here gets :func:`ue_on_camera_ray` of its points (its image extent's
        middle).

    Returns
    -------
    (instance id or None, distance [m])
        The distance is the candidate's nearest point's from the fix. None when no
        (unoccluding, gated) object lies within :data:`UE_MATCH_RADIUS_M`.

    Examples
    --------
    The fix is 2 m from the end of the car ahead of the UE and 0.4 m from the UE's own side; a
    car seen from the camera at the origin:

    >>> ahead = np.array([[14.0, 3.0, 1.0], [14.0, 7.4, 1.0]])
    >>> own = np.array([[14.0, -2.0, 1.0], [14.0, 1.6, 1.0]])
    >>> fix = np.array([15.0, 0.0, 1.6])
    >>> identify_ue({1: ahead}, fix + [0, 1.0, 0], np.zeros(3))[0]
    1
    >>> identify_ue({1: ahead}, fix + [0, 1.0, 0], np.zeros(3), ray_gate_m=2.5)[0] is None
    True
    >>> identify_ue({1: ahead, 2: own}, fix, np.zeros(3), ray_gate_m=2.5)[0]
    2
    """
    fix = np.asarray(ue_xyz_m, dtype=np.float64)
    on_ray_m = on_ray_m or {}
    found = []
    for k, p in points.items():
        if len(p) == 0:
            continue
        dist = np.linalg.norm(p[:, :2] - fix[:2], axis=1)
        d = float(dist.min())
        if d > UE_MATCH_RADIUS_M:
            continue
        rank = d
        if eye_m is not None and fix.size == 3:
            near = p[dist <= UE_MATCH_RADIUS_M]
            in_front = np.linalg.norm(fix - eye_m) - np.median(np.linalg.norm(near - eye_m, axis=1))
            if in_front > UE_OCCLUSION_M:
                continue
            on_ray = np.asarray(on_ray_m[k]) if k in on_ray_m else ue_on_camera_ray(p, fix, eye_m)
            if ray_gate_m is not None and np.linalg.norm(on_ray[:2] - fix[:2]) > ray_gate_m:
                continue
            rank = _estimate_offset_m(p, fix, eye_m, on_ray)
        found.append((rank, k, d))
    if not found:
        return None, np.inf
    _, k, d = min(found)
    return k, d


def _estimate_offset_m(
    points_m: NDArray, fix_m: NDArray, eye_m: NDArray, on_ray_m: NDArray
) -> float:
    """Horizontal offset [m] of the fix (3,) from a candidate's position estimate: the point of
    the camera ray through ``on_ray_m`` (3,) at the median horizontal range of ``points_m``
    (n, 3) from ``eye_m`` (3,); the part along the ray weighted by :data:`UE_ALONG_RAY_WEIGHT`."""
    ray = np.asarray(on_ray_m, dtype=np.float64)[:2] - eye_m[:2]
    norm = float(np.linalg.norm(ray))
    if norm == 0.0:
        return float(np.linalg.norm(points_m[:, :2] - fix_m[:2], axis=1).min())
    unit = ray / norm
    r = float(np.median(np.linalg.norm(points_m[:, :2] - eye_m[:2], axis=1)))
    residual = eye_m[:2] + unit * r - fix_m[:2]
    along = float(residual @ unit)
    across = float(np.linalg.norm(residual - along * unit))
    return float(np.hypot(across, UE_ALONG_RAY_WEIGHT * along))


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
    candidates = _car_like(points, perception)
    on_ray = _middle_rays(perception, rng, candidates, ue_xyz, site, track)
    ue_id, ue_dist = _locate_ue(candidates, ue_xyz, site, notes, on_ray)
    if meshing.ue_from_image and ue_id is not None:
        ue_xyz = on_ray[ue_id]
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
        if len(pts):
            mask = perception.instance_id == inst.instance_id
            mesh = mesh_object(mask, rng, camera, inst.class_name, meshing, name)
        if mesh is None:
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
    points: dict[int, NDArray],
    ue_xyz: NDArray,
    site: Site,
    notes: list[str],
    on_ray: dict[int, NDArray],
) -> tuple[int | None, float]:
    """:func:`identify_ue` (with the ray gate of the site's GPS accuracy, :func:`ue_ray_gate_m`,
    and the candidates' middle rays ``on_ray``, :func:`_middle_rays`); appends to ``notes`` when
    the UE is not seen, or is seen with its fix outside the view (a fix off by metres puts a UE
    at the image's border outside it).

    Returns (instance id or None, match distance [m]).
    """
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
    return ue_id, ue_dist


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

"""Amodal completion of twin objects from class priors, and the UE's own vehicle.

Perception sees only the visible surface of each object: a bus behind a parked car loses its
lower half, a facade has holes where trees and poles stand in front of it, and the UE's own car
carries the antenna but is not part of the radio scene. With ``MeshingConfig(completion="amodal")``
:func:`meshtwin.reconstruct.build.build_twin` replaces the visible-surface mesh of

* **vehicles** (car, van, bus, truck) by a closed box of the class-typical size
  (:data:`meshtwin.constants.VEHICLE_SIZE_M`, never smaller than what is visible) standing on the
  ground, from z = 0 to its full height, fitted to the vertices of the visible grid mesh
  (:func:`vehicle_box`);
* **buildings** by a box whose front face is the vertical plane fitted (RANSAC, then least
  squares) to the footprint of all the vertices of its visible grid mesh (raw points would
  include flying pixels, see :data:`FIT_ON_MESH_CLASSES`), spanning the instance's whole
  horizontal extent (so columns hidden by poles, trees or vehicles between its visible parts are
  covered), from the ground to the roofline (highest visible point), reaching at least
  :data:`meshtwin.constants.BUILDING_MIN_DEPTH_M` back (:func:`facade_box`);
* **trees** by a trunk cylinder from the ground plus an ellipsoidal crown sized from the visible
  crown (:func:`tree_volume`), also fitted to its grid mesh's vertices; poles, signs and persons
  keep their meshes.

The visible-surface mesh stays on the object (:attr:`meshtwin.twin.TwinObject.visible_mesh`).
No completed mesh may enclose the UE antenna, the BS array or the camera: such a completion is
dropped (the visible mesh is kept) with a note. With ``MeshingConfig(ue_body=True)`` a car-sized
box below the UE antenna joins the twin as the UE's own vehicle (:func:`ue_body_object`).

Everything here sees the world only through the perception result (points, masks, depth), the
site's poses and the UE's GPS fix: no ground truth.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import NDArray

from meshtwin import geometry as geo3
from meshtwin.camera import BSPose, Camera
from meshtwin.classes import VEHICLE_CLASSES
from meshtwin.constants import BUILDING_MIN_DEPTH_M, TREE_TRUNK_RADIUS_M, VEHICLE_SIZE_M
from meshtwin.materials import material_for_class
from meshtwin.reconstruct.meshing import ReconstructedMesh, validate_mesh
from meshtwin.reconstruct.occlusion import occluded_sides, top_occluded
from meshtwin.twin import TwinObject

__all__ = [
    "COMPLETED_CLASSES",
    "UE_BODY_CLEARANCE_M",
    "UE_BODY_MIN_HEIGHT_M",
    "UE_BODY_NAME",
    "amodal_mesh",
    "complete_objects",
    "facade_box",
    "length_axis",
    "motion_axis",
    "occluded_sides",
    "tree_volume",
    "ue_body_object",
    "vehicle_box",
]

#: Classes whose meshes amodal completion replaces.
COMPLETED_CLASSES = frozenset(VEHICLE_CLASSES | {"building", "tree"})

#: The UE body's roof lies this far below the UE antenna [m] (a roof-mounted antenna sits a few
#: cm above the roof), so the antenna is never inside the body.
UE_BODY_CLEARANCE_M = 0.05

#: A UE body lower than this is not a car: the body is skipped (with a note) [m].
UE_BODY_MIN_HEIGHT_M = 0.5

#: The UE's GPS fixes must span at least this distance to give its direction of motion [m]
#: (consumer GPS errs by about a metre).
UE_TRACK_MIN_M = 1.0

#: Name of the UE body object (its mesh file is ``meshes/ue_body.ply``).
UE_BODY_NAME = "ue_body"

#: A vehicle's footprint gives its length axis (principal axis) only with this many points, a
#: principal/minor standard-deviation ratio of at least :data:`PCA_MIN_ANISOTROPY`, and a
#: principal extent longer than the class width + :data:`PCA_MIN_EXCESS_M` (else it may be the
#: front or a short piece of the side); otherwise the length axis is perpendicular to the
#: boresight (the BS looks across the street).
PCA_MIN_POINTS = 20
PCA_MIN_ANISOTROPY = 3.0
PCA_MIN_EXCESS_M = 0.3

#: A completed vehicle is at most this many times its class length and width: a longer visible
#: extent is taken as depth noise (points smeared along the viewing rays) or merged masks and
#: trimmed about the points' median.
VEHICLE_MAX_SCALE = 1.5

#: Classes whose completion is fitted to the vertices of their visible grid mesh rather than to
#: their raw points (see :func:`_fit_points`). With estimated depth a vehicle's raw points are
#: smeared along the viewing rays and their principal axis turns into the viewing direction
#: (seen on synth31's noisy perception). A building's or tree's raw points include flying pixels
#: (edge pixels whose depth is blended with the background far behind): the box's 99.5th
#: percentiles then reach them (noisy:mild perception, 113 buildings in every 20th row of
#: synth33: box tops a median 36.6 m above the true roofline, fitted to the mesh 0.7 m below it;
#: trees up to 2.6 times as tall as the true crown). The grid mesh splits at depth jumps and
#: drops them.
FIT_ON_MESH_CLASSES = VEHICLE_CLASSES | {"building", "tree"}

#: A vehicle whose top edge the image shows is as tall as this percentile of its visible heights.
VEHICLE_TOP_PERCENTILE = 99.0

#: Facade fit: RANSAC iterations, inlier distance [m], least inlier share, seed (fixed, so the
#: twin is deterministic) and the most footprint points it looks at.
RANSAC_ITERATIONS = 128
RANSAC_INLIER_M = 0.3
RANSAC_MIN_SHARE = 0.3
RANSAC_SEED = 0
RANSAC_MAX_POINTS = 3000

#: Raw points within this distance [m] of a fitted facade plane set its roofline (see
#: :func:`facade_box`); a flying pixel lies behind the plane by its share of the background's
#: range, so at most a metre's worth of blending passes (about 3 % of a 30 m range).
FACADE_ROOF_BAND_M = 1.0

#: Tree crowns: height slices [m]; the crown starts at the lowest slice at least this share as
#: wide as the widest; a tree narrower than :data:`CROWN_MIN_WIDTH_M` keeps its mesh.
CROWN_SLICE_M = 0.25
CROWN_START_SHARE = 0.5
CROWN_MIN_WIDTH_M = 1.0


def _unit(v: NDArray) -> NDArray:
    return v / np.linalg.norm(v)


def _perp(v: NDArray) -> NDArray:
    """The 2-D vector rotated by +90 deg."""
    return np.array([-v[1], v[0]])


def _street_axis(bs: BSPose) -> NDArray:
    """Horizontal unit vector (2,) perpendicular to the boresight (ENU)."""
    return _unit(bs.rotation[:2, 1])


# --- vehicles -----------------------------------------------------------------------------------


def length_axis(xy_m: NDArray, width_m: float, street_axis: NDArray) -> tuple[NDArray, str]:
    """The horizontal length axis of a vehicle from its visible footprint.

    Parameters
    ----------
    xy_m : ndarray, shape (n, 2)
        Ground projection of the visible points, ENU [m].
    width_m : float
        Class-typical width [m].
    street_axis : ndarray, shape (2,)
        Fallback axis: perpendicular to the boresight.

    Returns
    -------
    (ndarray, shape (2,), str)
        Unit axis and the rule used: ``"pca"`` (principal axis of the footprint, see
        :data:`PCA_MIN_POINTS`) or ``"boresight"`` (the fallback).
    """
    if len(xy_m) >= PCA_MIN_POINTS:
        d = xy_m - xy_m.mean(axis=0)
        evals, evecs = np.linalg.eigh(d.T @ d / len(d))
        axis = evecs[:, 1]
        lo, hi = np.percentile(d @ axis, [1, 99])
        anisotropic = evals[1] >= PCA_MIN_ANISOTROPY**2 * max(evals[0], 1e-12)
        if anisotropic and hi - lo > width_m + PCA_MIN_EXCESS_M:
            return _unit(axis), "pca"
    return _unit(np.asarray(street_axis, dtype=np.float64)), "boresight"


def vehicle_box(
    points_m: NDArray,
    class_name: str,
    camera: Camera,
    street_axis: NDArray,
    occluded: tuple[bool, bool] = (False, False),
    top_seen: bool = False,
) -> tuple[NDArray, NDArray, dict]:
    """A closed box of the class-typical size around a vehicle's visible points.

    The length axis comes from :func:`length_axis`. Across it, the box's near side passes through
    the visible points nearest the camera and the box extends away from the camera by the class
    width (or the visible depth, if larger). Along it, the box covers the visible span, extended
    to the class length: all towards an image side that is occluded (:func:`occluded_sides`)
    when only one is, otherwise equally on both ends. Visible extents beyond
    :data:`VEHICLE_MAX_SCALE` times the class length or width are trimmed (depth noise). It
    stands on the ground (z = 0) and is the class height tall (or the highest visible point, if
    higher); with ``top_seen`` as tall as the visible points (their :data:`VEHICLE_TOP_PERCENTILE`
    th percentile height): a car taken for a van is not a van's 2.4 m tall.

    Parameters
    ----------
    points_m : ndarray, shape (n, 3)
        Visible points, ENU [m].
    class_name : {"car", "van", "bus", "truck"}
    camera : Camera
    street_axis : ndarray, shape (2,)
        Horizontal unit vector perpendicular to the boresight (ENU).
    occluded : (bool, bool)
        Left and right image sides occluded.
    top_seen : bool
        Whether the image shows the vehicle's top edge (not cut by the border or a nearer object).

    Returns
    -------
    vertices : ndarray, shape (8, 3) [m]
    faces : ndarray, shape (12, 3)
    details : dict
        ``axis_rule`` and the box ``size_m`` (length, width, height) [m].
    """
    length, width, height = VEHICLE_SIZE_M[class_name]
    xy = points_m[:, :2]
    u, rule = length_axis(xy, width, street_axis)
    w = _perp(u)
    eye = camera.pose.position_m
    centre = points_m.mean(axis=0)
    if np.dot(w, centre[:2] - eye[:2]) < 0:
        w = -w  # +w points away from the camera
    pu, pw = xy @ u, xy @ w
    u_lo, u_hi = np.percentile(pu, [1, 99])
    if u_hi - u_lo > VEHICLE_MAX_SCALE * length:  # depth noise or merged masks: trim
        mid = float(np.median(pu))
        u_lo, u_hi = mid - VEHICLE_MAX_SCALE * length / 2, mid + VEHICLE_MAX_SCALE * length / 2
    missing = max(length - (u_hi - u_lo), 0.0)
    plus_right = camera.moves_right(centre, [u[0], u[1], 0.0])
    occ_plus, occ_minus = (occluded[1], occluded[0]) if plus_right else occluded
    share = 1.0 if occ_plus and not occ_minus else 0.0 if occ_minus and not occ_plus else 0.5
    u_lo, u_hi = u_lo - missing * (1.0 - share), u_hi + missing * share
    w_near = float(np.percentile(pw, 1))
    depth = float(np.clip(np.percentile(pw, 99) - w_near, width, VEHICLE_MAX_SCALE * width))
    w_far = w_near + depth
    if top_seen:
        top = float(np.percentile(points_m[:, 2], VEHICLE_TOP_PERCENTILE))
    else:
        top = max(height, float(points_m[:, 2].max()))
    base = u * (u_lo + u_hi) / 2 + w * (w_near + w_far) / 2
    size = (float(u_hi - u_lo), float(w_far - w_near), top)
    yaw = float(np.degrees(np.arctan2(u[1], u[0])))
    v, f = geo3.box(size, [base[0], base[1], 0.0], yaw)
    return v, f, {"axis_rule": rule, "size_m": size}


# --- buildings ----------------------------------------------------------------------------------


def _ransac_line(xy: NDArray) -> tuple[NDArray, NDArray, NDArray] | None:
    """Robust 2-D line through footprint points (n, 2): (point, unit direction, inlier mask)."""
    n = len(xy)
    rng = np.random.default_rng(RANSAC_SEED)
    pairs = rng.integers(0, n, size=(RANSAC_ITERATIONS, 2))
    d = xy[pairs[:, 1]] - xy[pairs[:, 0]]
    norm = np.linalg.norm(d, axis=1)
    ok = norm > 0.5
    if not np.any(ok):
        return None
    pairs, d = pairs[ok], d[ok] / norm[ok, None]
    rel = xy[None, :, :] - xy[pairs[:, 0]][:, None, :]
    dist = np.abs(rel[..., 0] * d[:, None, 1] - rel[..., 1] * d[:, None, 0])
    counts = np.sum(dist < RANSAC_INLIER_M, axis=1)
    inl = dist[int(np.argmax(counts))] < RANSAC_INLIER_M
    if inl.sum() < max(10, RANSAC_MIN_SHARE * n):
        return None
    p0 = xy[inl].mean(axis=0)
    _, _, vt = np.linalg.svd(xy[inl] - p0, full_matrices=False)  # least squares refit
    return p0, _unit(vt[0]), inl


def facade_box(
    points_m: NDArray, eye_m: NDArray, roof_points_m: NDArray | None = None
) -> tuple[NDArray, NDArray, dict] | None:
    """A closed box behind a building's fitted facade plane.

    The facade is the vertical plane of the RANSAC line through the footprint of the points
    (refitted by least squares on its inliers), placed at the front of its inliers (their 95th
    percentile towards the camera, so glass panes in front of a wall count). The box spans the
    extent of all the instance's points along the facade (covering hidden columns between visible
    parts), from the ground to the roofline (highest visible point), and reaches back to the
    deepest visible point or :data:`BUILDING_MIN_DEPTH_M`, whichever is further. The roofline is
    the higher of the points' and that of the ``roof_points_m`` within
    :data:`FACADE_ROOF_BAND_M` of the facade plane (a grid mesh's top vertex row lies up to a
    cell below the roof edge; raw points off the plane, flying pixels among them, do not count).

    Parameters
    ----------
    points_m : ndarray, shape (n, 3)
        Visible points of the building (the vertices of its visible grid mesh), ENU [m].
    eye_m : ndarray, shape (3,)
        Camera centre, ENU [m].
    roof_points_m : ndarray, shape (k, 3), optional
        The building's raw back-projected points, ENU [m]: only their roofline is used.

    Returns
    -------
    (vertices (8, 3) [m], faces (12, 3), details dict) or None
        None when no facade line fits (too few or scattered points, a sliver).
    """
    stride = max(1, int(np.ceil(len(points_m) / RANSAC_MAX_POINTS)))
    pts = points_m[::stride]
    if len(pts) < 10:
        return None
    xy = pts[:, :2]
    fit = _ransac_line(xy)
    if fit is None:
        return None
    p0, d, inl = fit
    normal = _perp(d)
    if np.dot(normal, eye_m[:2] - p0) < 0:
        normal = -normal  # towards the camera
    s, t = (xy - p0) @ normal, (xy - p0) @ d
    front = float(np.percentile(s[inl], 95))
    back = min(float(np.percentile(s, 0.5)), front - BUILDING_MIN_DEPTH_M)
    t_lo, t_hi = np.percentile(t, [0.5, 99.5])
    top = float(np.percentile(pts[:, 2], 99.5))
    if roof_points_m is not None and len(roof_points_m):
        rel = np.asarray(roof_points_m, dtype=np.float64)[:, :2] - p0
        rs, rt = rel @ normal, rel @ d
        on = (np.abs(rs - front) <= FACADE_ROOF_BAND_M) & (rt >= t_lo) & (rt <= t_hi)
        if on.sum() >= 10:
            top = max(top, float(np.percentile(np.asarray(roof_points_m)[on, 2], 99.5)))
    if t_hi - t_lo < 0.5 or top < 1.0:
        return None
    base = p0 + d * (t_lo + t_hi) / 2 + normal * (front + back) / 2
    size = (float(t_hi - t_lo), front - back, top)
    yaw = float(np.degrees(np.arctan2(d[1], d[0])))
    v, f = geo3.box(size, [base[0], base[1], 0.0], yaw)
    return v, f, {"size_m": size, "inlier_share": float(inl.mean())}


# --- trees --------------------------------------------------------------------------------------


def tree_volume(points_m: NDArray, eye_m: NDArray) -> tuple[NDArray, NDArray, dict] | None:
    """A trunk cylinder and an ellipsoidal crown from a tree's visible points.

    Across the viewing direction the points are sliced by height (:data:`CROWN_SLICE_M`); the
    crown starts at the lowest slice at least :data:`CROWN_START_SHARE` as wide as the widest and
    ends at the highest point. The crown is an ellipsoid as wide as the widest slice, centred
    half its width behind the visible crown's nearest points (the camera sees its front half);
    the trunk (radius :data:`meshtwin.constants.TREE_TRUNK_RADIUS_M`) stands on the ground below
    the crown's centre and reaches into the crown.

    Parameters
    ----------
    points_m : ndarray, shape (n, 3)
        Visible points, ENU [m].
    eye_m : ndarray, shape (3,)
        Camera centre, ENU [m].

    Returns
    -------
    (vertices (n, 3) [m], faces (m, 3), details dict) or None
        None when no crown is seen (narrower than :data:`CROWN_MIN_WIDTH_M`).
    """
    xy, z = points_m[:, :2], points_m[:, 2]
    if np.linalg.norm(xy.mean(axis=0) - eye_m[:2]) < 0.1:
        return None  # below the camera: no viewing direction
    view = _unit(xy.mean(axis=0) - eye_m[:2])
    lateral, along = xy @ _perp(view), xy @ view
    bins = np.floor(z / CROWN_SLICE_M).astype(np.int64)
    levels = np.unique(bins)
    widths = np.array([np.ptp(lateral[bins == b]) for b in levels])
    if widths.max() < CROWN_MIN_WIDTH_M:
        return None
    start = levels[np.argmax(widths >= CROWN_START_SHARE * widths.max())]
    crown = bins >= start
    z_lo, z_hi = start * CROWN_SLICE_M, float(z.max())
    if z_hi - z_lo < 0.5:
        return None
    r_h = float(widths.max()) / 2
    r_v = (z_hi - z_lo) / 2
    c_lat = (lateral[crown].min() + lateral[crown].max()) / 2
    c_along = float(np.percentile(along[crown], 2)) + r_h
    c_xy = view * c_along + _perp(view) * c_lat
    crown_mesh = geo3.icosphere(1.0, [c_xy[0], c_xy[1], z_lo + r_v], 1, scale=(r_h, r_h, r_v))
    trunk = geo3.cylinder(TREE_TRUNK_RADIUS_M, z_lo + r_v, [c_xy[0], c_xy[1], 0.0], 10)
    v, f = geo3.merge([trunk, crown_mesh])
    return v, f, {"crown_radii_m": (r_h, r_v), "crown_base_m": z_lo}


# --- objects ------------------------------------------------------------------------------------


def amodal_mesh(
    class_name: str,
    points_m: NDArray,
    mask: NDArray,
    instance_id: NDArray,
    own_id: int,
    range_m: NDArray,
    camera: Camera,
    bs: BSPose,
    raw_points_m: NDArray | None = None,
) -> tuple[NDArray, NDArray, str] | None:
    """The amodal mesh of one object, or None where its class keeps its visible mesh.

    Parameters
    ----------
    class_name : str
    points_m : ndarray, shape (n, 3)
        Visible points (or visible mesh vertices), ENU [m].
    mask, instance_id, range_m : ndarray, shape (H, W)
        The object's pixels (bool), the perception's instance image and its range depth [m].
    own_id : int
    camera : Camera
    bs : BSPose
    raw_points_m : ndarray, shape (k, 3), optional
        The object's raw back-projected points, ENU [m], when ``points_m`` are its mesh's
        vertices (a building's roofline is taken from them, see :func:`facade_box`).

    Returns
    -------
    (vertices (n, 3) [m], faces (m, 3), method) or None
        Method ``"amodal_box"`` (vehicles), ``"amodal_facade"`` or ``"amodal_tree"``.
    """
    if len(points_m) == 0 or class_name not in COMPLETED_CLASSES:
        return None
    eye = camera.pose.position_m
    if class_name in VEHICLE_CLASSES:
        occ = occluded_sides(mask, instance_id, range_m, own_id)
        top = not top_occluded(mask, instance_id, range_m, own_id)
        v, f, _ = vehicle_box(points_m, class_name, camera, _street_axis(bs), occ, top_seen=top)
        return v, f, "amodal_box"
    if class_name == "building":
        out = facade_box(points_m, eye, raw_points_m)
    else:
        out = tree_volume(points_m, eye)
    if out is None:
        return None
    return out[0], out[1], "amodal_facade" if class_name == "building" else "amodal_tree"


def _fit_points(o: TwinObject) -> NDArray:
    """The points a completion is fitted to: the vertices of the object's visible grid mesh for
    the classes of :data:`FIT_ON_MESH_CLASSES` (flying pixels and depth noise smeared along the
    viewing rays are filtered and smoothed there), else its back-projected points."""
    if o.mesh.method == "grid" and o.class_name in FIT_ON_MESH_CLASSES:
        return np.asarray(o.mesh.vertices_m, dtype=np.float64)
    return np.asarray(o.points_m, dtype=np.float64)


def _encloses(v: NDArray, f: NDArray, points: NDArray) -> bool:
    lo, hi = v.min(axis=0), v.max(axis=0)
    return any(np.all(p >= lo) and np.all(p <= hi) and geo3.point_in_mesh(p, v, f) for p in points)


def complete_objects(
    objects: list[TwinObject],
    instance_id: NDArray,
    range_m: NDArray,
    camera: Camera,
    bs: BSPose,
    keep_outside_m: NDArray,
    keep_clear_m: NDArray | None = None,
) -> tuple[list[TwinObject], list[str], list[str]]:
    """Replace the meshes of completable objects by their amodal meshes.

    Parameters
    ----------
    objects : list of TwinObject
        The twin's objects with their visible meshes (object ids are instance ids).
    instance_id : ndarray of int, shape (H, W)
        The perception's instance image.
    range_m : ndarray, shape (H, W)
        Range depth [m].
    camera : Camera
    bs : BSPose
    keep_outside_m : ndarray, shape (k, 3)
        Points no completed mesh may enclose (UE antenna, BS array, camera), ENU [m].
    keep_clear_m : ndarray, shape (k, 2, 3), optional
        Segments the image shows clear (the camera to a seen UE's antenna), ENU [m]: a completion
        that would cut one is dropped (the object keeps its visible mesh; the UE's own car aside).

    Returns
    -------
    objects : list of TwinObject
        Completed objects carry the amodal ``mesh`` and their old one as ``visible_mesh``.
    completed : list of str
        Names of the completed objects.
    notes : list of str
        Completions dropped (the object keeps its visible mesh), with the reason.
    """
    out, completed, notes = [], [], []
    for o in objects:
        if o.mesh is None or o.class_name not in COMPLETED_CLASSES:
            out.append(o)
            continue
        mask = instance_id == o.object_id
        raw = np.asarray(o.points_m, dtype=np.float64)
        got = amodal_mesh(
            o.class_name, _fit_points(o), mask, instance_id, o.object_id, range_m, camera, bs, raw
        )
        if got is None:
            out.append(o)
            continue
        v, f = validate_mesh(got[0], got[1], o.name)
        if _encloses(v, f, keep_outside_m):
            notes.append(
                f"amodal {o.name} would enclose the UE antenna, BS or camera: kept visible"
            )
            out.append(o)
            continue
        clear = () if keep_clear_m is None or o.is_ue else keep_clear_m
        if any(geo3.segment_hits_mesh(a, b, v, f) for a, b in clear):
            notes.append(f"amodal {o.name} would hide the UE the image shows: kept visible")
            out.append(o)
            continue
        out.append(
            dataclasses.replace(o, mesh=ReconstructedMesh(v, f, got[2]), visible_mesh=o.mesh)
        )
        completed.append(o.name)
    return out, completed, notes


def motion_axis(track_m: NDArray | None, bs: BSPose) -> tuple[NDArray, str]:
    """The UE's direction of motion from its fixes (k, 2+) ENU [m], oldest first, or the axis
    perpendicular to the boresight."""
    if track_m is not None:
        t = np.asarray(track_m, dtype=np.float64)[:, :2]
        t = t[np.all(np.isfinite(t), axis=1)]
        if len(t) >= 2 and np.linalg.norm(t[-1] - t[0]) >= UE_TRACK_MIN_M:
            return _unit(t[-1] - t[0]), "gps"
    return _street_axis(bs), "boresight"


def ue_body_object(
    ue_position_m: NDArray, object_id: int, bs: BSPose, track_m: NDArray | None = None
) -> tuple[TwinObject | None, list[str], dict]:
    """The UE's own car: a closed car-sized box below the UE antenna.

    The antenna is taken on the middle of the roof: the box is centred below it, oriented along
    the UE's motion (the displacement from its oldest to its newest GPS fix, when they lie
    :data:`UE_TRACK_MIN_M` apart) or else perpendicular to the boresight, stands on the ground
    and has its roof :data:`UE_BODY_CLEARANCE_M` below the antenna, at most the car height of
    :data:`meshtwin.constants.VEHICLE_SIZE_M`. A lower antenna shrinks the box (with a note);
    below :data:`UE_BODY_MIN_HEIGHT_M` the body is skipped (with a note). The antenna is never
    inside it.

    Parameters
    ----------
    ue_position_m : ndarray, shape (3,)
        UE antenna, ENU [m] (z: its height above the ground).
    object_id : int
        Id of the new object (unique in the twin, >= 1).
    bs : BSPose
    track_m : ndarray, shape (k, 2) or (k, 3), optional
        The UE's GPS fixes in ENU [m], oldest first (the last is the current one).

    Returns
    -------
    object : TwinObject or None
        Class car, flagged ``ue_body`` (not ``is_ue``: it stays in the radio scene).
    notes : list of str
        Warnings (shrunk or skipped).
    details : dict
        ``axis_rule`` (``"gps"`` or ``"boresight"``) and ``size_m`` (length, width, height) [m].
    """
    length, width, height = VEHICLE_SIZE_M["car"]
    ue = np.asarray(ue_position_m, dtype=np.float64)
    if not np.all(np.isfinite(ue)):
        return None, ["the UE's GPS fix is not finite: no UE body"], {}
    top = float(ue[2]) - UE_BODY_CLEARANCE_M
    if top < UE_BODY_MIN_HEIGHT_M:
        return (
            None,
            [f"UE antenna {ue[2]:.2f} m above the ground is too low for a car body: no UE body"],
            {},
        )
    notes = []
    if top < height:
        notes.append(f"UE body lowered to {top:.2f} m to stay below the antenna at {ue[2]:.2f} m")
        height = top
    axis, rule = motion_axis(track_m, bs)
    yaw = float(np.degrees(np.arctan2(axis[1], axis[0])))
    v, f = geo3.box([length, width, height], [ue[0], ue[1], 0.0], yaw)
    v, f = validate_mesh(v, f, UE_BODY_NAME)
    assert not geo3.point_in_mesh(ue, v, f)
    obj = TwinObject(
        object_id=int(object_id),
        name=UE_BODY_NAME,
        class_name="car",
        score=1.0,
        material=material_for_class("car").name,
        points_m=np.zeros((0, 3), np.float32),
        reflector=None,
        mesh=ReconstructedMesh(v, f, "ue_body"),
        ue_body=True,
    )
    return obj, notes, {"axis_rule": rule, "size_m": (length, width, height)}

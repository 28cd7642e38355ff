"""Per-object meshes from a depth map: grid triangulation, robust smoothing, decimation, solids,
class-prior primitives and the ground plane.

The default (``"grid"``) follows the measurements in ``docs/notes/perception-and-meshing.md``
§1: depth-grid triangulation of the object's pixels with a relative depth-jump filter and
small-component removal; the pixels that survive are smoothed (3x3 median, then a normalised
Gaussian on log-range restricted to them, so flying pixels never smear into the surface) and
re-triangulated; quadric decimation brings the mesh to a per-object triangle budget. ``solid=True``
extrudes the front surface along the viewing rays by a class-prior thickness into a closed solid.
Thin objects whose masks are too narrow (poles, trunks) become class-prior vertical cylinders at
their ground-contact point; an upright box is the last fallback. Every mesh is validated (finite,
consistent winding, no degenerate faces) before it is returned.
"""

from __future__ import annotations

import dataclasses
from types import MappingProxyType

import numpy as np
import trimesh
from numpy.typing import NDArray
from scipy import ndimage, sparse
from scipy.sparse.csgraph import connected_components

from meshtwin import geometry as geo3
from meshtwin.camera import Camera, pixel_centres, rotation_bs_to_world
from meshtwin.reconstruct import _o3d

__all__ = [
    "CLASS_THICKNESS_M",
    "COMPLETION_MODES",
    "MeshingConfig",
    "ReconstructedMesh",
    "grid_triangulate",
    "ground_plane",
    "mesh_object",
    "prior_cylinder",
    "upright_box",
    "validate_mesh",
]

#: Depth of an object behind its visible surface [m], per class (extrusion of solids).
CLASS_THICKNESS_M = MappingProxyType(
    {
        "building": 10.0,
        "tree": 3.0,
        "pole": 0.25,
        "sign": 0.05,
        "car": 1.8,
        "van": 2.0,
        "bus": 2.5,
        "truck": 2.5,
        "person": 0.4,
    }
)

#: Triangle budget per class after decimation (flat facades need few triangles).
CLASS_TRIANGLE_BUDGET = MappingProxyType(
    {"building": 400, "tree": 1500, "pole": 200, "sign": 100, "person": 300}
)

#: Smoothing of estimated (noisy) depth [px] (sigma about 2 px:
#: docs/notes/perception-and-meshing.md §1.5).
DEFAULT_SMOOTH_SIGMA_PX = 1.5

#: The depth grid is subsampled so that it has at most this many times the triangle budget.
GRID_OVERSAMPLING = 4.0

#: Classes that become vertical cylinders when their mask is thin.
CYLINDER_CLASSES = frozenset({"pole", "tree", "person"})

#: A thin object's (pole, trunk, person) distance from the camera is this percentile of its
#: points' horizontal distances: estimated depth smears a mask a few pixels wide towards the
#: background behind it (edge blur, mask bleed), so the nearest points are the least biased
#: (`synth33`, noisy:mild, a 6 px wide pole 36.6 m away: median depth 43.0 m, 10th percentile
#: 38.4 m, the perception's 3 % scale error included).
THIN_RANGE_PERCENTILE = 10.0

#: Values of :attr:`MeshingConfig.completion`.
COMPLETION_MODES = ("visible", "amodal")


@dataclasses.dataclass(frozen=True)
class MeshingConfig:
    """Meshing parameters.

    Attributes
    ----------
    method : {"grid", "box", "none"}
        ``"grid"``: depth-grid triangulation (default); ``"box"``: upright boxes for every object;
        ``"none"``: no meshes, only the point reflectors (all the point mode reads: its beams
        are those of a meshed twin, without the meshing's time).
    rel_jump : float
        Drop a triangle whose vertex ranges differ by more than this fraction.
    min_component_share : float
        Drop connected components with fewer faces than this share of the largest.
    smooth_sigma_px : float or None
        Gaussian smoothing of log-range over the surviving pixels [px]; 0 disables smoothing.
        None (default) chooses by the depth's origin in
        :func:`meshtwin.reconstruct.build.build_twin`: 0 for noise-free oracle depth
        (smoothing a clean depth map only bends planes: the median facade normal error of the
        test scenario's buildings rose from 0.0 to 1.6-8 deg with 1.5 px), and
        :data:`DEFAULT_SMOOTH_SIGMA_PX` for estimated depth (noisy, onnx).
    triangle_budget : int
        Decimation target for classes not in :data:`CLASS_TRIANGLE_BUDGET`.
    solid : bool
        Extrude the front surface into a closed solid by :data:`CLASS_THICKNESS_M`.
    thin_width_px : float
        Masks whose median row width is below this (or with fewer than ``min_pixels`` pixels)
        become class-prior primitives.
    min_pixels : int
        Objects with fewer pixels are not meshed (skipped and counted).
    completion : {"visible", "amodal"}
        ``"visible"`` (default): the meshes of the visible surfaces only. ``"amodal"``: vehicles,
        buildings and trees completed from class priors (:mod:`meshtwin.reconstruct.completion`);
        their visible meshes stay on the objects (``TwinObject.visible_mesh``).
    ue_from_image : bool
        Move the UE antenna onto the camera ray through its identified car, at the GPS fix's
        range (:func:`meshtwin.reconstruct.ue_identify.ue_on_camera_ray`): the image gives the
        direction to a fraction of a degree, the fix only to a few. Default False.
    ue_body : bool
        Add the UE's own car, a car-sized box below the UE antenna, to the twin and its radio
        scene (:func:`meshtwin.reconstruct.completion.ue_body_object`). Default False.
    """

    method: str = "grid"
    rel_jump: float = 0.07
    min_component_share: float = 0.05
    smooth_sigma_px: float | None = None
    triangle_budget: int = 1500
    solid: bool = False
    thin_width_px: float = 6.0
    min_pixels: int = 12
    completion: str = "visible"
    ue_body: bool = False
    ue_from_image: bool = False

    def __post_init__(self) -> None:
        if self.method not in ("grid", "box", "none"):
            raise ValueError(
                f"MeshingConfig.method must be 'grid', 'box' or 'none', got {self.method!r}"
            )
        if self.method == "none" and (self.completion != "visible" or self.ue_body):
            raise ValueError(
                "MeshingConfig.method 'none' builds no meshes to complete: it needs completion "
                "'visible' and no UE body"
            )
        if self.completion not in COMPLETION_MODES:
            raise ValueError(
                f"MeshingConfig.completion must be one of {COMPLETION_MODES}, "
                f"got {self.completion!r}"
            )
        if not self.rel_jump > 0:
            raise ValueError("MeshingConfig.rel_jump must be positive")
        if int(self.triangle_budget) < 4:
            raise ValueError("MeshingConfig.triangle_budget must be >= 4")


@dataclasses.dataclass(frozen=True)
class ReconstructedMesh:
    """The geometry of one twin object (or of the twin's ground) and how it was made.

    Only vertices, faces and the method: the object's name, class and material are on its
    :class:`meshtwin.twin.TwinObject`; :meth:`meshtwin.twin.DigitalTwin.radio_objects` joins both
    into :class:`meshtwin.geometry.SceneObject` s for the ray tracer.

    Attributes
    ----------
    vertices_m : ndarray, shape (n, 3) [m], ENU
    faces : ndarray, shape (m, 3), int
    method : str
        ``"grid"``, ``"grid+solid"``, ``"cylinder"`` or ``"box"`` (``"plane"`` for the ground);
        amodal completion: ``"amodal_box"``, ``"amodal_facade"``, ``"amodal_tree"``, and
        ``"ue_body"`` for the UE's own car.
    """

    vertices_m: NDArray
    faces: NDArray
    method: str


# --- validation ---------------------------------------------------------------------------------


def validate_mesh(vertices: NDArray, faces: NDArray, name: str) -> tuple[NDArray, NDArray]:
    """Remove degenerate faces and unused vertices, make the winding consistent, then check.

    Raises ValueError (naming the mesh) if nothing valid is left.
    """
    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    if not np.all(np.isfinite(v)):
        raise ValueError(f"mesh {name!r}: non-finite vertices")
    if len(f):
        tri = v[f]
        area2 = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
        f = f[(area2 > 1e-9) & (f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])]
    if not len(f):
        raise ValueError(f"mesh {name!r}: no non-degenerate faces")
    used, inverse = np.unique(f, return_inverse=True)
    v, f = v[used], inverse.reshape(-1, 3)
    if not _directed_edges_unique(f):
        m = trimesh.Trimesh(v, f, process=False)
        if not m.is_winding_consistent:
            trimesh.repair.fix_winding(m)
            v, f = np.asarray(m.vertices), np.asarray(m.faces, dtype=np.int64)
    geo3.check_mesh(v, f, name)
    return v, f


def _directed_edges_unique(faces: NDArray) -> bool:
    """Whether no directed edge occurs twice in faces (m, 3): then every two faces that share an
    edge run along it in opposite directions, i.e. the winding is consistent (a quick test that
    spares building a trimesh for the common case; False says nothing)."""
    e = faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    key = e[:, 0] * (int(faces.max()) + 1) + e[:, 1]
    return np.unique(key).size == key.size


# --- grid triangulation -------------------------------------------------------------------------


def grid_triangulate(
    points: NDArray,
    valid: NDArray,
    range_m: NDArray,
    eye_m: NDArray,
    rel_jump: float,
    min_component_share: float,
) -> tuple[NDArray, NDArray, NDArray]:
    """Triangulate a depth grid: two triangles per 2x2 block of valid pixels.

    Each block is split along its shorter 3-D diagonal; triangles whose vertex ranges differ by
    more than ``rel_jump`` (relative) are dropped (depth discontinuities, flying pixels); faces are
    wound to face the eye; connected components smaller than ``min_component_share`` of the
    largest are dropped.

    Parameters
    ----------
    points : ndarray, shape (h, w, 3)
        3-D point per pixel [m].
    valid : ndarray of bool, shape (h, w)
    range_m : ndarray, shape (h, w)
        Range per pixel [m] (for the jump test).
    eye_m : ndarray, shape (3,)
        Camera centre [m].

    Returns
    -------
    vertices : ndarray, shape (n, 3)
    faces : ndarray, shape (m, 3)
    used : ndarray of bool, shape (h, w)
        Pixels referenced by a kept face.
    """
    h, w = valid.shape
    idx = np.arange(h * w).reshape(h, w)
    a, b = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel()
    c, d = idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
    ok = valid.ravel()
    block = ok[a] & ok[b] & ok[c] & ok[d]
    a, b, c, d = a[block], b[block], c[block], d[block]
    p = points.reshape(-1, 3)
    diag1 = np.linalg.norm(p[a] - p[d], axis=1) <= np.linalg.norm(p[b] - p[c], axis=1)
    t1 = np.where(diag1[:, None], np.stack([a, c, d], 1), np.stack([a, c, b], 1))
    t2 = np.where(diag1[:, None], np.stack([a, d, b], 1), np.stack([b, c, d], 1))
    faces = np.concatenate([t1, t2])
    r = range_m.reshape(-1)[faces]
    faces = faces[r.max(axis=1) / np.maximum(r.min(axis=1), 1e-9) - 1.0 <= rel_jump]
    if len(faces):
        tri = p[faces]
        normal = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        away = np.sum(normal * (eye_m - tri[:, 0]), axis=1) < 0
        faces[away] = faces[away][:, [0, 2, 1]]
        # connected components through shared vertices
        n = h * w
        rows = np.concatenate([faces[:, 0], faces[:, 1]])
        cols = np.concatenate([faces[:, 1], faces[:, 2]])
        graph = sparse.coo_matrix((np.ones(rows.size), (rows, cols)), shape=(n, n))
        _, label = connected_components(graph, directed=False)
        face_label = label[faces[:, 0]]
        counts = np.bincount(face_label)
        faces = faces[counts[face_label] >= min_component_share * counts.max()]
    used = np.zeros(h * w, dtype=bool)
    used[faces.ravel()] = True
    uniq, inverse = np.unique(faces, return_inverse=True)
    return p[uniq], inverse.reshape(-1, 3), used.reshape(h, w)


def _smooth_log_range(range_m: NDArray, trusted: NDArray, sigma_px: float) -> NDArray:
    """3x3 median then normalised Gaussian of log-range, both over trusted pixels only."""
    logr = np.where(trusted, np.log(np.where(trusted, range_m, 1.0)), np.nan)
    padded = np.pad(logr, 1, constant_values=np.nan)
    h, w = logr.shape
    stack = np.stack([padded[i : i + h, j : j + w] for i in range(3) for j in range(3)])
    with np.errstate(all="ignore"):
        import warnings

        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN windows outside the mask
            med = np.nanmedian(stack, axis=0)
    med = np.where(trusted, med, 0.0)
    wgt = trusted.astype(np.float64)
    num = ndimage.gaussian_filter(med * wgt, sigma_px, mode="constant")
    den = ndimage.gaussian_filter(wgt, sigma_px, mode="constant")
    with np.errstate(divide="ignore", invalid="ignore"):
        out = np.exp(num / den)
    return np.where(trusted, out, np.nan)


def _crop(mask: NDArray, pad: int = 1) -> tuple[slice, slice]:
    """The bounding window of a non-empty mask (H, W), grown by ``pad`` pixels on each side."""
    rows = np.flatnonzero(mask.any(axis=1))
    cols = np.flatnonzero(mask[rows[0] : rows[-1] + 1].any(axis=0))
    r0, r1 = max(rows[0] - pad, 0), min(rows[-1] + pad + 1, mask.shape[0])
    c0, c1 = max(cols[0] - pad, 0), min(cols[-1] + pad + 1, mask.shape[1])
    return slice(r0, r1), slice(c0, c1)


def _depth_window(mask: NDArray, range_m: NDArray) -> tuple[slice, slice, NDArray] | None:
    """The padded bounding window of a mask's pixels with depth, and those pixels in it.

    Equals ``_crop(good)`` and ``good[_crop(good)]`` for ``good = mask & (range_m > 0)`` (finite),
    computed on the mask's own window (1 px around it, which holds ``good``'s padded box) rather
    than on the whole image. None when no pixel of the mask has depth.
    """
    if not mask.any():
        return None
    ws, wc = _crop(mask)
    r = range_m[ws, wc]
    good = mask[ws, wc] & np.isfinite(r) & (r > 0)
    if not good.any():
        return None
    rr, cc = _crop(good)
    rs = slice(ws.start + rr.start, ws.start + rr.stop)
    cs = slice(wc.start + cc.start, wc.start + cc.stop)
    return rs, cs, good[rr, cc]


def _extrude(vertices, faces, eye_m, thickness_m):
    """Close an open front surface into a solid by pushing a copy back along the viewing rays."""
    v, f = _o3d.remove_non_manifold(vertices, faces)
    if len(f) == 0:
        raise ValueError("nothing left to extrude")
    rays = v - eye_m
    rays /= np.linalg.norm(rays, axis=1, keepdims=True)
    back = v + rays * thickness_m
    n = len(v)
    edges = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    key = np.sort(edges, axis=1)
    _, inv, counts = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    boundary = edges[counts[inv.ravel()] == 1]
    # the front faces the eye; the back copy faces away; side quads follow the front's edges
    sides = np.concatenate(
        [
            np.stack([boundary[:, 1], boundary[:, 0], boundary[:, 0] + n], 1),
            np.stack([boundary[:, 1], boundary[:, 0] + n, boundary[:, 1] + n], 1),
        ]
    )
    faces_all = np.concatenate([f, f[:, [0, 2, 1]] + n, sides])
    return np.concatenate([v, back]), faces_all


# --- primitives ---------------------------------------------------------------------------------


def prior_cylinder(points_m: NDArray, mask: NDArray, range_m: NDArray, camera: Camera):
    """A closed vertical cylinder standing on the ground below the object's points.

    The visible points lie on the object's front: its front is :data:`THIN_RANGE_PERCENTILE` of
    their horizontal distances from the camera away, in the median direction of the points, and
    the axis one radius behind it. The radius is half the median mask row width back-projected
    at that distance (clamped to 0.05-1.0 m). The cylinder spans from the ground (z = 0) to the
    top of the points, their steepest elevation seen from the camera at that distance (so points
    smeared backwards along their rays neither move nor raise it).

    Parameters
    ----------
    points_m : ndarray, shape (n, 3)
        The object's back-projected points, ENU [m].
    mask : ndarray of bool, shape (h, w)
        Its pixels.
    range_m : ndarray, shape (h, w)
        Range depth [m] (unused; kept for the meshing backends' common signature).
    camera : Camera

    Returns
    -------
    (vertices (n, 3) [m], faces (m, 3))
    """
    eye = camera.pose.position_m
    rel = np.asarray(points_m[:, :2], dtype=np.float64) - eye[:2]
    dist = np.maximum(np.hypot(rel[:, 0], rel[:, 1]), 1e-6)
    mean_dir = rel.sum(axis=0) / dist.sum()
    base = np.arctan2(mean_dir[1], mean_dir[0])
    offset = np.arctan2(rel[:, 1], rel[:, 0]) - base
    azimuth = base + float(np.median(np.arctan2(np.sin(offset), np.cos(offset))))
    front = float(np.percentile(dist, THIN_RANGE_PERCENTILE))
    widths = mask.sum(axis=1)
    width_px = float(np.median(widths[widths > 0]))
    radius = float(np.clip(0.5 * width_px * front / camera.intrinsics.fx_px, 0.05, 1.0))
    axis = front + radius
    xy = eye[:2] + axis * np.array([np.cos(azimuth), np.sin(azimuth)])
    top = float(eye[2] + np.max((points_m[:, 2] - eye[2]) / dist) * front)
    return geo3.cylinder(radius, max(top, 0.3), [xy[0], xy[1], 0.0], sections=12)


def upright_box(points_m: NDArray):
    """A gravity-aligned box around the points: yaw from the 2-D principal axis of their ground
    projection, from the ground (z = 0) to their highest point; sides at least 0.2 m."""
    xy = points_m[:, :2]
    centre = xy.mean(axis=0)
    if len(xy) >= 3 and np.ptp(xy, axis=0).max() > 1e-6:
        _, _, vt = np.linalg.svd(xy - centre, full_matrices=False)
        axis = vt[0]
    else:
        axis = np.array([1.0, 0.0])
    yaw = float(np.degrees(np.arctan2(axis[1], axis[0])))
    c, s = np.cos(np.radians(yaw)), np.sin(np.radians(yaw))
    local = (xy - centre) @ np.array([[c, -s], [s, c]])
    lo, hi = local.min(axis=0), local.max(axis=0)
    ext = np.maximum(hi - lo, 0.2)
    mid = (lo + hi) / 2
    base = centre + np.array([[c, -s], [s, c]]) @ mid
    height = max(float(points_m[:, 2].max()), 0.2)
    return geo3.box([ext[0], ext[1], height], [base[0], base[1], 0.0], yaw)


def ground_plane(
    heading_deg: float, near_m: float = -30.0, far_m: float = 200.0, half_width_m: float = 200.0
):
    """The flat ground z = 0 as a quad around the BS: site-frame x (boresight) in
    [near_m, far_m] and |y| <= half_width_m [m].

    Returns vertices (4, 3) [m] (ENU) and faces (2, 3), normal up.
    """
    corners = np.array(
        [
            [near_m, -half_width_m, 0.0],
            [far_m, -half_width_m, 0.0],
            [far_m, half_width_m, 0.0],
            [near_m, half_width_m, 0.0],
        ]
    )
    return geo3.quad(corners @ rotation_bs_to_world(heading_deg).T)


# --- the per-object entry point -----------------------------------------------------------------


def mesh_object(
    mask: NDArray,
    range_m: NDArray,
    camera: Camera,
    class_name: str,
    config: MeshingConfig,
    name: str,
) -> ReconstructedMesh | None:
    """Mesh one object from its mask and the (range) depth image.

    Parameters
    ----------
    mask : ndarray of bool, shape (H, W)
        The object's pixels.
    range_m : ndarray, shape (H, W)
        Range depth [m]; non-finite or non-positive where unknown.
    camera : Camera
    class_name : str
    config : MeshingConfig
    name : str
        For error messages.

    Returns
    -------
    ReconstructedMesh or None
        None when the object has too few pixels with depth (the caller counts it as skipped).
    """
    window = _depth_window(mask, range_m)
    if window is None or window[2].sum() < config.min_pixels:
        return None
    rs, cs, sub = window
    rng = np.where(sub, range_m[rs, cs], np.nan)
    centres = pixel_centres(camera.intrinsics, rs, cs)
    rays = camera.pixel_to_world_ray(centres)
    eye = camera.pose.position_m
    pts = eye + rays * np.nan_to_num(rng)[..., None]
    obj_points = pts[sub]

    widths = sub.sum(axis=1)
    thin = float(np.median(widths[widths > 0])) < config.thin_width_px
    if config.method == "box":
        return ReconstructedMesh(*validate_mesh(*upright_box(obj_points), name), "box")
    if class_name == "pole" or (thin and class_name in CYLINDER_CLASSES):
        v, f = prior_cylinder(obj_points, sub, rng, camera)
        return ReconstructedMesh(*validate_mesh(v, f, name), "cylinder")

    budget = min(
        CLASS_TRIANGLE_BUDGET.get(class_name, config.triangle_budget), config.triangle_budget
    )
    # Subsample the grid so that decimation starts from at most ~GRID_OVERSAMPLING x the budget:
    # quadric decimation cost grows with its input, and a coarser grid loses nothing the budget
    # keeps (2 triangles per pixel block).
    stride = max(1, int(np.ceil(np.sqrt(2.0 * sub.sum() / (GRID_OVERSAMPLING * budget)))))
    sub_s, rng_s, rays_s = (
        sub[::stride, ::stride],
        rng[::stride, ::stride],
        rays[::stride, ::stride],
    )
    pts_s = pts[::stride, ::stride]
    jump = config.rel_jump * stride
    v, f, used = grid_triangulate(
        pts_s, sub_s, np.nan_to_num(rng_s), eye, jump, config.min_component_share
    )
    sigma = DEFAULT_SMOOTH_SIGMA_PX if config.smooth_sigma_px is None else config.smooth_sigma_px
    if sigma > 0 and used.sum() >= 4:
        smooth = _smooth_log_range(np.nan_to_num(rng_s), used, sigma / stride)
        pts2 = eye + rays_s * np.nan_to_num(smooth)[..., None]
        v, f, _ = grid_triangulate(
            pts2, used, np.nan_to_num(smooth), eye, jump, config.min_component_share
        )
    if len(f) < 2:
        return ReconstructedMesh(*validate_mesh(*upright_box(obj_points), name), "box")
    v, f = _o3d.decimate(v, f, budget)
    method = "grid"
    if config.solid:
        try:
            v, f = _extrude(v, f, eye, CLASS_THICKNESS_M.get(class_name, 1.0))
            method = "grid+solid"
        except ValueError:
            method = "grid"
    try:
        return ReconstructedMesh(*validate_mesh(v, f, name), method)
    except ValueError:
        return ReconstructedMesh(*validate_mesh(*upright_box(obj_points), name), "box")

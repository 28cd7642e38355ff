"""Triangle-mesh objects shared by the synthetic worlds and the twin, and primitive builders.

A :class:`SceneObject` is plain NumPy: vertices (num_vertices, 3) float64 in metres (world ENU),
faces (num_faces, 3) int64 indices, counter-clockwise seen from outside (outward normals). Sionna,
Mitsuba and open3d objects are built from it inside their adapters only.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import trimesh
from numpy.typing import ArrayLike, NDArray

from meshtwin.classes import CLASS_IDS
from meshtwin.materials import MATERIALS

__all__ = [
    "SceneObject",
    "box",
    "check_mesh",
    "cylinder",
    "icosphere",
    "merge",
    "point_in_mesh",
    "quad",
    "segment_hits_mesh",
    "transform",
]


def check_mesh(vertices: NDArray, faces: NDArray, name: str) -> None:
    """Raise ValueError unless a mesh is finite, non-empty, indexed correctly and non-degenerate.

    Parameters
    ----------
    vertices : ndarray, shape (num_vertices, 3) [m]
    faces : ndarray, shape (num_faces, 3) int
    name : str
        Used in the message.
    """
    if vertices.ndim != 2 or vertices.shape[1] != 3 or vertices.shape[0] < 3:
        raise ValueError(f"mesh {name!r}: vertices must have shape (>= 3, 3), got {vertices.shape}")
    if faces.ndim != 2 or faces.shape[1] != 3 or faces.shape[0] < 1:
        raise ValueError(f"mesh {name!r}: faces must have shape (>= 1, 3), got {faces.shape}")
    if not np.all(np.isfinite(vertices)):
        raise ValueError(f"mesh {name!r}: vertices must be finite")
    if faces.min() < 0 or faces.max() >= vertices.shape[0]:
        raise ValueError(f"mesh {name!r}: face indices must lie in [0, {vertices.shape[0] - 1}]")
    tri = vertices[faces]
    area2 = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    if np.any(area2 <= 1e-12):
        raise ValueError(
            f"mesh {name!r}: {int(np.sum(area2 <= 1e-12))} degenerate (zero-area) faces"
        )


@dataclasses.dataclass(frozen=True)
class SceneObject:
    """One object of a radio scene: a named triangle mesh with a class and a radio material.

    What the ray tracer and the renderer take (one Sionna ``SceneObject`` each in
    :mod:`meshtwin._rt`): the synthetic worlds' objects, and a twin's meshes with their identity
    (:meth:`meshtwin.twin.DigitalTwin.radio_objects`). A twin object's own geometry is a
    :class:`meshtwin.reconstruct.meshing.ReconstructedMesh` (no name, class or material).

    Attributes
    ----------
    name : str
        Unique within a scene (used as the Sionna object name).
    vertices_m : ndarray, shape (num_vertices, 3), float64
        Vertex positions in the world frame [m].
    faces : ndarray, shape (num_faces, 3), int64
        Triangle vertex indices.
    class_name : str
        One of :data:`meshtwin.classes.CLASSES`.
    material : str
        Key of :data:`meshtwin.materials.MATERIALS`.
    instance_id : int
        Positive id, unique within a scene (0 is "no object" in instance images).
    is_ue : bool
        True for the UE's vehicle.
    """

    name: str
    vertices_m: NDArray
    faces: NDArray
    class_name: str
    material: str
    instance_id: int
    is_ue: bool = False

    def __post_init__(self) -> None:
        v = np.ascontiguousarray(self.vertices_m, dtype=np.float64)
        f = np.ascontiguousarray(self.faces, dtype=np.int64)
        check_mesh(v, f, self.name)
        if self.class_name not in CLASS_IDS or self.class_name == "none":
            raise ValueError(f"mesh {self.name!r}: unknown class {self.class_name!r}")
        if self.material not in MATERIALS:
            raise ValueError(
                f"mesh {self.name!r}: unknown material {self.material!r}; "
                f"expected one of {', '.join(MATERIALS)}"
            )
        if int(self.instance_id) < 1:
            raise ValueError(f"mesh {self.name!r}: instance_id must be >= 1")
        object.__setattr__(self, "vertices_m", v)
        object.__setattr__(self, "faces", f)

    @property
    def bounds_m(self) -> NDArray:
        """Axis-aligned bounds, shape (2, 3): [min, max] [m]."""
        return np.stack([self.vertices_m.min(axis=0), self.vertices_m.max(axis=0)])

    def to_trimesh(self) -> trimesh.Trimesh:
        """The mesh as a :class:`trimesh.Trimesh` (not processed, so indices are kept)."""
        return trimesh.Trimesh(self.vertices_m, self.faces, process=False)

    def moved(self, translation_m: ArrayLike, yaw_deg: float = 0.0, name: str | None = None):
        """A copy rotated by ``yaw_deg`` about its own vertical axis through its base centre,
        then translated."""
        v = transform(self.vertices_m, translation_m, yaw_deg, pivot=self.base_centre_m)
        return dataclasses.replace(self, vertices_m=v, name=name or self.name)

    @property
    def base_centre_m(self) -> NDArray:
        """Centre of the bottom face of the bounding box, shape (3,) [m]."""
        lo, hi = self.bounds_m
        return np.array([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]])


def transform(
    vertices_m: NDArray, translation_m: ArrayLike, yaw_deg: float = 0.0, pivot: ArrayLike = 0.0
) -> NDArray:
    """Rotate points (n, 3) counter-clockwise by ``yaw_deg`` about a vertical axis through
    ``pivot`` (3,), then translate by ``translation_m`` (3,). Returns (n, 3) [m]."""
    c, s = np.cos(np.radians(yaw_deg)), np.sin(np.radians(yaw_deg))
    rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    p = np.asarray(pivot, dtype=np.float64)
    return (vertices_m - p) @ rot.T + p + np.asarray(translation_m, dtype=np.float64)


def box(extents_m: ArrayLike, base_centre_m: ArrayLike = (0, 0, 0), yaw_deg: float = 0.0):
    """A closed box standing on ``base_centre_m`` (3,), sides ``extents_m`` (3,) [m] before the yaw.

    Returns
    -------
    vertices : ndarray, shape (8, 3) [m]
    faces : ndarray, shape (12, 3)
        Shared vertices (so Sionna finds the wedges for diffraction), outward winding.
    """
    ext = np.asarray(extents_m, dtype=np.float64)
    m = trimesh.creation.box(extents=ext)
    v = np.asarray(m.vertices) + [0.0, 0.0, ext[2] / 2]
    return transform(v, base_centre_m, yaw_deg), np.asarray(m.faces, dtype=np.int64)


def cylinder(radius_m: float, height_m: float, base_centre_m: ArrayLike = (0, 0, 0), sections=12):
    """A closed vertical cylinder standing on ``base_centre_m`` (3,) [m].

    Returns vertices (n, 3) [m] and faces (m, 3), outward winding.
    """
    m = trimesh.creation.cylinder(radius=radius_m, height=height_m, sections=sections)
    v = np.asarray(m.vertices) + [0.0, 0.0, height_m / 2] + np.asarray(base_centre_m, float)
    return v, np.asarray(m.faces, dtype=np.int64)


def icosphere(radius_m: float, centre_m: ArrayLike, subdivisions: int = 1, scale=(1.0, 1.0, 1.0)):
    """A closed (ellipsoidal) icosphere; returns vertices (n, 3) [m] and faces (m, 3)."""
    m = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius_m)
    v = np.asarray(m.vertices) * np.asarray(scale, float) + np.asarray(centre_m, float)
    return v, np.asarray(m.faces, dtype=np.int64)


def quad(corners_m: ArrayLike):
    """A planar quadrilateral from 4 corners (4, 3) [m] in counter-clockwise order seen from the
    side its normal points to. Returns vertices (4, 3) and faces (2, 3)."""
    v = np.asarray(corners_m, dtype=np.float64)
    if v.shape != (4, 3):
        raise ValueError(f"quad(corners_m): expected shape (4, 3), got {v.shape}")
    return v, np.array([[0, 1, 2], [0, 2, 3]], dtype=np.int64)


def merge(parts) -> tuple[NDArray, NDArray]:
    """One mesh from several: ``parts`` is a sequence of (vertices (n_i, 3), faces (m_i, 3));
    returns the stacked vertices (sum n_i, 3) and faces (sum m_i, 3), re-indexed.

    Examples
    --------
    >>> v, f = merge([box([1, 1, 1]), box([1, 1, 1], [3, 0, 0])])
    >>> v.shape, f.shape, int(f.max())
    ((16, 3), (24, 3), 15)
    """
    verts, faces, offset = [], [], 0
    for v, f in parts:
        verts.append(np.asarray(v))
        faces.append(np.asarray(f) + offset)
        offset += len(v)
    return np.concatenate(verts), np.concatenate(faces)


def _ray_hits(origin_m: NDArray, direction: NDArray, v: NDArray, f: NDArray) -> NDArray:
    """Ray parameters t of the ray's crossings with each triangle (Moller-Trumbore), shape (m,);
    NaN where it misses. The ray is ``origin_m + t * direction``, t > 0."""
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    e1, e2 = b - a, c - a
    pv = np.cross(direction, e2)
    det = np.sum(e1 * pv, axis=1)
    ok = np.abs(det) > 1e-12
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    t_vec = origin_m - a
    u = np.sum(t_vec * pv, axis=1) * inv
    q = np.cross(t_vec, e1)
    w = (direction @ q.T) * inv
    t = np.sum(e2 * q, axis=1) * inv
    hits = ok & (u >= 0) & (w >= 0) & (u + w <= 1) & (t > 1e-9)
    return np.where(hits, t, np.nan)


def point_in_mesh(point_m: ArrayLike, vertices_m: NDArray, faces: NDArray) -> bool:
    """Whether a point lies inside a closed (watertight) mesh, by ray-crossing parity.

    Open meshes (surfaces) contain nothing and return False. Parameters: point (3,) [m],
    vertices (n, 3) [m], faces (m, 3).
    """
    v = np.asarray(vertices_m, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    if not trimesh.Trimesh(v, f, process=False).is_watertight:
        return False
    p = np.asarray(point_m, dtype=np.float64)
    d = np.array([0.5773, 0.5774, 0.5772])  # an oblique direction: avoids edges of boxes
    return bool(np.count_nonzero(np.isfinite(_ray_hits(p, d, v, f))) % 2 == 1)


def segment_hits_mesh(
    start_m: ArrayLike, end_m: ArrayLike, vertices_m: NDArray, faces: NDArray
) -> bool:
    """Whether the segment from ``start_m`` to ``end_m`` (3,) [m] crosses a triangle of the mesh
    (vertices (n, 3) [m], faces (m, 3)).

    >>> v, f = box((2.0, 2.0, 2.0))  # -1..1 in x and y, 0..2 in z
    >>> segment_hits_mesh([-5, 0, 1], [5, 0, 1], v, f)
    True
    >>> segment_hits_mesh([-5, 0, 3], [5, 0, 3], v, f)  # above the box
    False
    >>> segment_hits_mesh([-5, 0, 1], [-2, 0, 1], v, f)  # stops short of the box
    False
    """
    a = np.asarray(start_m, dtype=np.float64)
    d = np.asarray(end_m, dtype=np.float64) - a
    t = _ray_hits(a, d, np.asarray(vertices_m, dtype=np.float64), np.asarray(faces, np.int64))
    return bool(np.any(t[np.isfinite(t)] < 1.0))

"""Thin adapter around open3d: the only module of meshtwin that imports it (lazily).

Everything crossing the boundary is NumPy: vertices (n, 3) float64 [m], faces (m, 3) int64.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

__all__ = ["decimate", "remove_non_manifold"]


def _mesh(vertices: NDArray, faces: NDArray):
    import open3d as o3d

    m = o3d.geometry.TriangleMesh()
    m.vertices = o3d.utility.Vector3dVector(np.asarray(vertices, dtype=np.float64))
    m.triangles = o3d.utility.Vector3iVector(np.asarray(faces, dtype=np.int32))
    return m


def _arrays(m) -> tuple[NDArray, NDArray]:
    return np.asarray(m.vertices, dtype=np.float64), np.asarray(m.triangles, dtype=np.int64)


def decimate(vertices: NDArray, faces: NDArray, target_faces: int) -> tuple[NDArray, NDArray]:
    """Quadric-error decimation to at most ``target_faces`` triangles (no-op when already below).

    Returns cleaned vertices (n, 3) [m] and faces (m, 3): degenerate and duplicated triangles and
    unreferenced vertices removed.
    """
    if len(faces) <= target_faces:
        return vertices, faces
    m = _mesh(vertices, faces).simplify_quadric_decimation(int(target_faces))
    m.remove_degenerate_triangles()
    m.remove_duplicated_triangles()
    m.remove_unreferenced_vertices()
    return _arrays(m)


def remove_non_manifold(vertices: NDArray, faces: NDArray) -> tuple[NDArray, NDArray]:
    """Drop non-manifold edges and split bow-tie vertices' fans (needed before extrusion)."""
    m = _mesh(vertices, faces)
    m.remove_non_manifold_edges()
    bad = np.asarray(m.get_non_manifold_vertices())
    if bad.size:
        m.remove_vertices_by_index(bad.tolist())
    m.remove_degenerate_triangles()
    m.remove_unreferenced_vertices()
    return _arrays(m)

"""What the inspection figures draw, without drawing: the paths, the objects they touch, the
extents of the views. Pure NumPy, so that the choices can be tested without rendering.

Coordinates are world ENU [m] (origin on the ground below the BS), as in
:class:`meshtwin.twin.DigitalTwin`.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = [
    "DrawnPath",
    "Extent",
    "clipped_objects",
    "object_vertices",
    "plan_extents",
    "range_from_bs",
    "select_paths",
    "view_extent",
]

#: Speed of light [m/s].
_C = 299_792_458.0

#: A vertex closer than this to an object's bounding box is on that object [m].
TOUCH_TOLERANCE_M = 0.5

#: A vertex below this height touches the ground when it is on no object [m].
GROUND_HEIGHT_M = 0.2

#: Only the part of a touched object within this distance of the path's vertex on it enters the
#: extent (a reconstructed facade can reach hundreds of metres away) [m].
OBJECT_REACH_M = 20.0


@dataclasses.dataclass(frozen=True)
class Extent:
    """An axis-aligned rectangle of a view: ``(x_min, x_max, y_min, y_max)`` [m].

    For the top view x, y are east and north; for the side view, range from the BS and height.
    """

    x_min: float
    x_max: float
    y_min: float
    y_max: float

    def contains(self, points: ArrayLike) -> NDArray:
        """Which of the points (..., 2) lie inside (borders included), shape (...)."""
        p = np.asarray(points, dtype=np.float64)
        return (
            (p[..., 0] >= self.x_min)
            & (p[..., 0] <= self.x_max)
            & (p[..., 1] >= self.y_min)
            & (p[..., 1] <= self.y_max)
        )

    @property
    def xlim(self) -> tuple[float, float]:
        """(x_min, x_max)."""
        return (self.x_min, self.x_max)

    @property
    def ylim(self) -> tuple[float, float]:
        """(y_min, y_max)."""
        return (self.y_min, self.y_max)


@dataclasses.dataclass(frozen=True)
class DrawnPath:
    """One path as the figures draw it.

    Attributes
    ----------
    rank : int
        1 for the strongest drawn path.
    index : int
        Index of the path in the simulation result.
    kind : str
        ``"LoS"``, ``"P"`` (point reflector) or the interaction letters (``"RS"``, ...).
    objects : tuple of str
        The object at each interaction, UE to BS (``"ground"`` for the ground, ``"?"`` where
        none is found); empty for the line of sight.
    power_db : float
        Path power gain [dB].
    delay_ns : float
        Delay [ns].
    azimuth_deg : float
        Arrival azimuth at the BS from its boresight [deg].
    vertices_m : ndarray, shape (k, 3)
        Interaction points UE to BS, ENU [m] (k = 0 for the line of sight, and for a path whose
        result has no vertices: see ``has_vertices``).
    has_vertices : bool
        False when the result did not record the path's interaction points (an old result) and
        the path is a bounce: it cannot be drawn as a polyline.
    """

    rank: int
    index: int
    kind: str
    objects: tuple[str, ...]
    power_db: float
    delay_ns: float
    azimuth_deg: float
    vertices_m: NDArray
    has_vertices: bool

    def polyline_m(self, ue_m: ArrayLike, bs_m: ArrayLike) -> NDArray:
        """UE, the interaction points, BS: shape (k + 2, 3) [m]."""
        return np.vstack([np.reshape(ue_m, (1, 3)), self.vertices_m, np.reshape(bs_m, (1, 3))])


def object_vertices(obj) -> NDArray:
    """An object's geometry as points (n, 3) [m]: its mesh's vertices, else its pixels' points
    (and its reflector)."""
    if obj.mesh is not None:
        return np.asarray(obj.mesh.vertices_m, dtype=np.float64)
    pts = np.asarray(obj.points_m, dtype=np.float64).reshape(-1, 3)
    if obj.reflector is not None:
        pts = np.vstack([pts, np.reshape(obj.reflector.position_m, (1, 3))])
    return pts


def _box_distance(p: NDArray, lo: NDArray, hi: NDArray) -> float:
    return float(np.linalg.norm(np.maximum(0.0, np.maximum(lo - p, p - hi))))


def _vertex_objects(twin, vertices: NDArray) -> list[str]:
    """The nearest object (within :data:`TOUCH_TOLERANCE_M` of its bounds) of each vertex."""
    boxes = []
    for o in twin.objects:
        if o.is_ue:
            continue
        v = object_vertices(o)
        if len(v):
            boxes.append((o.name, v.min(axis=0), v.max(axis=0)))
    out = []
    for p in vertices:
        best, dist = "?", TOUCH_TOLERANCE_M
        for name, lo, hi in boxes:
            d = _box_distance(p, lo, hi)
            if d <= dist:
                best, dist = name, d
        if best == "?" and p[2] < GROUND_HEIGHT_M:
            best = "ground"
        out.append(best)
    return out


def select_paths(twin, result, num_paths: int = 5) -> tuple[DrawnPath, ...]:
    """The ``num_paths`` strongest paths of a result, strongest first.

    Parameters
    ----------
    twin : DigitalTwin
    result : SimulationResult or None
        None gives no paths.
    num_paths : int
        How many to draw (>= 0).

    Returns
    -------
    tuple of DrawnPath
    """
    if result is None or result.num_paths == 0 or num_paths <= 0:
        return ()
    order = np.argsort(-np.asarray(result.path_power), kind="stable")[: int(num_paths)]
    out = []
    for rank, i in enumerate(order, start=1):
        i = int(i)
        verts = None if result.path_vertices_m is None else result.path_vertices_m[i]
        v = np.zeros((0, 3)) if verts is None else np.asarray(verts, dtype=np.float64)
        v = v.reshape(-1, 3)
        objects = _vertex_objects(twin, v)
        first = result.path_object[i]
        if first and objects and objects[0] != first:
            objects[0] = first
        if not objects and first:
            objects = [first]
        power = float(result.path_power[i])
        out.append(
            DrawnPath(
                rank=rank,
                index=i,
                kind=result.path_kind[i],
                objects=tuple(objects),
                power_db=10 * np.log10(power) if power > 0 else -np.inf,
                delay_ns=float(result.path_delay_s[i]) * 1e9,
                azimuth_deg=float(result.path_azimuth_deg[i]),
                vertices_m=v,
                has_vertices=verts is not None or result.path_kind[i] == "LoS",
            )
        )
    return tuple(out)


def view_extent(points: ArrayLike, margin_m: float = 5.0, min_span_m: float = 20.0) -> Extent:
    """The smallest rectangle around points, with a margin and a minimum size.

    Parameters
    ----------
    points : array_like, shape (n, 2)
        Points that must be inside [m] (n >= 1).
    margin_m : float
        Added on every side [m].
    min_span_m : float
        Each side at least this long, grown about the centre [m].

    Returns
    -------
    Extent
    """
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    p = p[np.all(np.isfinite(p), axis=1)]
    if p.size == 0:
        raise ValueError("view_extent needs at least one finite point")
    lo, hi = p.min(axis=0) - margin_m, p.max(axis=0) + margin_m
    centre, half = (lo + hi) / 2, np.maximum((hi - lo) / 2, min_span_m / 2)
    x0, y0 = centre - half
    x1, y1 = centre + half
    return Extent(float(x0), float(x1), float(y0), float(y1))


def _required_points(twin, paths: tuple[DrawnPath, ...]) -> NDArray:
    """BS, UE, every path vertex, and the parts of the touched objects near those vertices."""
    pts = [np.reshape(twin.bs.position_m, (1, 3)), np.reshape(twin.ue_position_m, (1, 3))]
    by_name = {o.name: o for o in twin.objects}
    for p in paths:
        pts.append(p.vertices_m)
        for name, v in zip(p.objects, p.vertices_m, strict=False):
            if name in by_name:
                ov = object_vertices(by_name[name])
                pts.append(ov[np.linalg.norm(ov - v, axis=1) <= OBJECT_REACH_M])
    return np.vstack(pts)


def range_from_bs(twin, points_m: ArrayLike) -> NDArray:
    """Horizontal distance from the BS of points (..., 3) [m], shape (...)."""
    p = np.asarray(points_m, dtype=np.float64)
    return np.hypot(p[..., 0] - twin.bs.position_m[0], p[..., 1] - twin.bs.position_m[1])


def plan_extents(
    twin, paths: tuple[DrawnPath, ...], margin_m: float = 5.0, min_span_m: float = 20.0
) -> tuple[Extent, Extent]:
    """The extents of the top view (east, north) and the side view (range, height).

    Both contain the BS, the UE, every path vertex and the touched objects near the vertices
    (within :data:`OBJECT_REACH_M`), with ``margin_m`` around; objects no drawn path touches
    count for nothing, so a far facade does not zoom the view out.

    Parameters
    ----------
    twin : DigitalTwin
    paths : tuple of DrawnPath
        From :func:`select_paths`.
    margin_m, min_span_m : float
        See :func:`view_extent` [m].

    Returns
    -------
    top : Extent
        East and north [m].
    side : Extent
        Range from the BS [m] (from 0 or less) and height [m] (from 0 or less).
    """
    req = _required_points(twin, paths)
    top = view_extent(req[:, :2], margin_m, min_span_m)
    rz = np.column_stack([range_from_bs(twin, req), req[:, 2]])
    rz = np.vstack([rz, [[0.0, 0.0]]])
    side = view_extent(rz, margin_m / 2, min_span_m / 4)
    side = Extent(min(side.x_min, -1.0), side.x_max, min(side.y_min, -0.5), side.y_max)
    return top, side


def clipped_objects(twin, extent: Extent) -> tuple[int, int, float]:
    """What the top view leaves out.

    Returns
    -------
    num_objects : int
        Objects with no point inside ``extent`` (not drawn).
    num_points : int
        Object points (mesh vertices or pixel points) outside ``extent``, of all objects.
    farthest_m : float
        Horizontal distance from the BS of the farthest point outside [m] (0 for none).
    """
    n_obj, n_pts, far = 0, 0, 0.0
    for o in twin.objects:
        v = object_vertices(o)
        inside = extent.contains(v[:, :2])
        n_obj += int(not inside.any())
        n_pts += int((~inside).sum())
        if (~inside).any():
            far = max(far, float(range_from_bs(twin, v[~inside]).max()))
    return n_obj, n_pts, far

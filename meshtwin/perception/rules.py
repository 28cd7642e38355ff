"""Classes that COCO lacks (building, tree, pole...): semantic-model labels or geometric rules.

COCO detectors see people, vehicles and a few signs, but no buildings, trees or poles, which are
the strongest reflectors of a street. They come from one of two sources (``OnnxPerception``
picks):

1. **A semantic segmentation model** (:class:`~meshtwin.perception.onnx.SemanticModel`,
   e.g. a Cityscapes or ADE20K model exported to ONNX): its class names are mapped to meshtwin
   classes with :data:`SEMANTIC_TO_MESHTWIN`, and each class's pixels are split into instances at
   depth discontinuities (:func:`semantic_instances`).
2. **Geometric rules** on the metric depth and the known ground plane, when no semantic model is
   given (``docs/notes/perception-and-meshing.md`` §4.4):

   * *object pixels* (:func:`object_mask`): finite depth closer than :data:`MAX_OBJECT_RANGE_M`
     and in front of the ground plane by more than :data:`GROUND_TOLERANCE` (4 %) of the
     ground-plane range (pixels above the horizon, where there is no ground, count as object
     pixels; pixels *behind* the ground plane are depth errors and are dropped);
   * *components* (:func:`depth_components`): 4-connected regions of object pixels, cut wherever
     the range of two neighbours differs by more than :data:`DEPTH_JUMP` (5 %), of at least
     :data:`MIN_COMPONENT_PX` (40) pixels;
   * *classes from the 3-D extent* (:func:`component_extent`, :func:`classify_extent`), tried in
     this order:

     - **pole**: taller than :data:`POLE_MIN_HEIGHT_M` (3 m) and narrower than
       :data:`POLE_MAX_WIDTH_M` (0.6 m);
     - **building**: wider or taller than :data:`BUILDING_MIN_SIZE_M` (6 m) and near-vertical: at
       least :data:`BUILDING_MIN_VERTICAL_FRACTION` (70 %) of its surface has a normal within
       :data:`VERTICAL_NORMAL_MAX_Z` (|n_z| < 0.3, i.e. the surface is within about 17 degrees of
       vertical);
     - **tree**: not touching the ground (lowest point above :data:`GROUND_CONTACT_M` plus the
       height that the 4 % ground band hides, ``GROUND_TOLERANCE * camera height``) and
       :data:`TREE_WIDTH_M` (1.5 to 10 m) wide: a crown;
     - otherwise **unclassified**: ignored and counted.

   Width is the extent of the component's points along their main horizontal direction, height
   the extent in world z, both between the :data:`EXTENT_PERCENTILES` (2nd and 98th) so that a
   few stray pixels do not count. The rules are crude (a building whose foot is hidden by a
   truck and that is under 6 m tall, or a grounded tree, stay unclassified); instances they make
   get the score :data:`RULE_SCORE`.

All functions here are pure NumPy/SciPy on arrays.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping, Sequence
from types import MappingProxyType

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from meshtwin.classes import CLASS_IDS

__all__ = [
    "BUILDING_MIN_SIZE_M",
    "BUILDING_MIN_VERTICAL_FRACTION",
    "DEPTH_JUMP",
    "EXTENT_PERCENTILES",
    "GROUND_CONTACT_M",
    "GROUND_TOLERANCE",
    "MAX_OBJECT_RANGE_M",
    "MIN_COMPONENT_PX",
    "POLE_MAX_WIDTH_M",
    "POLE_MIN_HEIGHT_M",
    "RULE_SCORE",
    "SEMANTIC_TO_MESHTWIN",
    "TREE_WIDTH_M",
    "VERTICAL_NORMAL_MAX_Z",
    "ComponentExtent",
    "classify_components",
    "classify_extent",
    "component_extent",
    "depth_components",
    "object_mask",
    "semantic_class_ids",
    "semantic_instances",
    "semantic_to_meshtwin",
]

# --- Thresholds ---------------------------------------------------------------------------------

#: A pixel is ground when its range is within this fraction of the ground-plane range.
#: [docs/notes/perception-and-meshing.md §4.4]
GROUND_TOLERANCE: float = 0.04

#: Neighbouring pixels whose ranges differ by more than this fraction belong to different
#: components. [docs/notes/perception-and-meshing.md §4.4]
DEPTH_JUMP: float = 0.05

#: Smallest component kept [px]. [docs/notes/perception-and-meshing.md §4.4]
MIN_COMPONENT_PX: int = 40

#: Pixels farther than this [m] are sky or background, never objects.
#: [docs/notes/perception-and-meshing.md §4.4: sky > 200 m]
MAX_OBJECT_RANGE_M: float = 200.0

#: A pole is taller than this [m] ...
POLE_MIN_HEIGHT_M: float = 3.0

#: ... and narrower than this [m].
POLE_MAX_WIDTH_M: float = 0.6

#: A building is wider or taller than this [m] ...
BUILDING_MIN_SIZE_M: float = 6.0

#: ... and at least this share of its surface is near-vertical ...
BUILDING_MIN_VERTICAL_FRACTION: float = 0.7

#: ... a surface element being near-vertical when its unit normal has |n_z| below this.
VERTICAL_NORMAL_MAX_Z: float = 0.3

#: A tree crown (a component not touching the ground) is this wide [m], (min, max).
TREE_WIDTH_M: tuple[float, float] = (1.5, 10.0)

#: A component touches the ground when its lowest point is below this height [m] (plus the
#: height hidden by the ground band, ``GROUND_TOLERANCE * camera height``).
GROUND_CONTACT_M: float = 0.5

#: Percentiles [%] of the component's points that define its extent (robust to stray pixels).
EXTENT_PERCENTILES: tuple[float, float] = (2.0, 98.0)

#: Score given to instances made by the geometric rules (they are a crude fallback).
RULE_SCORE: float = 0.5

# --- Semantic class names -----------------------------------------------------------------------

#: Semantic-model class name -> meshtwin class. Covers the Cityscapes 19 training classes and the
#: street-relevant ADE20K names; ``"none"`` marks sky. Names are matched lower-case with ``_``
#: and ``-`` read as spaces; names not listed are unmapped (ignored, counted).
SEMANTIC_TO_MESHTWIN: Mapping[str, str] = MappingProxyType(
    {
        # Cityscapes
        "road": "ground",
        "sidewalk": "ground",
        "terrain": "ground",
        "building": "building",
        "wall": "building",
        "fence": "building",
        "pole": "pole",
        "traffic light": "sign",
        "traffic sign": "sign",
        "vegetation": "tree",
        "sky": "none",
        "person": "person",
        "rider": "person",
        "car": "car",
        "truck": "truck",
        "bus": "bus",
        "train": "bus",
        "motorcycle": "person",
        "bicycle": "person",
        # ADE20K (street-relevant names)
        "floor": "ground",
        "grass": "ground",
        "earth": "ground",
        "ground": "ground",
        "path": "ground",
        "field": "ground",
        "dirt track": "ground",
        "house": "building",
        "skyscraper": "building",
        "tower": "building",
        "tree": "tree",
        "plant": "tree",
        "palm": "tree",
        "streetlight": "pole",
        "street lamp": "pole",
        "signboard": "sign",
        "sign": "sign",
        "van": "van",
        "minibike": "person",
        "pedestrian": "person",
    }
)


def semantic_to_meshtwin(name: str) -> str | None:
    """meshtwin class of a semantic class name (``"none"`` for sky), None if unmapped."""
    key = str(name).strip().lower().replace("_", " ").replace("-", " ")
    return SEMANTIC_TO_MESHTWIN.get(key)


def semantic_class_ids(labels: NDArray, class_names: Sequence[str]) -> NDArray:
    """Per-pixel meshtwin class ids from a semantic model's label image.

    Parameters
    ----------
    labels : ndarray, shape (H, W), int
        Index into ``class_names`` per pixel.
    class_names : sequence of str
        The semantic model's class names.

    Returns
    -------
    ndarray, shape (H, W), int32
        :data:`meshtwin.classes.CLASS_IDS` id per pixel: 0 (``"none"``) for sky, -1 where the
        model's class is unmapped.
    """
    table = np.array(
        [CLASS_IDS[c] if (c := semantic_to_meshtwin(n)) is not None else -1 for n in class_names],
        dtype=np.int32,
    )
    lab = np.asarray(labels)
    if lab.size and (lab.min() < 0 or lab.max() >= len(table)):
        raise ValueError(
            f"semantic_class_ids(labels): values must lie in [0, {len(table) - 1}], "
            f"got [{lab.min()}, {lab.max()}]"
        )
    return table[lab]


# --- Object pixels and components ---------------------------------------------------------------


def object_mask(
    range_m: NDArray,
    ground_range_m: NDArray,
    tolerance: float = GROUND_TOLERANCE,
    max_range_m: float = MAX_OBJECT_RANGE_M,
) -> NDArray:
    """Pixels that see an object standing in front of the ground plane.

    Parameters
    ----------
    range_m : ndarray, shape (H, W)
        Estimated range depth [m]; non-finite or <= 0 means no estimate.
    ground_range_m : ndarray, shape (H, W)
        Range to the z = 0 ground plane [m], inf above the horizon.
    tolerance : float
        Relative band around the ground-plane range that counts as ground.
    max_range_m : float
        Pixels farther than this are background.

    Returns
    -------
    ndarray, shape (H, W), bool
        True where the depth is finite, < ``max_range_m`` and less than
        ``(1 - tolerance) * ground_range_m``.
    """
    r = np.asarray(range_m, dtype=np.float64)
    g = np.asarray(ground_range_m, dtype=np.float64)
    if r.shape != g.shape or r.ndim != 2:
        raise ValueError(
            f"object_mask: range_m and ground_range_m must have the same shape (H, W), "
            f"got {r.shape} and {g.shape}"
        )
    valid = np.isfinite(r) & (r > 0) & (r < max_range_m)
    with np.errstate(invalid="ignore"):
        in_front = np.where(np.isfinite(g), r < (1.0 - tolerance) * g, True)
    return valid & in_front


def depth_components(
    range_m: NDArray,
    mask: NDArray,
    jump: float = DEPTH_JUMP,
    min_pixels: int = MIN_COMPONENT_PX,
) -> NDArray:
    """Connected components of masked pixels, cut at depth discontinuities.

    Two 4-neighbours are connected when both are in ``mask`` and
    ``|r1 - r2| <= jump * min(r1, r2)``.

    Parameters
    ----------
    range_m : ndarray, shape (H, W)
        Depth [m] (range or z: only ratios of neighbours matter).
    mask : ndarray, shape (H, W), bool
        Pixels to group; pixels with non-finite or non-positive depth are left out.
    jump : float
        Relative depth difference that cuts a connection.
    min_pixels : int
        Components with fewer pixels are dropped (label 0).

    Returns
    -------
    ndarray, shape (H, W), int32
        0 outside any kept component, else 1..K in order of each component's first pixel
        (row-major).
    """
    r = np.asarray(range_m, dtype=np.float64)
    m = np.asarray(mask, dtype=bool)
    if r.shape != m.shape or r.ndim != 2:
        raise ValueError(
            f"depth_components: range_m and mask must have the same shape (H, W), "
            f"got {r.shape} and {m.shape}"
        )
    m = m & np.isfinite(r) & (r > 0)
    h, w = r.shape
    if not m.any():
        return np.zeros((h, w), dtype=np.int32)
    rr = np.where(m, r, 1.0)
    idx = np.arange(h * w).reshape(h, w)
    horiz = (
        m[:, :-1]
        & m[:, 1:]
        & (np.abs(rr[:, :-1] - rr[:, 1:]) <= jump * np.minimum(rr[:, :-1], rr[:, 1:]))
    )
    vert = (
        m[:-1, :]
        & m[1:, :]
        & (np.abs(rr[:-1, :] - rr[1:, :]) <= jump * np.minimum(rr[:-1, :], rr[1:, :]))
    )
    src = np.concatenate([idx[:, :-1][horiz], idx[:-1, :][vert]])
    dst = np.concatenate([idx[:, 1:][horiz], idx[1:, :][vert]])
    graph = coo_matrix((np.ones(src.size, dtype=np.int8), (src, dst)), shape=(h * w, h * w))
    _, lab = connected_components(graph.tocsr(), directed=False)
    lab = lab.reshape(h, w)
    counts = np.bincount(lab[m], minlength=int(lab.max()) + 1)
    keep = counts >= int(min_pixels)
    # Renumber kept components 1..K in order of their first pixel.
    first = np.full(counts.size, h * w, dtype=np.int64)
    np.minimum.at(first, lab[m], idx[m])
    kept = np.flatnonzero(keep)
    kept = kept[np.argsort(first[kept], kind="stable")]
    mapping = np.zeros(counts.size, dtype=np.int32)
    mapping[kept] = np.arange(1, kept.size + 1, dtype=np.int32)
    return np.where(m, mapping[lab], 0).astype(np.int32)


# --- Extent and classes -------------------------------------------------------------------------


@dataclasses.dataclass(frozen=True)
class ComponentExtent:
    """3-D extent of one component's points.

    Attributes
    ----------
    pixels : int
        Pixels with a finite 3-D point.
    width_m : float
        Horizontal extent along the points' main horizontal direction [m].
    height_m : float
        Vertical extent (world z) [m].
    bottom_m, top_m : float
        Lowest and highest point above the z = 0 ground [m].
    vertical_fraction : float
        Share of surface elements whose unit normal has ``|n_z| < VERTICAL_NORMAL_MAX_Z``
        (NaN when the component has no 2 x 2 block of pixels).
    """

    pixels: int
    width_m: float
    height_m: float
    bottom_m: float
    top_m: float
    vertical_fraction: float


def component_extent(points_world_m: NDArray, mask: NDArray) -> ComponentExtent:
    """Width, height, foot and verticality of the points of one component.

    Parameters
    ----------
    points_world_m : ndarray, shape (H, W, 3)
        Back-projected pixels in the world frame (ENU, z up, ground at z = 0) [m]; NaN where
        unknown.
    mask : ndarray, shape (H, W), bool
        The component's pixels.

    Returns
    -------
    ComponentExtent
        Extents between the :data:`EXTENT_PERCENTILES`; all NaN if no point is finite.
    """
    p = np.asarray(points_world_m, dtype=np.float64)
    m = np.asarray(mask, dtype=bool)
    if p.ndim != 3 or p.shape[-1] != 3 or p.shape[:2] != m.shape:
        raise ValueError(
            f"component_extent: expected points (H, W, 3) and mask (H, W), "
            f"got {p.shape} and {m.shape}"
        )
    valid = m & np.all(np.isfinite(p), axis=-1)
    pts = p[valid]
    if pts.shape[0] == 0:
        nan = float("nan")
        return ComponentExtent(0, nan, nan, nan, nan, nan)
    lo, hi = EXTENT_PERCENTILES
    z = pts[:, 2]
    bottom, top = (float(v) for v in np.percentile(z, [lo, hi]))
    xy = pts[:, :2] - pts[:, :2].mean(axis=0)
    if pts.shape[0] >= 2:
        _, vecs = np.linalg.eigh(xy.T @ xy)
        along = xy @ vecs[:, -1]
        a_lo, a_hi = np.percentile(along, [lo, hi])
        width = float(a_hi - a_lo)
    else:
        width = 0.0
    # Surface normals from the pixel grid: (right neighbour - p) x (lower neighbour - p).
    right = p[:-1, 1:] - p[:-1, :-1]
    down = p[1:, :-1] - p[:-1, :-1]
    ok = valid[:-1, :-1] & valid[:-1, 1:] & valid[1:, :-1]
    if ok.any():
        n = np.cross(right[ok], down[ok])
        norm = np.linalg.norm(n, axis=-1)
        good = norm > 0
        nz = np.abs(n[good, 2]) / norm[good]
        vertical = float(np.mean(nz < VERTICAL_NORMAL_MAX_Z)) if nz.size else float("nan")
    else:
        vertical = float("nan")
    return ComponentExtent(int(pts.shape[0]), width, top - bottom, bottom, top, vertical)


def classify_extent(extent: ComponentExtent, camera_height_m: float) -> str | None:
    """meshtwin class of a component from its extent (module docstring rules), or None.

    Parameters
    ----------
    extent : ComponentExtent
    camera_height_m : float
        Camera height above the ground [m]; sets the height hidden by the ground band.

    Returns
    -------
    str or None
        ``"pole"``, ``"building"``, ``"tree"``, or None (unclassified).
    """
    if extent.pixels == 0 or not np.isfinite(extent.height_m):
        return None
    if extent.height_m > POLE_MIN_HEIGHT_M and extent.width_m < POLE_MAX_WIDTH_M:
        return "pole"
    large = max(extent.width_m, extent.height_m) > BUILDING_MIN_SIZE_M
    vertical = (
        np.isfinite(extent.vertical_fraction)
        and extent.vertical_fraction >= BUILDING_MIN_VERTICAL_FRACTION
    )
    if large and vertical:
        return "building"
    contact_m = GROUND_CONTACT_M + GROUND_TOLERANCE * float(camera_height_m)
    if extent.bottom_m > contact_m and TREE_WIDTH_M[0] <= extent.width_m <= TREE_WIDTH_M[1]:
        return "tree"
    return None


def classify_components(
    labels: NDArray, points_world_m: NDArray, camera_height_m: float
) -> dict[int, str | None]:
    """Class of every component of a label image by :func:`classify_extent`.

    Parameters
    ----------
    labels : ndarray, shape (H, W), int
        Components 1..K (0 = none), e.g. from :func:`depth_components`.
    points_world_m : ndarray, shape (H, W, 3)
        World points of the pixels [m].
    camera_height_m : float
        Camera height above the ground [m].

    Returns
    -------
    dict int -> str or None
        Component label -> class (None = unclassified).
    """
    lab = np.asarray(labels)
    out: dict[int, str | None] = {}
    for k, sl in enumerate(ndimage.find_objects(lab), start=1):
        if sl is None:
            continue
        # One pixel of margin is not needed: normals only use pixels of the component.
        ext = component_extent(points_world_m[sl], lab[sl] == k)
        out[k] = classify_extent(ext, camera_height_m)
    return out


def semantic_instances(
    class_id: NDArray,
    score: NDArray,
    range_m: NDArray,
    available: NDArray,
    classes: Iterable[str],
    jump: float = DEPTH_JUMP,
    min_pixels: int = MIN_COMPONENT_PX,
) -> list[tuple[NDArray, str, float]]:
    """Instances of semantic classes: each class's pixels split at depth discontinuities.

    Parameters
    ----------
    class_id : ndarray, shape (H, W), int
        meshtwin class id per pixel (:func:`semantic_class_ids`).
    score : ndarray, shape (H, W), float
        The model's probability of its label per pixel, in [0, 1].
    range_m : ndarray, shape (H, W)
        Range depth [m]; pixels without a finite depth are left out.
    available : ndarray, shape (H, W), bool
        Pixels not yet taken by another instance.
    classes : iterable of str
        meshtwin classes to turn into instances (e.g. ``("building", "tree", "pole", "sign")``).
    jump, min_pixels
        As in :func:`depth_components`.

    Returns
    -------
    list of (mask, class_name, score)
        mask (H, W) bool, the meshtwin class, and the mean pixel score of the instance; in
        class order, then component order.
    """
    cid = np.asarray(class_id)
    out = []
    for name in classes:
        if name not in CLASS_IDS or name in ("none", "ground"):
            raise ValueError(f"semantic_instances(classes): {name!r} is not an object class")
        sel = (cid == CLASS_IDS[name]) & np.asarray(available, dtype=bool)
        if not sel.any():
            continue
        comp = depth_components(range_m, sel, jump, min_pixels)
        for k, sl in enumerate(ndimage.find_objects(comp), start=1):
            if sl is None:
                continue
            mask = comp == k
            out.append((mask, name, float(np.clip(np.mean(score[mask]), 0.0, 1.0))))
    return out

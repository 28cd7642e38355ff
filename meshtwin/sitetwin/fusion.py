"""Fusion of many frames of one fixed camera into one static frame (NumPy).

The camera at the BS sees the same static scene in every frame; vehicles and persons pass in
front of it. Each frame is reduced to three per-pixel images (range [m], class id, instance id,
plus the instance's score); the frames are stacked and, per pixel:

1. observations of a **dynamic** class (:data:`DYNAMIC_CLASSES`: vehicles and persons) are
   masked out, except where a vehicle stands still: a pixel held by a vehicle in at least
   ``parked_share`` of the frames (and in at least ``min_parked_frames`` frames) at a range that
   varies by at most ``parked_rel_spread`` (relative, 10th to 90th percentile) is a **parked
   vehicle** and its vehicle observations count as static;
2. the fused **class** is the most frequent class among the remaining (static) observations, sky
   (class 0) included; ties go to the lower class id;
3. the fused **range** is the ``quantile`` (default 0.8: a far quantile, robust to occluders that
   perception did not mask) of the finite ranges of the observations of the fused class; NaN for
   sky;
4. the fused **instance** is, with ``instances="associate"`` (the default, for every backend),
   the most frequent **track** among the observations of the fused class: each frame's own
   instance ids (a segmenter numbers every image anew) are first associated across the frames
   by mask overlap and range agreement (:func:`meshtwin.sitetwin.associate.associate_frames`),
   so no backend's ids are trusted to name the same object twice; an id that spans several
   fused classes is split, one id per class. With ``instances="vote"`` the given ids are voted
   as they are (for stacks whose ids already name one object in every frame, e.g. associated
   ones), and with ``instances="components"`` the fused instances are the connected components
   of each object class of the fused class image. The fused ids are ``1..n`` in the order of
   their first pixel (row-major).

Pixels that no frame saw static (a vehicle stood there in every frame) stay **unknown**:
``support == 0``, class 0, range NaN, instance 0. Ground pixels (class 1) have instance 0 but
keep their range, as in :class:`meshtwin.perception.base.PerceptionResult`.
"""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from meshtwin.classes import CLASS_IDS, CLASSES, VEHICLE_CLASSES
from meshtwin.perception.base import Instance, PerceptionResult, boxes_from_masks
from meshtwin.sitetwin.associate import associate_frames

__all__ = [
    "DYNAMIC_CLASSES",
    "INSTANCE_MODES",
    "FusionError",
    "StaticFrame",
    "frame_images",
    "fuse_frames",
    "fuse_images",
]

#: Classes that move: masked out of every frame before fusion (unless parked).
DYNAMIC_CLASSES: frozenset[str] = frozenset(VEHICLE_CLASSES | {"person"})

_DYNAMIC_IDS = np.array(sorted(CLASS_IDS[c] for c in DYNAMIC_CLASSES))
_VEHICLE_IDS = np.array(sorted(CLASS_IDS[c] for c in VEHICLE_CLASSES))
_GROUND, _NONE = CLASS_IDS["ground"], CLASS_IDS["none"]

#: How :func:`fuse_images` fuses instance ids (see the module docstring).
INSTANCE_MODES = ("associate", "vote", "components")


class FusionError(ValueError):
    """The frames cannot be fused (none given, sizes differ, unknown option)."""


@dataclasses.dataclass(frozen=True)
class StaticFrame:
    """The static scene of a fixed camera, fused from ``num_frames`` frames.

    Attributes
    ----------
    range_m : ndarray, shape (H, W), float32
        Range from the camera centre along each pixel's ray [m]; NaN for sky and unknown pixels.
    class_id : ndarray, shape (H, W), uint8
        Fused class (:data:`meshtwin.classes.CLASSES` ids); 0 for sky and unknown pixels.
    instance_id : ndarray, shape (H, W), int32
        Fused instance; 0 for ground, sky and unknown pixels.
    support : ndarray, shape (H, W), int32
        Number of frames with a static observation of the pixel (0: unknown).
    score : ndarray, shape (H, W), float32
        Mean perception score of the observations behind the fused class (0 where unknown).
    parked : ndarray of bool, shape (H, W)
        Pixels of parked vehicles (vehicle observations counted as static there).
    num_frames : int
        Frames fused.
    quantile : float
        Range quantile used.
    instances : str
        ``"associate"``, ``"vote"`` or ``"components"`` (how instance ids were fused; site twins
        saved before association was added say ``"vote"``).
    """

    range_m: NDArray
    class_id: NDArray
    instance_id: NDArray
    support: NDArray
    score: NDArray
    parked: NDArray
    num_frames: int
    quantile: float
    instances: str

    @property
    def shape(self) -> tuple[int, int]:
        """Image size (H, W) [px]."""
        return tuple(self.range_m.shape)

    @property
    def known(self) -> NDArray:
        """Pixels seen static in at least one frame, shape (H, W), bool."""
        return self.support > 0

    def instance_classes(self) -> dict[int, str]:
        """Class name of every fused instance id (> 0)."""
        out = {}
        ids = self.instance_id.ravel()
        cls = self.class_id.ravel()
        for k in np.unique(ids[ids > 0]).tolist():
            out[int(k)] = CLASSES[int(np.bincount(cls[ids == k]).argmax())]
        return out

    def to_perception(self, backend: str = "site") -> PerceptionResult:
        """The static frame as a :class:`PerceptionResult` (range depth, NaN where unknown).

        Each instance's score is the mean of :attr:`score` over its pixels.
        """
        boxes = boxes_from_masks(self.instance_id)
        classes = self.instance_classes()
        ids = self.instance_id.ravel()
        sums = np.bincount(ids, weights=self.score.ravel().astype(np.float64))
        counts = np.bincount(ids)
        instances = tuple(
            Instance(k, classes[k], float(np.clip(sums[k] / counts[k], 0.0, 1.0)), box)
            for k, box in boxes.items()
        )
        return PerceptionResult(self.range_m, self.instance_id, instances, "range", backend)

    def arrays(self) -> dict[str, NDArray]:
        """The per-pixel images by name (for ``np.savez``)."""
        return {
            "range_m": self.range_m,
            "class_id": self.class_id,
            "instance_id": self.instance_id,
            "support": self.support,
            "score": self.score,
            "parked": self.parked,
        }

    @classmethod
    def from_arrays(cls, arrays, num_frames: int, quantile: float, instances: str) -> StaticFrame:
        """Inverse of :meth:`arrays` (e.g. from ``np.load``)."""
        return cls(
            np.asarray(arrays["range_m"], dtype=np.float32),
            np.asarray(arrays["class_id"], dtype=np.uint8),
            np.asarray(arrays["instance_id"], dtype=np.int32),
            np.asarray(arrays["support"], dtype=np.int32),
            np.asarray(arrays["score"], dtype=np.float32),
            np.asarray(arrays["parked"], dtype=bool),
            int(num_frames),
            float(quantile),
            str(instances),
        )


def frame_images(perception: PerceptionResult, camera=None) -> tuple[NDArray, ...]:
    """The per-pixel images of one frame that fusion uses.

    Parameters
    ----------
    perception : PerceptionResult
    camera : meshtwin.camera.Camera, optional
        Needed only for z-depth (converted to range).

    Returns
    -------
    range_m : ndarray, shape (H, W), float32
        Range [m]; NaN where perception has no depth.
    class_id : ndarray, shape (H, W), uint8
        The instance's class; 1 (ground) for pixels without an instance but with depth, 0 (none)
        for pixels without depth (sky).
    instance_id : ndarray, shape (H, W), int32
    score : ndarray, shape (H, W), float32
        The instance's score; 1 for ground and sky.
    """
    depth = perception.depth_m
    if perception.depth_kind == "z":
        if camera is None:
            raise FusionError("a frame holds z-depth: give the camera to convert it to range")
        pts = camera.depth_to_world(depth, kind="z")
        depth = np.linalg.norm(pts - camera.pose.position_m, axis=-1)
    rng = np.where(np.isfinite(depth) & (depth > 0), depth, np.nan).astype(np.float32)
    inst = perception.instance_id
    top = int(inst.max(initial=0))
    cls_lut = np.zeros(top + 1, dtype=np.uint8)
    score_lut = np.ones(top + 1, dtype=np.float32)
    for i in perception.instances:
        if i.instance_id <= top:
            cls_lut[i.instance_id] = CLASS_IDS[i.class_name]
            score_lut[i.instance_id] = i.score
    cls = cls_lut[inst]
    cls = np.where(inst > 0, cls, np.where(np.isfinite(rng), _GROUND, _NONE)).astype(np.uint8)
    return rng, cls, inst, score_lut[inst]


def fuse_frames(
    perceptions: Sequence[PerceptionResult],
    camera=None,
    *,
    quantile: float = 0.8,
    instances: str = "associate",
    parked_share: float = 0.9,
    min_parked_frames: int = 3,
    parked_rel_spread: float = 0.1,
) -> StaticFrame:
    """Fuse the perception of frames 0..k-1 of one camera into its static frame.

    Parameters
    ----------
    perceptions : sequence of PerceptionResult, length k >= 1
        Frames of the same camera, all of the same size (H, W).
    camera : meshtwin.camera.Camera, optional
        Needed only when a frame holds z-depth.
    quantile, instances, parked_share, min_parked_frames, parked_rel_spread
        See :func:`fuse_images`. The frames' instance ids are taken as each frame's own, whatever
        the backend: with ``instances="associate"`` they are associated across frames from the
        masks and ranges only.

    Returns
    -------
    StaticFrame

    Raises
    ------
    FusionError
        No frames, frames of different sizes, or bad options.
    """
    perceptions = list(perceptions)
    if not perceptions:
        raise FusionError("no frames to fuse: give at least one frame")
    shapes = {p.shape for p in perceptions}
    if len(shapes) > 1:
        first = perceptions[0].shape
        k, other = next((k, p.shape) for k, p in enumerate(perceptions) if p.shape != first)
        raise FusionError(
            f"frames of different sizes: frame 0 is {first[1]}x{first[0]} px, frame {k} is "
            f"{other[1]}x{other[0]} px (one camera, one image size)"
        )
    stacks = [
        np.stack(a) for a in zip(*(frame_images(p, camera) for p in perceptions), strict=True)
    ]
    return fuse_images(
        *stacks,
        quantile=quantile,
        instances=instances,
        parked_share=parked_share,
        min_parked_frames=min_parked_frames,
        parked_rel_spread=parked_rel_spread,
    )


def _check_stacks(range_m, class_id, instance_id, score):
    rng = np.asarray(range_m, dtype=np.float32)
    if rng.ndim != 3:
        raise FusionError(f"range_m: expected shape (k, H, W), got {rng.shape}")
    if rng.shape[0] == 0:
        raise FusionError("no frames to fuse: give at least one frame")
    out = [rng]
    for name, a in (("class_id", class_id), ("instance_id", instance_id), ("score", score)):
        a = np.asarray(a) if a is not None else np.ones(rng.shape, np.float32)
        if a.shape != rng.shape:
            raise FusionError(f"{name}: expected shape {rng.shape} like range_m, got {a.shape}")
        out.append(a)
    return out


def fuse_images(
    range_m: NDArray,
    class_id: NDArray,
    instance_id: NDArray,
    score: NDArray | None = None,
    *,
    quantile: float = 0.8,
    instances: str = "associate",
    parked_share: float = 0.9,
    min_parked_frames: int = 3,
    parked_rel_spread: float = 0.1,
) -> StaticFrame:
    """Fuse stacked per-pixel images of k frames (see the module docstring for the rules).

    Parameters
    ----------
    range_m : ndarray, shape (k, H, W)
        Range [m]; NaN/inf/<= 0 where unknown (sky).
    class_id : ndarray of int, shape (k, H, W)
        Class ids (:data:`meshtwin.classes.CLASSES`); 0 none/sky, 1 ground.
    instance_id : ndarray of int, shape (k, H, W)
        Instance ids, each frame's own (0 for ground and sky); with ``instances="vote"`` an id
        must name the same object in every frame.
    score : ndarray, shape (k, H, W), optional
        Perception score of each pixel's instance (default 1).
    quantile : float
        Range quantile in [0, 1] over the observations of the fused class (0.8: far).
    instances : {"associate", "vote", "components"}
        How instance ids are fused (module docstring, rule 4).
    parked_share : float
        Share of the k frames in (0, 1] a vehicle must hold a pixel for it to count as parked.
    min_parked_frames : int
        Fewer frames than this never make a parked vehicle (a single frame cannot tell parked
        from passing).
    parked_rel_spread : float
        Largest relative spread of a parked vehicle's range at a pixel (10th-90th percentile
        over its median).

    Returns
    -------
    StaticFrame
    """
    rng, cls, inst, sc = _check_stacks(range_m, class_id, instance_id, score)
    if not 0.0 <= float(quantile) <= 1.0:
        raise FusionError(f"quantile must lie in [0, 1], got {quantile}")
    if instances not in INSTANCE_MODES:
        raise FusionError(
            f"instances must be one of {', '.join(map(repr, INSTANCE_MODES))}, got {instances!r}"
        )
    if not 0.0 < float(parked_share) <= 1.0:
        raise FusionError(f"parked_share must lie in (0, 1], got {parked_share}")
    k = rng.shape[0]
    rng = np.where(np.isfinite(rng) & (rng > 0), rng, np.nan)
    cls = cls.astype(np.int64)
    vehicle = np.isin(cls, _VEHICLE_IDS)
    parked, parked_obs = _parked(
        rng, vehicle, k, parked_share, min_parked_frames, parked_rel_spread
    )
    static = ~np.isin(cls, _DYNAMIC_IDS) | parked_obs
    counts = np.stack([np.sum(static & (cls == c), axis=0) for c in range(len(CLASSES))])
    fused_cls = counts.argmax(axis=0)  # ties: the lower id
    support = static.sum(axis=0).astype(np.int32)
    fused_cls = np.where(support > 0, fused_cls, _NONE)
    chosen = static & (cls == fused_cls[None])
    (fused_rng,) = _nan_quantiles(np.where(chosen, rng, np.nan), [float(quantile)])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN pixels (sky, unknown)
        mean_score = np.nanmean(np.where(chosen, sc.astype(np.float32), np.nan), axis=0)
    fused_rng = np.where(fused_cls == _NONE, np.nan, fused_rng).astype(np.float32)
    is_object = (fused_cls != _NONE) & (fused_cls != _GROUND) & np.isfinite(fused_rng)
    fused_cls = np.where((fused_cls != _NONE) & ~np.isfinite(fused_rng), _NONE, fused_cls)
    if instances == "components":
        fused_inst = _components(fused_cls, is_object)
    else:
        if instances == "associate":
            inst = associate_frames(rng, inst)
        fused_inst = _vote(np.where(chosen & (inst > 0), inst, -1))
        fused_inst = np.where(is_object & (fused_inst > 0), fused_inst, 0)
        fused_inst = _compact(_split_by_class(fused_inst, fused_cls))
    return StaticFrame(
        range_m=fused_rng,
        class_id=fused_cls.astype(np.uint8),
        instance_id=fused_inst.astype(np.int32),
        support=support,
        score=np.nan_to_num(mean_score, nan=0.0).astype(np.float32),
        parked=parked,
        num_frames=int(k),
        quantile=float(quantile),
        instances=instances,
    )


def _parked(rng, vehicle, k, share, min_frames, rel_spread):
    """Pixels of parked vehicles (H, W) and the vehicle observations counted static (k, H, W)."""
    n = vehicle.sum(axis=0)
    candidate = (n >= max(int(min_frames), int(np.ceil(share * k)))) & (k >= int(min_frames))
    if not candidate.any():
        return candidate, np.zeros_like(vehicle)
    vr = np.where(vehicle, rng, np.nan)[:, candidate]
    lo, med, hi = _nan_quantiles(vr, [0.1, 0.5, 0.9])
    steady = (hi - lo) <= rel_spread * med
    parked = np.zeros_like(candidate)
    parked[candidate] = steady
    with np.errstate(invalid="ignore"):
        near = np.zeros_like(vehicle)
        near[:, candidate] = np.abs(vr - med) <= rel_spread * med
    return parked, vehicle & near & parked[None]


def _nan_quantiles(values: NDArray, qs) -> NDArray:
    """Quantiles along axis 0 ignoring NaN, linear interpolation (``np.nanquantile``'s default),
    vectorised; NaN where a column has no value.

    ``values`` has shape (k, ...); returns shape (len(qs), ...).
    """
    k = values.shape[0]
    s = np.sort(values.reshape(k, -1), axis=0)  # NaN last
    n = np.sum(np.isfinite(s), axis=0)
    cols = np.arange(s.shape[1])
    out = []
    for q in qs:
        pos = q * np.maximum(n - 1, 0)
        lo = np.floor(pos).astype(np.int64)
        hi = np.minimum(lo + 1, np.maximum(n - 1, 0))
        frac = pos - lo
        a, b = s[lo, cols], s[hi, cols]
        v = a + (b - a) * frac
        out.append(np.where(n > 0, v, np.nan).reshape(values.shape[1:]))
    return np.stack(out)


def _vote(values: NDArray) -> NDArray:
    """Most frequent value >= 0 along axis 0 (-1 marks no value; ties: the smaller value).

    ``values`` has shape (k, H, W); returns (H, W), -1 where a pixel has no value.
    """
    k = values.shape[0]
    s = np.sort(values.reshape(k, -1), axis=0)
    idx = np.arange(k)[:, None]
    start = np.ones_like(s, dtype=bool)
    start[1:] = s[1:] != s[:-1]
    first = np.maximum.accumulate(np.where(start, idx, 0), axis=0)
    run = np.where(s >= 0, idx - first + 1, 0)
    best = run.argmax(axis=0)
    out = s[best, np.arange(s.shape[1])]
    out = np.where(run.max(axis=0) > 0, out, -1)
    return out.reshape(values.shape[1:])


def _split_by_class(inst: NDArray, cls: NDArray) -> NDArray:
    """Give an instance id that spans several fused classes one id per class (the pixels of its
    most frequent class keep the id; the others get new ids above the largest)."""
    ids = inst.ravel()
    c = cls.ravel()
    on = ids > 0
    if not on.any():
        return inst
    pairs, counts = np.unique(np.stack([ids[on], c[on]], 1), axis=0, return_counts=True)
    out = ids.copy()
    nxt = int(ids.max()) + 1
    for k in np.unique(pairs[:, 0]):
        rows = np.nonzero(pairs[:, 0] == k)[0]
        if len(rows) == 1:
            continue
        keep = rows[np.argmax(counts[rows])]
        for r in rows:
            if r != keep:
                out[on & (ids == k) & (c == pairs[r, 1])] = nxt
                nxt += 1
    return out.reshape(inst.shape)


def _compact(inst: NDArray) -> NDArray:
    """The nonzero ids of an id image (H, W) renumbered ``1..n`` in the order of their first
    pixel (row-major); 0 stays 0."""
    ids, first = np.unique(inst.ravel(), return_index=True)
    keep = ids > 0
    ids = ids[keep][np.argsort(first[keep], kind="stable")]
    lut = np.zeros(int(inst.max(initial=0)) + 1, dtype=np.int32)
    lut[ids] = np.arange(1, ids.size + 1, dtype=np.int32)
    return lut[inst]


def _components(cls: NDArray, is_object: NDArray) -> NDArray:
    """Instance ids 1..n: 4-connected components of each object class (SciPy's labelling)."""
    from scipy import ndimage

    out = np.zeros(cls.shape, dtype=np.int32)
    nxt = 1
    for c in np.unique(cls[is_object]).tolist():
        lab, n = ndimage.label(is_object & (cls == c))
        out = np.where(lab > 0, lab + (nxt - 1), out)
        nxt += n
    return out

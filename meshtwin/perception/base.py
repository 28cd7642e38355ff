"""The perception interface: what every backend returns for one camera image.

A backend turns a camera image (and, for the oracle, the ground-truth sidecars) into a
:class:`PerceptionResult`: per-pixel metric depth, per-pixel instance ids, and per instance a
class, a score and a bounding box. Depth is **range** (distance from the camera centre along the
pixel's viewing ray, metres) unless ``depth_kind`` says ``"z"``; non-finite or non-positive depth
means "no estimate" (sky).
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numpy.typing import NDArray

from meshtwin.classes import CLASS_IDS

__all__ = ["Instance", "PerceptionError", "PerceptionResult", "boxes_from_masks"]


class PerceptionError(ValueError):
    """Bad input to a perception backend (the message names the file or argument)."""


@dataclasses.dataclass(frozen=True)
class Instance:
    """One detected object.

    Attributes
    ----------
    instance_id : int
        Id (>= 1) used in :attr:`PerceptionResult.instance_id`.
    class_name : str
        One of :data:`meshtwin.classes.CLASSES` (not ``"none"``).
    score : float
        Confidence in [0, 1] (1 for the oracle).
    box_xyxy_px : tuple of 4 float
        Bounding box (u_min, v_min, u_max, v_max) in continuous pixel coordinates.
    """

    instance_id: int
    class_name: str
    score: float
    box_xyxy_px: tuple[float, float, float, float]

    def __post_init__(self) -> None:
        if int(self.instance_id) < 1:
            raise ValueError(f"Instance.instance_id must be >= 1, got {self.instance_id}")
        if self.class_name not in CLASS_IDS or self.class_name == "none":
            raise ValueError(f"Instance.class_name: unknown class {self.class_name!r}")
        if not 0.0 <= float(self.score) <= 1.0:
            raise ValueError(f"Instance.score must lie in [0, 1], got {self.score}")


@dataclasses.dataclass(frozen=True)
class PerceptionResult:
    """Depth, instance masks and instance attributes of one image.

    Attributes
    ----------
    depth_m : ndarray, shape (H, W), float32
        Metric depth [m] (range unless ``depth_kind == "z"``); NaN/inf/<= 0 where unknown.
    instance_id : ndarray, shape (H, W), int32
        Instance of each pixel; 0 where none (ground, sky or unsegmented).
    instances : tuple of Instance
        One entry per id present in ``instance_id`` (ids not present are allowed: an instance
        whose mask is empty is kept but cannot be reconstructed).
    depth_kind : {"range", "z"}
    backend : str
        Name of the backend that produced it.
    """

    depth_m: NDArray
    instance_id: NDArray
    instances: tuple[Instance, ...]
    depth_kind: str = "range"
    backend: str = ""

    def __post_init__(self) -> None:
        depth = np.asarray(self.depth_m, dtype=np.float32)
        inst = np.asarray(self.instance_id)
        if depth.ndim != 2:
            raise ValueError(f"PerceptionResult.depth_m: expected shape (H, W), got {depth.shape}")
        if inst.shape != depth.shape:
            raise ValueError(
                f"PerceptionResult.instance_id: expected shape {depth.shape} like depth_m, "
                f"got {inst.shape}"
            )
        if not np.issubdtype(inst.dtype, np.integer):
            raise ValueError("PerceptionResult.instance_id must hold integers")
        if self.depth_kind not in ("range", "z"):
            raise ValueError(f"depth_kind must be 'range' or 'z', got {self.depth_kind!r}")
        ids = [i.instance_id for i in self.instances]
        if len(set(ids)) != len(ids):
            raise ValueError("PerceptionResult.instances: instance ids must be unique")
        present = set(np.unique(inst[inst > 0]).tolist())
        unknown = present - set(ids)
        if unknown:
            raise ValueError(
                "PerceptionResult.instance_id contains ids without an Instance: "
                f"{sorted(unknown)[:5]}"
            )
        object.__setattr__(self, "depth_m", depth)
        object.__setattr__(self, "instance_id", inst.astype(np.int32, copy=False))

    @property
    def shape(self) -> tuple[int, int]:
        """Image size (H, W) [px]."""
        return tuple(self.depth_m.shape)

    def instance(self, instance_id: int) -> Instance:
        """The :class:`Instance` with this id (KeyError if absent)."""
        for i in self.instances:
            if i.instance_id == instance_id:
                return i
        raise KeyError(instance_id)


def boxes_from_masks(instance_id: NDArray) -> dict[int, tuple[float, float, float, float]]:
    """Bounding boxes (u_min, v_min, u_max, v_max) [px] of every id > 0 in an id image (H, W).

    Box edges are pixel edges: a single pixel (i, j) gives (j, i, j + 1, i + 1).
    """
    from scipy import ndimage

    ids = np.unique(instance_id[instance_id > 0])
    if ids.size == 0:
        return {}
    # ids -> 1..n (ids can be large), then one pass over the image for every box
    pos = np.searchsorted(ids, instance_id)
    labels = np.where(instance_id > 0, pos + 1, 0)
    out = {}
    for k, box in zip(ids.tolist(), ndimage.find_objects(labels, max_label=ids.size), strict=True):
        rows, cols = box
        out[int(k)] = (float(cols.start), float(rows.start), float(cols.stop), float(rows.stop))
    return out

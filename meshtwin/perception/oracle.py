"""The ``oracle`` backend: ground truth from a synthetic sample's sidecars.

Reads ``images.npz`` (range depth, instance and class images) and ``sample.json`` (object list)
from ``ground_truth/sample_<i>/``. Ground (roads, sidewalks) is not an instance: its pixels get
instance 0 but keep their depth, so the reconstruction can still see the ground.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from meshtwin._io import read_json, read_npz
from meshtwin.classes import CLASSES
from meshtwin.perception.base import Instance, PerceptionError, PerceptionResult, boxes_from_masks

__all__ = ["load_ground_truth", "oracle_perception"]

#: Classes that are not objects of the twin (kept as depth only).
_BACKGROUND = frozenset({"none", "ground"})


def load_ground_truth(sidecar_dir: str | Path) -> tuple[dict, dict]:
    """Read a sample's sidecars: ``(images, meta)``; images has range_m, instance_id, class_id."""
    d = Path(sidecar_dir) if sidecar_dir is not None else None
    if d is None or not d.is_dir():
        raise PerceptionError(
            f"oracle perception needs the ground-truth sidecars of a synthetic sample; "
            f"folder {str(d)!r} does not exist (real DeepSense data has none: use "
            f"--perception onnx)"
        )
    files = {"images.npz": d / "images.npz", "sample.json": d / "sample.json"}
    missing = [n for n, p in files.items() if not p.is_file()]
    if missing:
        raise PerceptionError(f"{d}: missing ground-truth files {missing}")
    try:
        arrays = read_npz(files["images.npz"], "ground-truth images file")
        images = {k: arrays[k] for k in ("range_m", "instance_id", "class_id")}
    except KeyError as err:
        raise PerceptionError(f"{files['images.npz']}: no array {err} (ground truth)") from None
    except ValueError as err:
        raise PerceptionError(str(err)) from None
    try:
        meta = read_json(files["sample.json"], "ground-truth file")
    except ValueError as err:
        raise PerceptionError(str(err)) from None
    if not isinstance(meta, dict) or not isinstance(meta.get("objects", []), list):
        raise PerceptionError(f"{files['sample.json']}: expected an object with a list 'objects'")
    return images, meta


def oracle_perception(sidecar_dir: str | Path, image_shape: tuple[int, int] | None = None):
    """Perfect perception of a synthetic sample.

    Parameters
    ----------
    sidecar_dir : path-like
        ``ground_truth/sample_<i>`` folder.
    image_shape : (H, W), optional
        Expected image size; a mismatch raises :class:`PerceptionError`.

    Returns
    -------
    PerceptionResult
        Range depth, instance ids (ground and sky are 0) and one Instance per object seen.
    """
    images, meta = load_ground_truth(sidecar_dir)
    depth = images["range_m"].astype(np.float32)
    inst = images["instance_id"].astype(np.int32)
    cls = images["class_id"]
    if image_shape is not None and tuple(depth.shape) != tuple(image_shape):
        raise PerceptionError(
            f"{sidecar_dir}: ground-truth images are {depth.shape[1]}x{depth.shape[0]} px, "
            f"the camera image is {image_shape[1]}x{image_shape[0]} px"
        )
    background = np.isin(cls, [CLASSES.index(c) for c in _BACKGROUND])
    inst = np.where(background, 0, inst)
    by_id = {int(o["instance_id"]): o for o in meta.get("objects", [])}
    boxes = boxes_from_masks(inst)
    instances = []
    for k, box in boxes.items():
        if k not in by_id:
            raise PerceptionError(
                f"{sidecar_dir}: instance {k} is in the image but not in sample.json"
            )
        instances.append(Instance(k, by_id[k]["class"], 1.0, box))
    return PerceptionResult(depth, inst, tuple(instances), "range", "oracle")

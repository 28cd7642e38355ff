"""The composition (:class:`OnnxPerception`): depth + detections + masks + the classes COCO lacks.

Gives one :class:`~meshtwin.perception.base.PerceptionResult` (``backend="onnx"``) per image; the
classes COCO lacks come from a semantic model, else from the geometric rules of
:mod:`meshtwin.perception.rules`.
"""

from __future__ import annotations

import dataclasses
from collections import Counter
from collections.abc import Mapping
from types import MappingProxyType

import numpy as np
from numpy.typing import ArrayLike, NDArray

from meshtwin.camera import Camera
from meshtwin.classes import CLASSES
from meshtwin.perception import rules
from meshtwin.perception.base import Instance, PerceptionError, PerceptionResult
from meshtwin.perception.coco import detector_class_to_meshtwin
from meshtwin.perception.onnx._common import (
    _box_mask,
    _check_camera_size,
    _check_image,
    _mask_box,
)
from meshtwin.perception.onnx.depth import DepthModel, DepthPrediction, ground_plane_range
from meshtwin.perception.onnx.detector import YoloDetector
from meshtwin.perception.onnx.segmenter import SamSegmenter
from meshtwin.perception.onnx.semantic import SEMANTIC_EXTRA_CLASSES, SemanticModel

__all__ = ["OnnxPerception", "OnnxPerceptionOutput"]

_OBJECT_CLASSES: tuple[str, ...] = tuple(c for c in CLASSES if c not in ("none", "ground"))


@dataclasses.dataclass(frozen=True)
class OnnxPerceptionOutput:
    """Everything :meth:`OnnxPerception.run_detailed` found.

    Attributes
    ----------
    result : PerceptionResult
        Range depth (inf = sky or beyond ``max_range_m``), instance ids 1..n, instances.
    summary : Mapping[str, int]
        ``detections`` (from the detector), ``detections_mapped`` (kept as instances),
        ``unmapped`` (detections of classes without a meshtwin class), ``semantic_instances``,
        ``rule_classified`` and ``unclassified`` (geometric-rule components) and ``instances``.
    unmapped_classes : Mapping[str, int]
        Detector class name -> number of detections ignored.
    rule_classes : Mapping[str, int]
        meshtwin class -> number of instances made by the geometric rules.
    depth : DepthPrediction
        The depth model's output.
    """

    result: PerceptionResult
    summary: Mapping[str, int]
    unmapped_classes: Mapping[str, int]
    rule_classes: Mapping[str, int]
    depth: DepthPrediction


class OnnxPerception:
    """The ``onnx`` backend: depth + detections + masks + classes COCO lacks, for one camera.

    Parameters
    ----------
    depth_model : DepthModel
        Required: gives the range depth.
    detector : YoloDetector, optional
        Objects with COCO (or meshtwin) classes, mapped by
        :func:`meshtwin.perception.coco.detector_class_to_meshtwin`.
    segmenter : SamSegmenter, optional
        Masks from the detector's boxes. Without it, a seg detector's own masks are used, and
        for a detection-only model each box keeps the largest depth-discontinuity component
        (:func:`meshtwin.perception.rules.depth_components`) inside it.
    semantic : SemanticModel, optional
        Adds instances of :data:`~meshtwin.perception.onnx.semantic.SEMANTIC_EXTRA_CLASSES`
        (every object class if there is no detector) and sets sky pixels to inf. Without it, the
        geometric rules of :mod:`meshtwin.perception.rules` classify what the detections leave.
    camera : Camera
        The camera that took the images (intrinsics size = image size; pose gives the ground).
    max_range_m : float
        Depth beyond this [m] is reported as inf (sky or far background).

    Notes
    -----
    Instances are painted by descending score, each pixel going to the first instance that
    claims it; detections come first (ids 1..), then semantic or rule instances. An instance
    whose mask ends up empty is kept (its box is the detector's).
    """

    def __init__(
        self,
        depth_model: DepthModel,
        detector: YoloDetector | None = None,
        segmenter: SamSegmenter | None = None,
        semantic: SemanticModel | None = None,
        *,
        camera: Camera,
        max_range_m: float = rules.MAX_OBJECT_RANGE_M,
    ) -> None:
        if segmenter is not None and detector is None:
            raise PerceptionError(
                "OnnxPerception: the segmenter is prompted with the detector's boxes; "
                "pass a detector too"
            )
        if not isinstance(camera, Camera):
            raise PerceptionError(
                f"OnnxPerception(camera): expected a meshtwin.camera.Camera, got "
                f"{type(camera).__name__}"
            )
        self.depth_model, self.detector = depth_model, detector
        self.segmenter, self.semantic = segmenter, semantic
        self.camera = camera
        self.max_range_m = float(max_range_m)

    def run(self, image_rgb: ArrayLike) -> PerceptionResult:
        """Perceive one image.

        Parameters
        ----------
        image_rgb : array_like, shape (H, W, 3), uint8
            Must match the camera intrinsics' size.

        Returns
        -------
        PerceptionResult
            ``backend="onnx"``, ``depth_kind="range"``.
        """
        return self.run_detailed(image_rgb).result

    def run_detailed(self, image_rgb: ArrayLike) -> OnnxPerceptionOutput:
        """Like :meth:`run`, plus the counts of what was kept, ignored and classified."""
        img = _check_image(image_rgb)
        _check_camera_size(img, self.camera)
        hw = img.shape[:2]
        ground = ground_plane_range(self.camera)
        depth = self.depth_model.predict(img, self.camera, ground)
        rng = np.asarray(depth.range_m, dtype=np.float64).copy()
        with np.errstate(invalid="ignore"):
            rng[~(np.isfinite(rng) & (rng > 0) & (rng <= self.max_range_m))] = np.inf

        sem_ids = sem = None
        if self.semantic is not None:
            sem = self.semantic.predict(img)
            sem_ids = rules.semantic_class_ids(sem.labels, self.semantic.class_names)
            rng[sem_ids == 0] = np.inf  # sky

        instance_id = np.zeros(hw, dtype=np.int32)
        taken = np.zeros(hw, dtype=bool)
        instances: list[Instance] = []

        def add(mask: NDArray, cls: str, score: float, box) -> None:
            k = len(instances) + 1
            m = mask & ~taken
            instance_id[m] = k
            taken[m] = True
            instances.append(Instance(k, cls, float(np.clip(score, 0.0, 1.0)), box))

        # 1. Detections.
        dets = self.detector.detect(img) if self.detector is not None else []
        unmapped: Counter[str] = Counter()
        kept = []
        for d in dets:
            name = self.detector.class_name(d.class_index)
            cls = detector_class_to_meshtwin(name)
            if cls is None:
                unmapped[name] += 1
            else:
                kept.append((d, cls))
        kept.sort(key=lambda t: -t[0].score)
        if kept:
            if self.segmenter is not None:
                masks = self.segmenter.segment(img, np.stack([d.box_xyxy for d, _ in kept]))
            else:
                comps = None
                masks = []
                for d, _ in kept:
                    if d.mask is not None:
                        masks.append(d.mask)
                        continue
                    if comps is None:
                        comps = rules.depth_components(
                            rng, rules.object_mask(rng, ground), min_pixels=1
                        )
                    masks.append(_largest_component_in_box(comps, d.box_xyxy))
            for (d, cls), mask in zip(kept, masks, strict=True):
                add(mask, cls, d.score, tuple(float(v) for v in d.box_xyxy))

        # 2. Classes COCO lacks: semantic model, else geometric rules.
        n_semantic = n_rule = n_unclassified = 0
        rule_classes: Counter[str] = Counter()
        if sem is not None:
            classes = SEMANTIC_EXTRA_CLASSES if self.detector is not None else _OBJECT_CLASSES
            avail = ~taken & np.isfinite(rng)
            for mask, cls, score in rules.semantic_instances(
                sem_ids, sem.score, rng, avail, classes
            ):
                add(mask, cls, score, _mask_box(mask))
                n_semantic += 1
        else:
            comps = rules.depth_components(rng, rules.object_mask(rng, ground) & ~taken)
            if comps.any():
                points = self.camera.depth_to_world(np.where(np.isfinite(rng), rng, np.nan))
                height = float(self.camera.pose.position_m[2])
                for k, cls in rules.classify_components(comps, points, height).items():
                    if cls is None:
                        n_unclassified += 1
                        continue
                    mask = comps == k
                    add(mask, cls, rules.RULE_SCORE, _mask_box(mask))
                    rule_classes[cls] += 1
                    n_rule += 1

        result = PerceptionResult(
            depth_m=rng.astype(np.float32),
            instance_id=instance_id,
            instances=tuple(instances),
            depth_kind="range",
            backend="onnx",
        )
        summary = {
            "detections": len(dets),
            "detections_mapped": len(kept),
            "unmapped": sum(unmapped.values()),
            "semantic_instances": n_semantic,
            "rule_classified": n_rule,
            "unclassified": n_unclassified,
            "instances": len(instances),
        }
        return OnnxPerceptionOutput(
            result=result,
            summary=MappingProxyType(summary),
            unmapped_classes=MappingProxyType(dict(unmapped)),
            rule_classes=MappingProxyType(dict(rule_classes)),
            depth=depth,
        )


def _largest_component_in_box(components: NDArray, box_xyxy: ArrayLike) -> NDArray:
    """(H, W) bool: the component with most pixels inside the box, restricted to the box."""
    inbox = _box_mask(box_xyxy, components.shape)
    labels = components[inbox]
    labels = labels[labels > 0]
    if labels.size == 0:
        return np.zeros(components.shape, dtype=bool)
    best = np.bincount(labels).argmax()
    return inbox & (components == best)

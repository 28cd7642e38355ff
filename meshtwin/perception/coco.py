"""COCO-80 class names and their meshtwin classes.

Ultralytics YOLOv8 / YOLO11 detectors trained on COCO use the 80 names of
``ultralytics/cfg/datasets/coco.yaml`` (:data:`COCO80_NAMES`, index = class index). meshtwin keeps
only the classes that matter to a radio twin of a street (:data:`COCO_TO_MESHTWIN`):

============================================  ==========  =========================================
COCO name                                     meshtwin    why
============================================  ==========  =========================================
person                                        person
bicycle, motorcycle                           person      the box is mostly its rider; a two-wheeler
                                                          is too small and open to reflect like a
                                                          car body, and ``car`` would give it a
                                                          car's size and metal material
car                                           car         (vans are detected as car or truck)
bus                                           bus
truck                                         truck
traffic light, stop sign, parking meter       sign        small metal objects on a post
fire hydrant                                  pole        a short metal post
potted plant                                  tree        vegetation
============================================  ==========  =========================================

Every other COCO class (train, bench, animals, indoor objects...) is **unmapped**: the
detection is ignored and counted (``OnnxPerception`` reports the counts). COCO has no tree, pole,
building or road class; those come from a semantic model or the geometric rules of
:mod:`meshtwin.perception.rules`.
"""

from __future__ import annotations

from collections.abc import Mapping
from types import MappingProxyType

from meshtwin.classes import CLASSES

__all__ = ["COCO80_NAMES", "COCO_TO_MESHTWIN", "detector_class_to_meshtwin"]

#: The 80 COCO class names in Ultralytics' index order (``coco.yaml``).
COCO80_NAMES: tuple[str, ...] = (
    "person",
    "bicycle",
    "car",
    "motorcycle",
    "airplane",
    "bus",
    "train",
    "truck",
    "boat",
    "traffic light",
    "fire hydrant",
    "stop sign",
    "parking meter",
    "bench",
    "bird",
    "cat",
    "dog",
    "horse",
    "sheep",
    "cow",
    "elephant",
    "bear",
    "zebra",
    "giraffe",
    "backpack",
    "umbrella",
    "handbag",
    "tie",
    "suitcase",
    "frisbee",
    "skis",
    "snowboard",
    "sports ball",
    "kite",
    "baseball bat",
    "baseball glove",
    "skateboard",
    "surfboard",
    "tennis racket",
    "bottle",
    "wine glass",
    "cup",
    "fork",
    "knife",
    "spoon",
    "bowl",
    "banana",
    "apple",
    "sandwich",
    "orange",
    "broccoli",
    "carrot",
    "hot dog",
    "pizza",
    "donut",
    "cake",
    "chair",
    "couch",
    "potted plant",
    "bed",
    "dining table",
    "toilet",
    "tv",
    "laptop",
    "mouse",
    "remote",
    "keyboard",
    "cell phone",
    "microwave",
    "oven",
    "toaster",
    "sink",
    "refrigerator",
    "book",
    "clock",
    "vase",
    "scissors",
    "teddy bear",
    "hair drier",
    "toothbrush",
)

#: COCO name -> meshtwin class (see the module docstring); names not listed are unmapped.
COCO_TO_MESHTWIN: Mapping[str, str] = MappingProxyType(
    {
        "person": "person",
        "bicycle": "person",
        "motorcycle": "person",
        "car": "car",
        "bus": "bus",
        "truck": "truck",
        "traffic light": "sign",
        "stop sign": "sign",
        "parking meter": "sign",
        "fire hydrant": "pole",
        "potted plant": "tree",
    }
)

_OBJECT_CLASSES = frozenset(CLASSES) - {"none", "ground"}


def detector_class_to_meshtwin(name: str) -> str | None:
    """The meshtwin class of a detector's class name, or None if it is unmapped.

    COCO names go through :data:`COCO_TO_MESHTWIN`; a name that already is a meshtwin object
    class (a detector trained on meshtwin's classes, e.g. ``"van"`` or ``"pole"``) maps to
    itself. Matching ignores case and surrounding spaces and treats ``_`` as a space.
    """
    key = str(name).strip().lower().replace("_", " ")
    if key in COCO_TO_MESHTWIN:
        return COCO_TO_MESHTWIN[key]
    if key in _OBJECT_CLASSES:
        return key
    return None

"""Object classes: the one home for class names, ids and display colours.

Class id 0 means "no object" (sky, or a pixel without a segment). Ids are stable: they are stored
in ground-truth class images and twin files.
"""

from __future__ import annotations

from types import MappingProxyType

__all__ = ["CLASSES", "CLASS_COLOURS", "CLASS_IDS", "VEHICLE_CLASSES", "class_id"]

#: Class names in id order; ``CLASSES[i]`` has id ``i``.
CLASSES: tuple[str, ...] = (
    "none",
    "ground",
    "building",
    "tree",
    "pole",
    "sign",
    "car",
    "van",
    "bus",
    "truck",
    "person",
)

#: Name -> id.
CLASS_IDS: MappingProxyType[str, int] = MappingProxyType({n: i for i, n in enumerate(CLASSES)})

#: Classes that move and carry a metal body.
VEHICLE_CLASSES: frozenset[str] = frozenset({"car", "van", "bus", "truck"})

#: Base albedo per class (linear RGB in [0, 1]) for renders and mesh exports.
CLASS_COLOURS: MappingProxyType[str, tuple[float, float, float]] = MappingProxyType(
    {
        "none": (0.55, 0.70, 0.90),
        "ground": (0.28, 0.28, 0.30),
        "building": (0.62, 0.58, 0.52),
        "tree": (0.20, 0.42, 0.16),
        "pole": (0.45, 0.45, 0.48),
        "sign": (0.85, 0.75, 0.15),
        "car": (0.70, 0.12, 0.12),
        "van": (0.85, 0.85, 0.88),
        "bus": (0.15, 0.35, 0.75),
        "truck": (0.90, 0.50, 0.10),
        "person": (0.80, 0.60, 0.45),
    }
)


def class_id(name: str) -> int:
    """Id of a class name; raises ValueError naming the known classes."""
    try:
        return CLASS_IDS[name]
    except KeyError:
        raise ValueError(f"unknown class {name!r}; expected one of {', '.join(CLASSES)}") from None

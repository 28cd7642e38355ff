"""Site twins: the static part of a BS's surroundings built once from many frames.

The camera is fixed at the BS and sees the same static scene in every frame; built from one
frame, the twin's facades have holes behind passing vehicles, trees and poles. The site twin fuses
the static part of frames 0..k-1 (:mod:`~meshtwin.sitetwin.fusion`; each frame's instances are
first associated across the frames by mask overlap and range, :mod:`~meshtwin.sitetwin.associate`,
since a segmenter numbers every image anew), meshes it once
(:mod:`~meshtwin.sitetwin.site_twin`), and each later frame adds only its vehicles, persons and
UE (:mod:`~meshtwin.sitetwin.combine`). Frames are chosen without look-ahead
(:mod:`~meshtwin.sitetwin.frames`). :class:`~meshtwin.sitetwin.scene.SiteScene` keeps one ray
tracing scene of the static part and edits each frame's dynamic objects into it.
"""

from meshtwin.sitetwin.associate import AssociationError, associate_frames
from meshtwin.sitetwin.combine import (
    LookAheadError,
    build_and_save_with_site,
    twin_for_sample_with_site,
    twin_with_site,
)
from meshtwin.sitetwin.frames import perceive_rows, rows_before, site_twin_for_dataset
from meshtwin.sitetwin.fusion import (
    DYNAMIC_CLASSES,
    FusionError,
    StaticFrame,
    frame_images,
    fuse_frames,
    fuse_images,
)
from meshtwin.sitetwin.scene import SiteScene
from meshtwin.sitetwin.site_twin import (
    SITE_TWIN_FORMAT,
    SiteMismatchError,
    SiteTwin,
    build_site_twin,
    check_same_site,
)

__all__ = [
    "DYNAMIC_CLASSES",
    "SITE_TWIN_FORMAT",
    "AssociationError",
    "FusionError",
    "LookAheadError",
    "SiteMismatchError",
    "SiteScene",
    "SiteTwin",
    "StaticFrame",
    "associate_frames",
    "build_and_save_with_site",
    "build_site_twin",
    "check_same_site",
    "frame_images",
    "fuse_frames",
    "fuse_images",
    "perceive_rows",
    "rows_before",
    "site_twin_for_dataset",
    "twin_for_sample_with_site",
    "twin_with_site",
]

"""Inspection figures of a twin and its paths that a person can read at a glance.

:func:`~meshtwin.view.write.write_views` (what ``meshtwin view`` runs) writes ``camera.png``,
``top.png``, ``side.png`` and ``paths.csv``; :mod:`meshtwin.view.layout` chooses what to draw
(the strongest paths, the objects they touch, the views' extents) without drawing, and
:mod:`meshtwin.view.figures` draws.
"""

from meshtwin.view.layout import DrawnPath, Extent, plan_extents, select_paths, view_extent
from meshtwin.view.write import (
    CSV_COLUMNS,
    ViewReport,
    draw_views,
    find_camera_image,
    write_views,
)

__all__ = [
    "CSV_COLUMNS",
    "DrawnPath",
    "Extent",
    "ViewReport",
    "draw_views",
    "find_camera_image",
    "plan_extents",
    "select_paths",
    "view_extent",
    "write_views",
]

"""The three inspection figures: the camera image with the twin on it, a top-down map and a side
view of the strongest paths. What to draw comes from :mod:`meshtwin.view.layout`.

Every figure has a fixed pixel size (:data:`CAMERA_PX` wide, :data:`TOP_PX`, :data:`SIDE_PX`);
matplotlib is reached through :mod:`meshtwin._plot`.
"""

from __future__ import annotations

import itertools

import numpy as np
from numpy.typing import NDArray

from meshtwin.classes import CLASS_COLOURS
from meshtwin.view.layout import (
    DrawnPath,
    Extent,
    clipped_objects,
    object_vertices,
    range_from_bs,
)

__all__ = ["CAMERA_WIDTH_PX", "DPI", "SIDE_PX", "TOP_PX", "draw_camera", "draw_side", "draw_top"]

#: Resolution of every figure [dots per inch].
DPI = 100
#: Width of ``camera.png`` [px]; its height follows the image's aspect (plus a title band).
CAMERA_WIDTH_PX = 1000
#: Size of ``top.png`` (width, height) [px].
TOP_PX = (1400, 760)
#: Size of ``side.png`` (width, height) [px].
SIDE_PX = (1400, 520)


def path_colours(paths: tuple[DrawnPath, ...]):
    """One RGBA colour per path by its power (plasma: bright = strong), and the norm and map."""
    from matplotlib import colormaps
    from matplotlib.colors import Normalize

    cmap = colormaps["plasma"]
    db = np.array([p.power_db for p in paths], dtype=float)
    db = db[np.isfinite(db)]
    hi = float(db.max()) if db.size else 0.0
    lo = float(db.min()) if db.size else -1.0
    norm = Normalize(lo - 1.0 if hi - lo < 1.0 else lo, hi)
    # plasma's brightest end is pale yellow: keep to 0.9 of the map so lines stay visible
    return [cmap(0.9 * norm(p.power_db)) for p in paths], norm, cmap


def _hull(xy: NDArray) -> NDArray | None:
    """Convex hull polygon (m, 2) of 2-D points, or None when they are degenerate."""
    from scipy.spatial import ConvexHull, QhullError

    xy = np.unique(np.round(xy, 3), axis=0)
    if len(xy) < 3:
        return None
    try:
        return xy[ConvexHull(xy).vertices]
    except (QhullError, ValueError):
        return None


def _class_legend(ax, classes, extra=(), loc="upper right") -> None:
    from matplotlib.patches import Patch

    handles = [
        Patch(facecolor=CLASS_COLOURS[c], edgecolor="k", alpha=0.6, label=c) for c in classes
    ]
    ax.legend(handles=list(extra) + handles, fontsize=8, loc=loc, framealpha=0.85)


# --- camera ---------------------------------------------------------------------------------


def draw_camera(twin, image_rgb: NDArray | None, paths, note: str = "") -> object:
    """The camera image with the twin's meshes, reflectors, the UE and the path vertices.

    Parameters
    ----------
    twin : DigitalTwin
    image_rgb : ndarray, shape (H, W, 3), uint8, or None
        The camera image; None draws on a grey canvas of the camera's size (and says so).
    paths : tuple of DrawnPath
    note : str
        Why the image is missing, shown in the title.

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.collections import PolyCollection
    from matplotlib.lines import Line2D

    from meshtwin._plot import pyplot

    k = twin.camera.intrinsics
    w_in = CAMERA_WIDTH_PX / DPI
    fig = pyplot().figure(figsize=(w_in, w_in * k.height_px / k.width_px + 0.5), dpi=DPI)
    ax = fig.add_axes((0.0, 0.0, 1.0, k.height_px / k.width_px * w_in / fig.get_figheight()))
    if image_rgb is None:
        ax.imshow(np.full((k.height_px, k.width_px, 3), 150, np.uint8))
    else:
        ax.imshow(image_rgb)
    cam = twin.camera
    drawn = []
    order = sorted(
        (o for o in twin.objects if o.mesh is not None and not o.is_ue),
        key=lambda o: -float(np.linalg.norm(o.mesh.vertices_m.mean(0) - cam.pose.position_m)),
    )
    for o in order:  # far objects first, near ones on top
        v = np.asarray(o.mesh.vertices_m, dtype=np.float64)
        zc = cam.world_to_camera(v)[:, 2]
        uv, _ = cam.project(v)
        faces = np.asarray(o.mesh.faces)
        ok = np.all(zc[faces] > 0.5, axis=1)
        if not ok.any():
            continue
        colour = CLASS_COLOURS[o.class_name]
        ax.add_collection(
            PolyCollection(uv[faces[ok]], facecolors=[(*colour, 0.22)], edgecolors="none")
        )
        hull = _hull(uv[np.unique(faces[ok])])
        if hull is not None:
            ax.add_patch(
                pyplot().Polygon(hull, closed=True, fill=False, edgecolor=colour, lw=1.3, alpha=0.9)
            )
        drawn.append(o.class_name)
    _camera_markers(ax, twin, paths)
    ax.set_xlim(0, k.width_px)
    ax.set_ylim(k.height_px, 0)
    ax.set_axis_off()
    extra = [
        Line2D([], [], marker="*", ls="", color="red", mec="k", ms=11, label="UE (GPS)"),
        Line2D([], [], marker="o", ls="", color="w", mec="k", ms=6, label="point reflector"),
    ]
    if paths:
        extra.append(Line2D([], [], marker="o", ls="--", color="C1", ms=6, label="path vertex #"))
    _class_legend(ax, sorted(set(drawn)), extra)
    title = "camera image with the twin projected onto it"
    if image_rgb is None:
        title = f"no camera image ({note or 'not found'}): grey canvas of the camera's size"
    fig.suptitle(title, fontsize=10, y=1 - 0.12 / fig.get_figheight())
    return fig


def _camera_markers(ax, twin, paths) -> None:
    """Reflectors with gamma, the UE, and each path's vertices (numbered, joined to the UE)."""
    cam = twin.camera
    for o in twin.objects:
        if o.reflector is None:
            continue
        uv, front = cam.project(np.reshape(o.reflector.position_m, (1, 3)))
        if front[0]:
            ax.plot(*uv[0], "o", color=CLASS_COLOURS[o.class_name], mec="w", ms=7, mew=1.5)
            ax.annotate(
                f"\u03b3={o.reflector.reflectance:g}",
                uv[0],
                xytext=(5, 5),
                textcoords="offset points",
                fontsize=8,
                color="w",
                bbox={"facecolor": "k", "alpha": 0.55, "pad": 1.5, "lw": 0},
            )
    ue_uv, ue_front = cam.project(np.reshape(twin.ue_position_m, (1, 3)))
    colours = path_colours(paths)[0] if paths else []
    for p, colour in zip(paths, colours, strict=True):
        pts = np.vstack([np.reshape(twin.ue_position_m, (1, 3)), p.vertices_m])
        uv, front = cam.project(pts)
        if len(pts) > 1 and front.all():
            ax.plot(uv[:, 0], uv[:, 1], "--", color=colour, lw=1.2, alpha=0.9)
        for q, f in zip(uv[1:], front[1:], strict=True):
            if f:
                ax.plot(*q, "o", color=colour, mec="k", ms=6)
                ax.annotate(
                    str(p.rank), q, xytext=(4, -10), textcoords="offset points", fontsize=8,
                    color="k", bbox={"facecolor": "w", "edgecolor": colour, "pad": 1, "lw": 1.5},
                )  # fmt: skip
    if ue_front[0]:
        ax.plot(*ue_uv[0], "*", color="red", mec="k", ms=14)
        ax.annotate("UE", ue_uv[0], xytext=(7, 4), textcoords="offset points", fontsize=9,
                    color="red", fontweight="bold")  # fmt: skip


# --- top ------------------------------------------------------------------------------------


def _footprints(ax, twin, extent: Extent, paths) -> list[str]:
    """Each object with a point in the view as a filled convex footprint; names of touched ones."""
    touched = {n for p in paths for n in p.objects}
    classes = []
    for o in twin.objects:
        if o.is_ue:
            continue
        v = object_vertices(o)
        if not extent.contains(v[:, :2]).any():
            continue
        colour = CLASS_COLOURS[o.class_name]
        hull = _hull(v[:, :2])
        if hull is None:
            ax.plot(v[:, 0], v[:, 1], ".", color=colour, ms=3)
        else:
            ax.fill(hull[:, 0], hull[:, 1], color=colour, alpha=0.55, ec="k", lw=0.6, zorder=2)
        classes.append(o.class_name)
        if o.name in touched:
            c = v[extent.contains(v[:, :2])][:, :2].mean(axis=0)
            ax.text(*c, o.name, fontsize=7, ha="center", va="center", zorder=6, clip_on=True,
                    bbox={"facecolor": "w", "alpha": 0.7, "pad": 1, "lw": 0})  # fmt: skip
    return sorted(set(classes))


def _label_position(poly: NDArray, rank: int) -> NDArray:
    """A point along a polyline (n, 2), at a fraction of its length that differs per rank (so
    the numbers of paths sharing a segment do not sit on each other)."""
    seg = np.linalg.norm(np.diff(poly, axis=0), axis=1)
    total = float(seg.sum())
    if total <= 0:
        return poly[0]
    t = total * (0.18 + 0.13 * ((rank - 1) % 6))
    k = int(np.searchsorted(np.cumsum(seg), t))
    k = min(k, len(seg) - 1)
    before = float(np.cumsum(seg)[k] - seg[k])
    f = (t - before) / seg[k] if seg[k] > 0 else 0.0
    return poly[k] + f * (poly[k + 1] - poly[k])


def _bs_and_ue(ax, twin, xy_of) -> list:
    """BS (with its boresight and the camera's field of view) and UE markers; legend handles."""
    from matplotlib.lines import Line2D

    bs, ue = twin.bs.position_m, twin.ue_position_m
    if xy_of is None:  # top view: boresight and field-of-view edges
        half = np.radians(twin.camera.intrinsics.hfov_deg / 2)
        for a, ls in ((0.0, "-"), (half, ":"), (-half, ":")):
            d = twin.bs.rotation @ np.array([np.cos(a), np.sin(a), 0.0]) * 8.0
            ax.plot([bs[0], bs[0] + d[0]], [bs[1], bs[1] + d[1]], ls, color="k", lw=0.9, zorder=3)
        b, u = bs[:2], ue[:2]
    else:
        b, u = xy_of(bs), xy_of(ue)
    ax.plot(*b, "^", color="k", ms=10, zorder=8)
    ax.plot(*u, "*", color="red", mec="k", ms=13, zorder=8)
    ax.plot([b[0], u[0]], [b[1], u[1]], ":", color="0.35", lw=1.0, zorder=3)
    return [
        Line2D([], [], marker="^", ls="", color="k", ms=8, label="BS"),
        Line2D([], [], marker="*", ls="", color="red", mec="k", ms=10, label="UE (GPS)"),
        Line2D([], [], ls=":", color="0.35", label="geometric line of sight"),
    ]


def _path_table(ax, paths, colours, result_note: str) -> None:
    """The legend table: one row per drawn path."""
    import textwrap

    ax.set_axis_off()
    if not paths:
        ax.text(0.0, 0.95, result_note or "no paths drawn", fontsize=10, va="top", wrap=True)
        return
    rows = [
        [
            str(p.rank),
            p.kind,
            "\n".join(textwrap.wrap(" > ".join(p.objects) or "(line of sight)", 28)),
            f"{p.power_db:.1f}",
            f"{p.delay_ns:.1f}",
        ]
        for p in paths
    ]
    table = ax.table(
        cellText=rows,
        colLabels=["#", "kind", "objects (UE > BS)", "power [dB]", "delay [ns]"],
        colWidths=[0.07, 0.1, 0.5, 0.17, 0.16],
        loc="upper center",
        cellLoc="left",
    )
    table.auto_set_font_size(False)
    table.set_fontsize(9)
    for r, (row, colour) in enumerate(zip(rows, colours, strict=True), start=1):
        lines = row[2].count("\n") + 1
        for c in range(5):
            table[r, c].set_height(0.045 * lines)
        table[r, 0].set_facecolor(colour)
    for c in range(5):
        table[0, c].set_height(0.05)
        table[0, c].set_text_props(fontweight="bold")
    legend = (
        "kind: LoS line of sight, R specular reflection, S diffuse scattering, D diffraction, "
        "T transmission, P point reflector (one letter per interaction, UE to BS)"
    )
    ax.text(0.0, 0.0, "\n".join(textwrap.wrap(legend + ". " + result_note, 70)), fontsize=8,
            va="bottom", transform=ax.transAxes)  # fmt: skip


def draw_top(twin, paths, extent: Extent, result_note: str = "") -> object:
    """Top-down map zoomed to ``extent`` with the paths, and the path table beside it.

    Parameters
    ----------
    twin : DigitalTwin
    paths : tuple of DrawnPath
    extent : Extent
        East and north limits [m] (:func:`meshtwin.view.layout.plan_extents`).
    result_note : str
        A line under the table (e.g. which simulation, how many paths in all).

    Returns
    -------
    matplotlib.figure.Figure
    """
    from meshtwin._plot import pyplot

    plt = pyplot()
    fig = plt.figure(figsize=(TOP_PX[0] / DPI, TOP_PX[1] / DPI), dpi=DPI)
    ax = fig.add_axes((0.05, 0.08, 0.5, 0.85))
    ax_tab = fig.add_axes((0.6, 0.08, 0.38, 0.85))
    classes = _footprints(ax, twin, extent, paths)
    handles = _bs_and_ue(ax, twin, None)
    colours, norm, cmap = path_colours(paths) if paths else ([], None, None)
    for p, colour in zip(paths, colours, strict=True):
        if not p.has_vertices:
            continue
        poly = p.polyline_m(twin.ue_position_m, twin.bs.position_m)[:, :2]
        ax.plot(poly[:, 0], poly[:, 1], "-", color=colour, lw=2.2, alpha=0.9, zorder=5)
        ax.plot(poly[1:-1, 0], poly[1:-1, 1], "o", color=colour, mec="k", ms=5, zorder=6)
        ax.text(*_label_position(poly, p.rank), str(p.rank), fontsize=8, ha="center",
                va="center", zorder=7, clip_on=True,
                bbox={"boxstyle": "circle,pad=0.2", "facecolor": "w", "edgecolor": colour,
                      "lw": 2})  # fmt: skip
    ax.set_xlim(extent.xlim)
    ax.set_ylim(extent.ylim)
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    ax.grid(alpha=0.3)
    _class_legend(ax_tab, classes, handles, loc="center left")
    n_obj, n_pts, far = clipped_objects(twin, extent)
    if n_pts:
        ax.text(0.01, 0.01, f"outside this view: {n_obj} objects not drawn, {n_pts} points "
                f"clipped (farthest {far:.0f} m from the BS)", transform=ax.transAxes, fontsize=8,
                bbox={"facecolor": "w", "alpha": 0.8, "lw": 0})  # fmt: skip
    if norm is not None:
        from matplotlib.colors import ListedColormap

        cb_map = ListedColormap(cmap(np.linspace(0, 0.9, 256)))
        sm = plt.cm.ScalarMappable(norm=norm, cmap=cb_map)
        fig.colorbar(sm, ax=ax, fraction=0.035, pad=0.01, label="path power [dB]")
    ax.set_title(f"top view: the {len(paths)} strongest paths, UE > interactions > BS", fontsize=10)
    _path_table(ax_tab, paths, colours, result_note)
    return fig


# --- side -----------------------------------------------------------------------------------


def _near_track(v_xy: NDArray, polys: list[NDArray], tol_m: float) -> bool:
    """Whether any of the points (n, 2) lies within ``tol_m`` of a polyline's segments."""
    for poly in polys:
        for a, b in itertools.pairwise(poly):
            ab = b - a
            t = np.clip(((v_xy - a) @ ab) / max(float(ab @ ab), 1e-12), 0, 1)
            if np.any(np.linalg.norm(v_xy - (a + t[:, None] * ab), axis=1) <= tol_m):
                return True
    return False


def draw_side(twin, paths, extent: Extent, tol_m: float = 1.5) -> object:
    """Side view: height against horizontal range from the BS.

    Objects drawn are those the paths touch and those within ``tol_m`` of a path's (or the
    geometric line of sight's) ground track, so a vehicle roof or a wall that blocks the line of
    sight shows between the UE and the BS.

    Parameters
    ----------
    twin : DigitalTwin
    paths : tuple of DrawnPath
    extent : Extent
        Range [m] and height [m] limits (:func:`meshtwin.view.layout.plan_extents`).
    tol_m : float
        Horizontal distance from a track within which an object is drawn [m].

    Returns
    -------
    matplotlib.figure.Figure
    """
    from matplotlib.collections import PolyCollection

    from meshtwin._plot import pyplot

    fig = pyplot().figure(figsize=(SIDE_PX[0] / DPI, SIDE_PX[1] / DPI), dpi=DPI)
    ax = fig.add_axes((0.06, 0.12, 0.78, 0.78))
    bs, ue = twin.bs.position_m, twin.ue_position_m
    tracks = [np.vstack([ue, bs])[:, :2]] + [
        p.polyline_m(ue, bs)[:, :2] for p in paths if p.has_vertices
    ]
    touched = {n for p in paths for n in p.objects}
    ax.axhspan(extent.y_min, 0.0, color=CLASS_COLOURS["ground"], alpha=0.35, lw=0)
    classes = []
    for o in twin.objects:
        if o.is_ue or o.mesh is None:
            continue
        v = np.asarray(o.mesh.vertices_m, dtype=np.float64)
        if o.name not in touched and not _near_track(v[:, :2], tracks, tol_m):
            continue
        rz = np.column_stack([range_from_bs(twin, v), v[:, 2]])
        colour = CLASS_COLOURS[o.class_name]
        ax.add_collection(
            PolyCollection(rz[np.asarray(o.mesh.faces)], facecolors=[(*colour, 0.35)],
                           edgecolors="none", zorder=2)
        )  # fmt: skip
        top = rz[np.argmax(rz[:, 1])]
        ax.text(top[0], top[1] + 0.2, o.name, fontsize=7, ha="center", va="bottom", clip_on=True)
        classes.append(o.class_name)

    def rz_of(p):
        return np.array([range_from_bs(twin, p), p[2]])

    handles = _bs_and_ue(ax, twin, rz_of)
    colours = path_colours(paths)[0] if paths else []
    for p, colour in zip(paths, colours, strict=True):
        if not p.has_vertices:
            continue
        poly = p.polyline_m(ue, bs)
        # range is not linear along a segment: sample each one
        t = np.linspace(0, 1, 24)[:, None]
        dense = np.vstack([a + t * (b - a) for a, b in itertools.pairwise(poly)])
        ax.plot(range_from_bs(twin, dense), dense[:, 2], "-", color=colour, lw=2, zorder=5)
        vr = range_from_bs(twin, p.vertices_m)
        ax.plot(vr, p.vertices_m[:, 2], "o", color=colour, mec="k", ms=5, zorder=6)
        for r, z in zip(vr, p.vertices_m[:, 2], strict=True):
            box = {"facecolor": "w", "edgecolor": colour, "pad": 1, "lw": 1.2}
            ax.annotate(str(p.rank), (r, z), xytext=(4, 4 + 9 * ((p.rank - 1) % 3)),
                        textcoords="offset points", fontsize=8, zorder=7, bbox=box)  # fmt: skip
    ax.set_xlim(extent.xlim)
    ax.set_ylim(extent.ylim)
    ax.set_xlabel("horizontal range from the BS [m]")
    ax.set_ylabel("height [m]")
    ax.grid(alpha=0.3)
    _class_legend(ax, sorted(set(classes)), handles, loc="upper left")
    ax.legend_.set_bbox_to_anchor((1.01, 1.0))
    ax.set_title(
        "side view: objects the paths touch or pass within "
        f"{tol_m:g} m of, unfolded by range from the BS (path numbers as in top.png)",
        fontsize=10,
    )
    return fig

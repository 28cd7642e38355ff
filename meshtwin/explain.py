"""The paper's explainability figure for one sample, and a top-down map of the twin.

``explain_sample`` draws (1) the camera image with every point reflector (and meshed object)
marked at its azimuth, above the angular profiles on one axis: measured (Eq. 1), DT point,
DT mesh, adapted and end-to-end when given; and (2) a top-down map of the twin (object points,
BS, UE) with the strongest mesh-mode paths drawn as arrival directions from the BS.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["explain_sample"]


def explain_sample(
    twin,
    image_rgb: np.ndarray,
    profiles: dict,
    out_dir: str | Path,
    mesh_result=None,
    title: str = "",
    num_paths: int = 8,
) -> tuple[Path, Path]:
    """Write ``explain.png`` and ``explain_map.png`` into ``out_dir``.

    Parameters
    ----------
    twin : DigitalTwin
    image_rgb : ndarray, shape (H, W, 3), uint8
        The camera image the twin was built from.
    profiles : dict of label -> ndarray, shape (180,)
        Profiles to draw on one axis (each scaled to unit peak).
    out_dir : path-like
    mesh_result : SimulationResult, optional
        Mesh-mode result whose strongest paths are drawn on the map.
    title : str
    num_paths : int
        Paths drawn on the map.
    """
    from meshtwin._plot import pyplot, save_figure

    plt = pyplot()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    fig, (ax_img, ax_prof) = plt.subplots(
        2, 1, figsize=(8, 7), dpi=110, gridspec_kw={"height_ratios": [1.1, 1]}
    )
    _draw_image_panel(ax_img, twin, image_rgb, title)
    _draw_profile_panel(ax_prof, twin, profiles)
    fig.tight_layout()
    path1 = out / "explain.png"
    save_figure(fig, path1)

    fig, ax = plt.subplots(figsize=(6, 6), dpi=110)
    _draw_map(ax, twin, mesh_result, num_paths)
    fig.tight_layout()
    path2 = out / "explain_map.png"
    save_figure(fig, path2)
    return path1, path2


def _draw_image_panel(ax, twin, image_rgb: np.ndarray, title: str) -> None:
    """The camera image with every point reflector (and the UE) marked at its image column."""
    from meshtwin.classes import CLASS_COLOURS

    cam = twin.camera
    ax.imshow(image_rgb)
    ax.set_axis_off()
    for o in twin.objects:
        if o.reflector is None and not o.is_ue:
            continue
        pos = o.reflector.position_m if o.reflector is not None else o.points_m.mean(axis=0)
        uv, front = cam.project(np.asarray(pos, float)[None])
        if not front[0]:
            continue
        colour = CLASS_COLOURS[o.class_name]
        ax.axvline(uv[0, 0], color=colour, lw=1.2, alpha=0.9)
        label = "UE" if o.is_ue else f"{o.class_name} gamma={o.reflector.reflectance:g}"
        ax.text(
            uv[0, 0],
            12,
            label,
            color="white",
            fontsize=7,
            rotation=90,
            va="top",
            bbox={"facecolor": colour, "alpha": 0.7, "pad": 1, "lw": 0},
        )
    ax.set_title(title or "camera image with the twin's reflectors at their azimuths", fontsize=9)


def _draw_profile_panel(ax, twin, profiles: dict) -> None:
    """The profiles (unit peak) on one axis, with the reflectors' and the UE's azimuths."""
    from meshtwin.beams import angle_grid_deg, unit_peak
    from meshtwin.classes import CLASS_COLOURS

    grid = angle_grid_deg()
    for label, prof in profiles.items():
        p = np.asarray(prof, dtype=float)
        ax.plot(grid, unit_peak(p, axis=None) if np.all(np.isfinite(p)) else p, label=label)
    for o in twin.objects:
        if o.reflector is not None:
            ax.axvline(
                o.reflector.azimuth_deg,
                color=CLASS_COLOURS[o.class_name],
                lw=0.8,
                ls=":",
                alpha=0.8,
            )
    ue_az = float(twin.bs.azimuth_deg(twin.ue_position_m[None])[0])
    ax.axvline(ue_az, color="k", lw=1.0, ls="--", label="UE (GPS)")
    # image left is +azimuth: flip the axis so the profile lines up with the image above
    ax.set_xlim(89, -90)
    ax.set_xlabel("azimuth from boresight [deg] (left of the image = positive)")
    ax.set_ylabel("profile / peak")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=3)


def _draw_map(ax, twin, mesh_result, num_paths: int) -> None:
    """Top-down map of the twin: object points, BS, UE and the strongest mesh-mode paths."""
    from meshtwin.classes import CLASS_COLOURS

    for o in twin.objects:
        pts = o.points_m[:: max(1, len(o.points_m) // 400)]
        ax.scatter(pts[:, 0], pts[:, 1], s=2, color=CLASS_COLOURS[o.class_name], label=o.class_name)
    bs = twin.bs.position_m
    ax.plot(bs[0], bs[1], "k^", ms=9, label="BS")
    ue = twin.ue_position_m
    ax.plot(ue[0], ue[1], "r*", ms=12, label="UE")
    if mesh_result is not None and mesh_result.num_paths:
        _draw_paths(ax, twin, mesh_result, num_paths)
    handles, labels = ax.get_legend_handles_labels()
    uniq = dict(zip(labels, handles, strict=True))
    ax.legend(uniq.values(), uniq.keys(), fontsize=7, markerscale=3)
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    ax.set_aspect("equal")
    ax.grid(alpha=0.3)
    ax.set_title("top-down map of the twin with the strongest mesh-mode paths", fontsize=9)


def _draw_paths(ax, twin, mesh_result, num_paths: int) -> None:
    """The ``num_paths`` strongest paths as arrival directions from the BS, labelled in dB."""
    bs = twin.bs.position_m
    order = np.argsort(-mesh_result.path_power)[:num_paths]
    p_max = mesh_result.path_power[order[0]]
    for i in order:
        az = np.radians(mesh_result.path_azimuth_deg[i])
        d_bs = twin.bs.rotation @ np.array([np.cos(az), np.sin(az), 0.0])
        length = min(mesh_result.path_delay_s[i] * 299_792_458.0, 80.0) * 0.6
        rel = 10 * np.log10(mesh_result.path_power[i] / p_max)
        ax.plot(
            [bs[0], bs[0] + d_bs[0] * length],
            [bs[1], bs[1] + d_bs[1] * length],
            lw=max(0.5, 3 + rel / 5),
            alpha=0.7,
        )
        ax.text(
            bs[0] + d_bs[0] * length,
            bs[1] + d_bs[1] * length,
            f"{mesh_result.path_kind[i]} {mesh_result.path_object[i]} {rel:.0f} dB",
            fontsize=6,
        )

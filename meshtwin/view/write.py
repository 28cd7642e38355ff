"""Write the inspection figures of a saved twin (and a simulation of it) into a folder.

:func:`write_views` is what ``meshtwin view`` runs. It writes:

==============  ===================================================================================
``camera.png``  the camera image with the twin's meshes (class colours, outlines), the point
                reflectors and their gamma, the UE and each drawn path's interaction points
``top.png``     a top-down map zoomed to the BS, the UE and what the drawn paths touch, the paths
                as polylines coloured by power, and a table of the paths beside it
``side.png``    height against range from the BS of the same paths and the objects near them
``paths.csv``   the drawn paths, one row each (columns in :data:`CSV_COLUMNS`)
==============  ===================================================================================

``paths.csv`` columns: ``rank`` (1 = strongest), ``path_index`` (into the result's paths),
``kind``, ``objects`` (the object at each interaction, UE to BS, joined by ``" > "``),
``power_db`` (path power gain [dB]), ``delay_ns``, ``azimuth_deg`` (arrival at the BS from its
boresight), ``num_vertices``, and ``vertices_m``: a JSON list of [x, y, z] interaction points in
world ENU [m] (origin on the ground below the BS), in order from the UE to the BS, ``[]`` for the
line of sight (the UE and the BS positions are in ``twin.json``).
"""

from __future__ import annotations

import csv
import dataclasses
import json
import os
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from meshtwin._io import atomic_write

__all__ = ["CSV_COLUMNS", "ViewReport", "find_camera_image", "write_paths_csv", "write_views"]

#: Columns of ``paths.csv``.
CSV_COLUMNS = (
    "rank",
    "path_index",
    "kind",
    "objects",
    "power_db",
    "delay_ns",
    "azimuth_deg",
    "num_vertices",
    "vertices_m",
)


@dataclasses.dataclass(frozen=True)
class ViewReport:
    """What :func:`write_views` wrote.

    Attributes
    ----------
    files : tuple of Path
        ``camera.png``, ``top.png``, ``side.png``, ``paths.csv``.
    num_paths : int
        Paths drawn.
    image : str
        The camera image used, or why there is none (``"none: ..."``).
    top_extent, side_extent : Extent
        The limits of the top view (east, north [m]) and the side view (range, height [m]).
    notes : tuple of str
        What a user should know (no vertices in an old result, no image, ...).
    """

    files: tuple[Path, ...]
    num_paths: int
    image: str
    top_extent: object
    side_extent: object
    notes: tuple[str, ...]


def find_camera_image(twin) -> tuple[NDArray | None, str]:
    """The image a twin was built from, found through ``twin.info["source"]``.

    Returns
    -------
    image : ndarray, shape (H, W, 3), uint8, or None
        None when no image is recorded, the file is gone, or its size is not the camera's.
    where : str
        The image's path, or why there is none.
    """
    from PIL import Image

    src = twin.info.get("source", {}) or {}
    path = src.get("image")
    if path is None and "dataset" in src and "index" in src:
        try:
            from meshtwin.data import read_dataset

            ds = read_dataset(src["dataset"])
            rows = np.nonzero(np.asarray(ds.index) == int(src["index"]))[0]
            if rows.size:
                path = str(ds[int(rows[0])].image_path)
        except (OSError, ValueError, KeyError) as err:
            return None, f"dataset {src['dataset']} unreadable: {err}"
    if path is None:
        return None, "the twin records no image"
    if not Path(path).is_file():
        return None, f"{path} is missing"
    with Image.open(path) as im:
        rgb = np.asarray(im.convert("RGB"))
    k = twin.camera.intrinsics
    if rgb.shape[:2] != (k.height_px, k.width_px):
        return None, f"{path} is {rgb.shape[1]}x{rgb.shape[0]} px, not the camera's size"
    return rgb, str(path)


def write_paths_csv(paths, path: str | os.PathLike[str]) -> Path:
    """Write ``paths.csv`` (columns :data:`CSV_COLUMNS`, see the module docstring)."""
    p = Path(path)
    with atomic_write(p) as f:
        w = csv.writer(f)
        w.writerow(CSV_COLUMNS)
        for d in paths:
            w.writerow(
                [
                    d.rank,
                    d.index,
                    d.kind,
                    " > ".join(d.objects),
                    f"{d.power_db:.3f}",
                    f"{d.delay_ns:.3f}",
                    f"{d.azimuth_deg:.3f}",
                    len(d.vertices_m),
                    json.dumps(np.round(d.vertices_m, 3).tolist()),
                ]
            )
    return p


def _result_note(sim_dir, result, paths) -> tuple[str, list[str]]:
    notes = []
    if result is None:
        return "no simulation given (--sim): the twin alone", notes
    if result.path_vertices_m is None:
        notes.append(
            "this result has no path vertices (written before they were recorded): "
            "bounces are listed but not drawn; rerun meshtwin simulate"
        )
    line = f"{result.mode} mode ({sim_dir}): {len(paths)} strongest of {result.num_paths} paths."
    return line, notes


def write_views(
    twin_dir: str | os.PathLike[str],
    out_dir: str | os.PathLike[str],
    sim_dir: str | os.PathLike[str] | None = None,
    num_paths: int = 5,
    image_path: str | os.PathLike[str] | None = None,
    margin_m: float = 5.0,
) -> ViewReport:
    """Draw a saved twin (and the strongest paths of a simulation of it) into ``out_dir``.

    Parameters
    ----------
    twin_dir : str or PathLike
        Folder written by ``meshtwin build``.
    out_dir : str or PathLike
        Created if missing; the four files are replaced.
    sim_dir : str or PathLike, optional
        Folder written by ``meshtwin simulate`` for this twin; without it no paths are drawn.
    num_paths : int
        Strongest paths drawn (default 5).
    image_path : str or PathLike, optional
        Camera image to draw on, instead of the one the twin records.
    margin_m : float
        Margin of the views around what they must show [m].

    Returns
    -------
    ViewReport

    Raises
    ------
    FileNotFoundError, ValueError
        Not a saved twin or not a simulation folder; a bad ``image_path``.
    """
    from meshtwin.simulate_run import read_simulation
    from meshtwin.twin import DigitalTwin

    if int(num_paths) < 0:
        raise ValueError(f"num_paths must be >= 0, got {num_paths}")
    if not (np.isfinite(margin_m) and margin_m >= 0):
        raise ValueError(f"margin_m: expected a finite margin >= 0 [m], got {margin_m}")
    twin = DigitalTwin.load(twin_dir)
    result = None if sim_dir is None else read_simulation(sim_dir)
    if sim_dir is not None:
        check_simulation_of(twin_dir, sim_dir)
    if image_path is not None:
        from PIL import Image

        if not Path(image_path).is_file():
            raise FileNotFoundError(f"image {str(image_path)!r} does not exist")
        with Image.open(image_path) as im:
            image, where = np.asarray(im.convert("RGB")), str(image_path)
        k = twin.camera.intrinsics
        if image.shape[:2] != (k.height_px, k.width_px):
            raise ValueError(f"image {str(image_path)!r} is not the camera's size")
    else:
        image, where = find_camera_image(twin)
    return draw_views(twin, result, out_dir, image, where, int(num_paths), margin_m, sim_dir)


def check_simulation_of(twin_dir, sim_dir) -> None:
    """Refuse a simulation of another twin: its ``result.json`` records the SHA-256 of the
    ``twin.json`` it simulated (``twin_sha256``), which must be this twin's.

    Raises
    ------
    ValueError
        The fingerprints differ, or the simulation records none (written before fingerprints,
        or by hand): simulate the twin again.
    """
    import json

    from meshtwin.simulate_run import twin_fingerprint

    recorded = json.loads((Path(sim_dir) / "result.json").read_text(encoding="utf-8")).get(
        "twin_sha256"
    )
    if recorded is None:
        raise ValueError(
            f"{sim_dir}: the simulation does not record which twin it simulated (no twin_sha256 "
            f"in result.json); simulate this twin again with `meshtwin simulate {twin_dir}`"
        )
    if recorded != twin_fingerprint(twin_dir):
        raise ValueError(
            f"{sim_dir}: is a simulation of another twin (or of this twin before it was rebuilt), "
            f"not of {twin_dir}; simulate it with `meshtwin simulate {twin_dir}`"
        )


def draw_views(
    twin,
    result,
    out_dir: str | os.PathLike[str],
    image: NDArray | None,
    where: str,
    num_paths: int = 5,
    margin_m: float = 5.0,
    sim_dir=None,
) -> ViewReport:
    """The figures of :func:`write_views` from objects in memory (e.g. the benchmark's
    explained sample).

    Parameters
    ----------
    twin : DigitalTwin
    result : SimulationResult or None
        A simulation of the twin; None draws no paths.
    out_dir : str or PathLike
    image : ndarray, shape (H, W, 3), uint8, or None
        The camera image; None draws a grey canvas.
    where : str
        Where the image came from (shown in the figure).
    num_paths : int
    margin_m : float
    sim_dir : str or PathLike, optional
        The simulation's folder, named in the notes.
    """
    from meshtwin._plot import save_figure
    from meshtwin.view import figures, layout

    paths = layout.select_paths(twin, result, int(num_paths))
    top, side = layout.plan_extents(twin, paths, margin_m)
    line, notes = _result_note(sim_dir, result, paths)
    if image is None:
        notes.append(f"no camera image: {where}")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files = (
        save_figure(figures.draw_camera(twin, image, paths, where), out / "camera.png"),
        save_figure(figures.draw_top(twin, paths, top, line), out / "top.png"),
        save_figure(figures.draw_side(twin, paths, side), out / "side.png"),
        write_paths_csv(paths, out / "paths.csv"),
    )
    shown = where if image is not None else f"none: {where}"
    return ViewReport(files, len(paths), shown, top, side, tuple(notes))

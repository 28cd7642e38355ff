"""Simulate a saved twin at its UE position and write the result; plot angular profiles.

What ``meshtwin simulate`` runs, with typed arguments: :func:`simulate_saved_twin` computes,
:func:`write_simulation` writes ``result.json``, ``result.npz`` and ``profile.png``, and
:func:`read_simulation` reads a result folder back. Path interaction points are in
``result.json`` (each path's ``vertices_m``, a list of [x, y, z] ENU [m] from the UE to the BS)
and in ``result.npz`` (``path_vertices_m`` (sum k_i, 3) stacked, ``path_num_vertices`` (paths,)).
"""

from __future__ import annotations

import dataclasses
import json
import os
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from meshtwin._io import atomic_write, read_json, read_npz, staged_folder

if TYPE_CHECKING:
    from meshtwin.beams.codebook import Codebook
    from meshtwin.propagation.base import SimulationResult
    from meshtwin.twin import DigitalTwin

__all__ = [
    "SimulationRun",
    "make_simulator",
    "plot_profile",
    "read_simulation",
    "simulate_saved_twin",
    "write_simulation",
]


def plot_profile(path: str | os.PathLike[str], curves: Mapping[str, ArrayLike], title: str) -> None:
    """Write a PNG of one or more angular profiles, each scaled to unit peak.

    Parameters
    ----------
    path : str or PathLike
        PNG file to write.
    curves : mapping of str to array_like, shape (180,)
        Label -> profile on the angular grid (-90..89 deg), linear.
    title : str
    """
    from meshtwin._plot import pyplot, save_figure
    from meshtwin.beams import angle_grid_deg, unit_peak

    fig, ax = pyplot().subplots(figsize=(7, 3.2), dpi=120)
    for label, prof in curves.items():
        ax.plot(angle_grid_deg(), unit_peak(prof, axis=None), label=label)
    ax.set_xlabel("azimuth from boresight [deg] (+ = left)")
    ax.set_ylabel("profile / peak")
    ax.set_xlim(-90, 89)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    save_figure(fig, path)


def make_simulator(
    mode: str,
    twin: DigitalTwin,
    l2: Codebook,
    l1: Codebook,
    max_depth: int = 2,
    combining: str = "coherent",
) -> Callable[[], SimulationResult]:
    """A function that simulates the twin at its UE position.

    Parameters
    ----------
    mode : {"point", "mesh"}
        ``"point"``: the paper's point reflectors (Alg. 1); ``"mesh"``: Sionna RT on the twin's
        meshes (the scene is loaded here, once).
    twin : DigitalTwin
    l2, l1 : Codebook
        The L2 and L1 codebooks whose beam powers are predicted.
    max_depth : int
        Interactions per path in mesh mode.
    combining : {"coherent", "incoherent"}
        How mesh mode adds the paths up in a beam
        (:attr:`meshtwin.propagation.sionna_mesh.MeshSimConfig.combining`).

    Returns
    -------
    callable
        ``() -> SimulationResult``. In mesh mode it raises
        :class:`~meshtwin.propagation.sionna_mesh.UEInsideMeshError` when the UE is inside a mesh.
    """
    if mode == "point":
        from meshtwin.propagation.point_reflector import simulate_point

        return lambda: simulate_point(twin, l2.patterns, l1.patterns)
    from meshtwin.propagation.sionna_mesh import MeshSimConfig, MeshSimulator

    sim = MeshSimulator(twin, l2, l1, MeshSimConfig.of(max_depth=max_depth, combining=combining))
    return sim.simulate


@dataclasses.dataclass(frozen=True)
class SimulationRun:
    """One simulation of a saved twin.

    Attributes
    ----------
    twin_dir : str
        The twin's folder, as given.
    mode : {"point", "mesh"}
    result : SimulationResult
    seconds : float
        Wall time of the simulation alone [s].
    flags : tuple of str
        ``"no_paths"`` (nothing reaches the BS), ``"twin_without_objects"``.
    """

    twin_dir: str
    mode: str
    result: SimulationResult
    seconds: float
    flags: tuple[str, ...]

    def to_dict(self) -> dict:
        """The content of ``result.json``: the result's dict with ``seconds``, ``flags`` and
        ``twin_sha256``, the fingerprint of the simulated twin's ``twin.json``
        (:func:`twin_fingerprint`), so that a view can tell a simulation of another twin."""
        d = self.result.to_dict()
        d["seconds"] = self.seconds
        d["flags"] = list(self.flags)
        d["twin_sha256"] = twin_fingerprint(self.twin_dir)
        return d


def twin_fingerprint(twin_dir: str | os.PathLike[str]) -> str | None:
    """SHA-256 (hex) of a saved twin's ``twin.json`` bytes; None where it cannot be read."""
    import hashlib

    try:
        return hashlib.sha256((Path(twin_dir) / "twin.json").read_bytes()).hexdigest()
    except OSError:
        return None


def _check_ue(twin, twin_dir) -> None:
    """Refuse a twin whose UE position is not finite or more than 2 km from the BS."""
    from meshtwin.workflows import MAX_UE_DISTANCE_M, BuildError

    where = f"{Path(twin_dir) / 'twin.json'}: ue.position_m"
    ue = np.asarray(twin.ue_position_m, dtype=np.float64)
    if ue.shape != (3,) or not np.all(np.isfinite(ue)):
        raise BuildError(f"{where}: {ue.tolist()} is not a finite position")
    distance = float(np.hypot(*twin.ue_position_bs()[:2]))
    if not distance <= MAX_UE_DISTANCE_M:
        raise BuildError(
            f"{where}: the UE is {distance:.0f} m from the BS; at most "
            f"{MAX_UE_DISTANCE_M:.0f} m is accepted"
        )


def simulate_saved_twin(
    twin_dir: str | os.PathLike[str],
    *,
    mode: str = "point",
    max_depth: int = 2,
    site_file: str | None = None,
    combining: str = "incoherent",
) -> SimulationRun:
    """Load a twin written by ``meshtwin build`` and simulate it at its UE position.

    Parameters
    ----------
    twin_dir : str or PathLike
        Folder written by :meth:`DigitalTwin.save`.
    mode : {"point", "mesh"}
        See :func:`make_simulator`.
    max_depth : int
        Interactions per path in mesh mode.
    site_file : str, optional
        Site file with the codebooks; default the site the twin recorded.
    combining : {"incoherent", "coherent"}
        How mesh mode adds the paths up in a beam: ``"incoherent"`` (default for a
        reconstructed twin, the expected power over the paths' unknown relative phases) or
        ``"coherent"``.

    Returns
    -------
    SimulationRun

    Raises
    ------
    meshtwin.workflows.BuildError
        The twin records no site and no ``site_file`` is given.
    FileNotFoundError, ValueError
        Not a saved twin, or a bad site file.
    meshtwin.propagation.sionna_mesh.UEInsideMeshError
        Mesh mode with the UE inside a mesh.
    """
    from meshtwin.twin import DigitalTwin
    from meshtwin.workflows import codebooks_of_twin

    twin = DigitalTwin.load(twin_dir)
    _check_ue(twin, twin_dir)
    l2, l1 = codebooks_of_twin(twin, site_file)
    t0 = time.perf_counter()
    result = make_simulator(mode, twin, l2, l1, max_depth, combining)()
    elapsed = time.perf_counter() - t0
    flags = [] if result.num_paths else ["no_paths"]
    if not twin.objects:
        flags.append("twin_without_objects")
    return SimulationRun(str(twin_dir), mode, result, elapsed, tuple(flags))


def write_simulation(run: SimulationRun, out_dir: str | os.PathLike[str]) -> dict:
    """Write ``result.json``, ``result.npz`` and ``profile.png`` of a simulation into a folder.

    Parameters
    ----------
    run : SimulationRun
    out_dir : str or PathLike
        Created if missing; the three files are replaced.

    Returns
    -------
    dict
        The content of ``result.json`` (:meth:`SimulationRun.to_dict`).
    """
    result = run.result
    d = run.to_dict()
    # written into a folder beside --out and swapped in: a failure (a full disk) leaves nothing
    with staged_folder(out_dir) as out:
        with atomic_write(out / "result.json") as f:
            json.dump(d, f, indent=1)
        with atomic_write(out / "result.npz", "wb") as f:
            np.savez(
                f,
                profile=result.profile,
                l2_powers=result.l2_powers,
                l1_powers=result.l1_powers,
                path_azimuth_deg=result.path_azimuth_deg,
                path_power=result.path_power,
                path_delay_s=result.path_delay_s,
                **_vertex_arrays(result),
            )
        plot_profile(
            out / "profile.png",
            {f"{run.mode} mode": result.profile},
            f"{run.twin_dir}: best L2 beam {d['best_l2_beam']}, L1 beam {d['best_l1_beam']}",
        )
    return d


def _vertex_arrays(result: SimulationResult) -> dict:
    """``path_vertices_m`` (all paths' vertices stacked, (sum k_i, 3) [m]) and
    ``path_num_vertices`` ((num_paths,) int: k_i), or nothing without vertices."""
    if result.path_vertices_m is None:
        return {}
    verts = [np.asarray(v, dtype=np.float64).reshape(-1, 3) for v in result.path_vertices_m]
    return {
        "path_vertices_m": np.concatenate(verts) if verts else np.zeros((0, 3)),
        "path_num_vertices": np.array([len(v) for v in verts], dtype=np.int64),
    }


def read_simulation(sim_dir: str | os.PathLike[str]) -> SimulationResult:
    """Read the result that :func:`write_simulation` wrote into a folder.

    Parameters
    ----------
    sim_dir : str or PathLike
        Folder with ``result.json`` (and ``result.npz``, whose path vertices are used when
        ``result.json`` lacks them).

    Returns
    -------
    SimulationResult
        ``path_vertices_m`` is None for results written before vertices were recorded.

    Raises
    ------
    FileNotFoundError
        No ``result.json`` in the folder.
    ValueError
        ``result.json`` is not a simulation result.
    """
    from meshtwin.propagation.base import SimulationResult

    root = Path(sim_dir)
    path = root / "result.json"
    if not path.exists():
        raise FileNotFoundError(f"{root}: not a simulation folder (no result.json)")
    d = read_json(path, "simulation result")
    try:
        result = SimulationResult.from_dict(d)
    except (KeyError, TypeError, AttributeError, IndexError) as err:
        raise ValueError(f"{path}: not a meshtwin simulation result ({err})") from None
    npz = root / "result.npz"
    if result.path_vertices_m is None and npz.is_file():
        z = read_npz(npz, "simulation arrays file")
        counts = z.get("path_num_vertices")
        if counts is not None and counts.size == result.num_paths and "path_vertices_m" in z:
            parts = np.split(z["path_vertices_m"], np.cumsum(counts)[:-1])
            parts = parts if result.num_paths else []
            result = dataclasses.replace(result, path_vertices_m=tuple(parts))
    return result

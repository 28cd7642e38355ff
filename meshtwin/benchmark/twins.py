"""The benchmark's twin stage: a twin of every test and calibration sample, simulated once in
point mode (the paper's reflectors) and once in mesh mode (Sionna RT), shared by all the twin
methods.

Fallback (documented and counted in ``results.json["fallbacks"]``): where the mesh mode cannot run
(the UE antenna lies inside a mesh) or finds no path, the mesh rows use the point-mode profile.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from meshtwin.benchmark.protocol import BenchmarkConfig, BenchmarkData

__all__ = [
    "TwinPredictions",
    "TwinTaskResult",
    "TwinTaskSettings",
    "mesh_ranks",
    "mesh_sim_config",
    "meshing_config",
    "simulate_twins",
    "twin_seeds",
    "twin_task",
]


@dataclasses.dataclass(frozen=True, eq=False)
class TwinPredictions:
    """What the twin stage predicts for each sample.

    Attributes
    ----------
    twins : dict of SampleKey -> DigitalTwin
    point_profiles : dict of SampleKey -> ndarray, shape (180,)
        Point-mode angular profiles (linear power).
    mesh_profiles : dict of SampleKey -> ndarray, shape (180,)
        Mesh-mode profiles (point-mode profile where the mesh mode fell back).
    mesh_l2_rank, mesh_l1_rank : dict of SampleKey -> ndarray of int, shape (64,), (6,)
        Beams ranked by the mesh mode's beam powers (``BenchmarkConfig.mesh_combining``), best
        first.
    frame_l2_rank, frame_l1_rank : dict of SampleKey -> ndarray of int, shape (64,), (6,)
        The same ranks of the per-frame, visible-surface twin (the ``dt_mesh_frame`` ablation);
        empty when it was not run.
    alternatives : dict of str -> (dict, dict)
        Per :data:`ALTERNATIVE_RANKINGS` kind, the (L2, L1) ranks by SampleKey (ndarray of int,
        shape (64,), (6,)) of the mesh rows' twin's same paths, recombined
        (:func:`alternative_ranks`): ``"coherent"`` (the ``dt_mesh_coherent`` ablation) and
        ``"hedged"`` (``dt_mesh_hedged``); empty without the mesh mode.
    fallbacks : dict of str -> int
        ``ue_inside_mesh`` and ``no_paths`` counts.
    seconds : dict of str -> float
        Total seconds spent building twins (``twin``) and in each simulator (``point``,
        ``mesh``).
    """

    twins: dict
    point_profiles: dict
    mesh_profiles: dict
    mesh_l2_rank: dict
    mesh_l1_rank: dict
    fallbacks: dict
    seconds: dict
    frame_l2_rank: dict = dataclasses.field(default_factory=dict)
    frame_l1_rank: dict = dataclasses.field(default_factory=dict)
    alternatives: dict = dataclasses.field(default_factory=dict)

    def seconds_per_twin(self, mode: str) -> float | None:
        """Twin building plus ``mode``'s simulation [s] per twin (None if ``mode`` never ran);
        ``mode`` is ``"point"``, ``"mesh"`` or ``"mesh_frame"``."""
        if self.seconds.get(mode, 0.0) <= 0:
            return None
        return (self.seconds["twin"] + self.seconds[mode]) / max(len(self.twins), 1)


def twin_seeds(cfg: BenchmarkConfig) -> tuple[int, ...]:
    """The perception seeds a run builds twins for: each of its seeds ``0 .. seeds - 1`` with
    the noisy backend, so that every twin row's spread over the seeds covers the perception's
    noise; seed 0 alone with the oracle, whose twins no seed changes."""
    return tuple(range(max(int(cfg.seeds), 1))) if cfg.perception == "noisy" else (0,)


def mesh_sim_config(cfg: BenchmarkConfig):
    """A run's mesh-mode settings (:class:`~meshtwin.propagation.sionna_mesh.MeshSimConfig`)."""
    from meshtwin.constants import MEASUREMENT_BANDWIDTH_HZ
    from meshtwin.propagation.sionna_mesh import MeshSimConfig

    return MeshSimConfig.of(
        max_depth=cfg.mesh_max_depth,
        samples_per_src=cfg.mesh_samples_per_src,
        subcarriers=cfg.mesh_subcarriers,
        bandwidth_hz=MEASUREMENT_BANDWIDTH_HZ,
        combining=cfg.mesh_combining,
    )


def _ranks_of_profile(profile: NDArray, l2, l1) -> tuple[NDArray, NDArray]:
    from meshtwin.tasks import rank_from_profiles

    return (
        rank_from_profiles(profile[None], l2.patterns)[0],
        rank_from_profiles(profile[None], l1.patterns)[0],
    )


#: The alternative rankings :func:`mesh_ranks` can add from the same traced paths.
ALTERNATIVE_RANKINGS = ("coherent", "hedged")


def alternative_ranks(kind: str, l2, l1, sim_cfg, res) -> tuple[NDArray, NDArray]:
    """(L2, L1) ranks of a mesh-mode result's paths: ``"coherent"``, added coherently;
    ``"hedged"``, for the expected DBA (L2) and by the chance of being best (L1) over random path
    phases (:mod:`meshtwin.beams.decision`)."""
    from meshtwin.beams.decision import (
        best_probability_ranking,
        expected_dba_ranking,
        path_beam_responses,
        random_phase_powers,
    )
    from meshtwin.propagation.sionna_mesh import beam_powers_of_paths

    c = res.path_coefficients
    if kind == "coherent":
        cfg = dataclasses.replace(sim_cfg, combining="coherent")
        return tuple(
            np.argsort(-beam_powers_of_paths(cb, c, res.path_delay_s, cfg), kind="stable")
            for cb in (l2, l1)
        )
    if kind == "hedged":
        draws2 = random_phase_powers(path_beam_responses(l2.weights, c))
        draws1 = random_phase_powers(path_beam_responses(l1.weights, c))
        return expected_dba_ranking(draws2), best_probability_ranking(draws1)
    raise ValueError(f"alternative ranking {kind!r}: expected one of {ALTERNATIVE_RANKINGS}")


def mesh_ranks(twin, l2, l1, sim_cfg, point_profile, flags: dict, alternatives: dict | None = None):
    """(profile, L2 ranks, L1 ranks) of a twin in mesh mode, with the documented fallback to the
    point-mode profile where the mesh mode cannot run or finds no path (counted in ``flags``:
    ``ue_inside_mesh``, ``no_paths``). ``point_profile`` (180,), or None to simulate it only when
    the fallback needs it. Each key of a dict given as ``alternatives`` (of
    :data:`ALTERNATIVE_RANKINGS`) receives the (L2, L1) ranks of :func:`alternative_ranks` from
    the same paths (the fallback's ranks where it applies)."""
    from meshtwin.propagation.point_reflector import simulate_point
    from meshtwin.propagation.sionna_mesh import MeshSimulator, simulate_or_why

    res, why = simulate_or_why(MeshSimulator(twin, l2, l1, sim_cfg))
    if why is not None:
        flags[why] += 1
        if point_profile is None:
            point_profile = simulate_point(twin, l2.patterns, l1.patterns).profile
        ranks = _ranks_of_profile(point_profile, l2, l1)
        for kind in alternatives or {}:
            alternatives[kind] = ranks
        return (point_profile, *ranks)
    for kind in alternatives or {}:
        alternatives[kind] = alternative_ranks(kind, l2, l1, sim_cfg, res)
    return (
        res.profile,
        np.argsort(-res.l2_powers, kind="stable"),
        np.argsort(-res.l1_powers, kind="stable"),
    )


def meshing_config(cfg: BenchmarkConfig):
    """The meshing of the twins of the DT rows (completion steps of the run)."""
    from meshtwin.recipe import TwinRecipe

    return TwinRecipe.of_benchmark(cfg).meshing


@dataclasses.dataclass(frozen=True)
class TwinTaskSettings:
    """What every sample's twin task of a run shares (sent to each worker once).

    Attributes
    ----------
    recipe : meshtwin.recipe.TwinRecipe
        The mesh rows' twin (:meth:`TwinRecipe.of_benchmark`: perception, its run seed, meshing,
        recall, track fit); its :meth:`~TwinRecipe.per_frame` twin serves the point mode and,
        without completion, the mesh rows too.
    use_mesh, frame : bool
        Run the mesh mode; also simulate the per-frame twin in mesh mode (``dt_mesh_frame``).
    sim_cfg : MeshSimConfig or None
    """

    recipe: object
    use_mesh: bool
    frame: bool
    sim_cfg: object


@dataclasses.dataclass(frozen=True, eq=False)
class TwinTaskResult:
    """One sample's twins and their predictions (the fields of :class:`TwinPredictions`; ranks
    None where the mesh mode did not run, ``alternatives`` {kind: (L2, L1) ranks} empty then);
    ``flags`` and ``seconds`` are this sample's."""

    twin: object
    point_profile: NDArray
    mesh_profile: NDArray | None
    mesh_l2_rank: NDArray | None
    mesh_l1_rank: NDArray | None
    frame_l2_rank: NDArray | None
    frame_l1_rank: NDArray | None
    flags: dict
    seconds: dict
    alternatives: dict = dataclasses.field(default_factory=dict)


def twin_task(row: int, ds, settings: TwinTaskSettings) -> TwinTaskResult:
    """Build and simulate the twins of one dataset row: a pure function of its arguments, run
    on a cluster worker by :func:`simulate_twins` (or in this process). The beam powers are
    formed with the codebooks of the row's site (``ds.site``: a calibrated site's own beams)."""
    from meshtwin.propagation.point_reflector import simulate_point

    st = settings
    flags = {"ue_inside_mesh": 0, "no_paths": 0}
    seconds = {"twin": 0.0, "point": 0.0, "mesh": 0.0, "mesh_frame": 0.0}
    ta = time.perf_counter()
    row = int(row)
    recipe = st.recipe
    per = recipe.perceive(ds, row)
    frame_twin = recipe.per_frame().twin(ds, row, perceived=per)
    twin = frame_twin
    if recipe.completed and st.use_mesh:
        twin = recipe.twin(ds, row, perceived=per)
    tb = time.perf_counter()
    l2, l1 = ds.site.l2, ds.site.l1
    point = simulate_point(frame_twin, l2.patterns, l1.patterns).profile
    tc = time.perf_counter()
    seconds["twin"], seconds["point"] = tb - ta, tc - tb
    mesh = rank2 = rank1 = frame2 = frame1 = None
    alt = dict.fromkeys(ALTERNATIVE_RANKINGS) if st.use_mesh else {}
    if st.use_mesh:
        mesh, rank2, rank1 = mesh_ranks(twin, l2, l1, st.sim_cfg, point, flags, alt)
        td = time.perf_counter()
        seconds["mesh"] = td - tc
        if st.frame:
            if twin is frame_twin:
                frame2, frame1 = rank2, rank1
            else:
                _, frame2, frame1 = mesh_ranks(frame_twin, l2, l1, st.sim_cfg, point, flags)
            seconds["mesh_frame"] = time.perf_counter() - td
    return TwinTaskResult(twin, point, mesh, rank2, rank1, frame2, frame1, flags, seconds, alt)


def simulate_twins(
    data: BenchmarkData,
    cfg: BenchmarkConfig,
    use_mesh: bool,
    wrap: Callable = lambda it, **_: it,
    log: Callable[[str], None] = print,
    frame: bool = False,
    cluster=None,
    seed: int = 0,
) -> TwinPredictions:
    """Build and simulate the twin of every test and calibration sample, for one perception
    seed.

    Two twins per sample when the run completes its twins (``cfg.mesh_completion`` or
    ``cfg.mesh_ue_body``): the per-frame visible-surface twin, which the point mode (the
    paper's reflectors) and the ``dt_mesh_frame`` ablation use, and the completed twin of the
    mesh rows. Without completion both are the same twin. Each sample is one task
    (:func:`twin_task`); the results do not depend on where the tasks ran.

    Parameters
    ----------
    data : BenchmarkData
    cfg : BenchmarkConfig
        Perception backend, noise preset, meshing and mesh-mode settings.
    use_mesh : bool
        Also run the mesh mode.
    wrap : callable
        ``wrap(iterable, desc=..., total=...)`` progress wrapper, fed as tasks finish.
    log : callable
    frame : bool
        Also simulate the per-frame visible-surface twin in mesh mode (``dt_mesh_frame``).
    cluster : meshtwin.parallel.Cluster, optional
        Where the tasks run (default: this process).
    seed : int
        Run seed of the perception (:func:`twin_seeds`: one twin set per run seed with the
        noisy backend).
    """
    from meshtwin.parallel import run_tasks
    from meshtwin.recipe import TwinRecipe

    recipe = TwinRecipe.of_benchmark(cfg, seed)
    settings = TwinTaskSettings(
        recipe=recipe,
        use_mesh=use_mesh,
        frame=frame,
        sim_cfg=mesh_sim_config(cfg) if use_mesh else None,
    )
    twins, point, mesh, rank2, rank1 = {}, {}, {}, {}, {}
    frame2, frame1 = {}, {}
    alternatives = {kind: ({}, {}) for kind in ALTERNATIVE_RANKINGS} if use_mesh else {}
    flags = {"ue_inside_mesh": 0, "no_paths": 0}
    seconds = {"twin": 0.0, "point": 0.0, "mesh": 0.0, "mesh_frame": 0.0}
    for s in data.scenarios:
        rows = [int(r) for r in np.union1d(s.test, data.calibration.get(s.name, np.zeros(0, int)))]
        done = run_tasks(
            twin_task, rows, cluster, args=(s.ds, settings), key=f"twin-{s.name}-seed{seed}"
        )
        by_key = {}
        desc = f"twins {s.name}" + (f" seed {seed}" if seed else "")
        for pos, res in wrap(done, desc=desc, total=len(rows)):
            by_key[(s.name, rows[pos])] = res
        for key in sorted(by_key):  # dicts in sample order, wherever the tasks finished
            res = by_key[key]
            twins[key], point[key] = res.twin, res.point_profile
            for k in flags:
                flags[k] += res.flags[k]
            for k in seconds:
                seconds[k] += res.seconds[k]
            if use_mesh:
                mesh[key], rank2[key], rank1[key] = (
                    res.mesh_profile,
                    res.mesh_l2_rank,
                    res.mesh_l1_rank,
                )
                for kind, (by_l2, by_l1) in alternatives.items():
                    by_l2[key], by_l1[key] = res.alternatives[kind]
            if frame:
                frame2[key], frame1[key] = res.frame_l2_rank, res.frame_l1_rank
    log(
        f"twins: seed {seed}: {len(twins)} twins built and simulated"
        + (
            f" (completion {recipe.meshing.completion}, UE body {recipe.meshing.ue_body})"
            if recipe.completed
            else ""
        )
        + (f" (fallbacks: {flags})" if any(flags.values()) else "")
    )
    return TwinPredictions(
        twins, point, mesh, rank2, rank1, flags, seconds, frame2, frame1, alternatives
    )

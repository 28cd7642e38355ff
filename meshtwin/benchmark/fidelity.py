"""The fidelity ladder: how much of the gap between a twin's beam choice and the best possible
one comes from the solver, from perception and from the rest, on the same samples of one
synthetic dataset.

Each *row* ranks the 64 L2 beams of every chosen sample; every row is scored against the
dataset's measured (noisy) powers. The built-in rows, top (best information) to bottom:

==============  =================================================================================
``ceiling``     the noise-free true beam powers (``noiseless_powers_mw`` of the sidecar): what
                any ranking can reach against the measurement noise
``true_world``  the generator's TRUE scene (true meshes, materials, traffic) re-traced with the
                mesh twin's solver settings (max depth, rays per source, diffuse, diffraction,
                refraction): the cost of the solver settings alone, no reconstruction. Ray seeds
                are the generator's per-sample seeds and the measurement model (codebook, phase
                errors, subcarriers) is the scenario's, so with the generator's own settings this
                row reproduces ``ceiling`` (up to the ray tracer's run-to-run jitter). Needs the
                scenario file the data were generated from.
``true_world_incoherent``  the same true paths added incoherently (each path's own beam power
                summed): the ceiling of a twin that knows every path but not the paths'
                relative phases, which no reconstruction resolves (a wavelength is 5 mm)
``oracle``      the per-frame twin from oracle perception, simulated in mesh mode (Sionna RT),
                ranked by its beam powers with the paths added incoherently (the benchmark's
                ``mesh_combining``)
``oracle+STEPS``  the oracle twin with completion steps (``site``: on a site twin of the
                latest earlier frames; ``amodal``; ``ue_body``; ``ue_image``)
``noisy_mild``  the same from the ``noisy`` perception at the ``mild`` preset
``noisy_mild+all``  every per-frame completion step, with the static objects the frame's
                perception missed recalled from the latest earlier frames (the benchmark's
                ``dt_mesh`` twin) and the UE placed at a constant-velocity fit through the latest
                GPS fixes of its pass (:mod:`meshtwin.ue_track`);
                ``noisy_mild+all+no_recall`` the same without the recall,
                ``noisy_mild+all+no_track`` without the track fit (the sample's own fix);
                ``noisy_mild+site+all`` every step on a site twin of the latest earlier frames
                (the UE at its own fix: neither the recall nor the track fit)
``noisy_mild+all+coherent``  every completion step, the paths added coherently
``noisy_mild+all+hedged``  every completion step, the top 3 chosen for the expected DBA over
                random path phases (:mod:`meshtwin.beams.decision`)
``noisy_mild+all+exact_gps``  every completion step, built from the TRUE position of the
                UE's GPS antenna as an error-free GPS fix: a diagnosis row (what the GPS error
                and the UE identification it drives cost the twin), not a method
``noisy_mild+all+no_road_users``  the ``dt_mesh`` twin without the frame's other vehicles and
                persons: what the road users are worth to the twin (a diagnosis)
``gps_los``     GPS-LoS, a reference that needs no twin
``gps_los_track``  GPS-LoS at the ``dt_mesh`` twin's GPS track fit (the same fixes, no image):
                what the track fit alone gives the GPS-LoS reference
``gps_los_exact``  GPS-LoS from the true UE position: what steering at the line of sight alone
                reaches (a diagnosis row)
``noisy_mild+all+los_only``  the ``dt_mesh`` twin's UE position (its direction from the image)
                steered at as a line of sight, its paths ignored: the twin's localisation
                without its multipath model
==============  =================================================================================

On a dataset generated with deployment errors, :mod:`meshtwin.benchmark.fidelity_errors` adds a
row per error source (``noisy_mild+all+true_heading`` ... ``+true_codebook``, ``+true_site``,
``+true_site+exact_gps`` and ``gps_los_track+true_site``): the ``dt_mesh`` twin or GPS-LoS told
the true value of that source, so that each source's cost is visible.

Mesh-mode fallback (as :mod:`meshtwin.benchmark.twins`): where the mesh mode cannot run (the UE
antenna lies inside a mesh) or finds no path, the row ranks the beams by Eq. 2 of the twin's
point-mode profile; the counts are in ``diagnostics[row]["fallbacks"]``.

Conditions (``dba_by_condition``), all from the ground truth so that every row is split alike:

* ``los`` / ``blocked``: the sidecar's ``los_blocked`` (no line-of-sight path reaches the BS);
* ``in_view`` / ``out_of_view``: the UE's TRUE azimuth (sidecar ``ue_position_m`` in the BS frame)
  within the camera's half horizontal field of view ``site.hfov_deg / 2`` (a geometric rule, not
  the twin's ``ue_seen``, which depends on the perception; the oracle twin's ``ue_seen`` is
  recorded per sample as ``oracle_ue_seen``);
* ``beyond_coverage``: the true azimuth outside the regular L2 beams' steering span
  ``site.l2_span_deg``.

A condition without any sample scores ``None``. Adding a row is one :func:`register_row`::

    @register_row("oracle+site", after="oracle")
    def _oracle_site(ctx: FidelityContext, rows: NDArray) -> NDArray:
        ...  # (len(rows), 64) beams, best first
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from meshtwin.benchmark.fidelity_inputs import (
    CONDITIONS,
    FidelityError,
    FidelitySettings,
    benchmark_test_rows,
    choose_rows,
    open_synthetic_dataset,
    sample_conditions,
    scenario_for_dataset,
)
from meshtwin.benchmark.fidelity_report import (
    fidelity_markdown,
    sample_records,
    settings_record,
    write_fidelity,
)
from meshtwin.benchmark.fidelity_truth import (
    POSITION_TOLERANCE_M,
    true_world_powers,
    true_world_scenario,
)
from meshtwin.benchmark.fidelity_twins import exact_fix_latlon_deg, mesh_twin_rankings

__all__ = [
    "CONDITIONS",
    "POSITION_TOLERANCE_M",
    "FidelityContext",
    "FidelityError",
    "FidelitySettings",
    "LadderRow",
    "RowSkipped",
    "benchmark_test_rows",
    "choose_rows",
    "completion_row",
    "dt_mesh_row",
    "fidelity_markdown",
    "get_row",
    "ladder_context",
    "open_synthetic_dataset",
    "register_row",
    "row_names",
    "run_ladder",
    "sample_conditions",
    "scenario_for_dataset",
    "score_ranking",
    "steer_at_fixes",
    "track_fixes",
    "true_world_powers",
    "true_world_scenario",
    "write_fidelity",
]


@dataclasses.dataclass(eq=False)
class FidelityContext:
    """What a row's function may use.

    Attributes
    ----------
    ds : meshtwin.data.Dataset
        The synthetic dataset (with its site).
    scenario : Scenario or None
        The scenario it was generated from, sized like the dataset (None without a scenario file).
    settings : FidelitySettings
    rows : ndarray of int, shape (N,)
        The chosen dataset rows (0-based, sorted; :func:`choose_rows`).
    sidecars : dict of int -> dict
        ``sample.json`` of every chosen dataset row.
    log : callable
        Receives progress lines.
    diagnostics : dict of str -> dict
        Per row: ``fallbacks`` counts and ``seconds``; rows add their own keys with :meth:`count`.
    notes : dict of int -> dict
        Extra per-sample fields (dataset row -> {key: value}) copied into ``samples``.
    cache : dict
        What rows share (e.g. ``"true_world"``: the re-traced samples by dataset row).
    current : str
        Name of the row being evaluated.
    """

    ds: object
    scenario: object
    settings: FidelitySettings
    rows: NDArray
    sidecars: dict
    log: Callable[[str], None] = print
    diagnostics: dict = dataclasses.field(default_factory=dict)
    notes: dict = dataclasses.field(default_factory=dict)
    cache: dict = dataclasses.field(default_factory=dict)
    current: str = ""

    def count(self, key: str) -> None:
        """Add one to the current row's ``fallbacks[key]``."""
        fb = self.diagnostics.setdefault(self.current, {}).setdefault("fallbacks", {})
        fb[key] = fb.get(key, 0) + 1

    def mesh_sim_config(self, combining: str | None = None):
        """The mesh-mode solver settings (the benchmark's :func:`~meshtwin.benchmark.twins.
        mesh_sim_config` with this run's depth and rays; ``combining`` replaces the benchmark's
        default ``mesh_combining``)."""
        from meshtwin.benchmark.protocol import BenchmarkConfig
        from meshtwin.benchmark.twins import mesh_sim_config

        s = self.settings
        extra = {} if s.subcarriers is None else {"mesh_subcarriers": int(s.subcarriers)}
        if combining is not None:
            extra["mesh_combining"] = combining
        cfg = BenchmarkConfig(
            scenarios=(),
            mesh_max_depth=s.max_depth,
            mesh_samples_per_src=s.samples_per_src,
            **extra,
        )
        return mesh_sim_config(cfg)


class RowSkipped(Exception):
    """Raised by a row's function when the dataset lacks what the row needs (the message says
    what); the row is skipped and the reason recorded in ``settings["skipped"]``."""


#: A row: ``fn(ctx, rows) -> ndarray of int, shape (len(rows), 64)``, beams best first.
RowFunction = Callable[[FidelityContext, NDArray], NDArray]


@dataclasses.dataclass(frozen=True)
class LadderRow:
    """A registered ladder row.

    Attributes
    ----------
    name : str
        Its key in ``fidelity.json``.
    fn : callable
        ``fn(ctx, rows) -> rankings`` (see :data:`RowFunction`).
    needs_scenario : bool
        Needs the scenario file (skipped, and recorded as skipped, without one).
    """

    name: str
    fn: RowFunction
    needs_scenario: bool = False


_LADDER: list[LadderRow] = []


def register_row(
    name: str, *, needs_scenario: bool = False, after: str | None = None
) -> Callable[[RowFunction], RowFunction]:
    """Register ``fn(ctx, rows) -> rankings`` as ladder row ``name`` (a decorator).

    Parameters
    ----------
    name : str
    needs_scenario : bool
        The row re-runs the generator (needs the scenario file).
    after : str, optional
        Insert the row right after this registered row (default: at the end of the ladder).
    """

    def deco(fn: RowFunction) -> RowFunction:
        if any(r.name == name for r in _LADDER):
            raise ValueError(f"ladder row {name!r} is registered twice")
        pos = len(_LADDER)
        if after is not None:
            pos = [r.name for r in _LADDER].index(get_row(after).name) + 1
        _LADDER.insert(pos, LadderRow(name, fn, needs_scenario))
        return fn

    return deco


def row_names() -> tuple[str, ...]:
    """Every registered row, in ladder order."""
    return tuple(r.name for r in _LADDER)


def get_row(name: str) -> LadderRow:
    """The registered row ``name`` (:class:`FidelityError` naming the known ones otherwise)."""
    for r in _LADDER:
        if r.name == name:
            return r
    raise FidelityError(f"unknown ladder row {name!r}; known: {', '.join(row_names())}")


# --- scores ------------------------------------------------------------------------------------


def _finite(x: float) -> float | None:
    return float(x) if x is not None and math.isfinite(x) else None


def score_ranking(powers: NDArray, ranking: NDArray, conditions: dict[str, NDArray]) -> dict:
    """The cells of one row.

    Parameters
    ----------
    powers : ndarray, shape (n, 64)
        Measured linear L2 powers [mW] (NaN = missing; such samples are left out).
    ranking : ndarray of int, shape (n, 64)
        Beams best first.
    conditions : dict of str -> ndarray of bool, shape (n,)
        From :func:`sample_conditions`.

    Returns
    -------
    dict
        ``n``, ``dba`` (top-3, :func:`meshtwin.metrics.dba_score`), ``top1``, ``p50_top1_db``,
        ``p95_top1_db`` [dB] (:func:`meshtwin.metrics.power_loss_table`; non-finite -> None)
        and ``dba_by_condition`` ({condition: DBA or None without samples}).
    """
    from meshtwin.metrics import best_beam, dba_score, power_loss_table, top_k_accuracy

    rank = np.asarray(ranking, dtype=np.int64)
    true = best_beam(powers)
    ok = true >= 0
    if not ok.any():
        raise FidelityError("no chosen sample has a measured power")
    loss = power_loss_table(powers[ok], rank[ok], ks=(1,))
    by = {}
    for c in CONDITIONS:
        sel = ok & conditions[c]
        by[c] = dba_score(rank[sel, :3], true[sel]) if sel.any() else None
    return {
        "n": int(ok.sum()),
        "dba": dba_score(rank[ok, :3], true[ok]),
        "top1": top_k_accuracy(rank[ok], true[ok], 1),
        "p50_top1_db": _finite(loss["p50"][0]),
        "p95_top1_db": _finite(loss["p95"][0]),
        "dba_by_condition": by,
    }


# --- the built-in rows -------------------------------------------------------------------------


@register_row("ceiling")
def _ceiling(ctx: FidelityContext, rows: NDArray) -> NDArray:
    from meshtwin.metrics import rank_beams

    return rank_beams([ctx.sidecars[int(r)]["noiseless_powers_mw"] for r in rows])


@register_row("true_world", needs_scenario=True)
def _true_world(ctx: FidelityContext, rows: NDArray) -> NDArray:
    from meshtwin.metrics import rank_beams

    return rank_beams(true_world_powers(ctx, rows))


@register_row("true_world_incoherent", needs_scenario=True)
def _true_world_incoherent(ctx: FidelityContext, rows: NDArray) -> NDArray:
    from meshtwin.metrics import rank_beams

    return rank_beams(true_world_powers(ctx, rows, combining="incoherent"))


def _meshing(**kw):
    from meshtwin.reconstruct.meshing import MeshingConfig

    return MeshingConfig(**kw)


#: Every completion step of a per-frame twin.
_ALL = {"completion": "amodal", "ue_body": True, "ue_from_image": True}

#: The completion steps of the ladder: (row suffix, site twin, MeshingConfig fields).
COMPLETION_STEPS = (
    ("", False, {}),
    ("+site", True, {}),
    ("+amodal", False, {"completion": "amodal"}),
    ("+amodal+ue_body", False, {"completion": "amodal", "ue_body": True}),
    ("+site+amodal+ue_body", True, {"completion": "amodal", "ue_body": True}),
    ("+ue_image", False, {"ue_from_image": True}),
    ("+amodal+ue_body+ue_image", False, _ALL),
    ("+site+amodal+ue_body+ue_image", True, _ALL),
)


def completion_row(
    perception: str,
    site: bool,
    fields: dict,
    combining: str | None = None,
    ranking: str | None = None,
    exact_gps: bool = False,
    recall: bool = False,
    track: bool | None = None,
    l2=None,
    road_users: bool = True,
):
    """``recall``: the benchmark's recall of missed static objects; ``track``: the benchmark's
    GPS track fit of the UE position (default: with the recall, both read earlier frames);
    ``l2``: the L2 codebook of the twin's beam powers (default: the site's); ``road_users``:
    False leaves the frame's other vehicles and persons out of the twin."""
    track = recall if track is None else track

    def row(ctx: FidelityContext, rows: NDArray) -> NDArray:
        from meshtwin.benchmark.protocol import BenchmarkConfig

        noise = ctx.settings.noise
        meshing = _meshing(**fields) if fields else None
        cfg = BenchmarkConfig(scenarios=())
        recall_frames = cfg.mesh_recall_frames if recall else 0
        return mesh_twin_rankings(
            ctx,
            rows,
            perception,
            noise,
            site=site,
            exact_gps=exact_gps,
            meshing=meshing,
            combining=combining,
            ranking=ranking,
            recall_frames=recall_frames,
            gps_track_fixes=cfg.mesh_gps_track_fixes if track else 1,
            l2=l2,
            road_users=road_users,
        )

    return row


for _suffix, _site, _fields in COMPLETION_STEPS:
    register_row(f"oracle{_suffix}")(completion_row("oracle", _site, _fields))
register_row("noisy_mild")(completion_row("noisy", False, {}))
register_row("noisy_mild+all+no_recall")(completion_row("noisy", False, _ALL, track=True))
register_row("noisy_mild+all+no_track")(
    completion_row("noisy", False, _ALL, recall=True, track=False)
)
register_row("noisy_mild+all")(completion_row("noisy", False, _ALL, recall=True))
register_row("noisy_mild+site+all")(completion_row("noisy", True, _ALL))
#: ``dt_mesh_row(**kw)``: the row function of the benchmark's ``dt_mesh`` twin (every completion
#: step, the recall and the track fit), with :func:`completion_row`'s other keywords.
dt_mesh_row = functools.partial(completion_row, "noisy", False, _ALL, recall=True)
register_row("noisy_mild+all+coherent")(dt_mesh_row("coherent"))
register_row("noisy_mild+all+hedged")(dt_mesh_row(ranking="hedged"))
register_row("noisy_mild+all+exact_gps")(dt_mesh_row(exact_gps=True))
register_row("noisy_mild+all+no_road_users")(dt_mesh_row(road_users=False))


def steer_at_fixes(ctx: FidelityContext, fixes_latlon_deg: NDArray, l2=None) -> NDArray:
    """GPS-LoS rankings for GPS fixes (latitude, longitude) [deg], shape (N, 2), with the site's
    L2 codebook or ``l2``."""
    from meshtwin.baselines.gps_los import gps_los_ranking, ue_azimuth_deg

    site = ctx.ds.site
    azimuth = ue_azimuth_deg(fixes_latlon_deg, site.bs_latlon_deg, site.bs)
    return gps_los_ranking(azimuth, site.l2 if l2 is None else l2)


@register_row("gps_los")
def _gps_los(ctx: FidelityContext, rows: NDArray) -> NDArray:
    fixes = [np.asarray(ctx.ds.ue_latlon_deg[r]).reshape(-1, 2)[-1] for r in rows]
    return steer_at_fixes(ctx, np.stack(fixes))


def track_fixes() -> int:
    """GPS fixes of the benchmark's track fit (``mesh_gps_track_fixes``)."""
    from meshtwin.benchmark.protocol import BenchmarkConfig

    return BenchmarkConfig(scenarios=()).mesh_gps_track_fixes


@register_row("gps_los_track")
def _gps_los_track(ctx: FidelityContext, rows: NDArray) -> NDArray:
    from meshtwin.ue_track import track_for_row

    n = track_fixes()
    return steer_at_fixes(ctx, np.stack([track_for_row(ctx.ds, int(r), n)[0] for r in rows]))


@register_row("gps_los_exact")
def _gps_los_exact(ctx: FidelityContext, rows: NDArray) -> NDArray:
    fixes = [exact_fix_latlon_deg(ctx, r, antenna="radio") for r in rows]
    return steer_at_fixes(ctx, np.stack(fixes))


@register_row("noisy_mild+all+los_only")
def _twin_los_only(ctx: FidelityContext, rows: NDArray) -> NDArray:
    from meshtwin.baselines.gps_los import gps_los_ranking
    from meshtwin.sample_twin import twin_for_sample

    meshing, seed, noise = _meshing(**_ALL), ctx.settings.seed, ctx.settings.noise
    fixes = track_fixes()
    azimuth = []
    for r in rows:
        twin = twin_for_sample(ctx.ds, int(r), "noisy", noise, seed, meshing, gps_track_fixes=fixes)
        azimuth.append(float(twin.bs.azimuth_deg(np.asarray(twin.ue_position_m)[None])[0]))
    return gps_los_ranking(np.array(azimuth), ctx.ds.site.l2)


# --- the run -----------------------------------------------------------------------------------


def ladder_context(
    data_dir: str | Path,
    settings: FidelitySettings,
    scenario_file: str | Path | None = None,
    log: Callable[[str], None] = print,
) -> FidelityContext:
    """Open the dataset (and the scenario file), choose the samples and read their sidecars.

    Parameters are those of :func:`run_ladder`.

    Raises
    ------
    FidelityError
        See :func:`open_synthetic_dataset`, :func:`scenario_for_dataset`, :func:`choose_rows`.
    """
    ds, summary = open_synthetic_dataset(data_dir)
    scenario = None if scenario_file is None else scenario_for_dataset(scenario_file, ds, summary)
    if settings.dataset_rows is None:
        rows = choose_rows(len(ds), settings.samples, settings.seed)
    else:
        rows = np.unique(np.asarray(settings.dataset_rows, dtype=np.int64))
        bad = rows[(rows < 0) | (rows >= len(ds))]
        if bad.size:
            raise FidelityError(
                f"dataset rows must lie in [0, {len(ds) - 1}], got {', '.join(map(str, bad))}"
            )
    sidecars = {
        int(r): json.loads((ds.sidecar_paths[r] / "sample.json").read_text(encoding="utf-8"))
        for r in rows
    }
    return FidelityContext(ds, scenario, settings, rows, sidecars, log)


def run_ladder(
    data_dir: str | Path,
    settings: FidelitySettings,
    scenario_file: str | Path | None = None,
    log: Callable[[str], None] = print,
) -> dict:
    """Evaluate the ladder's rows on the same N samples of one synthetic dataset.

    Parameters
    ----------
    data_dir : path-like
        Folder written by ``meshtwin synth``.
    settings : FidelitySettings
    scenario_file : path-like, optional
        The scenario file the data were generated from (for ``true_world``; rows that need it
        are skipped without it, recorded in ``settings["skipped"]``).
    log : callable

    Returns
    -------
    dict
        ``rows`` (one dict per row, see :func:`score_ranking`, plus ``name``), ``samples``
        (per sample: dataset ``row`` and ``index``, ``seq_index``, ``los_blocked``,
        ``ue_azimuth_deg`` [deg], ``in_view``, ``beyond_coverage``, ``measured_best_beam``,
        ``top3`` per row, ``<row>_ue_seen`` of the twin rows), ``settings``, ``diagnostics``
        ({row: {"seconds", "fallbacks"}}) and ``wall_s``.
    """
    t0 = time.perf_counter()
    names = settings.rows if settings.rows is not None else row_names()
    ladder = [get_row(n) for n in names]
    ctx = ladder_context(data_dir, settings, scenario_file, log)
    ds, scenario, sidecars, rows = ctx.ds, ctx.scenario, ctx.sidecars, ctx.rows
    conditions = sample_conditions(ds, sidecars, rows)
    powers = ds.powers[rows]
    scored, rankings, skipped = [], {}, {}
    for row in ladder:
        if row.needs_scenario and scenario is None:
            skipped[row.name] = "needs the scenario file (--scenario)"
            log(f"fidelity: {row.name}: skipped ({skipped[row.name]})")
            continue
        ctx.current = row.name
        diag = ctx.diagnostics.setdefault(row.name, {})
        diag.setdefault("fallbacks", {})
        ta = time.perf_counter()
        try:
            rank = np.asarray(row.fn(ctx, rows))
        except RowSkipped as why:
            skipped[row.name] = str(why)
            log(f"fidelity: {row.name}: skipped ({why})")
            continue
        diag["seconds"] = time.perf_counter() - ta
        if rank.shape != powers.shape:
            raise ValueError(f"ladder row {row.name!r}: rankings {rank.shape}, need {powers.shape}")
        rankings[row.name] = rank
        scored.append({"name": row.name, **score_ranking(powers, rank, conditions)})
        log(f"fidelity: {row.name}: DBA {scored[-1]['dba']:.3f} ({diag['seconds']:.1f} s)")
    return {
        "rows": scored,
        "samples": sample_records(ctx, rows, conditions, rankings),
        "settings": settings_record(ctx, scenario_file, [r["name"] for r in scored], skipped),
        "diagnostics": ctx.diagnostics,
        "wall_s": time.perf_counter() - t0,
    }

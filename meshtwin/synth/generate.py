"""Synthetic samples: ground-truth ray tracing, measurement model, camera render, writing.

:func:`simulate_sample` is a pure function of (scenario, sample index): it places the dynamic
objects of that instant, ray traces UE -> BS on the true geometry and materials with Sionna RT
(line of sight, specular reflection, diffuse scattering, diffraction), forms the per-element
channel at the BS's 16-element array and the 64 beam powers, adds the receiver's thermal noise and
hardware phase errors, and renders the camera frame. Each worker process keeps one ray-tracing
scene per scenario and only moves the dynamic objects between samples, which gives the same
result as building the scene afresh (checked in the tests) without re-compiling Dr.Jit kernels.

:func:`generate_scenario` runs it over all samples, one task each, on a Dask cluster
(:mod:`meshtwin.parallel`: a LocalCluster by default, an existing cluster, or this process) and
writes a DeepSense-layout folder with :class:`meshtwin.data.DeepSenseWriter`; it is resumable, and
the files are the same bit for bit however many workers ran it.
"""

from __future__ import annotations

import dataclasses
import io
import json
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from PIL import Image

from meshtwin import _rt
from meshtwin.camera import Camera
from meshtwin.classes import CLASS_IDS, CLASSES
from meshtwin.data.site import Site
from meshtwin.data.writer import DeepSenseWriter, SampleEncoder
from meshtwin.gps import enu_to_latlon
from meshtwin.parallel import Cluster, ClusterConfig
from meshtwin.synth import fingerprint
from meshtwin.synth.deployment import (
    DeploymentTruth,
    draw_truth,
    fix_position,
    installed_camera,
    installed_heading_deg,
    installed_weights,
    write_truth,
)
from meshtwin.synth.measurement import KT_MW_PER_HZ, measure_beam_powers, wideband_channel
from meshtwin.synth.render import RenderOutput, SurfaceTable, render_sample, surface_table
from meshtwin.synth.scenario import Scenario
from meshtwin.synth.site_file import site_for
from meshtwin.synth.traffic import (
    dynamic_pool,
    pass_plans,
    placed_objects,
    placements,
    ue_antennas,
)
from meshtwin.synth.world import StaticWorld, build_static_world, site_to_world

__all__ = [
    "KT_MW_PER_HZ",
    "SampleResult",
    "generate_scenario",
    "measure_beam_powers",
    "simulate_sample",
    "site_for",
    "wideband_channel",
]


@dataclasses.dataclass(frozen=True)
class SampleResult:
    """Everything one synthetic sample produces.

    Attributes
    ----------
    index : int
        Sample number in the scenario (0-based; the files use ``index + 1``).
    seq_index : int
        Pass number (1-based).
    time_s : float
        Time since the start of the pass [s].
    render : RenderOutput
        Camera frame and lossless ground-truth images.
    powers_mw : ndarray, shape (num_beams,)
        Measured beam powers [mW] (with noise and phase errors).
    noiseless_powers_mw : ndarray, shape (num_beams,)
        |w_k^H sqrt(P_tx) g h|^2 [mW] without thermal noise.
    ue_position_m : ndarray, shape (3,)
        True UE antenna position, ENU [m] (the ray tracing's transmitter).
    ue_latlon_deg : ndarray, shape (2,)
        Noisy (DGPS-like) UE GPS fix [deg]: the GPS antenna's position (:attr:`ue_gps_antenna_m`)
        plus the noise.
    paths : _rt.TracedPaths
        True propagation paths (object indices refer to :attr:`scene_objects`).
    objects : list of dict
        Object list of the sample (class, instance id, material, pose, is_ue, visible pixels).
    los_blocked : bool
        True when no line-of-sight path reaches the BS.
    timings_s : dict
        Seconds spent in ``ray_tracing`` and ``render``.
    ue_gps_antenna_m : ndarray, shape (3,)
        True position of the UE's GPS antenna (the centre of its car's roof), ENU [m].
    """

    index: int
    seq_index: int
    time_s: float
    render: RenderOutput
    powers_mw: NDArray
    noiseless_powers_mw: NDArray
    ue_position_m: NDArray
    ue_latlon_deg: NDArray
    paths: _rt.TracedPaths
    objects: list
    los_blocked: bool
    timings_s: dict
    ue_gps_antenna_m: NDArray | None = None


@dataclasses.dataclass
class _Context:
    """Per-process state of one scenario: the world, the pool, the passes and the RT scene."""

    scenario: Scenario
    site: Site
    world: StaticWorld
    pool: tuple
    plans: tuple
    rts: _rt.RTScene
    surfaces: SurfaceTable
    first_pool_instance: int
    phase_errors_rad: NDArray
    bbox_offsets_m: dict
    truth: DeploymentTruth
    camera: Camera
    heading_deg: float
    l2_weights: NDArray


_CONTEXTS: dict[str, _Context] = {}

#: A compass bearing b is the angle 90 - b counter-clockwise from east [deg].
RIGHT_ANGLE_DEG = 90.0


def _context_key(scenario: Scenario) -> str:
    return json.dumps(dataclasses.asdict(scenario), sort_keys=True, default=str)


def _context(scenario: Scenario) -> _Context:
    key = _context_key(scenario)
    if key in _CONTEXTS:
        return _CONTEXTS[key]
    site = site_for(scenario)
    world = build_static_world(scenario)
    pool = dynamic_pool(scenario)
    plans = pass_plans(scenario, world, pool)
    first = max(o.instance_id for o in world.objects) + 1
    parked = placed_objects(
        pool,
        tuple(_parked(p.name) for p in pool),
        world.street_heading_deg,
        first,
    )
    objects = list(world.objects) + parked
    rts = _rt.build_rt_scene(
        objects, site.carrier_frequency_hz, site.num_antennas, site.spacing_wavelengths
    )
    offsets = {}
    for p in pool:
        v = site_to_world(p.vertices_site_m, world.street_heading_deg)
        offsets[p.name] = (v.min(axis=0) + v.max(axis=0)) / 2
    rng = np.random.default_rng(np.random.SeedSequence([scenario.seed, 3]))
    phase = rng.normal(0.0, np.radians(scenario.radio.phase_error_deg), site.num_antennas)
    truth = draw_truth(scenario.errors, scenario.seed, site.l2.num_beams)
    weights = installed_weights(
        site.l2.weights, site.l2.steering_deg, truth, site.num_antennas, site.spacing_wavelengths
    )
    ctx = _Context(
        scenario,
        site,
        world,
        pool,
        plans,
        rts,
        surface_table(objects, scenario.seed),
        first,
        phase,
        offsets,
        truth,
        installed_camera(site, truth),
        installed_heading_deg(site.bs_heading_deg, truth),
        weights,
    )
    _CONTEXTS[key] = ctx
    return ctx


def _parked(name: str):
    from meshtwin.synth.traffic import PARK_POSITION_M, Placement

    return Placement(name, PARK_POSITION_M, True)


def _object_list(ctx: _Context, active, render: RenderOutput) -> list[dict]:
    """The sample's objects by instance: class, parts with their ENU bounds, base centre, yaw
    of the mesh frame (dynamic objects), and a vehicle's true ``size_m`` (length, width,
    height) [m]."""
    statics = list(ctx.world.objects)
    sizes = dict(ctx.world.vehicle_sizes_m)
    sizes.update({p.name: p.shape.size_m for p in ctx.pool if p.shape is not None})
    everything = statics + active
    counts = np.bincount(render.instance_id.ravel(), minlength=1)
    by_instance: dict[int, dict] = {}
    for o in everything:
        entry = by_instance.setdefault(
            o.instance_id,
            {
                "instance_id": int(o.instance_id),
                "class": o.class_name,
                "class_id": int(CLASS_IDS[o.class_name]),
                "parts": [],
                "is_ue": bool(o.is_ue),
                "dynamic": o not in statics,
                "pixels": int(counts[o.instance_id]) if o.instance_id < counts.size else 0,
            },
        )
        lo, hi = o.bounds_m
        entry["parts"].append(
            {"name": o.name, "material": o.material, "bounds_m": [lo.tolist(), hi.tolist()]}
        )
        if o.name in sizes:
            entry["size_m"] = [float(v) for v in sizes[o.name]]
    for entry in by_instance.values():
        lo = np.min([p["bounds_m"][0] for p in entry["parts"]], axis=0)
        hi = np.max([p["bounds_m"][1] for p in entry["parts"]], axis=0)
        entry["base_centre_m"] = [(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]]
        yaw = float(RIGHT_ANGLE_DEG - ctx.world.street_heading_deg)  # of the mesh frame's x axis
        entry["yaw_deg"] = yaw if entry["dynamic"] else 0.0
    return sorted(by_instance.values(), key=lambda e: e["instance_id"])


def simulate_sample(scenario: Scenario, index: int) -> SampleResult:
    """Simulate sample ``index`` (0-based) of a scenario; a pure function of its arguments."""
    if not 0 <= int(index) < scenario.num_samples:
        raise ValueError(f"sample index must lie in [0, {scenario.num_samples - 1}], got {index}")
    ctx = _context(scenario)
    place, t = placements(scenario, ctx.world, ctx.pool, ctx.plans, int(index))
    plan = next(p for p in ctx.plans if p.start <= index < p.start + p.count)
    _rt.move_objects(
        ctx.rts,
        {pl.name: pl.base_centre_m + ctx.bbox_offsets_m[pl.name] for pl in place},
    )
    active = placed_objects(ctx.pool, place, ctx.world.street_heading_deg, ctx.first_pool_instance)
    ue_pos, gps_antenna = ue_antennas(scenario, ctx.world, ctx.pool, plan, place)
    site = ctx.site
    radio = scenario.radio
    config = _rt.TraceConfig(
        max_depth=radio.max_depth,
        samples_per_src=radio.samples_per_src,
        diffuse=radio.diffuse,
        diffraction=radio.diffraction,
        refraction=radio.refraction,
        seed=int(np.random.SeedSequence([scenario.seed, 4, index]).generate_state(1)[0] % 2**31),
    )
    t0 = time.perf_counter()
    paths = _rt.trace(ctx.rts, ue_pos, site.bs.position_m, ctx.heading_deg, config)
    t1 = time.perf_counter()
    render = render_sample(
        ctx.rts,
        ctx.surfaces,
        ctx.camera,
        scenario.image.lighting,
        ctx.world.lamps_m,
        seed=int(np.random.SeedSequence([scenario.seed, 5, index]).generate_state(1)[0]),
        sun_azimuth_deg=(scenario.bs.heading_deg + 140.0 + 37.0 * (scenario.seed % 5)) % 360.0,
        lens_distortion=ctx.truth.lens_distortion,
    )
    t2 = time.perf_counter()
    rng = np.random.default_rng(np.random.SeedSequence([scenario.seed, 6, index]))
    noise_mw = KT_MW_PER_HZ * radio.bandwidth_hz * 10 ** (radio.noise_figure_db / 10)
    channel = paths.channel
    if radio.subcarriers > 1:
        channel = wideband_channel(
            paths.coefficients, paths.delay_s, radio.bandwidth_hz, radio.subcarriers
        )
    powers, clean = measure_beam_powers(
        channel,
        ctx.l2_weights,
        radio.tx_power_dbm,
        noise_mw,
        ctx.phase_errors_rad,
        radio.snapshots,
        rng,
    )
    gps = _fix_antenna(ctx, plan, gps_antenna, index)[:2]
    gps = gps + rng.normal(0.0, scenario.ue.gps_noise_m, 2)
    lat, lon, _ = enu_to_latlon(gps, scenario.bs.latitude_deg, scenario.bs.longitude_deg)
    return SampleResult(
        index=int(index),
        seq_index=plan.seq_index,
        time_s=float(t),
        render=render,
        powers_mw=powers,
        noiseless_powers_mw=clean,
        ue_position_m=ue_pos,
        ue_latlon_deg=np.array([float(lat), float(lon)]),
        paths=paths,
        objects=_object_list(ctx, active, render),
        los_blocked=not bool(np.any(paths.is_los)),
        timings_s={"ray_tracing": t1 - t0, "render": t2 - t1},
        ue_gps_antenna_m=gps_antenna,
    )


def _fix_antenna(ctx: _Context, plan, gps_antenna_m: NDArray, index: int) -> NDArray:
    """Where the GPS antenna was when the sample's fix was taken, ENU (3,) [m]."""
    ue = next(m for m in plan.movers if m.name == "ue")
    heading = ctx.world.street_heading_deg
    velocity = site_to_world(np.array([0.0, ue.speed_mps, 0.0]), heading)
    velocity = velocity - site_to_world(np.zeros(3), heading)
    return fix_position(gps_antenna_m, velocity, ctx.truth, ctx.scenario.seed, index)


def sidecars(result: SampleResult, scenario: Scenario) -> dict:
    """Ground-truth files of a sample: images (npz), object list and paths."""
    p = result.paths
    inst = _context(scenario).surfaces.instance_id
    obj_inst = np.where(p.objects >= 0, inst[np.clip(p.objects, 0, None)], 0).astype(np.int32)
    order = np.argsort(-p.power)
    strongest = [
        {
            "azimuth_deg": float(p.azimuth_deg[i]),
            "elevation_deg": float(p.elevation_deg[i]),
            "power_db": float(10 * np.log10(max(p.power[i], 1e-30))),
            "delay_ns": float(p.delay_s[i] * 1e9),
            "type": _rt.path_kind(p.interactions[i]),
            "instances": [int(v) for v in obj_inst[i] if v > 0],
        }
        for i in order[:20]
    ]
    return {
        "images.npz": {
            "range_m": result.render.range_m,
            "instance_id": result.render.instance_id,
            "class_id": result.render.class_id,
        },
        "paths.npz": {
            "azimuth_deg": p.azimuth_deg.astype(np.float32),
            "elevation_deg": p.elevation_deg.astype(np.float32),
            "power": p.power.astype(np.float64),
            "delay_s": p.delay_s.astype(np.float64),
            "interactions": p.interactions.astype(np.uint8),
            "instance_id": obj_inst,
            "channel": p.channel.astype(np.complex128),
        },
        "sample.json": {
            "index": result.index + 1,
            "seq_index": result.seq_index,
            "time_s": result.time_s,
            "ue_position_m": result.ue_position_m.tolist(),
            "ue_gps_antenna_m": result.ue_gps_antenna_m.tolist(),
            "los_blocked": result.los_blocked,
            "noiseless_powers_mw": result.noiseless_powers_mw.tolist(),
            "num_paths": int(p.num_paths),
            "strongest_paths": strongest,
            "classes": list(CLASSES),
            "objects": result.objects,
        },
    }


def _time_stamp(scenario: Scenario, seq_index: int, time_s: float) -> str:
    start_h = 21 if scenario.image.lighting == "night" else 12
    total_us = round((start_h * 3600 + 90 * seq_index + time_s) * 1e6)
    s, us = divmod(total_us, 1_000_000)
    return f"{s // 3600 % 24:02d}:{s // 60 % 60:02d}:{s % 60:02d}-{us:06d}"


def _jpeg(rgb: NDArray, quality: int) -> bytes:
    buf = io.BytesIO()
    Image.fromarray(rgb).save(buf, format="JPEG", quality=int(quality))
    return buf.getvalue()


def encode_one(scenario: Scenario, index: int, encoder: SampleEncoder) -> tuple:
    """Simulate sample ``index`` and encode its files in memory.

    Returns
    -------
    (EncodedSample, dict)
        The files, and the sample's timings and blockage flag.
    """
    result = simulate_sample(scenario, index)
    if not np.any(np.isfinite(result.powers_mw) & (result.powers_mw > 0)):
        raise ValueError(
            f"{scenario.name}: sample {index}: every beam power is NaN or zero; check the "
            f"scenario's radio settings (tx_power_dbm {scenario.radio.tx_power_dbm}, "
            f"noise_figure_db {scenario.radio.noise_figure_db}, bandwidth_hz "
            f"{scenario.radio.bandwidth_hz})"
        )
    t0 = time.perf_counter()
    encoded = encoder.encode_sample(
        index=result.index + 1,
        seq_index=result.seq_index,
        time_stamp=_time_stamp(scenario, result.seq_index, result.time_s),
        image=_jpeg(result.render.rgb, scenario.image.jpeg_quality),
        powers=result.powers_mw,
        ue_latlon_deg=result.ue_latlon_deg,
        sidecars=sidecars(result, scenario),
    )
    timings = dict(result.timings_s, io=time.perf_counter() - t0)
    return encoded, {"index": index, "los_blocked": result.los_blocked, "timings_s": timings}


def write_one(scenario: Scenario, index: int, writer: DeepSenseWriter) -> dict:
    """Simulate sample ``index`` and write it; returns its timings and blockage flag."""
    encoded, info = encode_one(scenario, index, writer)
    t0 = time.perf_counter()
    writer.write_encoded(encoded)
    info["timings_s"]["io"] += time.perf_counter() - t0
    return info


# --- parallel driver ----------------------------------------------------------------------------

#: Per worker process: the writer (or encoder) of each output folder, made once.
_WORKER_WRITERS: dict = {}


def _writer_for(scenario: Scenario, root: str | None) -> SampleEncoder:
    key = (_context_key(scenario), root)
    if key not in _WORKER_WRITERS:
        quality = min(scenario.image.jpeg_quality, 95)
        site = site_for(scenario)
        _WORKER_WRITERS[key] = (
            SampleEncoder(site, quality)
            if root is None
            else DeepSenseWriter(root, scenario.name, site, jpeg_quality=quality)
        )
    return _WORKER_WRITERS[key]


def sample_task(index: int, scenario: Scenario, root: str | None):
    """One sample as a cluster task: written into ``root`` by the worker (a shared filesystem),
    or, with ``root=None`` (``--gather``), returned encoded for the client to write.

    Returns
    -------
    dict or (EncodedSample, dict)
        The sample's timings and blockage flag (and its files when ``root`` is None).
    """
    writer = _writer_for(scenario, root)
    if root is None:
        return encode_one(scenario, index, writer)
    return write_one(scenario, index, writer)


def generate_scenario(
    scenario: Scenario,
    root: str | Path,
    cluster: ClusterConfig | Cluster | None = None,
    progress: Callable[[int], None] | None = None,
    stride: int = 1,
    log: Callable[[str], None] = lambda _: None,
) -> dict:
    """Generate (or resume) a scenario folder in the DeepSense layout.

    Each sample not yet finished is one task (:func:`sample_task`); the folder's CSV is rebuilt
    from the finished samples at the end, also after an error or an interrupt, so a rerun resumes.
    A folder generated from other scenario settings, or holding another dataset's CSV, is
    refused before any work (:mod:`meshtwin.synth.fingerprint`).

    Parameters
    ----------
    scenario : Scenario
    root : path-like
        Output folder (the scenario folder itself).
    cluster : ClusterConfig or Cluster, optional
        Where the samples are simulated (:mod:`meshtwin.parallel`): a config (its cluster is
        started and closed here), an open :class:`~meshtwin.parallel.Cluster` (kept open), or
        None for the default (a LocalCluster of one worker per CPU core). With
        ``gather=True`` the workers return the files and this process writes them.
    progress : callable, optional
        Called with the number of samples finished since the last call.
    stride : int
        Generate only every ``stride``-th sample (indices 0, stride, 2 stride, ... below
        ``num_samples``): a thinned dataset that still covers every pass, e.g. for statistics
        of a scenario without generating all of it. Each sample is the same as in the full
        dataset (a sample is a pure function of the scenario and its index).
    log : callable
        Receives the cluster's start-up line (its dashboard address).

    Returns
    -------
    dict
        ``{"written": n, "skipped": n, "los_blocked_share": x, "timings_s": {...}, ...}``
        over the samples written in this call; also saved as ``root/summary.json``.
    """
    from meshtwin.parallel import open_cluster, run_tasks

    root = Path(root)
    fingerprint.check_folder(root, scenario)  # another scenario's folder: refused, untouched
    # the world and its passes, before any file: a scenario whose world fails (a broken XML
    # file, a BS outside it) leaves no fingerprinted folder that would refuse the fixed rerun
    pass_plans_cached(scenario)
    writer = DeepSenseWriter(
        root, scenario.name, site_for(scenario), jpeg_quality=min(scenario.image.jpeg_quality, 95)
    )
    fingerprint.record(root, scenario)
    write_truth(root, draw_truth(scenario.errors, scenario.seed, writer.site.l2.num_beams))
    if isinstance(stride, bool) or not isinstance(stride, int) or stride < 1:
        raise ValueError(f"stride: expected a positive integer, got {stride!r}")
    writer.remove_stale_temporaries()  # left by a killed earlier run
    wanted = range(0, scenario.num_samples, stride)
    todo = [i for i in wanted if not writer.is_done(i + 1)]
    skipped = len(wanted) - len(todo)
    if progress and skipped:
        progress(skipped)
    results: list[dict] = []
    t0 = time.perf_counter()
    try:
        with open_cluster(cluster if todo else ClusterConfig(workers=1), log) as c:
            gather = c.config.gather and not c.in_process
            task_root = None if gather else str(root)
            for _, out in run_tasks(
                sample_task, todo, c, args=(scenario, task_root), progress=progress, key="sample"
            ):
                if gather:
                    encoded, out = out
                    tw = time.perf_counter()
                    writer.write_encoded(encoded)
                    out["timings_s"]["io"] += time.perf_counter() - tw
                results.append(out)
    finally:
        writer.finalize()
    wall = time.perf_counter() - t0
    summary = _summary(scenario, root, writer, results, skipped, wall)
    from meshtwin._io import atomic_write

    with atomic_write(root / "summary.json") as f:
        json.dump(summary, f, indent=2)
    return summary


def _summary(scenario, root, writer, results, skipped, wall) -> dict:
    """Blockage share over all finished samples; timings over this call's samples."""
    blocked = []
    for i in writer.done_indices():
        meta = root / "ground_truth" / f"sample_{i}" / "sample.json"
        if meta.is_file():
            blocked.append(json.loads(meta.read_text())["los_blocked"])
    timing = {}
    for key in ("ray_tracing", "render", "io"):
        vals = [r["timings_s"][key] for r in results]
        timing[key] = float(np.mean(vals)) if vals else 0.0
    return {
        "scenario": scenario.name,
        "seen": scenario.seen,
        "num_samples": len(writer.done_indices()),
        "written": len(results),
        "skipped": skipped,
        "los_blocked_share": float(np.mean(blocked)) if blocked else 0.0,
        "num_passes": len({p.seq_index for p in pass_plans_cached(scenario)}),
        "wall_s": wall,
        "samples_per_minute": 60.0 * len(results) / wall if results and wall > 0 else 0.0,
        "mean_timings_s_per_sample": timing,
    }


def pass_plans_cached(scenario: Scenario):
    """The passes of a scenario (without building a ray-tracing scene)."""
    world = build_static_world(scenario)
    return pass_plans(scenario, world, dynamic_pool(scenario))

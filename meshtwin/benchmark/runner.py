"""Run the whole benchmark: data, twins, every selected method, scores, ``results.json``, the
report and the explainability figure."""

from __future__ import annotations

import dataclasses
import hashlib
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from meshtwin.beams.hardware import codebook_properties
from meshtwin.benchmark.conditions import sample_conditions
from meshtwin.benchmark.methods import (
    MethodContext,
    MethodRankings,
    get_method,
    method_names,
    run_method,
)
from meshtwin.benchmark.protocol import BenchmarkConfig, prepare_data
from meshtwin.benchmark.realism import scenario_realism
from meshtwin.benchmark.results import Results
from meshtwin.benchmark.resume import STAGE_DIR, StageStore, code_digest, run_digest
from meshtwin.benchmark.scoring import dba_by_condition, score_methods
from meshtwin.benchmark.twins import (
    TwinPredictions,
    mesh_sim_config,
    simulate_twins,
    twin_seeds,
)
from meshtwin.parallel import open_cluster

__all__ = ["machine_description", "run_benchmark"]


def machine_description() -> str:
    """One line on the machine a run used: CPU count, memory, OS, Python (for the results)."""
    import os
    import platform

    try:
        mem_gib = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30
        mem = f", {mem_gib:.0f} GiB"
    except (ValueError, OSError, AttributeError):
        mem = ""
    return (
        f"{os.cpu_count()} CPU cores ({platform.machine()}){mem}, {platform.system()} "
        f"{platform.release()}, Python {platform.python_version()}"
    )


def run_benchmark(
    cfg: BenchmarkConfig,
    out: str | Path,
    log: Callable[[str], None] = print,
    progress: Callable[..., object] | None = None,
    marker: str | None = None,
) -> dict:
    """Run the whole benchmark; writes results.json, tables (Markdown and CSV) and figures.

    Parameters
    ----------
    cfg : BenchmarkConfig
    out : path-like
        Run folder (data are generated into ``out/data`` and reused on the next run; the twin
        stage and each method's rankings are kept in ``out/stages`` and reused by a rerun with
        the same settings, data and code: :mod:`meshtwin.benchmark.resume`).
    log : callable
        Receives one line per stage.
    progress : callable, optional
        ``progress(iterable, desc=...)`` wrapper, e.g. ``tqdm.tqdm``.
    marker : str, optional
        File name written into ``out`` before anything else (a command's run marker,
        :data:`meshtwin.cli._outdir.RUN_MARKERS`), so that a run stopped at any point is
        recognised as that command's and resumed.

    Returns
    -------
    dict
        The content of ``results.json``.
    """
    from meshtwin.benchmark.report import write_report

    methods = [get_method(m) for m in (cfg.methods or method_names())]
    cfg = dataclasses.replace(cfg, methods=tuple(m.name for m in methods))
    wrap = progress or (lambda it, **_: it)
    out = Path(out)
    if marker:
        _write_marker(out / marker)
    t_start = time.perf_counter()
    timings: dict[str, float] = {}
    code = code_digest()  # the code this run imports, before anyone can edit it

    with open_cluster(cfg.cluster_config(), log) as cluster:
        t0 = time.perf_counter()
        data = prepare_data(cfg, out, log, cluster=cluster)
        _check_calibration_size(data, methods)
        realism = {s.name: scenario_realism(s.ds) for s in data.scenarios}
        timings["data"] = time.perf_counter() - t0

        stages = StageStore(out / STAGE_DIR, enabled=cfg.resume, log=log)
        resumed: list[str] = []
        t0 = time.perf_counter()
        twins = None
        if any(m.twin for m in methods):
            twins, seconds, loaded = _twin_stages(
                cfg, data, methods, stages, code, (wrap, log, cluster)
            )
            resumed += loaded
            timings["twins_and_simulation"] = seconds
        else:
            timings["twins_and_simulation"] = time.perf_counter() - t0
        calsite, site_calibration = None, None
        if any(m.twin == "mesh_calsite" for m in methods):
            calsite, site_calibration, seconds, loaded = _calsite_stages(
                cfg, data, stages, code, (wrap, log, cluster), twins
            )
            resumed += loaded
            timings["twins_and_simulation"] += seconds

        out.mkdir(parents=True, exist_ok=True)
        ctx = MethodContext(
            cfg, data, twins, out, log, wrap, cluster=cluster, twins_calsite=calsite
        )
        digest = run_digest(cfg, data, with_seeds=True, code=code)
        ranked = []
        for m in methods:
            name = f"method-{m.name}"
            got, loaded = stages.load_or_run(name, digest, lambda m=m: run_method(m, ctx))
            resumed += [name] if loaded else []
            ranked.append(got)
    ctx = dataclasses.replace(ctx, cluster=None)  # the cluster closed with the with-block
    timings["methods"] = sum(r.seconds_total for r in ranked)

    scores = score_methods(data, ranked)
    by_condition = dba_by_condition(data, ranked, sample_conditions(data))
    results = Results(
        scenarios={
            s.name: {
                "seen": bool(s.seen),
                "split": cfg.split,
                "data_seed": s.data_seed,
                "n_test": int(s.test.size),
                "test_rows": sorted(int(r) for r in s.test),
            }
            for s in data.scenarios
        },
        **scores,
        method_seconds_per_test_sample={r.name: r.seconds_per_test_sample for r in ranked},
        timings_s=dict(timings, total=time.perf_counter() - t_start),
        config=dataclasses.asdict(cfg),
        calibration={n: len(v) for n, v in data.calibration.items()},
        fallbacks=_fallbacks(twins),
        extra={
            "machine": machine_description(),
            "realism": realism,
            "codebook": codebook_properties(data.l2),
            "dba_by_condition": by_condition,
            "resumed_stages": resumed,
            **({"site_calibration": site_calibration} if site_calibration else {}),
        },
    )
    if twins is not None:
        _explain(ctx, {r.name: r for r in ranked})
    results.write(out / "results.json")
    d = results.to_dict()
    write_report(d, out)
    return d


def _check_calibration_size(data, methods) -> None:
    """Refuse, before any twin is built, a run whose calibration set is too small for the
    fits of its calibration-trained methods (they would fail only after the twin stage)."""
    from meshtwin.adapt.linear import MIN_CALIBRATION_SAMPLES, CalibrationError

    needs = [m.name for m in methods if m.trained_on == "calibration"]
    have = len(data.cal_keys)
    if needs and have < MIN_CALIBRATION_SAMPLES:
        raise CalibrationError(
            f"the calibration set holds {have} samples, and {', '.join(needs)} "
            f"need{'s' if len(needs) == 1 else ''} at least "
            f"{MIN_CALIBRATION_SAMPLES}: use more samples per scenario (--samples) or leave "
            "those methods out"
        )


def _write_marker(path: Path) -> None:
    from meshtwin._io import atomic_write

    with atomic_write(path) as fh:
        fh.write("a meshtwin benchmark run folder; rerun the same command to resume\n")


def _twin_stages(cfg, data, methods, stages, code: str, how) -> tuple[tuple, float, list[str]]:
    """The twin stage, once per perception seed (:func:`twin_seeds`), each seed its own
    resumable stage; ``how`` is (progress wrapper, log, cluster). Returns (one
    :class:`TwinPredictions` per seed, seconds, names of the stages loaded from ``stages``)."""
    wrap, log, cluster = how
    frame = any(m.twin == "mesh_frame" for m in methods)
    use_mesh = frame or any(m.twin == "mesh" for m in methods)
    name = "twins" + ("-mesh" if use_mesh else "") + ("-frame" if frame else "")

    def twin_stage(seed: int):
        ts = time.perf_counter()
        got = simulate_twins(
            data, cfg, use_mesh, wrap, log, frame=frame, cluster=cluster, seed=seed
        )
        return got, time.perf_counter() - ts

    base = run_digest(cfg, data, with_seeds=False, code=code)
    per_seed, seconds, loaded_names = [], 0.0, []
    for seed in twin_seeds(cfg):
        stage = f"{name}-seed{seed}"
        digest = hashlib.sha256(f"{base} perception seed {seed}".encode()).hexdigest()
        (got, sec), loaded = stages.load_or_run(stage, digest, lambda seed=seed: twin_stage(seed))
        loaded_names += [stage] if loaded else []
        per_seed.append(got)
        seconds += sec
    return tuple(per_seed), seconds, loaded_names


def _calsite_stages(cfg, data, stages, code: str, how, nominal) -> tuple:
    """The mesh twins on the calibrated sites (:mod:`meshtwin.benchmark.site_calibration`),
    once per perception seed, each its own resumable stage (the calibration with it); where no
    scenario could be calibrated, the nominal twins (``nominal``, when they hold the mesh
    mode). Returns (twins per seed, the calibrations per seed, seconds, names of the stages
    loaded)."""
    from meshtwin.benchmark.site_calibration import calibrated_data

    wrap, log, cluster = how

    def stage(seed: int):
        ts = time.perf_counter()
        cal_data, record = calibrated_data(data, cfg, seed, log)
        if cal_data is data and nominal is not None and nominal[seed].mesh_l2_rank:
            return nominal[seed], record, time.perf_counter() - ts
        got = simulate_twins(cal_data, cfg, True, wrap, log, cluster=cluster, seed=seed)
        return got, record, time.perf_counter() - ts

    base = run_digest(cfg, data, with_seeds=False, code=code)
    twins, records, seconds, loaded_names = [], [], 0.0, []
    for seed in twin_seeds(cfg):
        name = f"twins-mesh-calsite-seed{seed}"
        digest = hashlib.sha256(f"{base} calibrated site, perception seed {seed}".encode())
        (got, record, sec), loaded = stages.load_or_run(
            name, digest.hexdigest(), lambda seed=seed: stage(seed)
        )
        loaded_names += [name] if loaded else []
        twins.append(got)
        records.append(record)
        seconds += sec
    return tuple(twins), records, seconds, loaded_names


def _fallbacks(twins: tuple[TwinPredictions, ...] | None) -> dict:
    """Mesh-mode fallback counts of the twin stage, summed over the perception seeds (and
    ``per_seed``, the counts of each, where there are several)."""
    if not twins:
        return {"ue_inside_mesh": 0, "no_paths": 0}
    out = {k: sum(int(t.fallbacks[k]) for t in twins) for k in twins[0].fallbacks}
    if len(twins) > 1:
        out["per_seed"] = [dict(t.fallbacks) for t in twins]
    return out


def _explain(ctx: MethodContext, ranked: dict[str, MethodRankings]) -> None:
    """The explainability figure of the first unseen test sample whose UE the twin sees."""
    from PIL import Image

    from meshtwin.explain import explain_sample
    from meshtwin.tasks import measured_profiles

    data, twins = ctx.data, ctx.require_twins(0)
    assert isinstance(twins, TwinPredictions)
    seen = {s.name: s.seen for s in data.scenarios}
    keys = data.test_keys
    order = sorted(range(len(keys)), key=lambda i: seen[keys[i][0]])
    pick = next((i for i in order if twins.twins[keys[i]].ue_seen), order[0])
    key = keys[pick]
    name, row = key
    ds = data.dataset(name)
    profiles = {
        "measured (Eq. 1)": measured_profiles(ds.powers[row][None], data.l2.patterns)[0],
        "DT point": twins.point_profiles[key],
    }
    if key in twins.mesh_profiles:
        profiles["DT mesh"] = twins.mesh_profiles[key]
    if "dt_point_adapt" in ranked:
        fit = ranked["dt_point_adapt"].artefact
        profiles["DT-Adapt (point)"] = fit.apply(twins.point_profiles[key][None])[0]
    if "end_to_end" in ranked:
        model, x_te, az_te = ranked["end_to_end"].artefact
        profiles["end-to-end"] = model.predict(x_te[pick : pick + 1], az_te[pick : pick + 1])[0]
    mesh_res = None
    if any(get_method(m).twin in ("mesh", "mesh_frame") for m in ranked):
        from meshtwin.propagation.sionna_mesh import MeshSimulator

        mesh_res = MeshSimulator(
            twins.twins[key], ds.site.l2, ds.site.l1, mesh_sim_config(ctx.cfg)
        ).simulate()
    with Image.open(ds.image_paths[row][-1]) as im:
        rgb = np.asarray(im.convert("RGB"))
    explain_sample(
        twins.twins[key],
        rgb,
        profiles,
        ctx.out,
        mesh_res,
        title=f"{name}, sample {int(ds.index[row])}",
    )
    from meshtwin.view import draw_views

    draw_views(
        twins.twins[key],
        mesh_res,
        ctx.out / "view",
        rgb,
        f"{name}, sample {int(ds.index[row])}",
    )

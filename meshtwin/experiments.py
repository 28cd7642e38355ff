"""The benchmark protocol (``compare/README.md``): data, splits, every method, the paper's tables.

:func:`run_benchmark` generates (or reuses) the synthetic scenarios, splits each by pass into train
and test, draws the calibration set (half from the unseen scenario), builds a twin of every test
and calibration sample, runs the methods

============================  ==========================================================
``gps_los``                   GPS-LoS: pattern value at the UE's GPS azimuth
``end_to_end``                ResNet-18 + GPS network trained on train + calibration
``dt_point``                  the paper's point-reflector twin, Eq. 2
``dt_point_adapt``            ... with the linear map M fitted on the calibration set
``dt_point_adapt_beams``      ... with M fitted to the measured beam powers (ours)
``dt_mesh``                   Sionna RT on the mesh twin (its coherent beam powers)
``dt_mesh_adapt``             the mesh twin's profile with M, Eq. 2
``dt_mesh_adapt_beams``       ... with M fitted to the measured beam powers (ours)
``dt_mesh_calibrated``        the mesh twin with per-class materials and gains fitted
                              through Sionna RT's gradients on calibration samples
============================  ==========================================================

and scores them (DBA per scenario and pooled, L1 top-1/2, L2 power-loss percentiles). Stochastic
methods (the network, SGD, the cross-validation folds of the beam fit) are repeated over seeds and
reported as mean and standard deviation. The ``*_adapt`` rows are the paper's map (SGD to the
measured profiles of Eq. 1); the ``*_adapt_beams`` rows are
:func:`meshtwin.adapt.linear.fit_beam_linear` (closed form to the measured beam powers, ridge
toward the identity chosen by cross-validation), which avoids the Eq. 1 target's bias.
"""

from __future__ import annotations

import dataclasses
import json
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from meshtwin._io import atomic_write

__all__ = [
    "METHODS",
    "PAPER_NUMBERS",
    "BenchmarkConfig",
    "demo_config",
    "run_benchmark",
    "scenario_files",
    "validate_results",
]

#: Method keys of results.json, in table order.
METHODS = (
    "gps_los",
    "end_to_end",
    "dt_point",
    "dt_point_adapt",
    "dt_point_adapt_beams",
    "dt_mesh",
    "dt_mesh_adapt",
    "dt_mesh_adapt_beams",
    "dt_mesh_calibrated",
)

#: Which methods are stochastic (repeated over seeds).
_STOCHASTIC = frozenset(
    {"end_to_end", "dt_point_adapt", "dt_mesh_adapt", "dt_point_adapt_beams", "dt_mesh_adapt_beams"}
)

#: The paper's own numbers, measured on the real DeepSense 6G data (scenarios 31-34), for the
#: tables: DBA (Table I), L1 accuracy (Table II) and L2 power loss p50/p95 top-1/2/3 (Table III).
PAPER_NUMBERS = {
    "dba": {
        "end_to_end": {"31": 0.80, "32": 0.95, "33": 0.94, "34": 0.90, "overall": 0.87},
        "dt_point": {"31": 0.90, "32": 0.95, "33": 0.93, "34": 0.81, "overall": 0.90},
        "dt_point_adapt": {"31": 0.93, "32": 0.95, "33": 0.93, "34": 0.833, "overall": 0.92},
    },
    "l1_accuracy": {
        "gps_los": {"top1": 0.771, "top2": 0.988},
        "end_to_end": {"top1": 0.863, "top2": 0.999},
        "dt_point": {"top1": 0.858, "top2": 0.991},
    },
    "l2_power_loss_db": {
        "gps_los": {
            "31": ([0.40, 0.35, 0.26], [3.03, 2.78, 2.74]),
            "32": ([0.35, 0.34, 0.33], [3.16, 2.92, 2.90]),
            "33": ([0.52, 0.51, 0.50], [3.70, 3.62, 3.60]),
            "34": ([1.82, 1.24, 1.21], [7.18, 5.96, 5.76]),
        },
        "end_to_end": {
            "31": ([0.34, 0.0, 0.0], [9.68, 7.15, 6.41]),
            "32": ([0.19, 0.0, 0.0], [2.27, 0.86, 0.63]),
            "33": ([0.0, 0.0, 0.0], [2.21, 1.15, 0.82]),
            "34": ([0.0, 0.0, 0.0], [1.21, 1.01, 0.50]),
        },
        "dt_point": {
            "31": ([0.42, 0.0, 0.0], [6.10, 4.76, 4.11]),
            "32": ([0.0, 0.0, 0.0], [3.11, 2.41, 1.62]),
            "33": ([0.40, 0.07, 0.0], [3.95, 1.18, 0.93]),
            "34": ([0.77, 0.46, 0.12], [7.87, 6.79, 5.94]),
        },
        "dt_point_adapt": {
            "31": ([0.0, 0.0, 0.0], [0.96, 0.63, 0.41]),
            "32": ([0.0, 0.0, 0.0], [1.15, 0.75, 0.55]),
            "33": ([0.0, 0.0, 0.0], [1.25, 0.63, 0.43]),
            "34": ([0.20, 0.0, 0.0], [3.31, 2.78, 2.2]),
        },
    },
}


@dataclasses.dataclass(frozen=True)
class BenchmarkConfig:
    """Sizes and settings of a benchmark run (see ``compare/README.md``).

    Attributes
    ----------
    scenarios : tuple of str
        Scenario files; exactly one should be unseen.
    samples_per_scenario : int or None
        Samples generated per scenario (None: the scenario's own ``num_samples``).
    image_size : (width, height) or None
        Image size override.
    ground_truth_samples_per_src, ground_truth_max_depth : int or None
        Overrides of the ground-truth ray tracing (tiny test runs only; None keeps the
        scenario's settings).
    test_pass_share : float
        Share of a seen scenario's passes held out for testing (at least one pass).
    unseen_calibration_pass_share : float
        Share of the unseen scenario's passes reserved for calibration (never tested on).
    calibration : int
        Calibration samples, half from the unseen scenario.
    seeds : int
        Repeats of the stochastic methods.
    perception : str
        ``"oracle"`` or ``"noisy"`` (with ``noise``).
    mesh_max_depth, mesh_samples_per_src : int
        Mesh-mode path solver.
    material_samples, material_iterations : int
        Calibration samples and Adam steps of the material fit.
    e2e_image_size : (height, width)
    e2e_epochs : int
    sgd_epochs : int
        Epochs of the SGD fit of M.
    workers : int or None
        Generation workers.
    methods : tuple of str
    """

    scenarios: tuple[str, ...]
    samples_per_scenario: int | None = None
    image_size: tuple[int, int] | None = None
    ground_truth_samples_per_src: int | None = None
    ground_truth_max_depth: int | None = None
    test_pass_share: float = 0.3
    unseen_calibration_pass_share: float = 0.2
    calibration: int = 100
    seeds: int = 3
    perception: str = "noisy"
    noise: str = "mild"
    mesh_max_depth: int = 2
    mesh_samples_per_src: int = 200_000
    material_samples: int = 10
    material_iterations: int = 15
    e2e_image_size: tuple[int, int] = (128, 224)
    e2e_epochs: int = 15
    sgd_epochs: int = 3000
    workers: int | None = None
    methods: tuple[str, ...] = METHODS


def scenario_files() -> tuple[str, ...]:
    """The four shipped scenario files (``scenes/synth31..34.json`` next to the package)."""
    root = Path(__file__).resolve().parent.parent / "scenes"
    files = tuple(str(p) for p in sorted(root.glob("synth*.json")))
    if not files:
        raise FileNotFoundError(f"no scenario files in {root}")
    return files


def demo_config() -> BenchmarkConfig:
    """The small benchmark of ``meshtwin demo``: every method, all four scenarios at reduced
    size (about 10-15 minutes on a 2-core CPU, data cached between runs)."""
    return BenchmarkConfig(
        scenarios=scenario_files(),
        samples_per_scenario=80,
        image_size=(320, 180),
        calibration=40,
        seeds=2,
        mesh_samples_per_src=50_000,
        material_samples=6,
        material_iterations=8,
        e2e_image_size=(64, 112),
        e2e_epochs=8,
        sgd_epochs=1000,
    )


@dataclasses.dataclass
class _Scenario:
    name: str
    short: str
    seen: bool
    ds: object
    train: np.ndarray
    test: np.ndarray
    calib_pool: np.ndarray


def _split(name, seen, ds, cfg: BenchmarkConfig, rng) -> _Scenario:
    """Train/test (seen) or calibration/test (unseen) split by pass.

    With a single pass (tiny runs), the pass is split in time instead: its first samples are
    train (or calibration), its last ``test_pass_share`` (unseen: ``1 -
    unseen_calibration_pass_share``) are test.
    """
    passes = np.unique(ds.seq_index)
    share = cfg.test_pass_share if seen else 1.0 - cfg.unseen_calibration_pass_share
    if passes.size >= 2:
        order = rng.permutation(passes)
        n_test = min(max(1, round(share * passes.size)), passes.size - 1)
        test = np.nonzero(np.isin(ds.seq_index, order[:n_test]))[0]
        other = np.nonzero(np.isin(ds.seq_index, order[n_test:]))[0]
    else:
        n = len(ds)
        n_test = min(max(1, round(share * n)), n - 1)
        test, other = np.arange(n - n_test, n), np.arange(n - n_test)
    train = other if seen else np.zeros(0, dtype=int)
    short = "".join(c for c in name if c.isdigit())[-2:] or name
    return _Scenario(name, short, seen, ds, train, test, other)


def _calibration(scen: list[_Scenario], n: int, rng) -> dict[str, np.ndarray]:
    unseen = [s for s in scen if not s.seen]
    seen = [s for s in scen if s.seen]
    n_unseen = n // 2 if unseen else 0
    out = {}
    for group, count in ((unseen, n_unseen), (seen, n - n_unseen)):
        if not group:
            continue
        per = [count // len(group) + (k < count % len(group)) for k in range(len(group))]
        for s, m in zip(group, per, strict=True):
            m = min(m, s.calib_pool.size)
            out[s.name] = np.sort(rng.choice(s.calib_pool, size=m, replace=False))
    return out


def _stats(values: list[float]) -> tuple[float, float]:
    a = np.asarray(values, dtype=float)
    return float(a.mean()), float(a.std())


def run_benchmark(
    cfg: BenchmarkConfig,
    out: str | Path,
    log: Callable[[str], None] = print,
    progress: Callable[..., object] | None = None,
) -> dict:
    """Run the whole benchmark; writes results.json, tables (Markdown and CSV) and figures.

    Parameters
    ----------
    cfg : BenchmarkConfig
    out : path-like
        Run folder (data are generated into ``out/data`` and reused on the next run).
    log : callable
        Receives one line per stage.
    progress : callable, optional
        ``progress(iterable, desc=...)`` wrapper, e.g. ``tqdm.tqdm``.

    Returns
    -------
    dict
        The content of ``results.json``.
    """
    from meshtwin.baselines.gps_los import gps_los_ranking, ue_azimuth_deg
    from meshtwin.data import read_scenario
    from meshtwin.synth.generate import generate_scenario
    from meshtwin.synth.scenario import load_scenario
    from meshtwin.tasks import evaluate_rankings, measured_profiles, rank_from_profiles

    wrap = progress or (lambda it, **_: it)
    out = Path(out)
    t_start = time.perf_counter()
    timings: dict[str, float] = {}

    # --- data -------------------------------------------------------------------------------
    t0 = time.perf_counter()
    rng = np.random.default_rng(0)
    scen: list[_Scenario] = []
    for path in cfg.scenarios:
        s = load_scenario(path)
        changes = {}
        if cfg.samples_per_scenario:
            changes["num_samples"] = cfg.samples_per_scenario
        if cfg.image_size:
            changes["image_width_px"], changes["image_height_px"] = cfg.image_size
        s = s.with_overrides(**changes) if changes else s
        radio = {
            k: v
            for k, v in (
                ("samples_per_src", cfg.ground_truth_samples_per_src),
                ("max_depth", cfg.ground_truth_max_depth),
            )
            if v is not None
        }
        if radio:
            s = dataclasses.replace(s, radio=dataclasses.replace(s.radio, **radio))
        folder = out / "data" / s.name
        log(
            f"data: {s.name}: {s.num_samples} samples at {s.image.width_px}x{s.image.height_px}"
            f" ({'seen' if s.seen else 'unseen'}) -> {folder}"
        )
        summary = generate_scenario(s, folder, workers=cfg.workers)
        if summary["written"]:
            log(
                f"data: {s.name}: generated {summary['written']} samples "
                f"({summary['samples_per_minute']:.0f}/min)"
            )
        scen.append(_split(s.name, s.seen, read_scenario(folder), cfg, rng))
    calib = _calibration(scen, cfg.calibration, rng)
    timings["data"] = time.perf_counter() - t0
    site = scen[0].ds.site
    l2, l1 = site.l2, site.l1

    # --- twins and simulations ----------------------------------------------------------------
    t0 = time.perf_counter()
    needs_twin = {m for m in cfg.methods if m.startswith("dt_")}
    rows = {s.name: np.union1d(s.test, calib.get(s.name, np.zeros(0, int))) for s in scen}
    point_prof, mesh_prof, mesh_rank, mesh_l1_rank, twins = {}, {}, {}, {}, {}
    flags = {"ue_inside_mesh": 0, "no_paths": 0}
    sim_seconds = {"twin": 0.0, "point": 0.0, "mesh": 0.0}
    if needs_twin:
        from meshtwin.propagation.point_reflector import simulate_point
        from meshtwin.propagation.sionna_mesh import MeshConfig, MeshSimulator, UEInsideMeshError
        from meshtwin.workflows import twin_for_sample

        mesh_cfg = MeshConfig(
            max_depth=cfg.mesh_max_depth, samples_per_src=cfg.mesh_samples_per_src
        )
        use_mesh = any(m.startswith("dt_mesh") for m in cfg.methods)
        for s in scen:
            for r in wrap(rows[s.name], desc=f"twins {s.name}"):
                key = (s.name, int(r))
                ta = time.perf_counter()
                twin = twin_for_sample(s.ds, int(r), cfg.perception, cfg.noise, 0)
                twins[key] = twin
                tb = time.perf_counter()
                point_prof[key] = simulate_point(twin, l2.patterns, l1.patterns).profile
                tc = time.perf_counter()
                sim_seconds["twin"] += tb - ta
                sim_seconds["point"] += tc - tb
                if use_mesh:
                    try:
                        res = MeshSimulator(twin, l2, l1, mesh_cfg).simulate()
                    except UEInsideMeshError:
                        flags["ue_inside_mesh"] += 1
                        res = None
                    sim_seconds["mesh"] += time.perf_counter() - tc
                    if res is None or res.num_paths == 0:
                        flags["no_paths"] += int(res is not None)
                        mesh_prof[key] = point_prof[key]  # documented fallback, counted
                        mesh_rank[key] = rank_from_profiles(point_prof[key][None], l2.patterns)[0]
                        mesh_l1_rank[key] = rank_from_profiles(point_prof[key][None], l1.patterns)[
                            0
                        ]
                    else:
                        mesh_prof[key] = res.profile
                        mesh_rank[key] = np.argsort(-res.l2_powers, kind="stable")
                        mesh_l1_rank[key] = np.argsort(-res.l1_powers, kind="stable")
        log(
            f"twins: {len(twins)} twins built and simulated"
            + (f" (fallbacks: {flags})" if any(flags.values()) else "")
        )
    timings["twins_and_simulation"] = time.perf_counter() - t0

    # --- per-method rankings on the test samples, per seed -------------------------------------
    test_keys = [(s.name, int(r)) for s in scen for r in s.test]
    cal_keys = [(name, int(r)) for name, rr in calib.items() for r in rr]
    ds_of = {s.name: s.ds for s in scen}
    powers_test = np.stack([ds_of[n].powers[r] for n, r in test_keys])
    groups = np.array([next(s.short for s in scen if s.name == n) for n, _ in test_keys])
    powers_cal = np.stack([ds_of[n].powers[r] for n, r in cal_keys])
    meas_cal = measured_profiles(powers_cal, l2.patterns)
    rankings: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {}
    times: dict[str, float] = {}  # seconds per test sample (fits and training included)
    totals: dict[str, float] = {}  # seconds per method
    last_fit: dict = {}
    last_model = None

    def ue_azimuths(keys):
        """UE azimuth [deg] from the (last) GPS fix of each (scenario, row)."""
        return np.array(
            [
                ue_azimuth_deg(
                    ds_of[n].ue_latlon_deg[r].reshape(-1, 2)[-1:],
                    ds_of[n].site.bs_latlon_deg,
                    ds_of[n].site.bs,
                )[0]
                for n, r in keys
            ]
        )

    def from_profiles(prof):
        return rank_from_profiles(prof, l2.patterns), rank_from_profiles(prof, l1.patterns)

    n_twins = max(len(twins), 1)
    for mode in ("point", "mesh"):
        if sim_seconds[mode] > 0:
            times[f"dt_{mode}"] = (sim_seconds["twin"] + sim_seconds[mode]) / n_twins
    if "gps_los" in cfg.methods:
        t0 = time.perf_counter()
        az = ue_azimuths(test_keys)
        rankings["gps_los"] = [(gps_los_ranking(az, l2), gps_los_ranking(az, l1))]
        totals["gps_los"] = time.perf_counter() - t0
        times["gps_los"] = totals["gps_los"] / len(test_keys)
    for mode, prof in (("point", point_prof), ("mesh", mesh_prof)):
        base, adapt, beams = f"dt_{mode}", f"dt_{mode}_adapt", f"dt_{mode}_adapt_beams"
        if not {base, adapt, beams} & set(cfg.methods):
            continue
        test_prof = np.stack([prof[k] for k in test_keys])
        if base in cfg.methods:
            if mode == "point":
                rankings[base] = [from_profiles(test_prof)]
            else:
                rankings[base] = [
                    (
                        np.stack([mesh_rank[k] for k in test_keys]),
                        np.stack([mesh_l1_rank[k] for k in test_keys]),
                    )
                ]
        cal_prof = np.stack([prof[k] for k in cal_keys])
        from meshtwin.adapt.linear import fit_beam_linear, fit_linear

        for key in (adapt, beams):
            if key not in cfg.methods:
                continue
            t0 = time.perf_counter()
            fits = [
                fit_linear(
                    cal_prof,
                    meas_cal,
                    "sgd",
                    config={"mode": mode},
                    epochs=cfg.sgd_epochs,
                    seed=seed,
                )
                if key == adapt
                else fit_beam_linear(
                    cal_prof, powers_cal, l2.patterns, config={"mode": mode}, seed=seed
                )
                for seed in range(cfg.seeds)
            ]
            rankings[key] = [from_profiles(f.apply(test_prof)) for f in fits]
            totals[key] = time.perf_counter() - t0
            times[key] = totals[key] / (cfg.seeds * len(test_keys))
            fit = fits[-1]
            how = (
                ""
                if key == adapt
                else f", ridge {[f.summary['ridge'] for f in fits]} by cross-validation"
            )
            log(
                f"{key}: M fitted on {fit.summary['samples']} calibration samples{how} "
                f"({'' if key == adapt else 'beam '}MSE {fit.summary['loss_identity']:.4f} -> "
                f"{fit.summary['loss_final']:.4f})"
            )
            if key == adapt:
                last_fit[mode] = fit
    if "dt_mesh_calibrated" in cfg.methods:
        from meshtwin.adapt.materials import CalibrationSample, fit_materials
        from meshtwin.propagation.sionna_mesh import MeshConfig, MeshSimulator

        t0 = time.perf_counter()
        pick = cal_keys[:: max(1, len(cal_keys) // max(cfg.material_samples, 1))][
            : cfg.material_samples
        ]
        samples = [CalibrationSample(twins[k], ds_of[k[0]].powers[k[1]]) for k in pick]
        mfit = fit_materials(samples, l2, iterations=cfg.material_iterations)
        mfit.save(out / "materials.json")
        log(
            f"dt_mesh_calibrated: materials fitted on {len(samples)} samples, loss "
            f"{mfit.loss_curve[0]:.2f} -> {mfit.loss_curve[-1]:.2f} dB^2"
        )
        ranks = []
        mesh_cfg = MeshConfig(
            max_depth=cfg.mesh_max_depth, samples_per_src=cfg.mesh_samples_per_src
        )
        l1_ranks = []
        from meshtwin.propagation.sionna_mesh import UEInsideMeshError

        for k in wrap(test_keys, desc="calibrated mesh"):
            try:
                sim = MeshSimulator(twins[k], l2, l1, mesh_cfg, mfit.materials, mfit.gain_db)
                res = sim.simulate()
            except UEInsideMeshError:  # same fallback as dt_mesh (counted there)
                res = None
            if res is None or res.num_paths == 0:
                ranks.append(mesh_rank[k])
                l1_ranks.append(mesh_l1_rank[k])
                continue
            ranks.append(np.argsort(-res.l2_powers, kind="stable"))
            l1_ranks.append(np.argsort(-res.l1_powers, kind="stable"))
        rankings["dt_mesh_calibrated"] = [(np.stack(ranks), np.stack(l1_ranks))]
        totals["dt_mesh_calibrated"] = time.perf_counter() - t0
        times["dt_mesh_calibrated"] = totals["dt_mesh_calibrated"] / len(test_keys)
    if "end_to_end" in cfg.methods:
        from meshtwin.baselines import end_to_end as e2e

        t0 = time.perf_counter()
        train_keys = [(s.name, int(r)) for s in scen if s.seen for r in s.train] + cal_keys

        def batch(keys):
            paths = [ds_of[n].image_paths[r][-1] for n, r in keys]
            return e2e.prepare_images(paths, cfg.e2e_image_size), ue_azimuths(keys)

        x_tr, az_tr = batch(train_keys)
        y_tr = measured_profiles(np.stack([ds_of[n].powers[r] for n, r in train_keys]), l2.patterns)
        x_te, az_te = batch(test_keys)
        rankings["end_to_end"] = []
        for seed in range(cfg.seeds):
            model = e2e.train_end_to_end(
                x_tr,
                az_tr,
                y_tr,
                e2e.E2EConfig(image_size=cfg.e2e_image_size, epochs=cfg.e2e_epochs, seed=seed),
            )
            rankings["end_to_end"].append(from_profiles(model.predict(x_te, az_te)))
            last_model = (model, x_te, az_te)
            log(
                f"end_to_end: seed {seed}: trained on {len(train_keys)} samples, final loss "
                f"{model.loss_curve[-1]:.4f}"
            )
        totals["end_to_end"] = time.perf_counter() - t0
        times["end_to_end"] = totals["end_to_end"] / (cfg.seeds * len(test_keys))
    timings["methods"] = sum(totals.values())

    # --- scores -------------------------------------------------------------------------------
    results = _score(scen, rankings, powers_test, groups, l1, l2, evaluate_rankings)
    results["method_seconds_per_test_sample"] = times
    results["timings_s"] = dict(timings, total=time.perf_counter() - t_start)
    results["config"] = dataclasses.asdict(cfg)
    results["calibration"] = {n: len(v) for n, v in calib.items()}
    results["fallbacks"] = flags
    validate_results(results)
    out.mkdir(parents=True, exist_ok=True)
    if twins:
        _explain(scen, twins, test_keys, point_prof, mesh_prof, last_fit, last_model, l2, out, cfg)
    with atomic_write(out / "results.json") as f:
        json.dump(results, f, indent=1)
    from meshtwin.report import write_report

    write_report(results, out)
    return results


def _explain(scen, twins, test_keys, point_prof, mesh_prof, last_fit, last_model, l2, out, cfg):
    """The explainability figure of the first unseen test sample whose UE the twin sees."""
    from PIL import Image

    from meshtwin.explain import explain_sample
    from meshtwin.tasks import measured_profiles

    ds_of = {s.name: s.ds for s in scen}
    order = sorted(
        range(len(test_keys)), key=lambda i: next(s.seen for s in scen if s.name == test_keys[i][0])
    )
    pick = next((i for i in order if twins[test_keys[i]].ue_seen), order[0])
    name, row = test_keys[pick]
    ds = ds_of[name]
    profiles = {
        "measured (Eq. 1)": measured_profiles(ds.powers[row][None], l2.patterns)[0],
        "DT point": point_prof[test_keys[pick]],
    }
    if test_keys[pick] in mesh_prof:
        profiles["DT mesh"] = mesh_prof[test_keys[pick]]
    if "point" in last_fit:
        profiles["DT-Adapt (point)"] = last_fit["point"].apply(point_prof[test_keys[pick]][None])[0]
    if last_model is not None:
        model, x_te, az_te = last_model
        profiles["end-to-end"] = model.predict(x_te[pick : pick + 1], az_te[pick : pick + 1])[0]
    mesh_res = None
    if any(m.startswith("dt_mesh") for m in cfg.methods):
        from meshtwin.propagation.sionna_mesh import MeshConfig, MeshSimulator

        mesh_res = MeshSimulator(
            twins[test_keys[pick]],
            ds.site.l2,
            ds.site.l1,
            MeshConfig(max_depth=cfg.mesh_max_depth, samples_per_src=cfg.mesh_samples_per_src),
        ).simulate()
    with Image.open(ds.image_paths[row][-1]) as im:
        rgb = np.asarray(im.convert("RGB"))
    explain_sample(
        twins[test_keys[pick]],
        rgb,
        profiles,
        out,
        mesh_res,
        title=f"{name}, sample {int(ds.index[row])}",
    )


def _score(scen, rankings, powers, groups, l1, l2, evaluate_rankings) -> dict:
    names = {s.short: s.name for s in scen}
    results = {
        "scenarios": {s.name: {"seen": bool(s.seen), "n_test": int(s.test.size)} for s in scen},
        "dba": {},
        "dba_std": {},
        "l1_accuracy": {},
        "l1_accuracy_std": {},
        "l2_power_loss_db": {},
        "l2_topk_accuracy": {},
    }
    for method, runs in rankings.items():
        scores = [
            evaluate_rankings(r2, r1, powers, l1.patterns, l2.patterns, groups) for r2, r1 in runs
        ]
        dba = {}
        dba_std = {}
        for g in [*names, "overall"]:
            key = names.get(g, g)
            m, s = _stats([sc["dba"][g] for sc in scores])
            dba[key], dba_std[key] = m, s
        results["dba"][method] = dba
        results["dba_std"][method] = dba_std
        t1 = _stats([sc["l1_top1"] for sc in scores])
        t2 = _stats([sc["l1_top2"] for sc in scores])
        results["l1_accuracy"][method] = {"top1": t1[0], "top2": t2[0]}
        results["l1_accuracy_std"][method] = {"top1": t1[1], "top2": t2[1]}
        results["l2_topk_accuracy"][method] = {
            f"top{k}": _stats([sc[f"l2_top{k}"] for sc in scores])[0] for k in (1, 2, 3)
        }
        per = {}
        for short, name in names.items():
            sel = groups == short
            cells = [
                evaluate_rankings(r2[sel], r1[sel], powers[sel], l1.patterns, l2.patterns)[
                    "l2_power_loss_db"
                ]
                for r2, r1 in runs
            ]
            per[name] = {
                q: [float(np.mean([c[q][k] for c in cells])) for k in range(3)]
                for q in ("p50", "p95")
            }
        results["l2_power_loss_db"][method] = per
    return results


def validate_results(results: dict) -> None:
    """Check that results.json has the documented shape; raise ValueError naming what is wrong.

    Shape: ``{"scenarios": {name: {"seen": bool, "n_test": int}}, "dba": {method: {scenario: x,
    "overall": x}}, "l1_accuracy": {method: {"top1": x, "top2": x}}, "l2_power_loss_db":
    {method: {scenario: {"p50": [t1, t2, t3], "p95": [t1, t2, t3]}}}}`` (extra keys allowed),
    with method keys from :data:`METHODS`, DBA and accuracies in [0, 1] and losses >= 0.
    """
    for key in ("scenarios", "dba", "l1_accuracy", "l2_power_loss_db"):
        if key not in results:
            raise ValueError(f"results: missing key {key!r}")
    names = set(results["scenarios"])
    for name, v in results["scenarios"].items():
        if not isinstance(v.get("seen"), bool) or not isinstance(v.get("n_test"), int):
            raise ValueError(f"results.scenarios[{name!r}]: expected seen (bool), n_test (int)")
    for table in ("dba", "l1_accuracy", "l2_power_loss_db"):
        for method, cell in results[table].items():
            if method not in METHODS:
                raise ValueError(f"results.{table}: unknown method {method!r}")
            if table == "dba":
                if set(cell) != names | {"overall"}:
                    raise ValueError(f"results.dba[{method!r}]: keys {sorted(cell)}")
                vals = list(cell.values())
            elif table == "l1_accuracy":
                if set(cell) != {"top1", "top2"}:
                    raise ValueError(f"results.l1_accuracy[{method!r}]: keys {sorted(cell)}")
                vals = list(cell.values())
            else:
                if set(cell) != names:
                    raise ValueError(f"results.l2_power_loss_db[{method!r}]: keys {sorted(cell)}")
                vals = []
                for sc, q in cell.items():
                    if set(q) != {"p50", "p95"} or any(len(q[p]) != 3 for p in q):
                        raise ValueError(f"results.l2_power_loss_db[{method!r}][{sc!r}]: shape")
                    vals += [x for p in q.values() for x in p]
                if any(not x >= 0 for x in vals):
                    raise ValueError(f"results.l2_power_loss_db[{method!r}]: negative loss")
                continue
            if any(not 0.0 <= x <= 1.0 for x in vals):
                raise ValueError(f"results.{table}[{method!r}]: values outside [0, 1]")

"""The benchmark protocol: its configuration, the data, the splits, the calibration draw and the
paper's own numbers (see ``compare/README.md``).

:func:`prepare_data` generates (or reuses) the synthetic scenarios, splits each by pass into train
and test (the unseen scenario into calibration pool and test) and draws the calibration set, half
of it from the unseen scenario. All draws come from one ``numpy.random.default_rng(0)`` in a fixed
order (splits in scenario order, then the calibration), so a rerun selects the same samples.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from meshtwin.constants import MEASUREMENT_SUBCARRIERS, UE_TRACK_FIXES

__all__ = [
    "DATA_SPLITS",
    "DEMO_METHODS",
    "EVAL_SEED_OFFSET",
    "PAPER_NUMBERS",
    "SCENARIO_SETS",
    "SCENARIO_SET_HELP",
    "BenchmarkConfig",
    "BenchmarkData",
    "SampleKey",
    "ScenarioSplit",
    "data_folder",
    "data_seed",
    "demo_config",
    "draw_calibration",
    "prepare_data",
    "scenario_files",
    "split_scenario",
]

#: A test or calibration sample: (scenario name, row of its dataset).
SampleKey = tuple[str, int]

#: Seed of the split and calibration draws.
PROTOCOL_SEED = 0

#: The data splits a run can be made on (``compare/README.md``, "Development and evaluation"):
#: ``"dev"``, each scenario generated with its file's own seed, the data every earlier release
#: was tuned and debugged on and on which every threshold, gate, prior and decision rule is
#: tuned; ``"eval"``, the same scenarios generated with the seed plus :data:`EVAL_SEED_OFFSET`,
#: which no tuning run uses: the held-out data that the reported numbers come from.
DATA_SPLITS = ("dev", "eval")

#: Added to a scenario file's seed for its evaluation data (``split="eval"``). Scenario seeds are
#: 31-34 (and their harsh twins); 10 000 keeps every evaluation seed apart from every scenario's
#: development seed and from the extra development worlds' seeds
#: (:data:`DEV_WORLD_SEED_OFFSET`).
EVAL_SEED_OFFSET = 10_000

#: Added to a scenario file's seed, with k = 1, 2, ..., for extra development worlds of a seen
#: scenario (``meshtwin synth SCENARIO --seed SEED+20000+k``): more tuning data that never
#: overlaps the evaluation data.
DEV_WORLD_SEED_OFFSET = 20_000


def data_seed(scenario_seed: int, split: str) -> int:
    """The seed a scenario's data of ``split`` is generated with (:data:`DATA_SPLITS`).

    Examples
    --------
    >>> data_seed(31, "dev"), data_seed(31, "eval")
    (31, 10031)
    """
    if split not in DATA_SPLITS:
        raise ValueError(f"split: expected one of {list(DATA_SPLITS)}, got {split!r}")
    return int(scenario_seed) + (EVAL_SEED_OFFSET if split == "eval" else 0)


def data_folder(out: str | Path, split: str) -> Path:
    """Where a run keeps its generated data of ``split``: ``OUT/data`` (dev), ``OUT/data-eval``."""
    return Path(out) / ("data" if split == "dev" else f"data-{split}")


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
        Samples per scenario before thinning (None: the scenario's own ``num_samples``).
    stride : int
        Keep every ``stride``-th of those samples (1: all): fewer samples that still cover every
        pass of the scenario (each sample is the one the full scenario would have).
    image_size : (width, height) or None
        Image size override [px].
    ground_truth_samples_per_src, ground_truth_max_depth : int or None
        Overrides of the ground-truth ray tracing (tiny test runs only; None keeps the
        scenario's settings).
    test_pass_share : float
        Share of a seen scenario's passes held out for testing (at least one pass).
    unseen_calibration_pass_share : float
        Share of the unseen scenario's passes reserved for calibration (never tested on).
    calibration : int
        Calibration samples, half from the unseen scenario.
    site_samples : int or None
        Labelled samples per scenario that the site-trained rows (``gps_knn``, ``gps_mlp``)
        train on: the first N of the scenario's train split and calibration samples, in time
        order (``compare/data_efficiency.py``); None: all of them.
    seeds : int
        Repeats of the stochastic methods (seeds ``0 .. seeds - 1``); with the noisy perception
        also the perception's draws, so that every twin row is a mean and a standard deviation
        over the seeds (:func:`meshtwin.benchmark.twins.twin_seeds`).
    split : {"dev", "eval"}
        The data the run is made on (:data:`DATA_SPLITS`): development data (the scenario
        files' seeds; tune here) or held-out evaluation data (report here).
    perception : str
        ``"oracle"`` or ``"noisy"`` (with ``noise``).
    noise : str
        Noise preset of the noisy perception.
    mesh_max_depth, mesh_samples_per_src : int
        Mesh-mode path solver: interactions per path and rays per UE.
    mesh_completion : {"amodal", "visible"}
        Meshing of the mesh rows' twins: objects completed from class priors (vehicles as
        class-size boxes, facades over hidden columns) or the visible surface only
        (:class:`~meshtwin.reconstruct.meshing.MeshingConfig`). ``dt_mesh_frame`` always uses the
        visible per-frame twin.
    mesh_ue_body : bool
        Add the UE's own car below its antenna to the mesh rows' twins.
    mesh_ue_from_image : bool
        Place the mesh rows' UE antenna on the camera ray through its identified car (the
        direction from the image, the range from the GPS fix).
    mesh_recall_frames : int
        The mesh rows' twins recall the static objects (buildings, poles, trees, signs) their
        frame's perception missed from this many of the latest earlier frames of the dataset
        (:func:`meshtwin.sitetwin.recall.recall_static`; no look-ahead; 0: none).
    mesh_gps_track_fixes : int
        The mesh rows' twins place the UE at a constant-velocity fit through this many latest
        GPS fixes of its pass (:func:`meshtwin.ue_track.track_for_row`; no look-ahead; 1: the
        sample's own fix, as GPS-LoS and the point twin use it).
    mesh_subcarriers : int
        Frequencies the mesh mode averages its beam powers over, across
        :data:`~meshtwin.constants.MEASUREMENT_BANDWIDTH_HZ` (as the receiver measures them);
        1: the narrowband power at the carrier (the first release).
    mesh_combining : {"incoherent", "coherent"}
        How the mesh rows add paths up in a beam
        (:attr:`~meshtwin.propagation.sionna_mesh.MeshSimConfig.combining`): ``"incoherent"``
        (default), the expected beam power over unknown path phases, since a reconstructed
        twin's geometry is off by far more than a wavelength; ``"coherent"``, the exact-geometry
        sum (the first releases). The ``dt_mesh_coherent`` ablation row always adds coherently.
    material_samples, material_iterations : int
        Calibration samples and Adam steps of the material fit.
    e2e_image_size : (height, width)
        End-to-end network input size [px].
    e2e_epochs : int
    sgd_epochs : int
        Epochs of the SGD fit of M.
    workers : int or None
        Worker processes of the Dask LocalCluster of the run's per-sample work (generation and
        twins; default one per CPU core, 1: in this process).
    scheduler : str or None
        Address of a running Dask scheduler to use instead of a LocalCluster.
    gather : bool
        Workers return generated files for this process to write (no shared filesystem).
    methods : tuple of str or None
        Method names of :mod:`meshtwin.benchmark.methods` to run; None runs every registered
        method (results.json records the resolved tuple).
    resume : bool
        Load the stages an earlier run in the same folder finished and kept (the twin stage,
        each method's rankings; :mod:`meshtwin.benchmark.resume`), where they were computed
        under the same settings, data and code. False recomputes every stage (and keeps the
        new ones). Either way the results are the same.
    """

    scenarios: tuple[str, ...]
    samples_per_scenario: int | None = None
    stride: int = 1
    image_size: tuple[int, int] | None = None
    ground_truth_samples_per_src: int | None = None
    ground_truth_max_depth: int | None = None
    test_pass_share: float = 0.3
    unseen_calibration_pass_share: float = 0.2
    calibration: int = 100
    site_samples: int | None = None
    seeds: int = 3
    split: str = "dev"
    perception: str = "noisy"
    noise: str = "mild"
    mesh_max_depth: int = 2
    mesh_samples_per_src: int = 200_000
    mesh_completion: str = "amodal"
    mesh_ue_body: bool = True
    mesh_ue_from_image: bool = True
    mesh_recall_frames: int = 2
    mesh_gps_track_fixes: int = UE_TRACK_FIXES
    mesh_subcarriers: int = MEASUREMENT_SUBCARRIERS
    mesh_combining: str = "incoherent"
    material_samples: int = 10
    material_iterations: int = 15
    e2e_image_size: tuple[int, int] = (128, 224)
    e2e_epochs: int = 15
    sgd_epochs: int = 3000
    workers: int | None = None
    scheduler: str | None = None
    gather: bool = False
    methods: tuple[str, ...] | None = None
    resume: bool = True

    def cluster_config(self):
        """Where the run's per-sample tasks run (:class:`meshtwin.parallel.ClusterConfig`)."""
        from meshtwin.parallel import ClusterConfig

        return ClusterConfig(workers=self.workers, scheduler=self.scheduler, gather=self.gather)


#: Shipped scenario sets: folder under ``scenes/`` (``""`` is ``scenes/`` itself).
#: ``consumer-gps``: the previous default, with consumer-GNSS noise and no deployment error (the
#: camera and heading perfectly known). ``uniform``: the default scenarios without their world
#: variety (every vehicle its class's one box, streets perpendicular to the boresight, the
#: antenna over its car's middle), for the variety ablation.
SCENARIO_SETS = {
    "default": "",
    "consumer-gps": "consumer-gps",
    "ideal": "ideal",
    "harsh": "harsh",
    "uniform": "uniform",
}


#: The ``--set`` help of the commands that take a shipped set.
SCENARIO_SET_HELP = (
    "shipped scenario set: default (scenes/, like the real DeepSense scenarios: DGPS fixes, "
    "an installed heading, camera and codebook that differ from the site file), consumer-gps "
    "(scenes/consumer-gps/, the previous default: consumer GNSS, no deployment error), ideal "
    "(scenes/ideal/, the default ones without any GPS or deployment error), harsh "
    "(scenes/harsh/, the first release's harder scenarios with the 3GPP codebook) or uniform "
    "(scenes/uniform/, the consumer-gps ones without their world variety)"
)


def scenario_files(scenario_set: str = "default") -> tuple[str, ...]:
    """The four shipped scenario files of a set (``scenes/synth31..34.json`` next to the
    package; ``"harsh"``: ``scenes/harsh/``, the first release's harder scenarios with the 3GPP
    codebook)."""
    if scenario_set not in SCENARIO_SETS:
        raise ValueError(
            f"scenario set: expected one of {list(SCENARIO_SETS)}, got {scenario_set!r}"
        )
    root = Path(__file__).resolve().parents[2] / "scenes" / SCENARIO_SETS[scenario_set]
    files = tuple(str(p) for p in sorted(root.glob("synth*.json")))
    if not files:
        raise FileNotFoundError(f"no scenario files in {root}")
    return files


#: ``meshtwin demo`` keeps every DEMO_STRIDE-th sample of each scenario (50 of 600): every pass
#: is still represented, and the demo finishes in about 8 minutes from nothing on 2 cores.
DEMO_STRIDE = 12

#: The rows ``meshtwin demo`` runs: every kind of method once (the references, the end-to-end
#: network, the paper's point twin and its M, the mesh twin, its hedged ranking and its
#: beam-power M, the site-trained position models). Left to the full benchmark
#: (``compare/paper_tables.py``): the ablations ``dt_mesh_frame`` (a second trace per twin) and
#: ``dt_mesh_coherent``, the other two adaptations, and ``dt_mesh_calibrated`` (a
#: differentiable-RT fit and a re-trace of every test twin per seed: more than half of the
#: demo's time before).
DEMO_METHODS = (
    "ceiling",
    "gps_los",
    "gps_los_track",
    "end_to_end",
    "dt_point",
    "dt_point_adapt",
    "dt_mesh",
    "dt_mesh_hedged",
    "dt_mesh_adapt_beams",
    "gps_knn",
    "gps_mlp",
)


def demo_config(scenario_set: str = "default") -> BenchmarkConfig:
    """The small benchmark of ``meshtwin demo``: :data:`DEMO_METHODS` on the four scenarios of
    a set thinned to every :data:`DEMO_STRIDE`-th sample (every pass represented) at 320x180,
    two seeds (each a perception draw too); about 8 minutes on a 2-core CPU from nothing, less
    with its data kept."""
    return BenchmarkConfig(
        scenarios=scenario_files(scenario_set),
        stride=DEMO_STRIDE,
        # the twin measures beam power as the set's receiver does: wideband in the default set,
        # at the carrier in the harsh set (its scenarios' radio.subcarriers is 1)
        mesh_subcarriers=MEASUREMENT_SUBCARRIERS if scenario_set != "harsh" else 1,
        image_size=(320, 180),
        calibration=30,
        seeds=2,
        mesh_samples_per_src=50_000,
        material_samples=6,
        material_iterations=8,
        e2e_image_size=(64, 112),
        e2e_epochs=5,
        sgd_epochs=1000,
        methods=DEMO_METHODS,
    )


@dataclasses.dataclass(frozen=True, eq=False)
class ScenarioSplit:
    """One scenario's dataset and its split by pass.

    Attributes
    ----------
    name : str
        Scenario name (``"synth31"``).
    short : str
        Its group label in the scores (the last two digits, ``"31"``).
    seen : bool
        Whether its samples may be trained on.
    ds : Dataset
    train, test, calib_pool : ndarray of int, shape (n,)
        Dataset rows: training rows (empty when unseen), test rows, and the rows the
        calibration set is drawn from (everything that is not test).
    data_seed : int or None
        The seed its data were generated with (:func:`data_seed`), where known.
    """

    name: str
    short: str
    seen: bool
    ds: object
    train: NDArray
    test: NDArray
    calib_pool: NDArray
    data_seed: int | None = None


def split_scenario(name: str, seen: bool, ds, cfg: BenchmarkConfig, rng) -> ScenarioSplit:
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
    return ScenarioSplit(name, short, seen, ds, train, test, other)


def draw_calibration(scen: list[ScenarioSplit], n: int, rng) -> dict[str, NDArray]:
    """Draw ``n`` calibration rows: half from the unseen scenario(s), the rest spread evenly
    over the seen ones (each capped by its pool). Returns {scenario name: sorted rows}."""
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


@dataclasses.dataclass(frozen=True, eq=False)
class BenchmarkData:
    """Everything the methods see: the splits, the calibration set and the codebooks.

    Attributes
    ----------
    scenarios : tuple of ScenarioSplit
    calibration : dict of str -> ndarray of int
        Calibration rows per scenario.
    test_keys, cal_keys : tuple of SampleKey
        The test and calibration samples, in a fixed order (scenario order, then row).
    powers_test : ndarray, shape (num_test, 64)
        Measured linear L2 powers of the test samples (NaN = missing).
    powers_cal : ndarray, shape (num_cal, 64)
    groups : ndarray of str, shape (num_test,)
        Group label (:attr:`ScenarioSplit.short`) of each test sample.
    l2, l1 : Codebook
        The site's codebooks (64 narrow, 6 wide beams).
    """

    scenarios: tuple[ScenarioSplit, ...]
    calibration: dict
    test_keys: tuple[SampleKey, ...]
    cal_keys: tuple[SampleKey, ...]
    powers_test: NDArray
    powers_cal: NDArray
    groups: NDArray
    l2: object
    l1: object

    def dataset(self, name: str):
        """The :class:`~meshtwin.data.Dataset` of scenario ``name``."""
        return next(s.ds for s in self.scenarios if s.name == name)

    def powers(self, key: SampleKey) -> NDArray:
        """Measured linear L2 powers (64,) of one sample."""
        return self.dataset(key[0]).powers[key[1]]

    def ue_azimuths_deg(self, keys, track_fixes: int = 1) -> NDArray:
        """UE azimuth [deg] in the BS frame from the (last) GPS fix of each sample, or from a
        constant-velocity fit through the ``track_fixes`` latest fixes of its pass
        (:func:`meshtwin.ue_track.track_for_row`): (n,)."""
        from meshtwin.baselines.gps_los import ue_azimuth_deg
        from meshtwin.ue_track import track_for_row

        out = []
        for name, row in keys:
            ds = self.dataset(name)
            fix = track_for_row(ds, row, track_fixes)[0][None]
            out.append(ue_azimuth_deg(fix, ds.site.bs_latlon_deg, ds.site.bs)[0])
        return np.array(out)


def _scenario_for_run(path: str, cfg: BenchmarkConfig):
    """A scenario file with the run's size and ground-truth overrides applied."""
    from meshtwin.synth.scenario import load_scenario

    s = load_scenario(path)
    changes = {}
    if cfg.split != "dev":
        changes["seed"] = data_seed(s.seed, cfg.split)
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
    return s


def prepare_data(
    cfg: BenchmarkConfig, out: str | Path, log: Callable[[str], None] = print, cluster=None
) -> BenchmarkData:
    """Generate (or reuse, from ``out/data``) every scenario, split it and draw the calibration.

    Parameters
    ----------
    cfg : BenchmarkConfig
    out : path-like
        Run folder; the datasets live in ``out/data/<scenario>`` (``out/data-eval/<scenario>``
        for the evaluation split: :func:`data_folder`).
    log : callable
        Receives one line per scenario.
    cluster : meshtwin.parallel.Cluster, optional
        Where the samples are generated (default: the run's :meth:`BenchmarkConfig.cluster_config`,
        opened for this call).
    """
    from meshtwin.data import read_scenario
    from meshtwin.synth.generate import generate_scenario

    data_seed(0, cfg.split)  # a named error for an unknown split
    rng = np.random.default_rng(PROTOCOL_SEED)
    scen: list[ScenarioSplit] = []
    for path in cfg.scenarios:
        s = _scenario_for_run(path, cfg)
        folder = data_folder(out, cfg.split) / s.name
        thin = f" (every {cfg.stride}th of {s.num_samples})" if cfg.stride > 1 else ""
        log(
            f"data: {s.name}: {len(range(0, s.num_samples, cfg.stride))} samples{thin} at "
            f"{s.image.width_px}x{s.image.height_px} ({'seen' if s.seen else 'unseen'}, "
            f"{cfg.split} data, seed {s.seed}) -> {folder}"
        )
        summary = generate_scenario(
            s, folder, cluster=cluster or cfg.cluster_config(), stride=cfg.stride, log=log
        )
        if summary["written"]:
            log(
                f"data: {s.name}: generated {summary['written']} samples "
                f"({summary['samples_per_minute']:.0f}/min)"
            )
        split = split_scenario(s.name, s.seen, read_scenario(folder), cfg, rng)
        scen.append(dataclasses.replace(split, data_seed=int(s.seed)))
    calib = draw_calibration(scen, cfg.calibration, rng)
    test_keys = tuple((s.name, int(r)) for s in scen for r in s.test)
    cal_keys = tuple((name, int(r)) for name, rows in calib.items() for r in rows)
    ds_of = {s.name: s.ds for s in scen}
    site = scen[0].ds.site
    return BenchmarkData(
        scenarios=tuple(scen),
        calibration=calib,
        test_keys=test_keys,
        cal_keys=cal_keys,
        powers_test=np.stack([ds_of[n].powers[r] for n, r in test_keys]),
        powers_cal=np.stack([ds_of[n].powers[r] for n, r in cal_keys]),
        groups=np.array([next(s.short for s in scen if s.name == n) for n, _ in test_keys]),
        l2=site.l2,
        l1=site.l1,
    )

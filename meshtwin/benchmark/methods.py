"""The benchmark's methods, one registration each.

A method is a :class:`Method`: a ``name`` (its key in ``results.json``), a table ``label``, what it
is ``trained_on`` and whether it is ``stochastic`` (repeated over the run's seeds, reported as
mean and standard deviation), and ``predict(ctx, seed) -> Prediction``, which ranks the L2 and L1
beams of every test sample. Adding a method is one :func:`register` call::

    @register("my_method", label="My method", trained_on="calibration", stochastic=False)
    def _my_method(ctx: MethodContext, seed: int) -> Prediction:
        ...

Registration order is table order. The built-in methods:

============================  ==========================================================
``ceiling``                   not a method: the true world's noise-free beam powers
                              (synthetic data), the best possible ranking
``gps_los``                   GPS-LoS: pattern value at the UE's GPS azimuth
``gps_los_track``             GPS-LoS at a constant-velocity fit of the pass's latest fixes
``end_to_end``                ResNet-18 + GPS network trained on train + calibration
``dt_point``                  the paper's point-reflector twin, Eq. 2
``dt_point_adapt``            ... with the linear map M fitted on the calibration set
``dt_point_adapt_beams``      ... with M fitted to the measured beam powers (ours)
``dt_mesh``                   Sionna RT on the mesh twin (its paths' beam powers added
                              incoherently, ``BenchmarkConfig.mesh_combining``); the
                              twin's objects completed from class priors and the UE's car
                              added (``BenchmarkConfig.mesh_completion``, ``mesh_ue_body``),
                              its UE at the GPS track fit (``mesh_gps_track_fixes``)
``dt_mesh_frame``             the ablation: the per-frame twin of visible surfaces only
``dt_mesh_coherent``          the ablation: ``dt_mesh``'s paths added coherently
``dt_mesh_hedged``            ``dt_mesh``'s paths, the top 3 chosen for the expected DBA over
                              random path phases (covers a fading line of sight)
``dt_mesh_adapt``             the mesh twin's profile with M, Eq. 2
``dt_mesh_adapt_beams``       ... with M fitted to the measured beam powers (ours)
``dt_mesh_calibrated``        the mesh twin with per-class materials and gains fitted
                              through Sionna RT's gradients on calibration samples
============================  ==========================================================

The ``*_adapt`` rows are the paper's map (SGD to the measured profiles of Eq. 1); the
``*_adapt_beams`` rows are :func:`meshtwin.adapt.linear.fit_beam_linear` (closed form to the
measured beam powers, ridge toward the identity chosen by cross-validation), which avoids the
Eq. 1 target's bias.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from meshtwin.benchmark.protocol import BenchmarkConfig, BenchmarkData
from meshtwin.benchmark.twins import TwinPredictions, mesh_sim_config

__all__ = [
    "TRAINED_ON",
    "TWIN_KINDS",
    "Method",
    "MethodContext",
    "MethodRankings",
    "Prediction",
    "Rankings",
    "get_method",
    "method_names",
    "register",
    "run_method",
]

#: Which twin simulation a method needs: none, the point mode, the mesh mode of the run's
#: (completed) twin, the mesh mode of the per-frame visible-surface twin, or the mesh mode of
#: the completed twin on the calibrated site (:mod:`meshtwin.benchmark.site_calibration`).
TWIN_KINDS = ("", "point", "mesh", "mesh_frame", "mesh_calsite")

#: What a method may be trained or fitted on.
TRAINED_ON = ("nothing", "calibration", "train+calibration")


@dataclasses.dataclass(frozen=True, eq=False)
class Rankings:
    """Beams of every test sample ranked best first.

    Attributes
    ----------
    l2 : ndarray of int, shape (num_test, 64)
    l1 : ndarray of int, shape (num_test, 6)
    """

    l2: NDArray
    l1: NDArray


@dataclasses.dataclass(frozen=True, eq=False)
class Prediction:
    """One run of a method: its rankings and, optionally, what it fitted (a linear map, a
    network) for the report's explainability figure."""

    rankings: Rankings
    artefact: object = None


@dataclasses.dataclass(frozen=True, eq=False)
class MethodContext:
    """What a method's ``predict`` may use.

    Attributes
    ----------
    cfg : BenchmarkConfig
    data : BenchmarkData
    twins : tuple of TwinPredictions, or None
        One per perception seed (:func:`~meshtwin.benchmark.twins.twin_seeds`); None when no
        twin method runs.
    out : Path
        Run folder (for fitted parameters written beside the results).
    log : callable
    wrap : callable
        ``wrap(iterable, desc=...)`` progress wrapper.
    cache : dict
        Shared between the runs of one method (and across methods), e.g. prepared images.
    cluster : meshtwin.parallel.Cluster or None
        The run's open cluster, for per-sample work a method spreads over its workers (None:
        in this process).
    twins_calsite : tuple of TwinPredictions, or None
        The mesh twins on the calibrated sites, one per perception seed
        (:mod:`meshtwin.benchmark.site_calibration`); None when no ``mesh_calsite`` method runs.
    """

    cfg: BenchmarkConfig
    data: BenchmarkData
    twins: tuple[TwinPredictions, ...] | None
    out: Path
    log: Callable[[str], None]
    wrap: Callable
    cache: dict = dataclasses.field(default_factory=dict)
    cluster: object | None = None
    twins_calsite: tuple[TwinPredictions, ...] | None = None

    def cached(self, key: str, make: Callable[[], object]):
        """``cache[key]``, computed by ``make()`` the first time."""
        if key not in self.cache:
            self.cache[key] = make()
        return self.cache[key]

    def require_twins(self, seed: int = 0, calsite: bool = False) -> TwinPredictions:
        """The twins of perception seed ``seed`` (the only set where the perception has one);
        with ``calsite``, the mesh twins on the calibrated sites."""
        twins = self.twins_calsite if calsite else self.twins
        if twins is None:
            raise RuntimeError("this method needs the twin stage, which did not run")
        if len(twins) == 1:
            return twins[0]
        if not 0 <= seed < len(twins):
            raise ValueError(f"no twins of seed {seed}: the run built seeds 0..{len(twins) - 1}")
        return twins[seed]

    def runs_of(self, method: Method) -> range:
        """The seeds ``method`` runs with: every run seed for a stochastic method and for a twin
        method whose twins differ by seed (noisy perception), else seed 0 alone."""
        if method.stochastic or (method.twin and self.twins is not None and len(self.twins) > 1):
            return range(self.cfg.seeds)
        return range(1)


@dataclasses.dataclass(frozen=True)
class Method:
    """A registered method (see the module docstring).

    Attributes
    ----------
    name : str
        Key in ``results.json``.
    label : str
        Row label of the tables.
    trained_on : str
        One of :data:`TRAINED_ON`.
    stochastic : bool
        Repeated over the run's seeds (a twin method is repeated too, over the perception's
        seeds, when the twins differ by seed).
    twin : str
        One of :data:`TWIN_KINDS`: which twin simulation it needs.
    predict : callable
        ``predict(ctx, seed) -> Prediction``.
    """

    name: str
    label: str
    trained_on: str
    stochastic: bool
    twin: str
    predict: Callable[[MethodContext, int], Prediction]


@dataclasses.dataclass(frozen=True, eq=False)
class MethodRankings:
    """Every run of one method.

    Attributes
    ----------
    name : str
    runs : tuple of Rankings
        One per seed (one for a deterministic method).
    seconds_total : float
        Wall time of its fits, training and predictions [s].
    seconds_per_test_sample : float
        Its cost per test sample and run [s] (for the twin rows: twin building plus
        simulation per twin).
    artefact : object
        The last run's artefact (see :class:`Prediction`).
    """

    name: str
    runs: tuple[Rankings, ...]
    seconds_total: float
    seconds_per_test_sample: float
    artefact: object = None


_REGISTRY: dict[str, Method] = {}


def register(
    name: str, *, label: str, trained_on: str, stochastic: bool, twin: str = ""
) -> Callable[[Callable], Callable]:
    """Register ``predict(ctx, seed) -> Prediction`` as method ``name`` (a decorator)."""
    if trained_on not in TRAINED_ON:
        raise ValueError(f"method {name!r}: trained_on must be one of {TRAINED_ON}")
    if twin not in TWIN_KINDS:
        raise ValueError(f"method {name!r}: twin must be one of {TWIN_KINDS}, got {twin!r}")

    def deco(fn: Callable) -> Callable:
        if name in _REGISTRY:
            raise ValueError(f"method {name!r} is registered twice")
        _REGISTRY[name] = Method(name, label, trained_on, stochastic, twin, fn)
        return fn

    return deco


def method_names() -> tuple[str, ...]:
    """Every registered method, in table order."""
    return tuple(_REGISTRY)


def get_method(name: str) -> Method:
    """The registered method ``name`` (ValueError naming the known ones otherwise)."""
    try:
        return _REGISTRY[name]
    except KeyError:
        raise ValueError(f"unknown method {name!r}; known: {', '.join(_REGISTRY)}") from None


def run_method(method: Method, ctx: MethodContext) -> MethodRankings:
    """Run ``method`` once per seed of :meth:`MethodContext.runs_of` and time it."""
    seeds = ctx.runs_of(method)
    t0 = time.perf_counter()
    preds = [method.predict(ctx, seed) for seed in seeds]
    total = time.perf_counter() - t0
    per_sample = total / (len(preds) * max(len(ctx.data.test_keys), 1))
    if method.twin and method.name == f"dt_{method.twin}":
        per_sample = ctx.require_twins(0).seconds_per_twin(method.twin) or per_sample
    return MethodRankings(
        method.name, tuple(p.rankings for p in preds), total, per_sample, preds[-1].artefact
    )


# --- the built-in methods ----------------------------------------------------------------------


def _from_profiles(profiles: NDArray, data: BenchmarkData) -> Rankings:
    from meshtwin.tasks import rank_from_profiles

    return Rankings(
        rank_from_profiles(profiles, data.l2.patterns),
        rank_from_profiles(profiles, data.l1.patterns),
    )


def _stacked(l2_rank: dict, l1_rank: dict, keys) -> Rankings:
    """Per-sample ranks (dicts keyed by sample) stacked in ``keys`` order."""
    return Rankings(np.stack([l2_rank[k] for k in keys]), np.stack([l1_rank[k] for k in keys]))


def _profiles(ctx: MethodContext, mode: str, keys, seed: int) -> NDArray:
    """Twin profiles (num_keys, 180) of ``mode`` (``"point"`` or ``"mesh"``) of perception seed
    ``seed``."""
    twins = ctx.require_twins(seed)
    table = twins.point_profiles if mode == "point" else twins.mesh_profiles
    return np.stack([table[k] for k in keys])


@register(
    "ceiling", label="ceiling (true noise-free powers)", trained_on="nothing", stochastic=False
)
def _ceiling(ctx: MethodContext, seed: int) -> Prediction:
    """Not a method: the true world's noise-free beam powers ranked (synthetic data only), the
    best any twin can do against the noisy measurements."""
    from meshtwin.benchmark.conditions import noiseless_powers
    from meshtwin.tasks import measured_profiles, rank_from_profiles

    data = ctx.data
    p2 = np.stack([noiseless_powers(data.dataset(n), r) for n, r in data.test_keys])
    l1 = rank_from_profiles(measured_profiles(p2, data.l2.patterns), data.l1.patterns)
    return Prediction(Rankings(np.argsort(-p2, axis=1, kind="stable"), l1))


@register("gps_los", label="GPS-LoS", trained_on="nothing", stochastic=False)
def _gps_los(ctx: MethodContext, seed: int) -> Prediction:
    from meshtwin.baselines.gps_los import gps_los_ranking

    az = ctx.data.ue_azimuths_deg(ctx.data.test_keys)
    return Prediction(Rankings(gps_los_ranking(az, ctx.data.l2), gps_los_ranking(az, ctx.data.l1)))


@register("gps_los_track", label="GPS-LoS-track", trained_on="nothing", stochastic=False)
def _gps_los_track(ctx: MethodContext, seed: int) -> Prediction:
    """GPS-LoS at the UE position the mesh twins use: a constant-velocity fit through the
    latest fixes of the pass (``mesh_gps_track_fixes``), the image not used."""
    from meshtwin.baselines.gps_los import gps_los_ranking

    keys, fixes = ctx.data.test_keys, ctx.cfg.mesh_gps_track_fixes
    az = ctx.data.ue_azimuths_deg(keys, fixes)
    return Prediction(Rankings(gps_los_ranking(az, ctx.data.l2), gps_los_ranking(az, ctx.data.l1)))


def e2e_training_keys(data) -> list:
    """The end-to-end network's training samples: the seen scenarios' train splits and the
    calibration samples, each once (a seen scenario's calibration samples are drawn from its
    train split, so they are not added a second time).

    Parameters
    ----------
    data : BenchmarkData

    Returns
    -------
    list of SampleKey
        Train samples in scenario and row order, then the calibration samples not among them.
    """
    keys = [(s.name, int(r)) for s in data.scenarios if s.seen for r in s.train]
    taken = set(keys)
    return keys + [k for k in data.cal_keys if k not in taken]


def _e2e_batches(ctx: MethodContext):
    """Training and test inputs of the end-to-end network (prepared once per run)."""
    from meshtwin.baselines import end_to_end as e2e
    from meshtwin.tasks import measured_profiles

    data = ctx.data
    train_keys = e2e_training_keys(data)

    def batch(keys):
        paths = [data.dataset(n).image_paths[r][-1] for n, r in keys]
        return e2e.prepare_images(paths, ctx.cfg.e2e_image_size), data.ue_azimuths_deg(keys)

    x_tr, az_tr = batch(train_keys)
    y_tr = measured_profiles(np.stack([data.powers(k) for k in train_keys]), data.l2.patterns)
    x_te, az_te = batch(data.test_keys)
    return x_tr, az_tr, y_tr, x_te, az_te


@register("end_to_end", label="end-to-end", trained_on="train+calibration", stochastic=True)
def _end_to_end(ctx: MethodContext, seed: int) -> Prediction:
    from meshtwin.baselines import end_to_end as e2e

    x_tr, az_tr, y_tr, x_te, az_te = ctx.cached("e2e_batches", lambda: _e2e_batches(ctx))
    cfg = ctx.cfg
    model = e2e.train_end_to_end(
        x_tr,
        az_tr,
        y_tr,
        e2e.E2EConfig(image_size=cfg.e2e_image_size, epochs=cfg.e2e_epochs, seed=seed),
    )
    ctx.log(
        f"end_to_end: seed {seed}: trained on {len(y_tr)} samples, final loss "
        f"{model.loss_curve[-1]:.4f}"
    )
    return Prediction(
        _from_profiles(model.predict(x_te, az_te), ctx.data), artefact=(model, x_te, az_te)
    )


@register("dt_point", label="DT (point)", trained_on="nothing", stochastic=False, twin="point")
def _dt_point(ctx: MethodContext, seed: int) -> Prediction:
    return Prediction(_from_profiles(_profiles(ctx, "point", ctx.data.test_keys, seed), ctx.data))


def _fit_map(ctx: MethodContext, mode: str, target: str, seed: int) -> Prediction:
    """Fit the linear map M on the calibration twins of ``mode`` (``target``: ``"profile"``
    for the paper's SGD to the Eq. 1 profiles, ``"beams"`` for the closed-form beam fit)."""
    from meshtwin.adapt.linear import fit_beam_linear, fit_linear
    from meshtwin.tasks import measured_profiles

    data = ctx.data
    cal_prof = _profiles(ctx, mode, data.cal_keys, seed)
    if target == "profile":
        meas = ctx.cached(
            "measured_cal", lambda: measured_profiles(data.powers_cal, data.l2.patterns)
        )
        fit = fit_linear(
            cal_prof, meas, "sgd", config={"mode": mode}, epochs=ctx.cfg.sgd_epochs, seed=seed
        )
        how = ""
    else:
        fit = fit_beam_linear(
            cal_prof, data.powers_cal, data.l2.patterns, config={"mode": mode}, seed=seed
        )
        how = f", ridge {fit.summary['ridge']} by cross-validation"
    ctx.log(
        f"dt_{mode}_adapt{'' if target == 'profile' else '_beams'}: seed {seed}: M fitted on "
        f"{fit.summary['samples']} calibration samples{how} "
        f"({'' if target == 'profile' else 'beam '}MSE {fit.summary['loss_identity']:.4f} -> "
        f"{fit.summary['loss_final']:.4f})"
    )
    test_prof = _profiles(ctx, mode, data.test_keys, seed)
    return Prediction(_from_profiles(fit.apply(test_prof), data), artefact=fit)


register(
    "dt_point_adapt",
    label="DT-Adapt (point)",
    trained_on="calibration",
    stochastic=True,
    twin="point",
)(lambda ctx, seed: _fit_map(ctx, "point", "profile", seed))
register(
    "dt_point_adapt_beams",
    label="DT-Adapt-beams (point, ours)",
    trained_on="calibration",
    stochastic=True,
    twin="point",
)(lambda ctx, seed: _fit_map(ctx, "point", "beams", seed))


def _alternative(kind: str):
    """``predict`` of a row ranked by one of the twin stage's alternative rankings of the mesh
    rows' paths (:data:`~meshtwin.benchmark.twins.ALTERNATIVE_RANKINGS`)."""

    def predict(ctx: MethodContext, seed: int) -> Prediction:
        l2_rank, l1_rank = ctx.require_twins(seed).alternatives[kind]
        return Prediction(_stacked(l2_rank, l1_rank, ctx.data.test_keys))

    return predict


@register("dt_mesh", label="DT-mesh", trained_on="nothing", stochastic=False, twin="mesh")
def _dt_mesh(ctx: MethodContext, seed: int) -> Prediction:
    twins = ctx.require_twins(seed)
    return Prediction(_stacked(twins.mesh_l2_rank, twins.mesh_l1_rank, ctx.data.test_keys))


@register(
    "dt_mesh_frame",
    label="DT-mesh-frame (visible surfaces)",
    trained_on="nothing",
    stochastic=False,
    twin="mesh_frame",
)
def _dt_mesh_frame(ctx: MethodContext, seed: int) -> Prediction:
    """The ablation: the per-frame twin of visible surfaces only (no completion, no UE body)."""
    twins = ctx.require_twins(seed)
    return Prediction(_stacked(twins.frame_l2_rank, twins.frame_l1_rank, ctx.data.test_keys))


# The ablation: dt_mesh's paths added coherently, as an exactly known geometry would.
register(
    "dt_mesh_coherent",
    label="DT-mesh-coherent (paths added coherently)",
    trained_on="nothing",
    stochastic=False,
    twin="mesh",
)(_alternative("coherent"))
# dt_mesh's paths with random phases; the L2 top 3 maximise the expected DBA, the L1 beams are
# ranked by their chance of being the best (meshtwin.beams.decision).
register(
    "dt_mesh_hedged",
    label="DT-mesh-hedged (top 3 for the expected DBA, ours)",
    trained_on="nothing",
    stochastic=False,
    twin="mesh",
)(_alternative("hedged"))
register(
    "dt_mesh_adapt",
    label="DT-mesh-Adapt",
    trained_on="calibration",
    stochastic=True,
    twin="mesh",
)(lambda ctx, seed: _fit_map(ctx, "mesh", "profile", seed))
register(
    "dt_mesh_adapt_beams",
    label="DT-mesh-Adapt-beams (ours)",
    trained_on="calibration",
    stochastic=True,
    twin="mesh",
)(lambda ctx, seed: _fit_map(ctx, "mesh", "beams", seed))


@register(
    "dt_mesh_calibrated",
    label="DT-mesh-Calibrated",
    trained_on="calibration",
    stochastic=False,
    twin="mesh",
)
def _dt_mesh_calibrated(ctx: MethodContext, seed: int) -> Prediction:
    from meshtwin.adapt.material_fit import CalibrationSample, fit_materials

    data, twins, cfg = ctx.data, ctx.require_twins(seed), ctx.cfg
    cal = data.cal_keys
    pick = cal[:: max(1, len(cal) // max(cfg.material_samples, 1))][: cfg.material_samples]
    samples = [CalibrationSample(twins.twins[k], data.powers(k)) for k in pick]
    mfit = fit_materials(samples, data.l2, iterations=cfg.material_iterations)
    mfit.save(ctx.out / ("materials.json" if seed == 0 else f"materials_seed{seed}.json"))
    ctx.log(
        f"dt_mesh_calibrated: seed {seed}: materials fitted on {len(samples)} samples, loss "
        f"{mfit.loss_curve[0]:.2f} -> {mfit.loss_curve[-1]:.2f} dB^2"
    )
    from meshtwin.parallel import run_tasks

    keys = list(data.test_keys)
    args = (data.l2, data.l1, mesh_sim_config(cfg), mfit.materials, mfit.gain_db)
    done = run_tasks(
        _calibrated_ranks, [twins.twins[k] for k in keys], ctx.cluster, args=args, key="calibrated"
    )
    by_pos = dict(ctx.wrap(done, desc="calibrated mesh", total=len(keys)))
    ranks, l1_ranks = [], []
    for pos, k in enumerate(keys):
        got = by_pos[pos]
        if got is None:  # same fallback as dt_mesh (counted there)
            got = (twins.mesh_l2_rank[k], twins.mesh_l1_rank[k])
        ranks.append(got[0])
        l1_ranks.append(got[1])
    return Prediction(Rankings(np.stack(ranks), np.stack(l1_ranks)), artefact=mfit)


def _calibrated_ranks(twin, l2, l1, sim_cfg, materials, gain_db):
    """One test twin simulated with the fitted materials: its (L2, L1) beam ranks, best first
    (int arrays of shape (64,), (6,)), or None where the mesh mode cannot run or finds no path.
    A pure function of its arguments, run on a cluster worker (or in this process)."""
    from meshtwin.propagation.sionna_mesh import MeshSimulator, simulate_or_why

    res, why = simulate_or_why(MeshSimulator(twin, l2, l1, sim_cfg, materials, gain_db))
    if why is not None:
        return None
    return np.argsort(-res.l2_powers, kind="stable"), np.argsort(-res.l1_powers, kind="stable")

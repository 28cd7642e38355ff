"""Fit an adaptation on calibration samples of a dataset and write it into a folder.

What ``meshtwin adapt`` runs, with typed arguments: build the twins of N calibration samples,
simulate them, and fit either the paper's linear map M (or M fitted to the measured beam powers)
or per-class radio materials and gains through Sionna RT's gradients.
"""

from __future__ import annotations

import dataclasses
import json
import os
import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from meshtwin._io import atomic_write, staged_folder
from meshtwin.simulate_run import make_simulator, plot_profile

if TYPE_CHECKING:
    from meshtwin.adapt.linear import LinearAdaptation
    from meshtwin.adapt.material_fit import MaterialFit
    from meshtwin.data import Dataset
    from meshtwin.propagation.base import SimulationResult
    from meshtwin.twin import DigitalTwin

__all__ = ["ADAPTATION_FILE", "AdaptationRun", "fit_adaptation"]

#: The record ``meshtwin adapt`` writes into its --out (before 0.1.x+1 ``summary.json``, the name
#: of a synthetic dataset's own record: ``adapt --force`` into a dataset folder replaced it).
ADAPTATION_FILE = "adapt_run.json"


@dataclasses.dataclass(frozen=True)
class AdaptationRun:
    """A fitted adaptation and what it was fitted on.

    Attributes
    ----------
    method : {"linear", "materials"}
    solver : str
        ``"sgd"``, ``"ridge"`` or ``"beams"`` (meaningful for the linear method only).
    fit : LinearAdaptation or MaterialFit
        The fit (linear map M, or the materials and gains).
    num_samples : int
        Calibration samples whose twins were simulated (those not skipped).
    skipped : tuple of dict
        Samples skipped because the UE is inside a mesh: ``index`` (the CSV's) and ``reason``.
    scores_before, scores_after : dict or None
        Linear method: :func:`meshtwin.tasks.evaluate` scores of the twin's and the adapted
        profiles on the calibration samples; None for materials.
    summary : dict
        The content of ``adapt_run.json``.
    out_dir : Path
        The folder written.
    """

    method: str
    solver: str
    fit: LinearAdaptation | MaterialFit
    num_samples: int
    skipped: tuple[dict, ...]
    scores_before: dict | None
    scores_after: dict | None
    summary: dict
    out_dir: Path


def _calibration_rows(ds: Dataset, n: int, seed: int) -> NDArray:
    """n rows with a measurement, spread over the dataset (seeded)."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise ValueError(f"--calibration: expected an integer >= 1, got {n!r}")
    measured = np.nonzero(np.any(np.isfinite(ds.powers), axis=1))[0]
    if n > measured.size:
        raise ValueError(
            f"--calibration {n} asks for more samples than the dataset's {measured.size} "
            "measured ones"
        )
    rng = np.random.default_rng(seed)
    return np.sort(rng.choice(measured, size=n, replace=False))


def _simulate_rows(
    ds: Dataset,
    rows: NDArray,
    mode: str,
    max_depth: int,
    perception: str,
    noise: str,
    seed: int,
    meshing=None,
) -> tuple[list[tuple[int, DigitalTwin]], list[SimulationResult], list[dict]]:
    """Twins of the rows and their simulations; rows whose UE is inside a mesh are skipped."""
    from meshtwin.propagation.sionna_mesh import UEInsideMeshError
    from meshtwin.sample_twin import twin_for_sample

    l2, l1 = ds.site.l2, ds.site.l1
    twins, sims, skipped = [], [], []
    for r in rows:
        twin = twin_for_sample(ds, int(r), perception, noise, seed, meshing)
        try:
            sims.append(make_simulator(mode, twin, l2, l1, max_depth)())
            twins.append((int(r), twin))
        except UEInsideMeshError as err:
            skipped.append({"index": int(ds.index[r]), "reason": str(err)})
    return twins, sims, skipped


def _fit_linear_map(
    ds: Dataset,
    used: NDArray,
    sims: list[SimulationResult],
    out: Path,
    *,
    mode: str,
    solver: str,
    epochs: int,
    max_depth: int,
    seed: int,
) -> tuple[LinearAdaptation, dict, dict]:
    """Fit M, save it and a plot of the first sample; returns the fit and the scores."""
    from meshtwin.adapt.linear import fit_beam_linear, fit_linear
    from meshtwin.tasks import evaluate, measured_profiles

    l2, l1 = ds.site.l2, ds.site.l1
    config = {
        "mode": mode,
        "num_beams": int(l2.num_beams),
        "span_deg": [float(l2.steering_deg[0]), float(l2.steering_deg[-1])],
        "max_depth": max_depth if mode == "mesh" else None,
    }
    r_dt = np.stack([s.profile for s in sims])
    r_meas = measured_profiles(ds.powers[used], l2.patterns)
    if solver == "beams":
        fit = fit_beam_linear(r_dt, ds.powers[used], l2.patterns, config=config, seed=seed)
    else:
        fit = fit_linear(r_dt, r_meas, solver, config=config, epochs=epochs, seed=seed)
    fit.save(out / "adaptation")
    before = evaluate(r_dt, ds.powers[used], l2.patterns, l1.patterns)
    after = evaluate(fit.apply(r_dt), ds.powers[used], l2.patterns, l1.patterns)
    plot_profile(
        out / "example_profiles.png",
        {"measured (Eq. 1)": r_meas[0], "twin": r_dt[0], "adapted": fit.apply(r_dt[:1])[0]},
        f"calibration sample {int(ds.index[used[0]])}",
    )
    return fit, before, after


def _fit_materials(
    ds: Dataset,
    twins: list[tuple[int, DigitalTwin]],
    out: Path,
    iterations: int,
    samples_per_src: int,
    seed: int,
) -> MaterialFit:
    """Fit the materials and gains, save them and a plot of the loss curve."""
    from meshtwin.adapt.material_fit import CalibrationSample, fit_materials

    samples = [CalibrationSample(t, ds.powers[r]) for r, t in twins]
    fit = fit_materials(
        samples, ds.site.l2, iterations=iterations, samples_per_src=samples_per_src, seed=seed
    )
    fit.save(out / "materials.json")
    _plot_loss(out / "loss_curve.png", fit.loss_curve)
    return fit


def _plot_loss(path: Path, losses: NDArray) -> None:
    from meshtwin._plot import pyplot, save_figure

    fig, ax = pyplot().subplots(figsize=(5, 3), dpi=120)
    ax.plot(np.arange(1, len(losses) + 1), losses, marker=".")
    ax.set_xlabel("iteration")
    ax.set_ylabel("loss [dB$^2$]")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    save_figure(fig, path)


def fit_adaptation(
    dataset: str | os.PathLike[str],
    out_dir: str | os.PathLike[str],
    *,
    calibration: int = 100,
    mode: str = "point",
    method: str = "linear",
    solver: str = "sgd",
    epochs: int = 3000,
    iterations: int = 30,
    samples_per_src: int = 20000,
    max_depth: int = 2,
    perception: str = "oracle",
    noise: str = "mild",
    seed: int = 0,
    meshing=None,
) -> AdaptationRun:
    """Fit the linear map M or the radio materials on calibration samples of a dataset.

    Parameters
    ----------
    dataset : str or PathLike
        DeepSense-layout scenario folder with a ``site.json`` (synthetic: oracle or noisy
        perception reads its ground-truth sidecars).
    out_dir : str or PathLike
        Folder to write (created): ``adapt_run.json`` and, for the linear method,
        ``adaptation.npz`` and ``example_profiles.png``; for materials, ``materials.json`` and
        ``loss_curve.png``.
    calibration : int
        Number of calibration samples, drawn with ``seed`` among the measured ones.
    mode : {"point", "mesh"}
        Simulator (see :func:`meshtwin.simulate_run.make_simulator`).
    method : {"linear", "materials"}
        The linear map M, or the material calibration (``mode="mesh"`` only).
    solver : {"sgd", "ridge", "beams"}
        Linear method: M fitted to the measured profiles (Eq. 1) by SGD (batch 256, lr 1e-3,
        as the paper) or ridge, or to the measured beam powers (``"beams"``, ours).
    epochs : int
        SGD epochs.
    iterations : int
        Adam steps of the material calibration.
    samples_per_src : int
        Rays per UE in the material calibration.
    max_depth : int
        Interactions per path in mesh mode.
    perception : {"oracle", "noisy"}
        Perception of the calibration twins.
    noise : str
        Noise preset of the ``noisy`` perception: ``"clean"``, ``"mild"`` or ``"harsh"``.
    seed : int
        Seed of the sample draw, the perception noise and the fit.
    meshing : meshtwin.reconstruct.meshing.MeshingConfig, optional
        The calibration twins' meshing (default the builder's; ``meshtwin adapt``: dt_mesh's).

    Returns
    -------
    AdaptationRun

    Raises
    ------
    meshtwin.workflows.BuildError
        No site, or materials requested outside mesh mode.
    meshtwin.adapt.linear.CalibrationError
        Too few usable calibration samples.
    FileNotFoundError, ValueError
        An unreadable dataset, or more calibration samples than measured ones.
    """
    from meshtwin.data import read_dataset
    from meshtwin.workflows import BuildError

    t0 = time.perf_counter()
    ds = read_dataset(dataset)
    if ds.site is None:
        raise BuildError(f"{dataset}: no site.json")
    if method == "materials" and mode != "mesh":
        raise BuildError("--method materials fits Sionna RT materials: use --mode mesh")
    if method not in ("linear", "materials"):
        raise ValueError(f"method {method!r}: use linear or materials")
    rows = _calibration_rows(ds, calibration, seed)
    twins, sims, skipped = _simulate_rows(
        ds, rows, mode, max_depth, perception, noise, seed, meshing
    )
    used = np.array([r for r, _ in twins], dtype=int)
    out = Path(out_dir)
    with staged_folder(out) as stage:  # nothing left behind if the fit fails
        summary = {
            "dataset": str(dataset),
            "calibration_indices": ds.index[used].tolist(),
            "skipped": skipped,
            "mode": mode,
            "method": method,
            "meshing": None if meshing is None else dataclasses.asdict(meshing),
        }
        before = after = None
        if method == "linear":
            fit, before, after = _fit_linear_map(
                ds,
                used,
                sims,
                stage,
                mode=mode,
                solver=solver,
                epochs=epochs,
                max_depth=max_depth,
                seed=seed,
            )
            summary |= {
                "fit": fit.summary,
                "calibration_scores_before": before,
                "calibration_scores_after": after,
            }
        else:
            fit = _fit_materials(ds, twins, stage, iterations, samples_per_src, seed)
            summary |= {"fit": fit.to_dict()}
        summary["seconds"] = time.perf_counter() - t0
        with atomic_write(stage / ADAPTATION_FILE) as f:
            json.dump(summary, f, indent=1, default=float)
    return AdaptationRun(
        method, solver, fit, len(twins), tuple(skipped), before, after, summary, out
    )

"""``meshtwin simulate`` and ``meshtwin adapt``: simulate a saved twin, fit an adaptation."""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np

from meshtwin._io import atomic_write

__all__ = ["cmd_adapt", "cmd_simulate", "plot_profile"]


def plot_profile(path: Path, curves: dict, title: str) -> None:
    """Write a PNG of one or more profiles (label -> (180,) array), each scaled to unit peak."""
    from meshtwin._plot import pyplot, save_figure
    from meshtwin.beams import angle_grid_deg

    fig, ax = pyplot().subplots(figsize=(7, 3.2), dpi=120)
    for label, prof in curves.items():
        p = np.asarray(prof, dtype=float)
        peak = np.max(np.abs(p))
        ax.plot(angle_grid_deg(), p / peak if peak > 0 else p, label=label)
    ax.set_xlabel("azimuth from boresight [deg] (+ = left)")
    ax.set_ylabel("profile / peak")
    ax.set_xlim(-90, 89)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title, fontsize=9)
    fig.tight_layout()
    save_figure(fig, path)


def _simulator(mode, twin, l2, l1, max_depth):
    if mode == "point":
        from meshtwin.propagation.point_reflector import simulate_point

        return lambda: simulate_point(twin, l2.patterns, l1.patterns)
    from meshtwin.propagation.sionna_mesh import MeshConfig, MeshSimulator

    sim = MeshSimulator(twin, l2, l1, MeshConfig(max_depth=max_depth))
    return sim.simulate


def cmd_simulate(args) -> int:
    """Simulate a saved twin at its UE position and write JSON, NPZ and a PNG of the profile."""
    from meshtwin.propagation.sionna_mesh import UEInsideMeshError
    from meshtwin.twin import DigitalTwin
    from meshtwin.workflows import BuildError, codebooks_of_twin

    try:
        twin = DigitalTwin.load(args.twin)
        l2, l1 = codebooks_of_twin(twin, args.site)
        t0 = time.perf_counter()
        result = _simulator(args.mode, twin, l2, l1, args.max_depth)()
        elapsed = time.perf_counter() - t0
    except (BuildError, FileNotFoundError, ValueError, UEInsideMeshError) as err:
        print(f"meshtwin simulate: {err}", file=sys.stderr)
        return 2
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    d = result.to_dict()
    d["seconds"] = elapsed
    d["flags"] = [] if result.num_paths else ["no_paths"]
    if not twin.objects:
        d["flags"].append("twin_without_objects")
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
        )
    plot_profile(
        out / "profile.png",
        {f"{args.mode} mode": result.profile},
        f"{args.twin}: best L2 beam {d['best_l2_beam']}, L1 beam {d['best_l1_beam']}",
    )
    print(
        f"meshtwin simulate: {args.mode} mode, {result.num_paths} paths, best L2 beam "
        f"{d['best_l2_beam']} (0-based), best L1 beam {d['best_l1_beam']}, {elapsed:.2f} s"
    )
    for flag in d["flags"]:
        print(f"meshtwin simulate: warning: {flag.replace('_', ' ')}", file=sys.stderr)
    print(f"meshtwin simulate: wrote {out}/result.json, result.npz, profile.png")
    return 0


def _calibration_rows(ds, n: int, seed: int) -> np.ndarray:
    """n rows with a measurement, spread over the dataset (seeded)."""
    measured = np.nonzero(np.any(np.isfinite(ds.powers), axis=1))[0]
    if n > measured.size:
        raise ValueError(
            f"--calibration {n} asks for more samples than the dataset's {measured.size} "
            "measured ones"
        )
    rng = np.random.default_rng(seed)
    return np.sort(rng.choice(measured, size=n, replace=False))


def cmd_adapt(args) -> int:
    """Fit the linear map M or the materials on N calibration samples of a dataset."""
    from meshtwin.adapt.linear import CalibrationError, fit_beam_linear, fit_linear
    from meshtwin.data import read_dataset
    from meshtwin.propagation.sionna_mesh import UEInsideMeshError
    from meshtwin.tasks import evaluate, measured_profiles
    from meshtwin.workflows import BuildError, twin_for_sample

    t0 = time.perf_counter()
    try:
        ds = read_dataset(args.dataset)
        if ds.site is None:
            raise BuildError(f"{args.dataset}: no site.json")
        if args.method == "materials" and args.mode != "mesh":
            raise BuildError("--method materials fits Sionna RT materials: use --mode mesh")
        rows = _calibration_rows(ds, args.calibration, args.seed)
        l2, l1 = ds.site.l2, ds.site.l1
        twins, sims, skipped = [], [], []
        for r in rows:
            twin = twin_for_sample(ds, int(r), args.perception, args.noise, args.seed)
            try:
                sims.append(_simulator(args.mode, twin, l2, l1, args.max_depth)())
                twins.append((int(r), twin))
            except UEInsideMeshError as err:
                skipped.append({"index": int(ds.index[r]), "reason": str(err)})
        used = np.array([r for r, _ in twins], dtype=int)
        out = Path(args.out)
        out.mkdir(parents=True, exist_ok=True)
        config = {
            "mode": args.mode,
            "num_beams": int(l2.num_beams),
            "span_deg": [float(l2.steering_deg[0]), float(l2.steering_deg[-1])],
            "max_depth": args.max_depth if args.mode == "mesh" else None,
        }
        summary = {
            "dataset": str(args.dataset),
            "calibration_indices": ds.index[used].tolist(),
            "skipped": skipped,
            "mode": args.mode,
            "method": args.method,
        }
        if args.method == "linear":
            r_dt = np.stack([s.profile for s in sims])
            r_meas = measured_profiles(ds.powers[used], l2.patterns)
            if args.solver == "beams":
                fit = fit_beam_linear(
                    r_dt, ds.powers[used], l2.patterns, config=config, seed=args.seed
                )
            else:
                fit = fit_linear(
                    r_dt, r_meas, args.solver, config=config, epochs=args.epochs, seed=args.seed
                )
            fit.save(out / "adaptation")
            before = evaluate(r_dt, ds.powers[used], l2.patterns, l1.patterns)
            after = evaluate(fit.apply(r_dt), ds.powers[used], l2.patterns, l1.patterns)
            summary |= {
                "fit": fit.summary,
                "calibration_scores_before": before,
                "calibration_scores_after": after,
            }
            plot_profile(
                out / "example_profiles.png",
                {"measured (Eq. 1)": r_meas[0], "twin": r_dt[0], "adapted": fit.apply(r_dt[:1])[0]},
                f"calibration sample {int(ds.index[used[0]])}",
            )
            line = (
                f"linear map ({args.solver}) on {fit.summary['samples']} samples: "
                f"{'beam-power' if args.solver == 'beams' else 'profile'} MSE "
                f"{fit.summary['loss_identity']:.4f} -> {fit.summary['loss_final']:.4f}; "
                f"L2 top-1 on the calibration set {before['l2_top1']:.2f} -> "
                f"{after['l2_top1']:.2f}"
            )
        else:
            from meshtwin.adapt.materials import CalibrationSample, fit_materials

            samples = [CalibrationSample(t, ds.powers[r]) for r, t in twins]
            fit = fit_materials(
                samples,
                l2,
                iterations=args.iterations,
                samples_per_src=args.samples_per_src,
                seed=args.seed,
            )
            fit.save(out / "materials.json")
            summary |= {"fit": fit.to_dict()}
            _plot_loss(out / "loss_curve.png", fit.loss_curve)
            fitted = ", ".join(
                f"{c}: eps_r {fit.materials[c].relative_permittivity:.2f}, sigma "
                f"{fit.materials[c].conductivity_s_per_m:.3g} S/m, S "
                f"{fit.materials[c].scattering_coefficient:.2f}, gain {fit.gain_db[c]:+.1f} dB"
                for c in fit.classes
            )
            line = (
                f"materials on {len(samples)} samples: loss {fit.loss_curve[0]:.2f} -> "
                f"{fit.loss_curve[-1]:.2f} dB^2; {fitted}"
            )
        summary["seconds"] = time.perf_counter() - t0
        with atomic_write(out / "summary.json") as f:
            json.dump(summary, f, indent=1, default=float)
    except (BuildError, CalibrationError, FileNotFoundError, ValueError) as err:
        print(f"meshtwin adapt: {err}", file=sys.stderr)
        return 2
    print(f"meshtwin adapt: {line}")
    if skipped:
        print(
            f"meshtwin adapt: skipped {len(skipped)} sample(s): UE inside a mesh", file=sys.stderr
        )
    print(f"meshtwin adapt: wrote {out}/summary.json ({summary['seconds']:.1f} s)")
    return 0


def _plot_loss(path: Path, losses: np.ndarray) -> None:
    from meshtwin._plot import pyplot, save_figure

    fig, ax = pyplot().subplots(figsize=(5, 3), dpi=120)
    ax.plot(np.arange(1, len(losses) + 1), losses, marker=".")
    ax.set_xlabel("iteration")
    ax.set_ylabel("loss [dB$^2$]")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    save_figure(fig, path)

"""``meshtwin adapt``: fit the linear adaptation M or the radio materials."""

from __future__ import annotations

import argparse
import sys
from typing import TYPE_CHECKING

from meshtwin.cli._common import (
    HelpFormatter,
    check_perception_args,
    meshing_config,
    meshing_options,
    out_option,
    perception_options,
    positive_int,
    seed_option,
    simulator_options,
)
from meshtwin.cli._outdir import check_out, force_option

if TYPE_CHECKING:
    from meshtwin.adapt_run import AdaptationRun

__all__ = ["add_parser", "run"]

_DESCRIPTION = """\
Build twins of N calibration samples of a dataset, simulate them, and fit either
the paper's linear map M (--method linear; SGD as the paper or closed-form
ridge) between twin and measured profiles, or M fitted to the measured beam
powers (--solver beams, ours), or per-class radio materials and gains through
Sionna RT's gradients (--method materials, --mode mesh).
"""

_EPILOG = """\
examples:
  meshtwin adapt data/synth31 --calibration 100 --out runs/adapt
  meshtwin adapt data/synth31 --solver beams --out runs/adapt_beams
  meshtwin adapt data/synth31 --mode mesh --method materials --calibration 20 --out runs/mat
"""

_SOLVER_HELP = (
    "for --method linear: fit M to the measured profiles (Eq. 1) by SGD (batch 256, lr "
    "1e-3, as the paper; default) or by ridge, or fit it to the measured beam powers in closed "
    "form with a ridge pull toward the identity chosen by 5-fold cross-validation "
    "('beams', ours; avoids the bias of the Eq. 1 target)"
)


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Declare ``adapt`` and its options."""
    p = subparsers.add_parser(
        "adapt",
        help="fit the linear map M or radio materials on calibration data",
        description=_DESCRIPTION,
        epilog=_EPILOG,
        formatter_class=HelpFormatter,
        parents=[
            out_option(
                "folder for the fit: created, or an earlier fit whose files are replaced "
                "(other files kept); another non-empty folder needs --force"
            ),
            force_option(),
            simulator_options(),
            perception_options(
                ["oracle", "noisy"],
                "oracle",
                "perception of the calibration twins, from the ground-truth sidecars of "
                "synthetic data: oracle (exact, default) or noisy (degraded by --noise)",
            ),
            seed_option("seed of the sample draw, the perception noise and the fit (default 0)"),
            meshing_options(
                description="how the calibration twins are meshed in --mode mesh (default: the "
                "benchmark's DT-mesh twin); --mode point uses the paper's twin (visible "
                "surfaces, the UE at its GPS fix), as the benchmark's DT point rows do"
            ),
        ],
    )
    p.add_argument("dataset", metavar="DATASET_DIR", help="DeepSense-layout scenario folder")
    p.add_argument(
        "--calibration",
        type=positive_int,
        default=100,
        metavar="N",
        help="number of calibration samples, drawn with --seed (default 100)",
    )
    fit = p.add_argument_group("fit")
    fit.add_argument(
        "--method",
        choices=["linear", "materials"],
        default="linear",
        help="linear map M (default), or material calibration (mesh mode only)",
    )
    fit.add_argument(
        "--solver", choices=["sgd", "ridge", "beams"], default="sgd", help=_SOLVER_HELP
    )
    fit.add_argument(
        "--epochs",
        type=positive_int,
        default=3000,
        metavar="N",
        help="SGD epochs of --solver sgd (default 3000)",
    )
    fit.add_argument(
        "--iterations",
        type=positive_int,
        default=30,
        metavar="N",
        help="Adam steps of the material calibration (default 30)",
    )
    fit.add_argument(
        "--samples-per-src",
        type=positive_int,
        default=20000,
        metavar="N",
        help="rays per UE in the material calibration (default 20000)",
    )
    p.set_defaults(func=run)
    return p


def _report(fitted: AdaptationRun) -> str:
    """One line on the fit: losses and scores before and after."""
    fit = fitted.fit
    if fitted.method == "linear":
        before, after = fitted.scores_before, fitted.scores_after
        return (
            f"linear map ({fitted.solver}) on {fit.summary['samples']} samples: "
            f"{'beam-power' if fitted.solver == 'beams' else 'profile'} MSE "
            f"{fit.summary['loss_identity']:.4f} -> {fit.summary['loss_final']:.4f}; "
            f"L2 top-1 on the calibration set {before['l2_top1']:.2f} -> "
            f"{after['l2_top1']:.2f}"
        )
    materials = ", ".join(
        f"{c}: eps_r {fit.materials[c].relative_permittivity:.2f}, sigma "
        f"{fit.materials[c].conductivity_s_per_m:.3g} S/m, S "
        f"{fit.materials[c].scattering_coefficient:.2f}, gain {fit.gain_db[c]:+.1f} dB"
        for c in fit.classes
    )
    return (
        f"materials on {fitted.num_samples} samples: loss {fit.loss_curve[0]:.2f} -> "
        f"{fit.loss_curve[-1]:.2f} dB^2; {materials}"
    )


def run(args: argparse.Namespace) -> int:
    """Fit on the calibration samples, write the fit and print one line on it."""
    from meshtwin.adapt_run import fit_adaptation

    noise = check_perception_args(args, args.perception, seed_is_noise_only=False)
    check_out(args.out, "adapt", force=args.force)
    fitted = fit_adaptation(
        args.dataset,
        args.out,
        calibration=args.calibration,
        mode=args.mode,
        method=args.method,
        solver=args.solver,
        epochs=args.epochs,
        iterations=args.iterations,
        samples_per_src=args.samples_per_src,
        max_depth=args.max_depth,
        perception=args.perception,
        noise=noise,
        seed=args.seed,
        meshing=meshing_config(args) if args.mode == "mesh" else None,
    )
    print(f"meshtwin adapt: {_report(fitted)}")
    if fitted.skipped:
        print(
            f"meshtwin adapt: skipped {len(fitted.skipped)} sample(s): UE inside a mesh",
            file=sys.stderr,
        )
    print(
        f"meshtwin adapt: wrote {fitted.out_dir}/adapt_run.json ({fitted.summary['seconds']:.1f} s)"
    )
    return 0

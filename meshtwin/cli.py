"""The ``meshtwin`` command line. Subcommands are added stage by stage."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

import meshtwin

__all__ = ["build_parser", "main"]

_DESCRIPTION = """\
meshtwin builds a radio digital twin of a mmWave base station's surroundings from one camera
image and the user's GPS position, and uses it to pick beams without sweeping them.
"""


def _cmd_selfcheck(args: argparse.Namespace) -> int:
    from meshtwin.selfcheck import run_selfcheck

    results = run_selfcheck(trace=not args.no_trace)
    width = max(len(r.name) for r in results)
    for r in results:
        print(f"{'ok  ' if r.ok else 'FAIL'} {r.name:<{width}}  {r.detail}")
    failed = [r for r in results if not r.ok]
    if failed:
        print(f"meshtwin selfcheck: {len(failed)} check(s) failed", file=sys.stderr)
        return 1
    print("meshtwin selfcheck: all checks passed")
    return 0


def _cmd_synth(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from meshtwin.synth.generate import generate_scenario
    from meshtwin.synth.scenario import ScenarioError, load_scenario

    try:
        scenario = load_scenario(args.scenario)
        changes = {}
        if args.samples is not None:
            changes["num_samples"] = args.samples
        if args.seed is not None:
            changes["seed"] = args.seed
        if args.width is not None:
            changes["image_width_px"] = args.width
        if args.height is not None:
            changes["image_height_px"] = args.height
        if changes:
            scenario = scenario.with_overrides(**changes)
    except (ScenarioError, FileNotFoundError) as err:
        print(f"meshtwin synth: {err}", file=sys.stderr)
        return 2
    if args.workers is not None and args.workers < 1:
        print("meshtwin synth: --workers must be >= 1", file=sys.stderr)
        return 2
    print(
        f"meshtwin synth: {scenario.name}: {scenario.num_samples} samples at "
        f"{scenario.image.width_px}x{scenario.image.height_px} -> {args.out}"
    )
    with tqdm(total=scenario.num_samples, unit="sample", desc=scenario.name) as bar:
        try:
            summary = generate_scenario(
                scenario, args.out, workers=args.workers, progress=bar.update
            )
        except KeyboardInterrupt:
            bar.close()
            print(
                "meshtwin synth: interrupted; finished samples are kept, rerun to resume",
                file=sys.stderr,
            )
            return 130
    t = summary["mean_timings_s_per_sample"]
    print(
        f"meshtwin synth: wrote {summary['written']} samples, skipped {summary['skipped']} "
        f"already finished; {summary['samples_per_minute']:.1f} samples/min; per sample "
        f"ray tracing {t['ray_tracing']:.2f} s, render {t['render']:.2f} s, I/O {t['io']:.2f} s"
    )
    print(
        f"meshtwin synth: line of sight blocked in {100 * summary['los_blocked_share']:.1f} % "
        f"of {summary['num_samples']} samples ({summary['num_passes']} passes)"
    )
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``meshtwin`` command."""
    parser = argparse.ArgumentParser(
        prog="meshtwin",
        description=_DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"meshtwin {meshtwin.__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    p = sub.add_parser(
        "selfcheck",
        help="check the installation: libLLVM, packages, and one analytic Sionna RT trace",
        description=(
            "Check that Dr.Jit has a usable libLLVM (19 or newer), that every dependency imports, "
            "and that Sionna RT reproduces the analytic line-of-sight and wall-reflection paths "
            "of a one-wall scene at 60 GHz. Exits with 1 if any check fails."
        ),
    )
    p.add_argument(
        "--no-trace",
        action="store_true",
        help="skip the Sionna RT trace (only check libLLVM and the installed packages)",
    )
    p.set_defaults(func=_cmd_selfcheck)

    p = sub.add_parser(
        "synth",
        help="generate a synthetic scenario in the DeepSense 6G layout",
        description=(
            "Generate a synthetic scenario: for each sample, ray trace the UE -> BS channel with "
            "Sionna RT on the true world (line of sight, reflections, diffuse scattering, "
            "diffraction), form the 64 beam powers with noise, render the camera image and the "
            "ground-truth depth/instance/class images, and write everything in the DeepSense 6G "
            "layout. Rerunning resumes: finished samples are skipped, and an interrupt loses "
            "nothing already written."
        ),
    )
    p.add_argument("scenario", metavar="SCENARIO_FILE", help="scenario JSON file (see scenes/)")
    p.add_argument("--out", required=True, metavar="DIR", help="scenario folder to write")
    p.add_argument(
        "--samples", type=int, metavar="N", help="number of samples (default: the scenario's)"
    )
    p.add_argument("--width", type=int, metavar="W", help="image width in pixels")
    p.add_argument("--height", type=int, metavar="H", help="image height in pixels")
    p.add_argument("--seed", type=int, metavar="S", help="random seed (default: the scenario's)")
    p.add_argument(
        "--workers",
        type=int,
        metavar="K",
        help="worker processes (default: 2, or fewer CPU cores); 1 runs in-process",
    )
    p.set_defaults(func=_cmd_synth)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the process exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    return int(args.func(args))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())

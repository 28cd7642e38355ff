"""``meshtwin synth``: generate a synthetic scenario in the DeepSense 6G layout."""

from __future__ import annotations

import argparse

from meshtwin.cli._common import (
    HelpFormatter,
    caused_by_interrupt,
    cluster_config,
    cluster_options,
    out_option,
    progress_bar,
    report_interrupt,
    samples_option,
    seed_option,
)
from meshtwin.cli._outdir import check_out, force_option, lock_out

__all__ = ["add_parser", "run"]

_DESCRIPTION = """\
Generate a synthetic scenario: for each sample, ray trace the UE -> BS channel
with Sionna RT on the true world (line of sight, reflections, diffuse
scattering, diffraction), form the 64 beam powers with noise, render the camera
image and the ground-truth depth/instance/class images, and write everything in
the DeepSense 6G layout. Rerunning resumes: finished samples are skipped, and an
interrupt loses nothing already written.
"""

_EPILOG = """\
example:
  meshtwin synth scenes/synth31.json --out data/synth31 --samples 40
  meshtwin synth scenes/synth31.json --out data/synth31 --workers 1
  meshtwin synth scenes/synth31.json --out /shared/synth31 --scheduler tcp://10.0.0.5:8786
"""


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Declare ``synth`` and its options."""
    p = subparsers.add_parser(
        "synth",
        help="generate a synthetic scenario in the DeepSense 6G layout",
        description=_DESCRIPTION,
        epilog=_EPILOG,
        formatter_class=HelpFormatter,
        parents=[
            out_option(
                "scenario folder to write: created, or an earlier one of it, which is resumed; "
                "another non-empty folder needs --force"
            ),
            force_option(),
            samples_option("number of samples (default: the scenario's)"),
            seed_option("random seed (default: the scenario's)", default=None),
            cluster_options(),
        ],
    )
    p.add_argument(
        "scenario", metavar="SCENARIO_FILE", help="scenario JSON file (see scenes/README.md)"
    )
    p.add_argument(
        "--width", type=int, metavar="W", help="image width in pixels (default: the scenario's)"
    )
    p.add_argument(
        "--height", type=int, metavar="H", help="image height in pixels (default: the scenario's)"
    )
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Load the scenario with the overrides given, and generate it with a progress bar."""
    from meshtwin.synth.fingerprint import check_folder
    from meshtwin.synth.generate import generate_scenario, pass_plans_cached
    from meshtwin.synth.scenario import load_scenario

    overrides = {
        "num_samples": args.samples,
        "seed": args.seed,
        "image_width_px": args.width,
        "image_height_px": args.height,
    }
    changes = {k: v for k, v in overrides.items() if v is not None}
    cluster = cluster_config(args)
    scenario = load_scenario(args.scenario)
    if changes:
        scenario = scenario.with_overrides(**changes)
    check_out(args.out, "synth", force=args.force)
    check_folder(args.out, scenario)  # another dataset's folder: refused before any output
    pass_plans_cached(scenario)  # a world that cannot be built: refused before any output
    print(
        f"meshtwin synth: {scenario.name}: {scenario.num_samples} samples at "
        f"{scenario.image.width_px}x{scenario.image.height_px} -> {args.out}"
    )
    try:
        with lock_out(args.out), progress_bar(scenario.num_samples, scenario.name) as bar:
            check_folder(args.out, scenario)  # again, now that no other run can write there
            summary = generate_scenario(
                scenario, args.out, cluster=cluster, progress=bar.update, log=bar.write
            )
    except Exception as err:
        if not caused_by_interrupt(err):
            raise
        return report_interrupt("meshtwin synth", "finished samples are kept")
    except KeyboardInterrupt:
        return report_interrupt("meshtwin synth", "finished samples are kept")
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

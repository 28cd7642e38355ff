"""``meshtwin simulate``: simulate a saved twin at its UE position."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from meshtwin.cli._common import HelpFormatter, out_option, simulator_options, site_option
from meshtwin.cli._outdir import check_out, force_option

__all__ = ["add_parser", "run"]

_DESCRIPTION = """\
Simulate the channel of a saved twin at its UE position, with the paper's point
reflectors (--mode point) or Sionna RT on the meshes (--mode mesh). Writes
result.json, result.npz and profile.png into --out.
"""

_EPILOG = """\
examples:
  meshtwin simulate runs/twin --out runs/sim
  meshtwin simulate runs/twin --mode mesh --max-depth 3 --out runs/sim_mesh
"""


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Declare ``simulate`` and its options."""
    p = subparsers.add_parser(
        "simulate",
        help="simulate a saved twin: profile, L2/L1 beam powers, paths",
        description=_DESCRIPTION,
        epilog=_EPILOG,
        formatter_class=HelpFormatter,
        parents=[
            out_option(
                "folder for the results: created, or an earlier one whose three files are "
                "replaced (other files kept); another non-empty folder needs --force"
            ),
            force_option(),
            site_option("site file with the codebook (default: the one the twin recorded)"),
            simulator_options(),
        ],
    )
    p.add_argument(
        "--combining",
        choices=["incoherent", "coherent"],
        default="incoherent",
        help="mesh mode: how the paths add up in a beam. incoherent (default): the sum of each "
        "path's own beam power, the expected power when the paths' relative phases are unknown, "
        "as in a reconstructed twin whose geometry is off by far more than the 5 mm wavelength; "
        "coherent: |w^H h|^2 of the summed channel, for an exactly known geometry",
    )
    p.add_argument("twin", metavar="TWIN_DIR", help="folder written by meshtwin build")
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Simulate, write the three files and print the best beams."""
    from meshtwin.simulate_run import simulate_saved_twin, write_simulation

    check_out(args.out, "simulate", force=args.force)
    sim = simulate_saved_twin(
        args.twin,
        mode=args.mode,
        max_depth=args.max_depth,
        site_file=args.site,
        combining=args.combining,
    )
    d = write_simulation(sim, args.out)
    print(
        f"meshtwin simulate: {sim.mode} mode, {sim.result.num_paths} paths, best L2 beam "
        f"{d['best_l2_beam']} (0-based), best L1 beam {d['best_l1_beam']}, {sim.seconds:.2f} s"
    )
    for flag in sim.flags:
        print(f"meshtwin simulate: warning: {flag.replace('_', ' ')}", file=sys.stderr)
    print(f"meshtwin simulate: wrote {Path(args.out)}/result.json, result.npz, profile.png")
    return 0

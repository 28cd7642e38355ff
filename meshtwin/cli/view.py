"""``meshtwin view``: pictures of a saved twin and the strongest paths of a simulation of it."""

from __future__ import annotations

import argparse
import sys

from meshtwin.cli._common import HelpFormatter, non_negative_float, non_negative_int, out_option
from meshtwin.cli._outdir import check_out, force_option

__all__ = ["add_parser", "run"]

_DESCRIPTION = """\
Draw a saved twin and, with --sim, the strongest paths of a simulation of it. Writes into --out:
  camera.png  the camera image with the twin's meshes (class colours), the point reflectors and
              their gamma, the UE and each drawn path's interaction points (numbered)
  top.png     a top-down map zoomed to the BS, the UE and the objects the drawn paths touch,
              the paths as polylines UE > interactions > BS coloured by power, and a table of
              each path's kind, objects, power [dB] and delay [ns]
  side.png    height against range from the BS of the same paths and the objects near them
              (blockage by a vehicle roof, ground reflections)
  paths.csv   one row per drawn path: rank, path_index, kind, objects, power_db, delay_ns,
              azimuth_deg, num_vertices, vertices_m (JSON list of [x, y, z] ENU metres, UE to BS)
"""

_EPILOG = """\
examples:
  meshtwin view runs/twin --out runs/view
  meshtwin simulate runs/twin --mode mesh --out runs/sim
  meshtwin view runs/twin --sim runs/sim --paths 8 --out runs/view
"""


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Declare ``view`` and its options."""
    p = subparsers.add_parser(
        "view",
        help="draw a twin and its strongest paths: camera, top and side views, paths.csv",
        description=_DESCRIPTION,
        epilog=_EPILOG,
        formatter_class=HelpFormatter,
        parents=[
            out_option(
                "folder for the figures: created, or an earlier view whose four files are "
                "replaced (other files kept); another non-empty folder needs --force"
            ),
            force_option(),
        ],
    )
    p.add_argument("twin", metavar="TWIN_DIR", help="folder written by meshtwin build")
    p.add_argument(
        "--sim",
        metavar="SIM_DIR",
        help="folder written by meshtwin simulate for this twin (without it no paths are drawn); "
        "a simulation of another twin, or of this one before it was rebuilt, is refused",
    )
    p.add_argument(
        "--paths",
        type=non_negative_int,
        default=5,
        metavar="N",
        help="how many of the strongest paths to draw (default 5)",
    )
    p.add_argument(
        "--image",
        metavar="FILE",
        help="camera image to draw on (default: the image or dataset sample the twin records; "
        "a grey canvas when none is found)",
    )
    p.add_argument(
        "--margin",
        type=non_negative_float,
        default=5.0,
        metavar="M",
        help="margin of the top and side views around the BS, the UE and the paths [m] (default 5)",
    )
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Draw, write the four files and print what was drawn."""
    from meshtwin.view import write_views

    check_out(args.out, "view", force=args.force)
    try:
        report = write_views(
            args.twin,
            args.out,
            sim_dir=args.sim,
            num_paths=args.paths,
            image_path=args.image,
            margin_m=args.margin,
        )
    except (FileNotFoundError, ValueError) as err:
        print(f"meshtwin view: {err}", file=sys.stderr)
        return 2
    e = report.top_extent
    print(
        f"meshtwin view: {report.num_paths} paths drawn; top view east {e.x_min:.0f}..{e.x_max:.0f}"
        f" m, north {e.y_min:.0f}..{e.y_max:.0f} m; image: {report.image}"
    )
    for note in report.notes:
        print(f"meshtwin view: note: {note}", file=sys.stderr)
    print(f"meshtwin view: wrote {', '.join(str(f) for f in report.files)}")
    return 0

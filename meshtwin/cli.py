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

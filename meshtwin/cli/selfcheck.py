"""``meshtwin selfcheck``: check the installation."""

from __future__ import annotations

import argparse
import sys

from meshtwin.cli._common import HelpFormatter

__all__ = ["add_parser", "run"]

_DESCRIPTION = """\
Check that Dr.Jit has a usable libLLVM (19 or newer), that every dependency
imports, and that Sionna RT reproduces the analytic line-of-sight and
wall-reflection paths of a one-wall scene at 60 GHz. Exits with 1 if any check
fails.
"""


def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Declare ``selfcheck`` and its options."""
    p = subparsers.add_parser(
        "selfcheck",
        help="check libLLVM, the packages and one analytic Sionna RT trace",
        description=_DESCRIPTION,
        formatter_class=HelpFormatter,
    )
    p.add_argument(
        "--no-trace",
        action="store_true",
        help="skip the Sionna RT trace (only check libLLVM and the installed packages)",
    )
    p.set_defaults(func=run)
    return p


def run(args: argparse.Namespace) -> int:
    """Run the checks and print one line each; 1 if any failed."""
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

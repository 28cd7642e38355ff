"""The ``meshtwin`` command line: one module per command.

Each command module (:mod:`~meshtwin.cli.selfcheck`, :mod:`~meshtwin.cli.synth`,
:mod:`~meshtwin.cli.build`, :mod:`~meshtwin.cli.build_site`, :mod:`~meshtwin.cli.simulate`,
:mod:`~meshtwin.cli.view`, :mod:`~meshtwin.cli.adapt`, :mod:`~meshtwin.cli.demo`) has
``add_parser(subparsers)``, which declares the command and its options, and
``run(args) -> int``, which converts the parsed arguments into typed values, calls the library
and prints. Options several commands share are
parent parsers in :mod:`meshtwin.cli._common`. Library modules never import this package.
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence

import meshtwin
from meshtwin.cli import adapt, build, build_site, demo, selfcheck, simulate, synth, view
from meshtwin.cli._common import HelpFormatter

__all__ = ["COMMANDS", "build_parser", "main"]

#: The command modules, in the order ``meshtwin --help`` lists them.
COMMANDS = (selfcheck, synth, build, build_site, simulate, view, adapt, demo)

_DESCRIPTION = """\
meshtwin builds a radio digital twin of a mmWave base station's surroundings from one camera
image and the user's GPS position, and uses it to pick beams without sweeping them.
"""

_EPILOG = """\
a typical session:
  meshtwin selfcheck
  meshtwin synth scenes/synth31.json --out data/synth31 --samples 40
  meshtwin build data/synth31 --index 12 --out runs/twin
  meshtwin build-site data/synth31 --before 12 --out runs/site
  meshtwin simulate runs/twin --mode mesh --out runs/sim
  meshtwin view runs/twin --sim runs/sim --out runs/view
  meshtwin adapt data/synth31 --calibration 30 --out runs/adapt

Run 'meshtwin COMMAND --help' for the options of a command.
"""


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``meshtwin`` command.

    Returns
    -------
    argparse.ArgumentParser
        Its namespace has ``command`` (the command's name, None without one) and ``func``
        (the command's ``run``).
    """
    parser = argparse.ArgumentParser(
        prog="meshtwin",
        description=_DESCRIPTION,
        epilog=_EPILOG,
        formatter_class=HelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"meshtwin {meshtwin.__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", title="commands")
    for command in COMMANDS:
        command.add_parser(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line.

    Parameters
    ----------
    argv : sequence of str, optional
        The arguments after ``meshtwin``; default ``sys.argv[1:]``.

    Returns
    -------
    int
        The process exit status (0 success, 1 a failed self-check, 2 bad input, 130
        interrupted); argparse exits with 2 on a malformed command line.
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    return int(args.func(args))

"""The ``meshtwin`` command line: one module per command.

Each command module (:mod:`~meshtwin.cli.selfcheck`, :mod:`~meshtwin.cli.synth`,
:mod:`~meshtwin.cli.build`, :mod:`~meshtwin.cli.build_site`, :mod:`~meshtwin.cli.simulate`,
:mod:`~meshtwin.cli.predict`,
:mod:`~meshtwin.cli.view`, :mod:`~meshtwin.cli.adapt`, :mod:`~meshtwin.cli.demo`) has
``add_parser(subparsers)``, which declares the command and its options, and
``run(args) -> int``, which converts the parsed arguments into typed values, calls the library
and prints. Options several commands share are
parent parsers in :mod:`meshtwin.cli._common`. Library modules never import this package.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

import meshtwin
from meshtwin.cli import (
    adapt,
    build,
    build_site,
    calibrate,
    demo,
    predict,
    selfcheck,
    simulate,
    synth,
    view,
)
from meshtwin.cli._common import (
    HelpFormatter,
    OneLineErrorParser,
    caused_by_interrupt,
    report_interrupt,
    sigterm_as_interrupt,
)

__all__ = ["COMMANDS", "build_parser", "main"]

#: The command modules, in the order ``meshtwin --help`` lists them.
COMMANDS = (selfcheck, synth, build, build_site, simulate, predict, view, calibrate, adapt, demo)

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
  meshtwin predict data/synth31 --site-twin runs/site --out runs/pred.jsonl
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
    parser = OneLineErrorParser(
        prog="meshtwin",
        description=_DESCRIPTION,
        epilog=_EPILOG,
        formatter_class=HelpFormatter,
    )
    parser.add_argument("--version", action="version", version=f"meshtwin {meshtwin.__version__}")
    parser.add_argument(
        "--debug",
        action="store_true",
        help="on bad input, show the Python traceback instead of the one-line error",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", title="commands")
    for command in COMMANDS:
        command.add_parser(sub)
    return parser


def _input_error_types() -> tuple[type[BaseException], ...]:
    """The exceptions that mean bad input (printed on one line), not a programming error.

    The project's own errors all derive from ValueError; OSError covers FileNotFoundError,
    PermissionError and the other file errors of reading the inputs or writing --out.
    """
    return (ValueError, OSError)


def _one_line(err: BaseException) -> str:
    """``err`` as one line: ``FILE: reason`` for a file error, newlines folded otherwise."""
    if isinstance(err, OSError) and err.filename is not None:
        text = f"{err.filename}: {err.strerror or err}"
    else:
        text = str(err) or type(err).__name__
    return "; ".join(part.strip() for part in text.splitlines() if part.strip())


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
        interrupted by SIGINT or SIGTERM, with one line on stderr); argparse exits with 2 on a
        malformed command line. Bad input (a
        ValueError, such as the project's own errors, or an OSError) is printed as one line
        ``meshtwin COMMAND: FILE or OPTION: reason`` on stderr; with ``--debug`` it is re-raised
        to show the traceback. Any other exception is a bug and always propagates.
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 0
    try:
        with sigterm_as_interrupt():
            return int(args.func(args))
    except Exception as err:
        if args.debug or not (caused_by_interrupt(err) or isinstance(err, _input_error_types())):
            raise
        if caused_by_interrupt(err):
            return report_interrupt(f"meshtwin {args.command}")
        print(f"meshtwin {args.command}: {_one_line(err)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        if args.debug:
            raise
        return report_interrupt(f"meshtwin {args.command}")

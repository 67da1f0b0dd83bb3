"""The ehss command line (also python -m ehss): one module per subcommand, this file only
dispatches.

Each subcommand module exposes ``add_parser(subparsers)`` (registering its parser, with
``set_defaults(run=...)``) and a ``run(args) -> int``. The global options (-v, -q, --json,
--debug) are accepted before or after the subcommand; ``main`` makes the invocation's
:class:`~ehss.cli.console.UI` from them (``args.ui``) and keeps the command line
(``args.argv``) for the provenance of the output folders. A user error (:class:`EhssError`, or
a bad argument) is one line on stderr and exit code 2, a failed read or write of the system
(:class:`~ehss.config.errors.IOFailure`: a full disk, an I/O error) one line and exit code 1;
a traceback only with ``--debug``.
"""

from __future__ import annotations

import argparse
import os
import sys
import warnings
from typing import Any, Sequence

from ehss import __version__
from ehss.config.errors import EhssError

from . import (cmd_bench, cmd_config, cmd_decode, cmd_faults, cmd_firmware, cmd_generate,
               cmd_hil, cmd_identify, cmd_init, cmd_report, cmd_sim, cmd_sweep, cmd_verify,
               demo)
from .console import UI

# the subcommands in the order --help lists them
SUBCOMMANDS = (cmd_init, cmd_config, cmd_generate, cmd_verify, cmd_sim, cmd_sweep, cmd_hil,
               cmd_decode, cmd_faults, cmd_firmware, cmd_identify, cmd_bench, cmd_report, demo)


DESCRIPTION = ("Generate, prove, run in the loop and ship the laminar-flow compensator and P "
               "loop of an electro-hydraulic servo axis as fixed-point C.")


def _show_warning(message: Warning | str, category: type[Warning], filename: str, lineno: int,
                  file: object = None, line: str | None = None) -> None:
    """A warning (a deprecated config key, ...) as one line for the user."""
    print(f"ehss: warning: {message}", file=sys.stderr)


class _Parser(argparse.ArgumentParser):
    """argparse, but a bad argument raises instead of printing usage and exiting."""

    def error(self, message: str) -> "argparse.NoReturn":  # type: ignore[name-defined]
        raise EhssError(f"{self.prog}: {message} (see --help)")


def _add_global_options(p: argparse.ArgumentParser, *, top: bool) -> None:
    """-v/-q/--json/--debug; on a subcommand's parser without defaults, so that an option given
    before the subcommand is not reset by its parser."""
    def d(value: Any) -> Any:
        return value if top else argparse.SUPPRESS

    p.add_argument("-v", "--verbose", action="count", default=d(0),
                   help="say more on stderr: what is done (-v), the details (-vv)")
    p.add_argument("-q", "--quiet", action="store_true", default=d(False),
                   help="print nothing on success (errors still get their line on stderr)")
    p.add_argument("--json", action="store_true", default=d(False),
                   help="machine output: one JSON document on stdout, full precision, no "
                        "tables and no progress bars")
    p.add_argument("--debug", action="store_true", default=d(False),
                   help="show tracebacks on errors")


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="ehss", description=DESCRIPTION)
    parser.add_argument("--version", action="version", version=f"ehss {__version__}")
    _add_global_options(parser, top=True)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for command in SUBCOMMANDS:
        command.add_parser(sub)
    for p in sub.choices.values():
        _add_global_options(p, top=False)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv
    if not debug:
        warnings.showwarning = _show_warning
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
        if not getattr(args, "run", None):
            parser.print_help()
            return 2
        ui = args.ui = UI(verbosity=args.verbose, quiet=args.quiet and not args.json,
                          json_mode=args.json)
        args.argv = ["ehss", *argv]
        try:
            return int(args.run(args) or 0)
        finally:
            ui.end()     # a progress bar a failed step left running
    except EhssError as e:
        if debug:
            raise
        print(f"ehss: error: {e}", file=sys.stderr)
        return e.exit_code
    except BrokenPipeError:   # the reader went away (| head): stop quietly
        sys.stdout = open(os.devnull, "w")  # noqa: SIM115 - replaces the closed stream for exit
        return 0
    except KeyboardInterrupt:
        print("ehss: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())

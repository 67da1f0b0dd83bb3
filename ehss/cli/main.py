"""The `ehss` command line (also `python -m ehss`): one module per subcommand, this file only
dispatches.

Each subcommand module exposes ``add_parser(subparsers)`` (registering its parser, with
``set_defaults(run=...)``) and a ``run(args) -> int``. A user error (:class:`EhssError`, or a bad
argument) is one line on stderr and exit code 2; a traceback only with ``--debug``.
"""

from __future__ import annotations

import argparse
import sys
import warnings
from typing import Sequence

from ehss import __version__
from ehss.codegen.errors import EhssError

from . import (cmd_bench, cmd_config, cmd_faults, cmd_firmware, cmd_generate, cmd_hil, cmd_init,
               cmd_report, cmd_sim, cmd_verify, demo)

# the subcommands in the order --help lists them
SUBCOMMANDS = (cmd_init, cmd_config, cmd_generate, cmd_verify, cmd_sim, cmd_hil, cmd_faults,
               cmd_firmware, cmd_bench, cmd_report, demo)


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


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="ehss", description=DESCRIPTION)
    parser.add_argument("--version", action="version", version=f"ehss {__version__}")
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for command in SUBCOMMANDS:
        command.add_parser(sub)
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
        return int(args.run(args) or 0)
    except EhssError as e:
        if debug:
            raise
        print(f"ehss: error: {e}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("ehss: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())

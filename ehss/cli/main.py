"""The ehss command line (also python -m ehss): one module per subcommand, this file only
dispatches.

Each subcommand module (:data:`COMMANDS`) exposes ``add_parser(subparsers)`` (registering its
parser, with ``set_defaults(run=...)``) and a ``run(args) -> int``. Only the module of the
command given is imported (every one for ``ehss --help`` or an unknown command), and a command
imports what its work needs when it runs: ``ehss --version`` loads no subcommand at all. The
global options (-v, -q, --json,
--debug) are accepted before or after the subcommand; ``main`` makes the invocation's
:class:`~ehss.cli.console.UI` from them (``args.ui``) and keeps the command line
(``args.argv``) for the provenance of the output folders. A user error (:class:`EhssError`, or
a bad argument) is one line on stderr and exit code 2, a failed read or write of the system
(:class:`~ehss.config.errors.IOFailure`: a full disk, an I/O error) one line and exit code 1;
a traceback only with ``--debug``.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
import warnings
from typing import Any, Iterable, Sequence

from ehss import __version__
from ehss.config.errors import EhssError

# command name -> the module that defines it, in the order --help lists them
COMMANDS = {
    "init": "ehss.cli.cmd_init",
    "config": "ehss.cli.cmd_config",
    "generate": "ehss.cli.cmd_generate",
    "verify": "ehss.cli.cmd_verify",
    "scenarios": "ehss.cli.cmd_scenarios",
    "sim": "ehss.cli.cmd_sim",
    "tune": "ehss.cli.cmd_tune",
    "sweep": "ehss.cli.cmd_sweep",
    "hil": "ehss.cli.cmd_hil",
    "node": "ehss.cli.cmd_node",
    "decode": "ehss.cli.cmd_decode",
    "faults": "ehss.cli.cmd_faults",
    "firmware": "ehss.cli.cmd_firmware",
    "identify": "ehss.cli.cmd_identify",
    "bench": "ehss.cli.cmd_bench",
    "report": "ehss.cli.cmd_report",
    "demo": "ehss.cli.demo",
}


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


def command_of(argv: Sequence[str]) -> str | None:
    """The subcommand ``argv`` names: its first word that is not an option (no global option
    takes a value), if that is a command; None otherwise (no command, --version, --help, a
    misspelt command)."""
    word = next((a for a in argv if not a.startswith("-")), None)
    return word if word in COMMANDS else None


def _asks_version(argv: Sequence[str]) -> bool:
    """Whether argparse would print the version and stop: --version before any help option or
    command word."""
    first = next((a for a in argv if a in ("--version", "-h", "--help") or not a.startswith("-")),
                 None)
    return first == "--version"


def commands_to_load(argv: Sequence[str]) -> list[str]:
    """The commands whose modules ``argv`` needs: the one it names; none where it asks for the
    version; else every one (for --help, and so that a misspelt command lists the choices)."""
    command = command_of(argv)
    if command:
        return [command]
    return [] if _asks_version(argv) else list(COMMANDS)


def build_parser(commands: Iterable[str] = COMMANDS) -> argparse.ArgumentParser:
    """The parser with the subcommands ``commands`` (only their modules are imported)."""
    parser = _Parser(prog="ehss", description=DESCRIPTION)
    parser.add_argument("--version", action="version", version=f"ehss {__version__}")
    _add_global_options(parser, top=True)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    for name in commands:
        importlib.import_module(COMMANDS[name]).add_parser(sub)
    for p in sub.choices.values():
        _add_global_options(p, top=False)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv
    if not debug:
        warnings.showwarning = _show_warning
    try:
        parser = build_parser(commands_to_load(argv))
        args = parser.parse_args(argv)
        if not getattr(args, "run", None):
            parser.print_help()
            return 2
        from .console import UI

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

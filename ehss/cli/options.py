"""Options several subcommands share, defined once: the config, the compensator runs, the
output folder and its provenance, and the argument types argparse checks."""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path
from typing import Any, Callable, Iterable

from ehss.config import Config, load
from ehss.config.errors import EhssError
from ehss.config.numbers import parse_float, parse_int
from ehss.config.resources import example_config

from .console import log


def add_config_option(p: Any) -> None:
    """``--config CONFIG``; without it, the bundled paper bench."""
    p.add_argument("--config", default=None, metavar="CONFIG",
                   help="bench config (TOML; default: the bundled paper bench, "
                        "see ehss init)")


def config_path(args: argparse.Namespace) -> str:
    return str(args.config) if args.config else str(example_config())


def load_config(args: argparse.Namespace) -> Config:
    return load(config_path(args))


def check_plant_inputs(cfg: Config) -> None:
    """Read the files the plant of ``cfg`` reads (``plant.flow_table`` of a law table), so that
    a bad one is refused before an output folder is made (the grids are kept for the run)."""
    from ehss.hil.sim.flow_table import load_grids
    load_grids(cfg)


# --compensator: which runs, in the order they are made (off first: the paper's comparison)
COMPENSATOR_RUNS = {"on": (True,), "off": (False,), "both": (False, True)}


def add_compensator_option(p: Any) -> None:
    """``--compensator on|off|both`` (default both)."""
    p.add_argument("--compensator", default="both", choices=list(COMPENSATOR_RUNS),
                   help="run with the compensator on, off or both (default both: the paper's "
                        "comparison)")


def compensator_runs(args: argparse.Namespace) -> tuple[bool, ...]:
    return COMPENSATOR_RUNS[args.compensator]


def positive_float(limit: float, what: str = "a number") -> Callable[[str], float]:
    """An argparse ``type``: a finite number > 0 and <= limit, in plain decimal
    (:func:`ehss.config.numbers.parse_float`: NaN, inf, ``1_0`` and non-ASCII digits fail)."""
    def parse(text: str) -> float:
        x = parse_float(text)
        if x is None or not 0 < x <= limit:
            raise argparse.ArgumentTypeError(f"got {text!r}; allowed: {what} > 0 and "
                                             f"<= {limit:g}")
        return x
    return parse


def bounded_int(lo: int, hi: int, what: str = "a whole number") -> Callable[[str], int]:
    """An argparse ``type``: a whole number lo..hi in decimal digits
    (:func:`ehss.config.numbers.parse_int`: ``1_0`` and non-ASCII digits fail)."""
    def parse(text: str) -> int:
        n = parse_int(text)
        if n is None or not lo <= n <= hi:
            raise argparse.ArgumentTypeError(f"got {text!r}; allowed: {what} {lo}..{hi}")
        return n
    return parse


def add_force_option(p: Any) -> None:
    """``--force``: write into an output folder that holds files of the names the command
    writes though ehss did not write them (:func:`ehss.config.files.check_out_folder`)."""
    p.add_argument("--force", action="store_true",
                   help="write into DIR even where it holds files of the names this command "
                        "writes that are not an earlier ehss output (refused without it)")


# the files every run folder gets (ehss.codegen.provenance), and a run's own
PROVENANCE_FILES = ("config.toml", "provenance.json", "ehss.dbc")
RUN_FOLDERS = ("comp-off", "comp-on")       # the runs of --compensator both
RUN_FILES = (*PROVENANCE_FILES, "run.csv", "summary.json", *RUN_FOLDERS)


def writable_out(out: Path) -> Path:
    """``out``, created if missing, once a file could be written there: an output folder that
    cannot take the run's files is one clear error before anything runs."""
    try:
        if out.exists() and not out.is_dir():
            raise EhssError(f"-o {out}: exists and is not a folder")
        out.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=out):
            pass
    except OSError as e:
        raise EhssError(f"-o {out}: cannot write there: {e.strerror or e}") from None
    return out


def provenance(args: argparse.Namespace, out: Path, cfg: Config,
               files: Iterable[str | Path], *, can: bool = False) -> list[Path]:
    """The provenance files of an output folder (:mod:`ehss.codegen.provenance`), with this
    invocation's command line; returns the paths written."""
    from ehss.codegen.provenance import write_provenance

    command = getattr(args, "argv", None) or ["ehss", str(getattr(args, "command", ""))]
    written = write_provenance(out, cfg, files, command=command, can=can)
    log.debug("provenance of %s: %s", out, ", ".join(p.name for p in written))
    return written

"""What a command imports: the command line alone and ``--version`` load none of the large
libraries, ``generate`` and ``verify`` none of the plotting, table-file and cluster ones.

Each command runs in a new interpreter and ``sys.modules`` is read when it returns
(:func:`ehss.bench.startup.heavy_imported`); how long start-up takes is ``make bench``'s
table, never asserted.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from ehss.bench.startup import HEAVY, heavy_imported
from ehss.cli.main import COMMANDS, commands_to_load

from .conftest import CONFIGS

NONE_AT_START = {"scipy", "matplotlib", "pyarrow", "dask", "distributed", "unicorn"}
NONE_FOR_CODE = {"matplotlib", "pyarrow", "dask", "distributed"}


def test_the_probe_looks_for_every_library_named_here() -> None:
    assert NONE_AT_START | NONE_FOR_CODE <= set(HEAVY)


@pytest.mark.parametrize("argv", [[], ["--version"]], ids=["import ehss.cli.main", "--version"])
def test_the_command_line_alone_imports_no_large_library(argv: list[str]) -> None:
    assert not set(heavy_imported(argv)) & NONE_AT_START


def test_generate_imports_no_plotting_table_file_or_cluster_library(tmp_path: Path) -> None:
    loaded = set(heavy_imported(["generate", str(CONFIGS["bench"]), "-o", str(tmp_path)]))
    assert not loaded & NONE_FOR_CODE, loaded
    assert (tmp_path / "ehss_ctrl.c").is_file()     # the command did its work


def test_verify_imports_no_plotting_table_file_or_cluster_library() -> None:
    loaded = set(heavy_imported(["verify", str(CONFIGS["bench"])]))
    assert not loaded & NONE_FOR_CODE, loaded
    # it generated the C (jinja2) and swept the envelope (numpy): the probe sees its imports
    # (cffi itself only where the build was not cached yet)
    assert {"jinja2", "numpy"} <= loaded


@pytest.mark.parametrize("argv, loaded", [
    (["generate", "x.toml"], ["generate"]),
    (["-v", "--json", "sim", "dp-sweep"], ["sim"]),
    (["--version"], []),
    (["-q", "--version"], []),
    (["--help"], list(COMMANDS)),
    (["frobnicate"], list(COMMANDS)),       # so that argparse lists the choices
    ([], list(COMMANDS)),
])
def test_only_the_named_command_is_loaded(argv: list[str], loaded: list[str]) -> None:
    assert commands_to_load(argv) == loaded

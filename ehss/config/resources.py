"""Where the package's data lives on disk: templates, C sources, scenarios, example configs.

Found through the import system (:mod:`importlib.resources`), so a checkout, an editable
install and an installed wheel all work; the data are never written to.
"""

from __future__ import annotations

from importlib.resources import files
from pathlib import Path

from .errors import EhssError


def package_dir(package: str) -> Path:
    """The folder of an ``ehss`` package on the file system (compilers need real paths)."""
    root = files(package)
    if not isinstance(root, Path):
        raise EhssError(f"{package} is installed in a form without real files ({root!r}); "
                        "install ehss as a normal (unzipped) package")
    return root


def example_config(name: str = "bench.toml") -> Path:
    """A bundled example config; ``bench.toml`` is the paper's bench, the default everywhere."""
    return package_dir("ehss.examples") / name

"""Generation: config -> {file name: text} (pure), and the one place that writes them.

:func:`generate` returns every generated file: the controller (ehss_ctrl.[ch], manifest.json)
and, where :mod:`codegen.can` is present, the CAN database and its C pack/unpack.
:func:`write_files` writes every file in full into a temporary folder inside the target first
and only then renames each into place, so no generated file is ever left half-written.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path
from typing import Mapping

from . import can
from .config import Config
from .design import Design, design
from .errors import EhssError
from .render import render


def generate(cfg: Config, d: Design | None = None) -> dict[str, str]:
    """All generated files for ``cfg``, as texts (byte-stable: no timestamps)."""
    d = design(cfg) if d is None else d
    files = render(d, can=can.manifest_entry(cfg))
    files.update(can.render_files(cfg))
    return dict(sorted(files.items()))


def write_files(files: Mapping[str, str], out_dir: str | Path) -> Path:
    """Write ``files`` into ``out_dir``; returns the folder.

    Other files in ``out_dir`` are left alone; the generated ones are all written to a
    temporary folder first and moved in (one rename each) only after every one was written.
    """
    out = Path(out_dir)
    try:
        out.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=".ehss-", dir=out))
    except OSError as e:
        raise EhssError(f"-o {out_dir}: cannot create the output folder: "
                        f"{e.strerror or e}") from None
    try:
        for name, text in files.items():
            (tmp / name).write_text(text, encoding="utf-8", newline="\n")
        for name in files:
            os.replace(tmp / name, out / name)
    except OSError as e:
        raise EhssError(f"-o {out_dir}: cannot write the generated files: "
                        f"{e.strerror or e}") from None
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return out

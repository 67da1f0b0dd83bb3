"""The one place that writes generated files: all or nothing, never half-written.

:func:`write_files` writes every file in full into a temporary folder inside the target first
and only then renames each into place.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path
from typing import Mapping

from ehss.config.errors import EhssError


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

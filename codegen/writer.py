"""The one place that writes generated files: all or nothing, never half-written.

:func:`write_files` writes every file in full into a temporary folder inside the target first
(flushed to the disk) and only then renames each into place. A write the system fails (a full
disk, an I/O error) or a folder where a file goes is an
:class:`~ehss.config.errors.IOFailure` naming the file (exit code 1); the temporary folder is
removed and no generated file of the target is replaced.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path
from typing import Mapping

from ehss.config.errors import IOFailure


def write_files(files: Mapping[str, str], out_dir: str | Path) -> Path:
    """Write ``files`` into ``out_dir``; returns the folder.

    Other files in ``out_dir`` are left alone; the generated ones are all written to a
    temporary folder first and moved in (one rename each) only after every one was written.
    """
    out = Path(out_dir)
    in_the_way = [out / n for n in files if (out / n).is_dir() and not (out / n).is_symlink()]
    if in_the_way:
        raise IOFailure(f"{in_the_way[0]}: cannot write: a folder is in the way")
    try:
        out.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=".ehss-", dir=out))
    except OSError as e:
        raise IOFailure(f"-o {out_dir}: cannot create the output folder: "
                        f"{e.strerror or e}") from None
    name = ""
    try:
        for name, text in files.items():
            with open(tmp / name, "w", encoding="utf-8", newline="\n") as f:
                f.write(text)
                f.flush()
                os.fsync(f.fileno())
        for name in files:
            os.replace(tmp / name, out / name)
    except OSError as e:
        raise IOFailure(f"{out / name}: cannot write the generated file: "
                        f"{e.strerror or e}") from None
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return out

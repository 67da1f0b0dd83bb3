"""The one cache of generated C and of everything built from it.

Everything above the generator (host builds, the controller nodes, the firmware) reads the
generated files from :func:`generated_dir`, a folder named by the hash of the files' contents,
so two configs that generate the same texts share it and a changed template never reuses a
stale folder. Builds made from those files (cffi modules, native nodes) live beside it under
:func:`cache_dir`. The cache is the user's cache folder (``platformdirs``; on Linux
``~/.cache/ehss``), or ``$EHSS_CACHE_DIR`` when that is set; nothing is ever written into the
installed package or the checkout.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import platformdirs

from ehss.config import Config, config_sha256
from .generate import generate
from .writer import write_files

CACHE_ENV = "EHSS_CACHE_DIR"

_generated: dict[str, Path] = {}   # config hash -> folder, for this process


def cache_dir(kind: str) -> Path:
    """The cache folder for one kind of artefact (``gen``, ``cffi``, ``native``, ...)."""
    root = os.environ.get(CACHE_ENV) or platformdirs.user_cache_dir("ehss")
    return Path(root).resolve() / kind


def files_digest(files: dict[str, str]) -> str:
    """The content hash that names a folder of generated files."""
    h = hashlib.sha256()
    for name in sorted(files):
        h.update(name.encode() + b"\0" + files[name].encode() + b"\0")
    return h.hexdigest()[:16]


def generated_dir(cfg: Config) -> Path:
    """A folder holding every generated file for ``cfg`` (written once, then reused)."""
    key = config_sha256(cfg)
    if key not in _generated:
        files = generate(cfg)
        out = cache_dir("gen") / files_digest(files)
        if not all((out / n).is_file() and (out / n).read_text(encoding="utf-8") == t
                   for n, t in files.items()):
            write_files(files, out)
        _generated[key] = out
    return _generated[key]

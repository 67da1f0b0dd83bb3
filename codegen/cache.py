"""The one cache of generated C and of everything built from it.

Everything above the generator (host builds, the controller nodes, the firmware) reads the
generated files from :func:`generated_dir`, a folder named by the hash of the files' contents,
so two configs that generate the same texts share it and a changed template never reuses a
stale folder. Builds made from those files (cffi modules, native nodes) live beside it under
:func:`cache_dir`. The cache is the user's cache folder (``platformdirs``; on Linux
``~/.cache/ehss``), or ``$EHSS_CACHE_DIR`` when that is set; nothing is ever written into the
installed package or the checkout.

A build is a cache *entry*: a folder ``cache_dir(kind)/<name>`` holding the built files and
``entry.json``, the sha256 of each. A builder works in a staging folder of its own (a hidden
``.<name>.*`` beside the entry, unique to the process and thread) and publishes the finished
folder with one rename (:func:`publish`), so no process ever sees half an entry and
concurrent builders of one key never write into each other's files; the first rename wins and
the others drop their copy. A reader takes an entry's file only once its digest matches
(:func:`verified_file`); an entry that fails that (a file truncated, emptied or overwritten,
an entry of an older layout) is moved aside and removed (:func:`discard`) and built again.
"""

from __future__ import annotations

import errno
import hashlib
import json
import os
import shutil
import tempfile
import threading
from pathlib import Path
from typing import Sequence

import platformdirs

from ehss.config import Config, config_sha256
from .generate import generate
from .writer import write_files

CACHE_ENV = "EHSS_CACHE_DIR"

ENTRY_FILE = "entry.json"          # an entry's digests: {"files": {name: sha256}}
ENTRY_BYTES_MAX = 64 << 10         # an entry.json is a few hundred bytes

_generated: dict[tuple[Path, str], Path] = {}   # (cache root, config hash) -> folder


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


def _holds(path: Path, text: str) -> bool:
    """Whether ``path`` is a regular file holding exactly ``text`` (anything else, garbage
    included, is no)."""
    data = text.encode()
    try:
        return (path.is_file() and not path.is_symlink() and path.stat().st_size == len(data)
                and path.read_bytes() == data)
    except OSError:
        return False


def generated_dir(cfg: Config) -> Path:
    """A folder holding every generated file for ``cfg`` (written once, then reused; a file
    found different from what the generator makes is written again)."""
    key = (cache_dir("gen"), config_sha256(cfg))
    if key not in _generated:
        files = generate(cfg)
        out = key[0] / files_digest(files)
        if not all(_holds(out / n, t) for n, t in files.items()):
            write_files(files, out)
        _generated[key] = out
    return _generated[key]


def file_sha256(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def staging_dir(entry: Path) -> Path:
    """A new, empty folder beside ``entry`` for one builder (this process and thread) to build
    it in."""
    entry.parent.mkdir(parents=True, exist_ok=True)
    return Path(tempfile.mkdtemp(prefix=f".{entry.name}.{os.getpid()}.{threading.get_ident()}.",
                                 dir=entry.parent))


def publish(staging: Path, entry: Path, files: Sequence[str]) -> None:
    """Record the digests of ``files`` (names in ``staging``) and move ``staging`` into place
    as ``entry`` with one rename. If another builder published the entry first, its entry
    stays and ``staging`` is removed."""
    digests = {n: file_sha256(staging / n) for n in files}
    (staging / ENTRY_FILE).write_text(json.dumps({"files": digests}, indent=1) + "\n",
                                      encoding="utf-8")
    try:
        os.rename(staging, entry)
    except OSError as e:
        shutil.rmtree(staging, ignore_errors=True)
        if e.errno not in (errno.EEXIST, errno.ENOTEMPTY):
            raise


def verified_file(entry: Path, name: str) -> Path | None:
    """``entry/name`` if the entry records it and its sha256 matches the record; None for an
    entry that is missing, incomplete, of another layout or damaged."""
    try:
        record = entry / ENTRY_FILE
        if not record.is_file() or record.stat().st_size > ENTRY_BYTES_MAX:
            return None
        doc = json.loads(record.read_text(encoding="utf-8"))
        want = doc["files"][name]
        path = entry / name
        if not path.is_file() or path.is_symlink():
            return None
        return path if file_sha256(path) == want else None
    except (OSError, ValueError, KeyError, TypeError, RecursionError):
        return None


def discard(entry: Path) -> None:
    """Remove an entry that failed its check: renamed aside first (so no reader takes a file
    of it from now on), then deleted."""
    aside = entry.with_name(f".{entry.name}.discarded.{os.getpid()}.{threading.get_ident()}")
    try:
        os.rename(entry, aside)
    except FileNotFoundError:
        return
    except OSError:
        aside = entry
    if aside.is_dir() and not aside.is_symlink():
        shutil.rmtree(aside, ignore_errors=True)
    else:
        aside.unlink(missing_ok=True)

"""Provenance of an output folder: the config it ran, its hash, the generator and the files.

Every command that writes an output folder (generate, sim, hil, firmware, bench, faults, demo)
ends with :func:`write_provenance`, which adds beside the folder's files:

* ``config.toml``: the validated config as TOML (every value, defaults filled in), so the run
  can be repeated and the folder read without the original file;
* ``ehss.dbc`` for runs over CAN: the CAN database the run's frames were packed with (the
  EHSS_* set, or the CANopen device's frames with ``can.profile = "cia408"``), so its
  log decodes with the right scaling (``ehss decode``); a folder of ``ehss generate`` already
  holds it;
* ``provenance.json``: the keys of :data:`KEYS` (``config_sha256`` as in the generated files'
  banner and the manifest, ``generator_version``, ``can_profile`` (the config's CAN
  profile), the command line, the DBC's file name and
  hash or null, and ``files``: each file the command wrote, as a path relative to the folder
  with its size and sha256). No time stamp: the same command over the same config writes the
  same bytes (the files' own times say when).
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any, Iterable, Sequence

import tomli_w

from ehss import __version__

from ehss.config import Config, config_sha256, to_dict
from ehss.config.schema import CAN_PROFILES
from .canopen_dbc import profile_dbc
from ehss.config.documents import HEX64, PLAIN_NAME, checked
from ehss.config.errors import EhssError, InputFileError, IOFailure
from ehss.config.files import read_json, write_text

CONFIG_FILE = "config.toml"
DBC_FILE = "ehss.dbc"
PROVENANCE_FILE = "provenance.json"
KEYS = ("generator", "generator_version", "config_name", "config_sha256", "config_file",
        "can_profile", "dbc_file", "dbc_sha256", "command", "files")


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with path.open("rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _without_none(d: Any) -> Any:
    """TOML has no null: an unset optional value is left out (loading fills in None again)."""
    if isinstance(d, dict):
        return {k: _without_none(v) for k, v in d.items() if v is not None}
    return d


def config_toml(cfg: Config) -> str:
    """The validated config as TOML, with a comment naming its hash."""
    return (f"# the validated config of this run (ehss {__version__}); "
            f"config_sha256 {config_sha256(cfg)}\n" + tomli_w.dumps(_without_none(to_dict(cfg))))


def write_provenance(out_dir: str | Path, cfg: Config, files: Iterable[str | Path], *,
                     command: Sequence[str], can: bool = False) -> list[Path]:
    """Write config.toml, the DBC when ``can`` (unless the folder already holds the same one)
    and provenance.json into ``out_dir``, listing ``files`` (the files the command wrote there
    or below). Returns the paths it wrote."""
    out = Path(out_dir)
    written = []
    try:
        write_text(out / CONFIG_FILE, config_toml(cfg))
        written.append(out / CONFIG_FILE)
        dbc_sha = None
        if can:
            text = profile_dbc(cfg)
            dbc = out / DBC_FILE
            if not (dbc.is_file() and dbc.read_text(encoding="utf-8") == text):
                write_text(dbc, text)
                written.append(dbc)
            dbc_sha = _sha256(dbc)
        listed: dict[str, dict[str, Any]] = {}
        for f in [*files, *written]:
            p = Path(f)
            rel = Path(os.path.relpath(p.resolve(), out.resolve())).as_posix()
            listed[rel] = {"bytes": p.stat().st_size, "sha256": _sha256(p)}
        doc = {"generator": "ehss", "generator_version": __version__, "config_name": cfg.name,
               "config_sha256": config_sha256(cfg), "config_file": CONFIG_FILE,
               "can_profile": cfg.can.profile, "dbc_file": DBC_FILE if can else None,
               "dbc_sha256": dbc_sha,
               "command": list(command),
               "files": dict(sorted(listed.items()))}
        write_text(out / PROVENANCE_FILE, json.dumps(doc, indent=2) + "\n")
    except OSError as e:
        raise IOFailure(f"-o {out}: cannot write the provenance files: "
                        f"{e.strerror or e}") from None
    written.append(out / PROVENANCE_FILE)
    return written


# what read_provenance accepts: the keys write_provenance writes, each of its type; the files
# named are plain names beside provenance.json (the DBC, the config) or relative paths below it
_RELATIVE = {"type": "string", "maxLength": 4096,
             "pattern": r"^(?!/)(?!.*(^|/)\.\.(/|$))[^\x00-\x1f]+$"}
SCHEMA: dict[str, Any] = {
    "type": "object",
    "required": list(KEYS),
    "properties": {
        "generator": {"const": "ehss"},
        "generator_version": {"type": "string", "maxLength": 200},
        "config_name": {"type": "string", "maxLength": 1000},
        "config_sha256": HEX64,
        "config_file": PLAIN_NAME,
        "can_profile": {"enum": list(CAN_PROFILES)},
        "dbc_file": {"oneOf": [PLAIN_NAME, {"type": "null"}]},
        "dbc_sha256": {"oneOf": [HEX64, {"type": "null"}]},
        "command": {"type": "array", "items": {"type": "string"}},
        "files": {"type": "object", "propertyNames": _RELATIVE,
                  "additionalProperties": {
                      "type": "object", "required": ["bytes", "sha256"],
                      "properties": {"bytes": {"type": "integer", "minimum": 0},
                                     "sha256": HEX64}}},
    },
}


def read_provenance(run_dir: str | Path) -> dict[str, Any]:
    """A folder's provenance.json checked against :data:`SCHEMA`, or one clear EhssError saying
    why there is none."""
    d = Path(run_dir)
    p = d / PROVENANCE_FILE
    if not d.is_dir():
        raise EhssError(f"RUN_DIR {d}: not a folder")
    if not (p.exists() or p.is_symlink()):
        raise EhssError(f"RUN_DIR {d}: no {PROVENANCE_FILE} (not an ehss output folder, or "
                        "written before ehss recorded provenance)")
    try:
        doc = checked(read_json(p), SCHEMA, str(p), "a provenance record of ehss")
    except InputFileError as e:
        raise EhssError(f"RUN_DIR {d}: {PROVENANCE_FILE}: {e.detail}") from None
    return dict(doc)

"""A command of ehss on a full disk, for tests/test_hostile_disk.py.

``python -m tests.full_disk DIR FREE -- ARGV...`` (inside a mount namespace, with a small tmpfs
mounted on DIR: see :func:`run_on_full_disk`) fills DIR up to FREE bytes left free, runs
``ehss ARGV`` in this process and prints one JSON document: the exit code, stderr, every path
left under DIR (the filler left out) and the text of the small JSON files among them. The
tmpfs goes away with the namespace, so what the command left is reported from inside it.
"""

from __future__ import annotations

import contextlib
import errno
import io
import json
import os
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

FILLER = ".filler"
DISK_BYTES = 4 << 20        # the tmpfs


def fill(folder: Path, free: int) -> None:
    """Write a filler file into ``folder`` until the disk is full, then give ``free`` bytes
    back."""
    path = folder / FILLER
    block = bytes(1 << 16)
    with open(path, "wb", buffering=0) as f:
        try:
            while True:
                f.write(block)
        except OSError as e:
            if e.errno != errno.ENOSPC:
                raise
    size = path.stat().st_size
    os.truncate(path, max(0, size - free))


def main(argv: list[str]) -> int:
    folder, free, rest = Path(argv[0]), int(argv[1]), argv[argv.index("--") + 1:]
    from ehss.cli.main import main as ehss_main

    fill(folder, free)
    err = io.StringIO()
    with contextlib.redirect_stderr(err), contextlib.redirect_stdout(io.StringIO()):
        try:
            code: Any = ehss_main(rest)
        except BaseException as e:   # noqa: BLE001 - reported to the test
            code = f"raised {type(e).__name__}: {e}"
    left = sorted(p.relative_to(folder).as_posix() for p in folder.rglob("*")
                  if p.name != FILLER)
    texts = {p: (folder / p).read_text(errors="replace") for p in left
             if p.endswith(".json") and (folder / p).is_file()
             and (folder / p).stat().st_size < 100_000}
    print(json.dumps({"code": code, "err": err.getvalue(), "left": left, "json": texts}))
    return 0


def run_on_full_disk(folder: Path, free: int, argv: list[str], *, setup: str = "",
                     timeout_s: float = 300.0) -> dict[str, Any]:
    """``ehss ARGV`` with ``folder`` a DISK_BYTES tmpfs that has ``free`` bytes left, in a
    mount namespace of its own (``unshare``; as root, or mapped to root in a user namespace).
    ``setup`` is a shell command run on the empty tmpfs first (e.g. copying a sweep in)."""
    unshare = shutil.which("unshare")
    assert unshare, "unshare (util-linux) is needed to mount a small tmpfs"
    folder.mkdir(parents=True, exist_ok=True)
    userns = [] if os.geteuid() == 0 else ["--map-root-user"]
    script = (f"mount -t tmpfs -o size={DISK_BYTES} tmpfs {folder} && {setup or 'true'} && "
              f'exec "{sys.executable}" -m tests.full_disk {folder} {free} -- "$@"')
    r = subprocess.run([unshare, "--mount", *userns, "sh", "-c", script, "sh", *argv],
                       capture_output=True, text=True, timeout=timeout_s,
                       cwd=Path(__file__).resolve().parent.parent)
    assert r.returncode == 0 and r.stdout.strip(), (r.returncode, r.stderr[-3000:])
    doc: dict[str, Any] = json.loads(r.stdout.strip().splitlines()[-1])
    return doc


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))

"""Start-up benchmark: the wall time of a command that does little, beside the interpreter's own.

Each command runs as its own process, as a user starts it, :data:`RUNS` times: ``python -c
pass`` (the floor: the interpreter alone), ``ehss --version`` (the command line itself) and
``ehss generate CONFIG`` (the smallest command with real work: the fixed-point design and the
texts written into a temporary folder). Beside the times, the libraries of :data:`HEAVY` each
command has imported when it is done (:func:`heavy_imported`, read from ``sys.modules`` in a
process of its own). Times depend on the machine and its load: printed, never asserted.

Run alone: ``python -m ehss.bench.startup [CONFIG]``.
"""

from __future__ import annotations

import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Sequence

from rich.text import Text

from ehss.config import Config
from ehss.config.resources import example_config
from ehss.config.tables import table

from .result import Result

RUNS = 5   # processes per command; the table gives the median and the fastest

# the large libraries a command may pull in, by top-level package name
HEAVY = ("numpy", "scipy", "jinja2", "cffi", "cantools", "can", "rich", "matplotlib",
         "pyarrow", "dask", "distributed", "unicorn")

# run in a fresh interpreter: the command through ehss.cli.main, then the HEAVY packages loaded
_PROBE = """
import contextlib, io, json, sys
from ehss.cli.main import main
argv, heavy = json.loads(sys.argv[1]), json.loads(sys.argv[2])
if argv:
    with contextlib.redirect_stdout(io.StringIO()):
        try:
            code = main(argv)
        except SystemExit as e:
            code = e.code
else:
    code = 0
print(json.dumps({"code": code, "loaded": [h for h in heavy if h in sys.modules]}))
"""


def heavy_imported(argv: Sequence[str]) -> list[str]:
    """The packages of :data:`HEAVY` that ``ehss ARGV`` (``[]``: ``import ehss.cli.main``
    alone) has imported when it returns, from a new interpreter; an error if the command
    failed."""
    r = subprocess.run([sys.executable, "-c", _PROBE, json.dumps(list(argv)), json.dumps(HEAVY)],
                       capture_output=True, text=True, check=False)
    if r.returncode != 0:
        raise RuntimeError(f"ehss {' '.join(argv)}: the probe failed: {r.stderr.strip()}")
    doc = json.loads(r.stdout.strip().splitlines()[-1])
    if doc["code"] not in (0, None):
        raise RuntimeError(f"ehss {' '.join(argv)}: exit code {doc['code']}")
    return list(doc["loaded"])


def _ehss() -> list[str]:
    """How a user starts ehss here: the console script beside this interpreter, else
    ``python -m ehss``."""
    script = Path(sys.executable).with_name("ehss")
    return [str(script)] if script.is_file() else [sys.executable, "-m", "ehss"]


def _seconds(argv: Sequence[str]) -> list[float]:
    out = []
    for _ in range(RUNS):
        t0 = time.perf_counter()
        subprocess.run(argv, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        out.append(time.perf_counter() - t0)
    return out


def bench(cfg: Config, config_path: str | None = None) -> Result:
    """Start-up times of ``python -c pass``, ``ehss --version`` and ``ehss generate`` (with
    the config at ``config_path``, default the bundled bench) and what each imported."""
    path = config_path or str(example_config())
    with tempfile.TemporaryDirectory(prefix="ehss-startup-") as tmp:
        commands = [("python -c pass", [sys.executable, "-c", "pass"], None),
                    ("ehss --version", [*_ehss(), "--version"], ["--version"]),
                    (f"ehss generate {Path(path).name}", [*_ehss(), "generate", path, "-o", tmp],
                     ["generate", path, "-o", tmp])]
        rows: list[dict[str, Any]] = []
        for name, argv, probe in commands:
            ts = _seconds(argv)
            rows.append({"command": name, "median_s": statistics.median(ts), "min_s": min(ts),
                         "runs": RUNS,
                         "heavy_imported": None if probe is None else heavy_imported(probe)})
    floor = rows[0]["median_s"]
    load = (f"; load average {os.getloadavg()[0]:.1f} over 1 min"
            if hasattr(os, "getloadavg") else "")
    return Result(rows, [
        table(("command", "median ms", "fastest ms", "median - python -c pass ms",
               "large libraries imported"),
              [(r["command"], f"{r['median_s'] * 1e3:.0f}", f"{r['min_s'] * 1e3:.0f}",
                f"{(r['median_s'] - floor) * 1e3:.0f}",
                "-" if r["heavy_imported"] is None else ", ".join(r["heavy_imported"]) or "none")
               for r in rows], right=(1, 2, 3),
              title=f"start-up: wall time of a new process, {RUNS} runs each, on this machine "
                    f"now{load}"),
        Text(f"large libraries looked for: {', '.join(HEAVY)}")])


if __name__ == "__main__":  # pragma: no cover
    from ehss.config import load as load_config

    where = sys.argv[1] if len(sys.argv) > 1 else str(example_config())
    print(bench(load_config(where), config_path=where).text(), end="")

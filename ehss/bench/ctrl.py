"""Benchmark of the generator: full-envelope accuracy of the C, time to generate and build."""

from __future__ import annotations

import dataclasses
import shutil
import tempfile
import time
from pathlib import Path

from rich.text import Text

from ehss.codegen.build import Flavor, build
from ehss.config import Config
from ehss.codegen.design import design
from ehss.codegen.generate import generate
from ehss.codegen.host import HostController
from ehss.codegen.verify import envelope, pressure_grid
from ehss.config.tables import table
from ehss.codegen.writer import write_files

from .result import Result


def bench(cfg: Config, n_p1: int = 256) -> Result:
    t0 = time.perf_counter()
    files = generate(cfg)
    t_gen = time.perf_counter() - t0
    tmp = Path(tempfile.mkdtemp(prefix="ehss-bench-"))
    try:
        write_files(files, tmp)
        cache = Path(tempfile.mkdtemp(prefix="ehss-bench-cache-"))
        t0 = time.perf_counter()
        build([tmp / "ehss_ctrl.c"], [tmp / "ehss_ctrl.h"], Flavor(), cache=cache)
        t_build = time.perf_counter() - t0
        shutil.rmtree(cache, ignore_errors=True)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    d = design(cfg)
    grid = pressure_grid(d, n_p1=n_p1)
    rows = []
    for cc in ("gcc", "clang"):
        if shutil.which(cc) is None:
            continue
        h = HostController(cfg, Flavor(cc=cc))
        t0 = time.perf_counter()
        r = envelope(d, h.compensate, grid)
        rows.append({"compiler": cc, **dataclasses.asdict(r),
                     "sweep_s": time.perf_counter() - t0})
    data = {"config": cfg.name, "grid": grid.text, "compilers": rows,
            "generate_ms": 1000 * t_gen, "build_s": t_build}
    return Result(data, [
        table(("compiler", "max err LSB", "mean err LSB", "bound LSB", "saturated %",
               "!= golden", "sweep s"),
              [(r["compiler"], f"{r['max_err_lsb']:.4f}", f"{r['mean_err_lsb']:.4f}",
                f"{r['bound_lsb']:.4f}", f"{100 * r['saturated_share']:.2f}",
                r["golden_mismatches"], f"{r['sweep_s']:.1f}") for r in rows],
              title=f"Controller generator: {cfg.name}; grid: {grid.text}"),
        Text(f"generate (design + render, all files): {1000 * t_gen:.1f} ms; "
             f"build (strict compile + cffi, cold cache): {t_build:.2f} s")])

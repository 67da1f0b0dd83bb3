"""Build and run the libFuzzer harnesses of tests/fuzz against the generated C of a config.

``python -m tests.fuzz.run [--seconds S] [--only NAME] [--config PATH]`` builds every harness
(``fuzz_<name>.c``) with ``clang -fsanitize=fuzzer,address,undefined -fno-sanitize-recover=all``
plus the strict flags of :mod:`ehss.codegen.build` against the generated C of the config
(default: examples/bench.toml), into the cache (``cache_dir("fuzz")``), runs each for S seconds
(``-max_total_time``) on a copy of its seed corpus (``tests/fuzz/corpus/<name>/``) in a
temporary folder, and reports the executions per harness. Nothing is written into the
checkout: the corpus copy is thrown away, and a crashing input is kept in the cache
(``cache_dir("fuzz")/artifacts/<name>/``), its path printed. Exit status 1 when a harness
crashed (an assertion, a sanitizer report, a timeout), 2 when clang or libFuzzer is missing.
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from ehss import config
from ehss.codegen.build import STRICT_FLAGS
from ehss.codegen.cache import cache_dir, generated_dir
from ehss.config.resources import example_config
from ehss.firmware.sources import CORE, LINUX

HERE = Path(__file__).resolve().parent
CORPUS = HERE / "corpus"
CLANG = os.environ.get("EHSS_FUZZ_CC", "clang")
FUZZ_FLAGS: tuple[str, ...] = (
    "-fsanitize=fuzzer,address,undefined", "-fno-sanitize-recover=all", "-fno-wrapv",
    "-fno-omit-frame-pointer", "-g", "-O1",
)

# harness name -> does it link the control task and the in-memory port
HARNESSES: dict[str, bool] = {
    "compensate": False,
    "loop_step": False,
    "can_unpack": False,
    "can_pack": False,
    "sequence": False,
    "task": True,
}


class FuzzSetupError(RuntimeError):
    """clang with libFuzzer is not usable here."""


@dataclass
class Result:
    name: str
    returncode: int
    execs: int
    seconds: float
    artifact: Path | None
    log: str

    @property
    def crashed(self) -> bool:
        return self.returncode != 0


def check_clang() -> str:
    """The clang to use; raises :class:`FuzzSetupError` (with what to install) if it, or its
    libFuzzer runtime, is missing."""
    exe = shutil.which(CLANG)
    if exe is None:
        raise FuzzSetupError(f"{CLANG!r} not found: the fuzz harnesses need clang with "
                             "libFuzzer (Debian: apt-get install clang libclang-rt-14-dev)")
    with tempfile.TemporaryDirectory() as tmp:
        src = Path(tmp) / "probe.c"
        src.write_text("#include <stddef.h>\n#include <stdint.h>\n"
                       "int LLVMFuzzerTestOneInput(const uint8_t *d, size_t n);\n"
                       "int LLVMFuzzerTestOneInput(const uint8_t *d, size_t n)"
                       "{ (void)d; (void)n; return 0; }\n")
        p = subprocess.run([exe, *FUZZ_FLAGS, str(src), "-o", str(Path(tmp) / "probe")],
                           capture_output=True, text=True)
        if p.returncode != 0:
            raise FuzzSetupError(f"{exe} cannot build a libFuzzer program (is libclang-rt-dev "
                                 f"installed?):\n{p.stderr.strip()}")
    return exe


def gen_dir(config_path: Path | None = None) -> Path:
    cfg = config.load(config_path) if config_path else config.load(example_config())
    return generated_dir(cfg)


def sources(name: str, gen: Path) -> list[Path]:
    srcs = [HERE / f"fuzz_{name}.c", gen / "ehss_ctrl.c", gen / "ehss_can.c"]
    if HARNESSES[name]:
        srcs += [CORE / "ehss_task.c", LINUX / "ehss_port_shim.c"]
    return srcs


def manifest_defines(gen: Path) -> list[str]:
    """The design values a harness checks against that the headers do not export."""
    m = json.loads((gen / "manifest.json").read_text(encoding="utf-8"))
    pl = m["loop"]["plausibility"]
    return [f"-DEHSS_FUZZ_P1_F={int(pl['f_counts'])}", f"-DEHSS_FUZZ_P1_R={int(pl['r_q'])}",
            f"-DEHSS_FUZZ_P1_TOL={int(pl['tol_counts'])}",
            f"-DEHSS_FUZZ_P1_CHECK={1 if pl['can_fire'] else 0}"]


def build(name: str, gen: Path | None = None, defines: tuple[str, ...] = ()) -> Path:
    """Build one harness into the cache (reused when sources, flags and compiler are the
    same) and return the executable."""
    if name not in HARNESSES:
        raise KeyError(f"unknown harness {name!r} (have: {', '.join(HARNESSES)})")
    cc = check_clang()
    gen = gen or gen_dir()
    srcs = sources(name, gen)
    incs = [gen, CORE, LINUX, HERE]
    flags = [*STRICT_FLAGS, *FUZZ_FLAGS, *manifest_defines(gen), *(f"-D{d}" for d in defines)]
    h = hashlib.sha256()
    for part in (cc, *flags):
        h.update(part.encode() + b"\0")
    for f in [*srcs, *sorted(HERE.glob("*.h")), *sorted(gen.glob("*.h")),
              *sorted(CORE.glob("*.h")), *sorted(LINUX.glob("*.h"))]:
        h.update(f.name.encode() + b"\0" + f.read_bytes() + b"\0")
    out = cache_dir("fuzz") / h.hexdigest()[:16] / f"fuzz_{name}"
    if not out.is_file():
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = out.with_suffix(f".tmp{os.getpid()}")
        cmd = [cc, *flags, *(f"-I{i}" for i in incs), *map(str, srcs), "-o", str(tmp)]
        p = subprocess.run(cmd, capture_output=True, text=True)
        if p.returncode != 0:
            raise RuntimeError(f"building fuzz_{name} failed:\n{' '.join(cmd)}\n{p.stderr}")
        tmp.replace(out)
    return out


def run(name: str, seconds: float, exe: Path | None = None,
        extra_args: tuple[str, ...] = ()) -> Result:
    """Run one harness for ``seconds`` on a temporary copy of its seed corpus."""
    exe = exe or build(name)
    art_dir = cache_dir("fuzz") / "artifacts" / name
    art_dir.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix=f"ehss-fuzz-{name}-") as tmp:
        corpus = Path(tmp) / "corpus"
        seeds = CORPUS / name
        if seeds.is_dir():
            shutil.copytree(seeds, corpus)
        else:
            corpus.mkdir()
        art = Path(tmp) / "artifacts"
        art.mkdir()
        cmd = [str(exe), f"-max_total_time={max(1, int(round(seconds)))}",
               "-print_final_stats=1", "-timeout=10", "-rss_limit_mb=2048",
               f"-artifact_prefix={art}/", *extra_args, str(corpus)]
        t0 = time.monotonic()
        p = subprocess.run(cmd, capture_output=True, text=True, cwd=tmp,
                           timeout=seconds + 120)
        dt = time.monotonic() - t0
        log = p.stdout + p.stderr
        m = re.findall(r"stat::number_of_executed_units:\s*(\d+)", log)
        execs = int(m[-1]) if m else 0
        if not m:   # a crash ends the run before the final stats: use the last status line
            m2 = re.findall(r"#(\d+)\s", log)
            execs = int(m2[-1]) if m2 else 0
        artifact = None
        found = sorted(art.iterdir())
        if found:
            artifact = art_dir / found[0].name
            shutil.copyfile(found[0], artifact)
    return Result(name, p.returncode, execs, dt, artifact, log)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m tests.fuzz.run",
                                 description=(__doc__ or "").split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=10.0, help="run time per harness (s)")
    ap.add_argument("--only", action="append", choices=sorted(HARNESSES),
                    help="run only this harness (repeatable)")
    ap.add_argument("--config", type=Path, default=None,
                    help="config whose generated C is fuzzed (default: examples/bench.toml)")
    a = ap.parse_args(argv)
    try:
        check_clang()
    except FuzzSetupError as e:
        print(f"fuzz: {e}", file=sys.stderr)
        return 2
    gen = gen_dir(a.config)
    bad = 0
    print(f"{'harness':<12} {'result':<8} {'executions':>12} {'exec/s':>9}  artifact")
    for name in a.only or list(HARNESSES):
        r = run(name, a.seconds, build(name, gen))
        bad += r.crashed
        rate = r.execs / r.seconds if r.seconds > 0 else 0.0
        print(f"{name:<12} {'CRASH' if r.crashed else 'ok':<8} {r.execs:>12} {rate:>9.0f}  "
              f"{r.artifact or ''}", flush=True)
        if r.crashed:
            print("\n".join(r.log.splitlines()[-40:]), file=sys.stderr)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())

"""Host builds of the generated C through cffi (API mode).

The generated sources are compiled on their own with the strict flags (`STRICT_FLAGS`, plus
`-Werror`), so a warning in *our* C fails the build; only cffi's glue is compiled with Python's
flags, and it links the strict objects. Builds are cached in the cache's ``cffi/<hash>``
(:mod:`ehss.codegen.cache`), the hash covering the sources, the flags, the compiler and the
Python, and the extension module is named after the
hash, so several builds load side by side in one process.

The sanitizer flavour (`sanitize=True`) adds ``-fsanitize=undefined,address
-fno-sanitize-recover=all -fno-wrapv``; it has to be *loaded* in a process started with
``LD_PRELOAD`` of the compiler's ASan runtime (see :func:`sanitizer_env`).
"""

from __future__ import annotations

import hashlib
import importlib.util
import os
import re
import shutil
import subprocess
import sys
import threading
import types
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

from .cache import cache_dir, generated_dir
from ehss.config import Config
from ehss.config.errors import EhssError
from ehss.config.resources import package_dir

STRICT_FLAGS: tuple[str, ...] = (
    "-std=c99", "-Wall", "-Wextra", "-Wpedantic", "-Wconversion", "-Wsign-conversion",
    "-Wshadow", "-Werror",
)
SANITIZE_FLAGS: tuple[str, ...] = (
    "-fsanitize=undefined,address", "-fno-sanitize-recover=all", "-fno-wrapv",
    "-fno-omit-frame-pointer",
)

HARNESS = package_dir("ehss.codegen") / "harness"   # batch loops over the generated C

CFFI_BEGIN = "/* cffi-begin */"
CFFI_END = "/* cffi-end */"


class BuildError(EhssError):
    """The C did not compile or link (compiler output attached)."""


@dataclass(frozen=True)
class Flavor:
    cc: str = "gcc"
    sanitize: bool = False
    m32: bool = False
    opt: str = "-O2"

    @property
    def cflags(self) -> tuple[str, ...]:
        flags = (*STRICT_FLAGS, self.opt, "-fPIC")
        if self.sanitize:
            flags += SANITIZE_FLAGS
        if self.m32:
            flags += ("-m32",)
        return flags

    @property
    def tag(self) -> str:
        return f"{self.cc}{'-san' if self.sanitize else ''}{'-m32' if self.m32 else ''}"


def cdef_from_headers(headers: Sequence[Path]) -> str:
    """The declarations between the cffi markers of each header (no preprocessor lines)."""
    parts = []
    for h in headers:
        text = h.read_text()
        for m in re.finditer(re.escape(CFFI_BEGIN) + r"(.*?)" + re.escape(CFFI_END), text, re.S):
            parts.append(m.group(1))
    if not parts:
        raise BuildError(f"no {CFFI_BEGIN} section in {', '.join(map(str, headers))}")
    return "\n".join(parts)


def compile_objects(sources: Sequence[Path], include: Sequence[Path], outdir: Path,
                    flavor: Flavor) -> list[Path]:
    """Compile each source with the strict flags into ``outdir``; warnings are errors."""
    if shutil.which(flavor.cc) is None:
        raise BuildError(f"compiler {flavor.cc!r} not found on PATH")
    outdir.mkdir(parents=True, exist_ok=True)
    objs = []
    for src in sources:
        obj = outdir / (src.stem + ".o")
        cmd = [flavor.cc, *flavor.cflags, *[f"-I{i}" for i in include], "-c", str(src),
               "-o", str(obj)]
        r = subprocess.run(cmd, capture_output=True, text=True)
        if r.returncode != 0 or r.stderr.strip():
            raise BuildError(f"{flavor.cc} failed on {src.name}:\n{' '.join(cmd)}\n{r.stderr}")
        objs.append(obj)
    return objs


def _digest(sources: Sequence[Path], headers: Sequence[Path], flavor: Flavor) -> str:
    h = hashlib.sha256()
    for p in (*sources, *headers):
        h.update(p.name.encode())
        h.update(p.read_bytes())
    h.update(repr(flavor).encode())
    h.update(sys.version.encode())
    return h.hexdigest()[:16]


def build(sources: Sequence[Path], headers: Sequence[Path], flavor: Flavor = Flavor(),
          *, cache: Path | None = None) -> types.ModuleType:
    """Compile the sources strictly, wrap the headers' cffi section, import the module.

    Returns the extension module (``.ffi`` and ``.lib``). ``cache`` is the folder of builds
    (default: the cache's ``cffi``).
    """
    import cffi

    sources = [Path(s).resolve() for s in sources]
    headers = [Path(h).resolve() for h in headers]
    digest = _digest(sources, headers, flavor)
    name = f"_ehss_{flavor.tag.replace('-', '_')}_{digest}"
    outdir = (cache or cache_dir("cffi")) / name
    so = next(outdir.glob(f"{name}*.so"), None) if outdir.exists() else None
    if so is None:
        objs = compile_objects(sources, sorted({h.parent for h in headers}), outdir / "obj",
                               flavor)
        ffi = cffi.FFI()
        ffi.cdef(cdef_from_headers(headers))
        includes = "".join(f'#include "{h.name}"\n' for h in headers)
        link = list(SANITIZE_FLAGS[:1]) if flavor.sanitize else []
        if flavor.m32:
            raise BuildError("an -m32 build cannot be loaded into this 64-bit Python; "
                             "use compile_objects() and a 32-bit harness")
        ffi.set_source(name, includes, extra_objects=[str(o) for o in objs],
                       include_dirs=[str(d) for d in sorted({h.parent for h in headers})],
                       extra_compile_args=["-O1"], extra_link_args=link)
        env_save = {k: os.environ.get(k) for k in ("CC", "LDSHARED")}
        os.environ["CC"] = flavor.cc
        os.environ["LDSHARED"] = f"{flavor.cc} -shared"
        try:
            r = ffi.compile(tmpdir=str(outdir), verbose=False)
        except Exception as e:  # distutils' CompileError/LinkError carry the compiler output
            raise BuildError(f"cffi build failed ({flavor.tag}): {e}") from e
        finally:
            for k, v in env_save.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v
        so = Path(r)
    spec = importlib.util.spec_from_file_location(name, so)
    assert spec is not None and spec.loader is not None
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def build_executable(name: str, sources: Sequence[Path], headers: Sequence[Path],
                     flags: Sequence[str], *, libs: Sequence[str] = (), cc: str = "gcc"
                     ) -> Path:
    """A native executable from ``sources`` (include folders: those of ``headers``), cached in
    the cache's ``native/<hash>/name``, the hash covering the sources, headers, compiler and
    flags; any compiler output fails the build. Built under a temporary name and renamed, so
    concurrent builders never see half an executable."""
    h = hashlib.sha256()
    for p in (*sources, *headers):
        h.update(p.name.encode() + b"\0" + p.read_bytes())
    h.update(repr((cc, tuple(flags), tuple(libs))).encode())
    exe = cache_dir("native") / h.hexdigest()[:16] / name
    if exe.exists():
        return exe
    if shutil.which(cc) is None:
        raise BuildError(f"compiler {cc!r} not found on PATH")
    exe.parent.mkdir(parents=True, exist_ok=True)
    tmp = exe.with_name(f"{name}.{os.getpid()}.{threading.get_ident()}.tmp")
    incs = sorted({str(p.parent) for p in headers})
    cmd = [cc, *flags, *[f"-I{i}" for i in incs], *map(str, sources), *libs, "-o", str(tmp)]
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0 or r.stderr.strip():
        tmp.unlink(missing_ok=True)
        raise BuildError(f"{name} build failed:\n{' '.join(cmd)}\n{r.stderr}")
    tmp.rename(exe)
    return exe


def sanitizer_env(cc: str = "gcc") -> dict[str, str]:
    """Environment for a child process that loads a sanitizer build."""
    env = dict(os.environ)
    lib = subprocess.run([cc, "-print-file-name=libasan.so"], capture_output=True,
                         text=True).stdout.strip()
    if cc.startswith("clang"):
        lib = subprocess.run([cc, "-print-file-name=libclang_rt.asan-x86_64.so"],
                             capture_output=True, text=True).stdout.strip()
    env["LD_PRELOAD"] = lib
    env["ASAN_OPTIONS"] = "detect_leaks=0:abort_on_error=1"
    env["UBSAN_OPTIONS"] = "print_stacktrace=1:halt_on_error=1"
    return env


def build_for_config(cfg: Config, flavor: Flavor = Flavor(), *,
                     harness: bool = True) -> types.ModuleType:
    """Generate and build the controller for ``cfg`` (with the batch harness by default)."""
    gen = generated_dir(cfg)
    sources = [gen / "ehss_ctrl.c"]
    headers = [gen / "ehss_ctrl.h"]
    if harness:
        sources.append(HARNESS / "ehss_batch.c")
        headers.append(HARNESS / "ehss_batch.h")
    return build(sources, headers, flavor)

"""Host builds of the generated C through cffi (API mode).

The generated sources are compiled on their own with the strict flags (`STRICT_FLAGS`, plus
`-Werror`), so a warning in *our* C fails the build; only cffi's glue is compiled with Python's
flags, and it links the strict objects. Builds are cached in the cache's ``cffi/<hash>``
(:mod:`ehss.codegen.cache`), the hash covering the sources, the flags, the compiler and the
Python, and the extension module is named after the
hash, so several builds load side by side in one process.

Each build is a cache entry (:mod:`ehss.codegen.cache`): built in a staging folder of its own,
published whole with one rename, its library's sha256 recorded and checked before the library
is loaded (a truncated or overwritten ``.so`` would otherwise crash the process in ``dlopen``).
An entry that fails the check, or whose library does not load, is removed and built once more;
if that build does not load either, the error is one line naming the entry.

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
import types
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

from .cache import CACHE_ENV, cache_dir, discard, generated_dir, publish, staging_dir, verified_file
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


_loaded: dict[str, types.ModuleType] = {}    # extension modules of this process, by name


def _load(name: str, so: Path) -> types.ModuleType:
    """Import the extension module ``name`` from the library ``so``."""
    spec = importlib.util.spec_from_file_location(name, so)
    if spec is None or spec.loader is None:
        raise ImportError(f"{so}: not an extension module")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _compile_entry(name: str, entry: Path, sources: Sequence[Path], headers: Sequence[Path],
                   flavor: Flavor) -> None:
    """Build the extension module in a staging folder of this process and publish it as
    ``entry`` (or leave the entry another builder published first)."""
    import cffi

    if flavor.m32:
        raise BuildError("an -m32 build cannot be loaded into this 64-bit Python; "
                         "use compile_objects() and a 32-bit harness")
    try:
        staging = staging_dir(entry)
    except OSError as e:
        raise BuildError(f"cache entry {entry}: cannot create a build folder: "
                         f"{e.strerror or e}") from None
    try:
        objs = compile_objects(sources, sorted({h.parent for h in headers}), staging / "obj",
                               flavor)
        ffi = cffi.FFI()
        ffi.cdef(cdef_from_headers(headers))
        includes = "".join(f'#include "{h.name}"\n' for h in headers)
        link = list(SANITIZE_FLAGS[:1]) if flavor.sanitize else []
        ffi.set_source(name, includes, extra_objects=[str(o) for o in objs],
                       include_dirs=[str(d) for d in sorted({h.parent for h in headers})],
                       extra_compile_args=["-O1"], extra_link_args=link)
        env_save = {k: os.environ.get(k) for k in ("CC", "LDSHARED")}
        os.environ["CC"] = flavor.cc
        os.environ["LDSHARED"] = f"{flavor.cc} -shared"
        try:
            so = Path(ffi.compile(tmpdir=str(staging), verbose=False))
        except Exception as e:  # distutils' CompileError/LinkError carry the compiler output
            raise BuildError(f"cffi build failed ({flavor.tag}): {e}") from e
        finally:
            for k, v in env_save.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v
        os.replace(so, staging / _library_name(name))
        publish(staging, entry, [_library_name(name)])
    except OSError as e:
        raise BuildError(f"cache entry {entry}: cannot write the build: "
                         f"{e.strerror or e}") from None
    finally:
        shutil.rmtree(staging, ignore_errors=True)


def _library_name(name: str) -> str:
    return f"{name}.so"


def build(sources: Sequence[Path], headers: Sequence[Path], flavor: Flavor = Flavor(),
          *, cache: Path | None = None) -> types.ModuleType:
    """Compile the sources strictly, wrap the headers' cffi section, import the module.

    Returns the extension module (``.ffi`` and ``.lib``). ``cache`` is the folder of builds
    (default: the cache's ``cffi``). A cached build is loaded only after its digest matched;
    a damaged entry, or one whose library does not load, is built once more (see the module
    docstring)."""
    sources = [Path(s).resolve() for s in sources]
    headers = [Path(h).resolve() for h in headers]
    digest = _digest(sources, headers, flavor)
    name = f"_ehss_{flavor.tag.replace('-', '_')}_{digest}"
    if name in _loaded:
        return _loaded[name]
    entry = (cache or cache_dir("cffi")) / name
    failure = ""
    for attempt in range(2):
        so = verified_file(entry, _library_name(name))
        if so is None:
            if entry.exists() or entry.is_symlink():
                discard(entry)
            _compile_entry(name, entry, sources, headers, flavor)
            so = verified_file(entry, _library_name(name))
            if so is None:
                failure = "its library does not match the digest recorded for it"
                continue
        try:
            _loaded[name] = _load(name, so)
            return _loaded[name]
        except (ImportError, OSError) as e:
            failure = f"its library does not load: {str(e).splitlines()[0] if str(e) else e}"
            if attempt == 0:
                discard(entry)
    raise BuildError(f"cache entry {entry}: {failure}, also when built again; remove the "
                     f"entry, or set {CACHE_ENV} to another folder")


def build_executable(name: str, sources: Sequence[Path], headers: Sequence[Path],
                     flags: Sequence[str], *, libs: Sequence[str] = (), cc: str = "gcc"
                     ) -> Path:
    """A native executable from ``sources`` (include folders: those of ``headers``), cached in
    the cache's ``native/<hash>/name``, the hash covering the sources, headers, compiler and
    flags; any compiler output fails the build. A cache entry as the cffi builds are: built in
    a staging folder of its own, published with one rename, returned only once its digest
    matched (a damaged entry is built again)."""
    h = hashlib.sha256()
    for p in (*sources, *headers):
        h.update(p.name.encode() + b"\0" + p.read_bytes())
    h.update(repr((cc, tuple(flags), tuple(libs))).encode())
    entry = cache_dir("native") / h.hexdigest()[:16]
    exe = verified_file(entry, name)
    if exe is not None:
        return exe
    if shutil.which(cc) is None:
        raise BuildError(f"compiler {cc!r} not found on PATH")
    if entry.exists() or entry.is_symlink():
        discard(entry)
    try:
        staging = staging_dir(entry)
        try:
            incs = sorted({str(p.parent) for p in headers})
            cmd = [cc, *flags, *[f"-I{i}" for i in incs], *map(str, sources), *libs, "-o",
                   str(staging / name)]
            r = subprocess.run(cmd, capture_output=True, text=True)
            if r.returncode != 0 or r.stderr.strip():
                raise BuildError(f"{name} build failed:\n{' '.join(cmd)}\n{r.stderr}")
            publish(staging, entry, [name])
        finally:
            shutil.rmtree(staging, ignore_errors=True)
    except OSError as e:
        raise BuildError(f"cache entry {entry}: cannot write the build: "
                         f"{e.strerror or e}") from None
    exe = verified_file(entry, name)
    if exe is None:
        raise BuildError(f"cache entry {entry}: {name} does not match the digest recorded for "
                         f"it right after it was built; remove the entry, or set {CACHE_ENV} "
                         "to another folder")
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

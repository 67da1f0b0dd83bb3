"""The build cache cannot poison a run: a cached library truncated, emptied or corrupted is
found out by its digest before it is loaded and rebuilt; concurrent builders of one entry on a
cold cache each load a whole library; a library that does not load even when rebuilt is one
line naming the cache entry; a generated file of the cache that was overwritten with garbage is
written again."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from ehss import config
from ehss.codegen import build as build_mod
from ehss.codegen import cache
from ehss.config.errors import EhssError

from .conftest import CONFIGS, ROOT
from .hostile import run_child

# a source big enough that a half-written library is a real window (a 400 KiB table)
SOURCE = """#include "sq.h"
static const int table[100000] = {1, 2, 3};
int sq(int x) { return x * x + table[x % 3] - table[x % 3]; }
"""
HEADER = """/* cffi-begin */
int sq(int x);
/* cffi-end */
"""
BUILD_AND_CALL = textwrap.dedent("""
    import sys, time
    from pathlib import Path
    from ehss.codegen.build import build
    src = Path(sys.argv[1])
    while time.time() < float(sys.argv[2]):   # all start together
        time.sleep(0.001)
    mod = build([src / "sq.c"], [src / "sq.h"])
    print(mod.lib.sq(12))
""")


@pytest.fixture
def sources(tmp_path: Path) -> Path:
    d = tmp_path / "src"
    d.mkdir()
    (d / "sq.c").write_text(SOURCE)
    (d / "sq.h").write_text(HEADER)
    return d


def _libraries(root: Path) -> list[Path]:
    return sorted((root / "cffi").glob("*/*.so"))


@pytest.mark.parametrize("damage", ["truncated to 1000 bytes", "emptied"])
def test_verify_rebuilds_a_damaged_cached_library(damage: str, tmp_path: Path) -> None:
    env = {cache.CACHE_ENV: str(tmp_path / "cache")}
    code = ("import sys; from ehss import config; from ehss.codegen.build import "
            f"build_for_config; build_for_config(config.load({str(CONFIGS['bench'])!r}))")
    subprocess.run([sys.executable, "-c", code], check=True, env={**_env(), **env}, cwd=ROOT)
    libs = _libraries(tmp_path / "cache")
    assert libs, "the build is cached"
    for so in libs:
        data = so.read_bytes()
        so.write_bytes(data[:1000] if damage.startswith("truncated") else b"")
    out = run_child(["verify", str(CONFIGS["bench"])], env=env, timeout_s=300)
    assert out.code == 0, (out.code, out.err[-2000:])
    assert "Traceback" not in out.err
    assert all(so.stat().st_size > 1000 for so in _libraries(tmp_path / "cache"))


def _env() -> dict[str, str]:
    import os
    return dict(os.environ)


def test_a_library_corrupted_in_place_is_rebuilt(sources: Path, tmp_path: Path,
                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(cache.CACHE_ENV, str(tmp_path / "cache"))
    code = f"from ehss.codegen.build import build; from pathlib import Path; " \
           f"print(build([Path({str(sources / 'sq.c')!r})], [Path({str(sources / 'sq.h')!r})])" \
           f".lib.sq(7))"
    first = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                           cwd=ROOT)
    assert first.stdout.strip() == "49", first.stderr
    (so,) = _libraries(tmp_path / "cache")
    data = bytearray(so.read_bytes())
    mid = len(data) // 2
    data[mid:mid + 4096] = bytes(4096)        # same size, a block of it zeroed
    so.write_bytes(bytes(data))
    again = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                           cwd=ROOT, timeout=120)
    assert again.returncode == 0 and again.stdout.strip() == "49", again.stderr[-2000:]


def test_concurrent_builders_on_a_cold_cache_all_load_a_whole_library(
        sources: Path, tmp_path: Path) -> None:
    import time
    env = {**_env(), cache.CACHE_ENV: str(tmp_path / "cache")}
    start = time.time() + 3.0
    procs = [subprocess.Popen([sys.executable, "-c", BUILD_AND_CALL, str(sources), str(start)],
                              stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                              env=env, cwd=ROOT) for _ in range(8)]
    results = [p.communicate(timeout=300) for p in procs]
    codes = [p.returncode for p in procs]
    assert codes == [0] * 8, [(c, e[-500:]) for c, (_, e) in zip(codes, results)]
    assert [o.strip() for o, _ in results] == ["144"] * 8
    assert len(_libraries(tmp_path / "cache")) == 1
    leftovers = [p for p in (tmp_path / "cache" / "cffi").iterdir() if p.name.startswith(".")]
    assert leftovers == [], "no build folder of a process is left behind"


def test_a_library_that_does_not_load_when_rebuilt_is_one_line_naming_the_entry(
        sources: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(cache.CACHE_ENV, str(tmp_path / "cache"))
    compiled: list[Path] = []
    real_compile = build_mod.compile_objects

    def compile_objects(*a: object, **kw: object) -> list[Path]:
        objs = real_compile(*a, **kw)  # type: ignore[arg-type]
        compiled.extend(objs)
        return objs

    def refuse(name: str, so: Path) -> object:
        raise ImportError(f"{so}: invalid ELF header")

    monkeypatch.setattr(build_mod, "compile_objects", compile_objects)
    monkeypatch.setattr(build_mod, "_load", refuse, raising=False)
    with pytest.raises(EhssError) as e:
        build_mod.build([sources / "sq.c"], [sources / "sq.h"])
    msg = str(e.value)
    assert len(msg.splitlines()) == 1 and str(tmp_path / "cache" / "cffi") in msg
    assert "invalid ELF header" in msg
    assert len(compiled) == 2, "built once, rebuilt once, then refused"


def test_a_generated_file_overwritten_with_garbage_is_written_again(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv(cache.CACHE_ENV, str(tmp_path / "cache"))
    cfg = config.load(CONFIGS["bench"])
    code = ("from ehss import config; from ehss.codegen.cache import generated_dir; "
            f"print(generated_dir(config.load({str(CONFIGS['bench'])!r})))")
    gen = Path(subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                              check=True, cwd=ROOT).stdout.strip())
    good = (gen / "ehss_ctrl.c").read_bytes()
    (gen / "ehss_ctrl.c").write_bytes(b"\xff\xfe\x00garbage")
    assert cache.generated_dir(cfg) == gen
    assert (gen / "ehss_ctrl.c").read_bytes() == good

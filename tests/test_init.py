"""`ehss init`: the config for a new axis names every section, each key with its meaning, unit
and limits above it, the paper's values in the sections a new bench needs (the simulated plant
and its default load cylinder included), the optional ones commented out at their defaults."""

from __future__ import annotations

import re
from pathlib import Path

from ehss.cli.main import main
from ehss.codegen.reference import OPTIONAL_SECTIONS, keys
from ehss.config import Config, load

NEEDED = ("oil", "valve", "supply", "cylinder", "sensors.pressure", "sensors.position",
          "controller", "plant")


def _init(tmp_path: Path) -> str:
    assert main(["-q", "init", str(tmp_path / "axis")]) == 0
    return (tmp_path / "axis" / "bench.toml").read_text(encoding="utf-8")


def _section(key: str) -> str:
    return key.rsplit(".", 1)[0] if "." in key else ""


def test_init_writes_every_section_a_new_bench_needs(tmp_path: Path, bench_cfg: Config) -> None:
    text = _init(tmp_path)
    for sec in NEEDED:
        assert re.search(rf"(?m)^\[{re.escape(sec)}\]$", text), sec
    for sec in OPTIONAL_SECTIONS:
        assert re.search(rf"(?m)^# \[{re.escape(sec)}\]$", text), sec
    assert re.search(r"(?m)^load_bore_m = 0\.05$", text), "the default load cylinder"
    assert "docs/scenarios.md" in text and "docs/config.md" in text
    assert load(tmp_path / "axis" / "bench.toml") == bench_cfg


def test_every_key_says_what_it_is_and_its_unit(tmp_path: Path) -> None:
    lines = _init(tmp_path).splitlines()
    section, seen = "", set()
    for i, line in enumerate(lines):
        m = re.match(r"^(?:# )?\[([a-z_0-9.]+)\]$", line)
        if m:
            section = m.group(1)
            continue
        m = re.match(r"^(?:# )?([a-z_0-9]+) = ", line)
        if not m:
            continue
        key = f"{section}.{m.group(1)}" if section else m.group(1)
        (k,) = [k for k in keys() if k.key == key]
        j = i - 1
        while lines[j].startswith("#   "):       # a wrapped comment
            j -= 1
        above = " ".join(x.lstrip("# ").strip() for x in lines[j:i])
        assert " ".join(k.doc.split()) in above, key
        assert not k.unit or f"[{k.unit}]" in above, key
        seen.add(key)
    assert seen == {k.key for k in keys()}, "every key of the config is in the file"


def test_the_optional_sections_hold_their_defaults(tmp_path: Path, bench_cfg: Config) -> None:
    uncommented = re.sub(r"(?m)^# (\[|[a-z_0-9]+ = )", r"\1", _init(tmp_path))
    path = tmp_path / "all.toml"
    path.write_text(uncommented, encoding="utf-8")
    assert load(path) == bench_cfg


def test_init_never_overwrites(tmp_path: Path) -> None:
    _init(tmp_path)
    (tmp_path / "axis" / "bench.toml").write_text("mine")
    assert main(["init", str(tmp_path / "axis")]) == 2
    assert (tmp_path / "axis" / "bench.toml").read_text() == "mine"

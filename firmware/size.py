"""The size report of a flash image: text/data/bss of every object (from the link map, adding
up to the ELF's sections as ``arm-none-eabi-size`` counts them,
:func:`ehss.firmware.elf.berkeley_sizes`), and the controller core alone with the library
helpers it needs; :func:`format_sizes` is ``size.txt``."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from rich.console import RenderableType
from rich.text import Text

from ehss.config.tables import plain, table

from .elf import berkeley_sizes
from .linker import Image
from .mapfile import library_members_used_by, parse_map
from .targets import Settings, Target


def size_report(img: Image, ctrl_obj: Path) -> dict[str, Any]:
    """Sizes of ``img`` per object, in total, and of the controller object ``ctrl_obj``."""
    per = parse_map(img.map)
    total = berkeley_sizes(img.elf)
    ctrl = per.get(ctrl_obj.name, {"text": 0, "data": 0, "bss": 0})
    helpers = library_members_used_by(img.map, ctrl_obj.name)
    helper_sz = {k: sum(per.get(h, {}).get(k, 0) for h in helpers) for k in ("text", "data",
                                                                              "bss")}
    core = {"object": ctrl_obj.name, **ctrl, "helpers": helpers,
            "helpers_text": helper_sz["text"],
            "flash": ctrl["text"] + ctrl["data"] + helper_sz["text"] + helper_sz["data"],
            "ram": ctrl["data"] + ctrl["bss"] + helper_sz["data"] + helper_sz["bss"]}
    return {"image": img.elf.name, "total": total, "objects": per, "controller_core": core}


def size_tables(sizes: dict[str, Any], tgt: Target, st: Settings) -> list[RenderableType]:
    """The size report for people: the per-object table, the controller core alone, the stack
    reserved."""
    s = sizes
    rows: list[tuple[Any, ...]] = [
        (obj, d["text"], d["data"], d["bss"])
        for obj, d in sorted(s["objects"].items(), key=lambda kv: -sum(kv[1].values()))]
    t = s["total"]
    rows.append(("total (arm-none-eabi-size)", t["text"], t["data"], t["bss"]))
    c = s["controller_core"]
    return [table(("object", "text", "data", "bss"), rows,
                  title=f"{s['image']} ({tgt.name}, {tgt.part} memory: flash "
                        f"{st.flash_kb or tgt.flash_kb} KiB, RAM {st.ram_kb or tgt.ram_kb} KiB)"),
            Text(f"controller core alone: {c['object']} text {c['text']} data {c['data']} "
                 f"bss {c['bss']}; with its library helpers "
                 f"({', '.join(c['helpers']) or 'none'}: {c['helpers_text']} bytes) "
                 f"flash {c['flash']} B, RAM {c['ram']} B"),
            Text(f"stack reserved: {st.stack_bytes} B")]


def format_sizes(sizes: dict[str, Any], tgt: Target, st: Settings) -> str:
    """The size report as text (``size.txt``)."""
    return plain(*size_tables(sizes, tgt, st))

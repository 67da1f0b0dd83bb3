"""The size report of a flash image: text/data/bss of every object (from the link map, adding
up to the ELF's sections as ``arm-none-eabi-size`` counts them,
:func:`ehss.firmware.elf.berkeley_sizes`), and the controller core alone with the library
helpers it needs; :func:`format_sizes` is ``size.txt``."""

from __future__ import annotations

from pathlib import Path
from typing import Any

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


def format_sizes(sizes: dict[str, Any], tgt: Target, st: Settings) -> str:
    """The size report as text (``size.txt``)."""
    s = sizes
    lines = [f"{s['image']} ({tgt.name}, {tgt.part} memory: flash "
             f"{st.flash_kb or tgt.flash_kb} KiB, RAM "
             f"{st.ram_kb or tgt.ram_kb} KiB)",
             f"{'object':<40} {'text':>7} {'data':>7} {'bss':>7}"]
    for obj, d in sorted(s["objects"].items(), key=lambda kv: -sum(kv[1].values())):
        lines.append(f"{obj:<40} {d['text']:>7} {d['data']:>7} {d['bss']:>7}")
    t = s["total"]
    lines.append(f"{'total (arm-none-eabi-size)':<40} {t['text']:>7} {t['data']:>7} "
                 f"{t['bss']:>7}")
    c = s["controller_core"]
    lines.append("")
    lines.append(f"controller core alone: {c['object']} text {c['text']} data {c['data']} "
                 f"bss {c['bss']}; with its library helpers "
                 f"({', '.join(c['helpers']) or 'none'}: {c['helpers_text']} bytes) "
                 f"flash {c['flash']} B, RAM {c['ram']} B")
    lines.append(f"stack reserved: {st.stack_bytes} B")
    return "\n".join(lines) + "\n"

"""Symbols and section sizes of a linked image, read with pyelftools (no nm/size text parsed).

:func:`code_symbols` is what ``nm`` prints as ``T``/``t`` (defined, not weak, in a section of
machine code; ARM mapping symbols such as ``$t`` left out); :func:`berkeley_sizes` adds up the
allocated sections as ``size -B`` does (code or read-only: text; with contents: data; else bss);
:func:`arm_attributes` gives the ARM build attributes ``readelf -A`` prints.
"""

from __future__ import annotations

from pathlib import Path

from elftools.elf.constants import SH_FLAGS
from elftools.elf.elffile import ELFFile
from elftools.elf.sections import ARMAttributesSection, SymbolTableSection


def code_symbols(elf: Path) -> list[tuple[int, str]]:
    """(address, name) of every global or local symbol defined in an executable section."""
    out = []
    with open(elf, "rb") as fh:
        ef = ELFFile(fh)
        symtab = ef.get_section_by_name(".symtab")
        if not isinstance(symtab, SymbolTableSection):
            return []
        for s in symtab.iter_symbols():
            shndx = s["st_shndx"]
            if (not s.name or s.name.startswith("$") or not isinstance(shndx, int)
                    or s["st_info"]["bind"] not in ("STB_GLOBAL", "STB_LOCAL")
                    or s["st_info"]["type"] in ("STT_SECTION", "STT_FILE")):
                continue
            if ef.get_section(shndx)["sh_flags"] & SH_FLAGS.SHF_EXECINSTR:
                out.append((s["st_value"], s.name))
    return out


def berkeley_sizes(elf: Path) -> dict[str, int]:
    """text, data and bss bytes of the allocated sections, as ``size -B`` counts them."""
    total = {"text": 0, "data": 0, "bss": 0}
    with open(elf, "rb") as fh:
        for sec in ELFFile(fh).iter_sections():
            flags = sec["sh_flags"]
            if not flags & SH_FLAGS.SHF_ALLOC:
                continue
            if flags & SH_FLAGS.SHF_EXECINSTR or not flags & SH_FLAGS.SHF_WRITE:
                total["text"] += sec["sh_size"]
            elif sec["sh_type"] != "SHT_NOBITS":
                total["data"] += sec["sh_size"]
            else:
                total["bss"] += sec["sh_size"]
    return total


def arm_attributes(elf: Path) -> dict[str, object]:
    """The ``.ARM.attributes`` of an image as {tag: value} (pyelftools' tag names, e.g.
    ``TAG_CPU_ARCH`` 10 for v7, 12 for v6S-M, 13 for v7E-M); empty when it has none."""
    with open(elf, "rb") as fh:
        sec = ELFFile(fh).get_section_by_name(".ARM.attributes")
        if not isinstance(sec, ARMAttributesSection):
            return {}
        return {a.tag: a.value for sub in sec.iter_subsections()
                for ss in sub.iter_subsubsections() for a in ss.iter_attributes()}

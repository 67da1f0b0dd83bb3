"""What the report page shows: its sections as tables and plots, formatted here (the template only
substitutes), and the builders both sources share (a config run now, or a run folder read).

Every section of :data:`SECTIONS` is on every page: one without data says why (``not_run``)
rather than vanishing.
"""

from __future__ import annotations

import base64
import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

from ehss.codegen import bus_load
from ehss.codegen.dbc import period_us
from ehss.config.errors import EhssError
from ehss.hil.sim.paper import PAPER_MAX_ERROR_MM

# id -> title, in page order
SECTIONS = {
    "overview": "Overview",
    "files": "Generated files",
    "quantities": "Quantities: Q format and proven range",
    "verify": "Verification against the double model",
    "closed-loop": "Closed-loop results",
    "can": "CAN message set",
    "firmware": "Firmware size and cost",
}

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"

# summary.json keys shown first, in this order; any others follow in the file's order
SUMMARY_KEYS = ("scenario", "compensator", "controller", "bus", "node", "max_abs_error_mm",
                "rms_error_mm", "dp_min_mpa", "dp_max_mpa", "p1_min_mpa", "p1_max_mpa")


@dataclass
class Table:
    """One table: a caption, column names and rows of already formatted cells."""

    caption: str
    header: tuple[str, ...]
    rows: Sequence[tuple[str, ...]]
    note: str = ""


@dataclass
class Plot:
    """One PNG embedded in the page as a ``data:`` URI."""

    name: str
    data_uri: str


@dataclass
class Section:
    id: str
    title: str
    tables: list[Table] = field(default_factory=list)
    plots: list[Plot] = field(default_factory=list)
    verdict: str = ""          # "PASS" / "FAIL" where the section has one
    note: str = ""             # what part of the section was not run, and why
    not_run: str = ""          # why the section has no data at all ("" when it has)


@dataclass
class Report:
    """The page: a title and one :class:`Section` per entry of :data:`SECTIONS`, in order."""

    title: str
    sections: list[Section]


def assemble(title: str, found: Mapping[str, Section], missing: Mapping[str, str]) -> Report:
    """Every section of :data:`SECTIONS` in order: the one ``found`` or, for a section not
    found, a "not run" section with its reason from ``missing``."""
    secs = []
    for sid, stitle in SECTIONS.items():
        if sid in found:
            secs.append(found[sid])
        else:
            secs.append(Section(sid, stitle, not_run=missing.get(sid, "no data")))
    return Report(title, secs)


def cell(v: Any) -> str:
    """A value as a table cell: floats to 6 significant digits, ints with thousands separators,
    lists and mappings as JSON, None as a dash."""
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return f"{v:,}"
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, (list, tuple, dict)):
        return json.dumps(v, sort_keys=isinstance(v, dict))
    return str(v)


def overview(title: str, rows: Iterable[tuple[str, Any]]) -> Section:
    return Section("overview", SECTIONS["overview"],
                   tables=[Table(title, ("", ""), [(k, cell(v)) for k, v in rows])])


def files_section(files: Mapping[str, bytes], where: str) -> Section:
    """The generated files with their sizes and SHA-256."""
    rows = [(name, f"{len(data):,}", hashlib.sha256(data).hexdigest())
            for name, data in sorted(files.items())]
    return Section("files", SECTIONS["files"],
                   tables=[Table(where, ("file", "bytes", "sha256"), rows)])


def _flatten(prefix: str, v: Any) -> Iterable[tuple[str, Any]]:
    if isinstance(v, dict):
        for k in sorted(v):
            yield from _flatten(f"{prefix}.{k}" if prefix else str(k), v[k])
    else:
        yield prefix, v


def quantities_section(manifest: Mapping[str, Any]) -> Section:
    """The proof table of manifest.json (every intermediate's C type, Q format and proven
    range) and the design constants beside it."""
    proof = manifest.get("proof")
    if not isinstance(proof, list):
        raise EhssError("manifest.json: no \"proof\" list (not a manifest of ehss generate)")
    keys = ("name", "ctype", "fmt", "lsb", "lo", "hi", "limit", "headroom_bits", "doc")
    rows = []
    for r in proof:
        if not isinstance(r, dict):
            raise EhssError(f"manifest.json: a \"proof\" entry is not an object: {r!r:.60}")
        rows.append(tuple(cell(r.get(k)) for k in keys))
    constants = [(k, cell(v)) for k, v in _flatten("", {k: v for k, v in manifest.items()
                                                       if k not in ("proof", "can")})]
    return Section("quantities", SECTIONS["quantities"], tables=[
        Table("Every quantity of the generated arithmetic (manifest.json \"proof\"): range "
              "proven over the whole input envelope", ("quantity", "C type", "Q format", "LSB",
                                                       "proven min", "proven max", "type limit",
                                                       "spare bits", "what it is"), rows),
        Table("Design constants (manifest.json)", ("key", "value"), constants)])


def verify_section(rows: Sequence[tuple[str, str]], ok: bool, note: str) -> Section:
    return Section("verify", SECTIONS["verify"], verdict="PASS" if ok else "FAIL",
                   tables=[Table(note, ("", ""), list(rows))])


def embed_png(path: Path) -> Plot | None:
    """A PNG file as a data URI; None for a file that is not a PNG."""
    data = path.read_bytes()
    if not data.startswith(PNG_MAGIC):
        return None
    return Plot(path.name, "data:image/png;base64," + base64.b64encode(data).decode("ascii"))


def _run_label(s: Mapping[str, Any]) -> str:
    comp = s.get("compensator")
    label = "compensator " + ("on" if comp is True else "off" if comp is False else cell(comp))
    return label + (f" ({cell(s['controller'])})" if "controller" in s else "")


def run_group_table(title: str, summaries: Sequence[Mapping[str, Any]]) -> Table:
    """One group of runs (a summary.json): one column per run, one row per summary key."""
    keys = list(dict.fromkeys([*(k for k in SUMMARY_KEYS if any(k in s for s in summaries)),
                               *(k for s in summaries for k in s)]))
    rows = [(k, *(cell(s.get(k)) for s in summaries)) for k in keys]
    note = ""
    if any(s.get("scenario") == "sine-heavy-load" for s in summaries):
        note = (f"paper (Zeng, Tan, Yang 2021, sec. 6.3), sine-heavy-load: max error "
                f"{PAPER_MAX_ERROR_MM[False]:g} mm without, {PAPER_MAX_ERROR_MM[True]:g} mm "
                "with the compensator")
    return Table(title, ("summary key", *(_run_label(s) for s in summaries)), rows, note)


def closed_loop_section(groups: Sequence[tuple[str, Sequence[Mapping[str, Any]],
                                               Sequence[Path]]]) -> Section:
    """(title, summaries, PNG files) per group of runs."""
    sec = Section("closed-loop", SECTIONS["closed-loop"])
    for title, summaries, pngs in groups:
        sec.tables.append(run_group_table(title, summaries))
        for p in pngs:
            plot = embed_png(p)
            if plot is None:
                sec.note += f"{title}: {p.name} is not a PNG, left out. "
            else:
                sec.plots.append(Plot(f"{title}: {plot.name}", plot.data_uri))
    return sec


def can_section(db: Any, manifest_can: Mapping[str, Any], where: str) -> Section:
    """The CAN message set from the loaded DBC (cantools): periods from its EHSS_CycleTimeUs,
    the data IDs and the bus load from manifest.json."""
    listed = manifest_can.get("messages")
    data_ids = {m.get("name"): m.get("data_id") for m in (listed if isinstance(listed, list)
                                                          else []) if isinstance(m, dict)}
    msgs = Table(f"Messages ({where}; timeout {cell(manifest_can.get('timeout_periods'))} "
                 "periods)", ("id", "name", "bytes", "FD", "period us", "sender", "receivers",
                              "E2E data ID", "what it carries"),
                 [(f"0x{m.frame_id:03X}", m.name, str(m.length), cell(bool(m.is_fd)),
                   cell(period_us(m)), ", ".join(m.senders), ", ".join(sorted(m.receivers)),
                   cell(data_ids.get(m.name)), m.comment or "") for m in db.messages])
    tables = [msgs]
    load = manifest_can.get("bus_load")
    if isinstance(load, dict):
        tables.append(Table(bus_load.title(load), bus_load.TABLE_COLUMNS,
                            bus_load.table_rows(load),
                            note=str(load.get("analysis", ""))))
    for m in db.messages:
        tables.append(Table(f"0x{m.frame_id:03X} {m.name}",
                            ("signal", "start bit", "bits", "signed", "scale", "offset",
                             "min", "max", "unit", "what it is"),
                            [(s.name, str(s.start), str(s.length), cell(s.is_signed),
                              cell(float(s.scale)), cell(float(s.offset)), cell(s.minimum),
                              cell(s.maximum), s.unit or "", s.comment or "")
                             for s in m.signals]))
    return Section("can", SECTIONS["can"], tables=tables)


def _mapping(v: Any) -> Mapping[str, Any]:
    """``v`` if it is a JSON object, else an empty one (a run folder's files are input)."""
    return v if isinstance(v, dict) else {}


def firmware_size_tables(size: Mapping[str, Any]) -> list[Table]:
    """The size.json of one firmware build (``ehss firmware``) as tables: flash and RAM per
    object, the controller core alone, the worst-case stack per root."""
    target = cell(size.get("target"))
    total, core = _mapping(size.get("total")), _mapping(size.get("controller_core"))
    per_object = {k: _mapping(v) for k, v in _mapping(size.get("objects")).items()}
    objs = [(name, cell(d.get("text")), cell(d.get("data")), cell(d.get("bss")))
            for name, d in sorted(per_object.items(),
                                  key=lambda kv: -sum(v for v in kv[1].values()
                                                      if isinstance(v, int)))]
    objs.append(("total (arm-none-eabi-size)", cell(total.get("text")),
                 cell(total.get("data")), cell(total.get("bss"))))
    helpers = core.get("helpers") or []
    core_note = (f"controller core {cell(core.get('object'))}: flash {cell(core.get('flash'))} "
                 f"B, RAM {cell(core.get('ram'))} B with its library helpers "
                 f"({', '.join(map(str, helpers)) or 'none'})")
    stack_rows = [(root, cell(w.get("bytes")), " -> ".join(map(str, w.get("path") or [])))
                  for root, w in _mapping(size.get("stack")).items()
                  if root != "functions" and isinstance(w, dict)]
    return [Table(f"{target}: flash image {cell(size.get('image'))}, bytes per object",
                  ("object", "text", "data", "bss"), objs, core_note),
            Table(f"{target}: worst-case stack (static, from -fstack-usage and the machine code)",
                  ("root", "bytes", "deepest path"), stack_rows)]


def read_json(path: Path) -> Any:
    """A JSON file, or one clear error naming it."""
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise EhssError(f"{path}: not readable JSON: {e}") from None

"""What the report page shows: its sections as tables and plots, formatted here (the template only
substitutes), and the builders both sources share (a config run now, or a run folder read).

Every section of :data:`SECTIONS` is on every page, in that order: first what the reader decides
on (the verdict, the bench's figures, the plots: :mod:`ehss.report.verdict`), then the details,
the provenance last. A section without data says why (``not_run``) rather than vanishing. Every
value is a formatted cell (:func:`cell`): no raw dictionary reaches the page.
"""

from __future__ import annotations

import base64
import hashlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Mapping, Sequence

from ehss.codegen import bus_load
from ehss.codegen.dbc import period_us
from ehss.config.errors import EhssError, InputFileError
from ehss.config.files import PLOT_BYTES_MAX, read_bytes
from ehss.hil.sim.paper import PAPER_MAX_ERROR_MM, PAPER_SCENARIO

# id -> title, in page order
SECTIONS = {
    "verdict": "Verdict and the bench's figures",
    "closed-loop": "Closed-loop results",
    "verify": "Verification against the double model",
    "quantities": "Quantities: Q format and proven range",
    "identification": "Identification of the valve",
    "firmware": "Firmware size and cost",
    "can": "CAN message set",
    "files": "Generated files",
    "overview": "About this report",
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
    lead: list[str] = field(default_factory=list)   # sentences above the tables


@dataclass
class Report:
    """The page: a title and one :class:`Section` per entry of :data:`SECTIONS`, in order;
    ``lacking``: what this machine lacks for a section (one line each, for stderr too)."""

    title: str
    sections: list[Section]
    lacking: list[str] = field(default_factory=list)


@dataclass
class RunGroup:
    """The runs of one summary.json: where they are, their summaries, their PNG plots, and
    whether they are the paper's experiment (its numbers are shown beside them only then)."""

    title: str
    summaries: Sequence[Mapping[str, Any]]
    plots: Sequence[Path] = ()
    papers: bool = False


def assemble(title: str, found: Mapping[str, Section], missing: Mapping[str, str],
             lacking: Sequence[str] = ()) -> Report:
    """Every section of :data:`SECTIONS` in order: the one ``found`` or, for a section not
    found, a "not run" section with its reason from ``missing``."""
    secs = []
    for sid, stitle in SECTIONS.items():
        if sid in found:
            secs.append(found[sid])
        else:
            secs.append(Section(sid, stitle, not_run=missing.get(sid, "no data")))
    return Report(title, secs, list(lacking))


def cell(v: Any) -> str:
    """A value as a table cell: floats to 6 significant digits, ints with thousands separators,
    None as a dash; a mapping as "key value, ..." and a list as its cells joined (mappings in
    a list by "; "), never as a dictionary's text."""
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int):
        return f"{v:,}"
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, dict):
        return ", ".join(f"{k} {cell(x)}" for k, x in v.items()) or "-"
    if isinstance(v, (list, tuple)):
        sep = "; " if any(isinstance(x, dict) for x in v) else ", "
        return sep.join(cell(x) for x in v) or "none"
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


def _key_values(caption: str, values: Mapping[str, Any]) -> Table:
    """A what/value table of a mapping, nested mappings as dotted keys."""
    return Table(caption, ("key", "value"), [(k, cell(v)) for k, v in _flatten("", dict(values))])


def _per_row(caption: str, first: str, rows: Mapping[str, Any]) -> Table:
    """One row per entry of ``rows`` (name -> mapping), one column per key any entry has."""
    flat = {name: dict(_flatten("", _mapping(r))) for name, r in rows.items()}
    keys = list(dict.fromkeys(k for r in flat.values() for k in r))
    return Table(caption, (first, *keys),
                 [(name, *(cell(r.get(k)) for k in keys)) for name, r in flat.items()])


# the manifest's top-level constants, by what they are about (what no group names, and no
# section shows elsewhere, goes into "other design constants")
CONSTANT_GROUPS = (
    ("Sensors and the control period", ("pressure_lsb_pa", "pressure_max_counts",
                                        "position_lsb_m", "position_max_counts",
                                        "sample_period_s", "q15_one")),
    ("The compensator's law (docs/math.md)", ("nominal_supply_drop_pa", "delta_min", "lambda",
                                              "mu", "error_bound_lsb")),
)
SHOWN_ELSEWHERE = ("proof", "can", "name", "generator_version", "config_sha256", "compensator",
                   "loop")


def constants_tables(manifest: Mapping[str, Any]) -> list[Table]:
    """The design constants of manifest.json grouped for reading: the sensors, the law, the
    compensator in fixed point (a row per edge, a row per oil-temperature set), the loop."""
    tables = [_key_values(f"{caption} (manifest.json)",
                          {k: manifest[k] for k in keys if k in manifest})
              for caption, keys in CONSTANT_GROUPS]
    comp = _mapping(manifest.get("compensator"))
    edges = _mapping(comp.get("edges"))
    sched = _mapping(comp.get("oil_temp_schedule"))
    tables.append(_key_values("The compensator in fixed point (manifest.json \"compensator\")",
                              {k: v for k, v in comp.items()
                               if k not in ("edges", "oil_temp_schedule")}))
    if edges:
        tables.append(_per_row("Each compensated edge's constants (P->A for u >= 0, A->T for "
                               "u < 0)", "edge", {k.upper(): v for k, v in edges.items()}))
    if sched:
        tables.append(_key_values("The oil-temperature schedule",
                                  {k: v for k, v in sched.items() if k != "sets"}))
        sets = [s for s in sched.get("sets") or [] if isinstance(s, dict)]
        if sets:
            tables.append(_per_row("Its constant sets, one a row", "set",
                                   {str(i): s for i, s in enumerate(sets)}))
    if "loop" in manifest:
        tables.append(_key_values("The position loop (manifest.json \"loop\")",
                                  _mapping(manifest["loop"])))
    grouped = {k for _c, keys in CONSTANT_GROUPS for k in keys} | set(SHOWN_ELSEWHERE)
    other = {k: v for k, v in manifest.items() if k not in grouped}
    if other:
        tables.append(_key_values("Other design constants (manifest.json)", other))
    return tables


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
    return Section("quantities", SECTIONS["quantities"], tables=[
        Table("Every quantity of the generated arithmetic (manifest.json \"proof\"): range "
              "proven over the whole input envelope", ("quantity", "C type", "Q format", "LSB",
                                                       "proven min", "proven max", "type limit",
                                                       "spare bits", "what it is"), rows),
        *constants_tables(manifest)])


def verify_section(rows: Sequence[tuple[str, str]], ok: bool, note: str) -> Section:
    return Section("verify", SECTIONS["verify"], verdict="PASS" if ok else "FAIL",
                   tables=[Table(note, ("", ""), list(rows))])


def embed_png(path: Path) -> Plot | None:
    """A PNG file as a data URI; None for what is not a PNG (not a regular file, bigger than
    :data:`~ehss.config.files.PLOT_BYTES_MAX`, or not PNG data)."""
    try:
        data = read_bytes(path, PLOT_BYTES_MAX)
    except InputFileError:
        return None
    if not data.startswith(PNG_MAGIC):
        return None
    return Plot(path.name, "data:image/png;base64," + base64.b64encode(data).decode("ascii"))


def _run_label(s: Mapping[str, Any]) -> str:
    comp = s.get("compensator")
    label = "compensator " + ("on" if comp is True else "off" if comp is False else cell(comp))
    return label + (f" ({cell(s['controller'])})" if "controller" in s else "")


PAPER_NOTE = (f"paper (Zeng, Tan, Yang 2021, sec. 6.3), {PAPER_SCENARIO} on its bench: max error "
              f"{PAPER_MAX_ERROR_MM[False]:g} mm without, {PAPER_MAX_ERROR_MM[True]:g} mm with "
              "the compensator")


def run_group_table(group: RunGroup) -> Table:
    """One group of runs (a summary.json): one column per run, one row per summary key; the
    paper's numbers in its note where the runs are the paper's experiment."""
    summaries = group.summaries
    keys = list(dict.fromkeys([*(k for k in SUMMARY_KEYS if any(k in s for s in summaries)),
                               *(k for s in summaries for k in s)]))
    rows = [(k, *(cell(s.get(k)) for s in summaries)) for k in keys]
    return Table(group.title, ("summary key", *(_run_label(s) for s in summaries)), rows,
                 PAPER_NOTE if group.papers else "")


def plots_of(groups: Sequence[RunGroup]) -> tuple[list[Plot], str]:
    """The PNG plots of every group, embedded, and a note naming the files left out."""
    plots, note = [], ""
    for g in groups:
        for p in g.plots:
            plot = embed_png(p)
            if plot is None:
                note += f"{g.title}: {p.name} is not a PNG, left out. "
            else:
                plots.append(Plot(f"{g.title}: {plot.name}", plot.data_uri))
    return plots, note


def closed_loop_section(groups: Sequence[RunGroup]) -> Section:
    """Every summary key of every run, a table per group (the plots are the verdict's)."""
    return Section("closed-loop", SECTIONS["closed-loop"],
                   tables=[run_group_table(g) for g in groups])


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



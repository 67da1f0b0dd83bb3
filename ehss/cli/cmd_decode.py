"""ehss decode RUN_DIR: the frames of a run's CAN log, decoded with the run's own DBC.

RUN_DIR is a run folder of ehss hil (one compensator setting, or its comp-on or comp-off
folder). Its provenance.json names the DBC the run packed its frames with (ehss.dbc beside
the log, checked against the hash recorded), so each signal is scaled as the run's config
scaled it. Every log format python-can reads is decoded (the reader is chosen by the file
suffix: .log candump, .asc, .blf, ...). A folder without provenance is refused.

Each frame carries its message's period from the DBC (EHSS_CycleTimeUs, exact in
microseconds) and the gap since the previous frame of that message; after the frames a table
says, per message, how the gaps compare with the period (gaps over 1.5 periods are frames
late or lost).
"""

from __future__ import annotations

import argparse
import hashlib
from pathlib import Path
from typing import Any, Iterator

from ehss.codegen.dbc import load_dbc_file, period_us
from ehss.config.errors import EhssError
from ehss.codegen.provenance import PROVENANCE_FILE, read_provenance
from ehss.config.tables import table

from .console import ui_of
from .options import bounded_int

LOG_STEM = "can"   # the log of a run: can.log, can.asc, can.blf, ...
COLUMNS = ("t s", "id", "message", "signals")
CHUNK = 200        # frames a table: the output streams, in columns that line up


def add_parser(sub: Any) -> None:
    p = sub.add_parser("decode", help="decode a run's CAN log with the run's own DBC",
                       description=__doc__)
    p.add_argument("run_dir", metavar="RUN_DIR", help="a run folder of ehss hil")
    p.add_argument("--message", action="append", metavar="NAME", default=None,
                   help="only frames of this message (repeatable), e.g. EHSS_Sensor")
    p.add_argument("--limit", type=bounded_int(1, 10**9, "a number of frames"), default=None,
                   metavar="N", help="at most N frames (default: all)")
    p.set_defaults(run=run)


def _log_file(run_dir: Path, prov: dict[str, Any]) -> Path:
    logs = sorted(run_dir / name for name in prov.get("files", {})
                  if "/" not in name and name.split(".")[0] == LOG_STEM)
    if not logs:
        subs = sorted({name.split("/")[0] for name in prov.get("files", {}) if "/" in name})
        where = f"; its runs are in {', '.join(s + '/' for s in subs)}" if subs else ""
        raise EhssError(f"RUN_DIR {run_dir}: the run recorded no CAN log{where}")
    if not logs[0].is_file():
        raise EhssError(f"RUN_DIR {run_dir}: {logs[0].name} is missing")
    return logs[0]


def _dbc(run_dir: Path, prov: dict[str, Any]) -> Any:
    name = prov.get("dbc_file")
    if not name:
        raise EhssError(f"RUN_DIR {run_dir}: its {PROVENANCE_FILE} names no DBC (not a run "
                        "over CAN)")
    path = run_dir / name
    try:
        digest = hashlib.sha256(path.read_bytes()).hexdigest()
    except OSError as e:
        raise EhssError(f"RUN_DIR {run_dir}: cannot read {name}: {e.strerror or e}") from None
    if digest != prov.get("dbc_sha256"):
        raise EhssError(f"RUN_DIR {run_dir}: {name} differs from the DBC the run recorded "
                        f"(sha256 {digest[:12]}..., recorded "
                        f"{str(prov.get('dbc_sha256'))[:12]}...)")
    return load_dbc_file(path)


LATE = 1.5    # a gap of more than this many periods: a frame late or lost


def frames(log: Path, db: Any, names: set[str] | None) -> Iterator[dict[str, Any]]:
    """Each frame of the log as a dict: time, id, message name, signals (physical values),
    the message's period in the DBC and the gap since its previous frame (us; None: the
    first, or not a message of the DBC)."""
    import can

    try:
        reader = can.LogReader(str(log))
    except ValueError as e:
        raise EhssError(f"{log}: {e}") from None
    t0 = None
    last: dict[int, float] = {}
    for msg in reader:
        t0 = msg.timestamp if t0 is None else t0
        prev = last.get(msg.arbitration_id)
        last[msg.arbitration_id] = msg.timestamp
        try:
            m = db.get_message_by_frame_id(msg.arbitration_id)
        except KeyError:
            m = None
        if names is not None and (m is None or m.name not in names):
            continue
        signals: dict[str, Any] | None = None
        error = None
        if m is not None:
            try:
                signals = dict(m.decode(bytes(msg.data), decode_choices=False))
            except Exception as e:  # noqa: BLE001 - cantools raises several types
                error = str(e)
        yield {"t_s": msg.timestamp - t0, "id": msg.arbitration_id,
               "name": m.name if m is not None else None, "signals": signals,
               "data": bytes(msg.data).hex(),
               "period_us": period_us(m) if m is not None else None,
               "gap_us": None if prev is None else 1e6 * (msg.timestamp - prev),
               **({"error": error} if error else {})}


def timing_rows(stats: dict[str, list[float]], periods: dict[str, int | None]
                ) -> list[tuple[str, ...]]:
    """Per message: its DBC period, frames, mean and largest gap, gaps over LATE periods."""
    rows: list[tuple[str, ...]] = []
    for name, gaps in stats.items():
        per = periods.get(name)
        late = "-" if per is None else str(sum(g > LATE * per for g in gaps))
        rows.append((name, "-" if per is None else str(per), str(len(gaps) + 1),
                     f"{sum(gaps) / len(gaps):.1f}" if gaps else "-",
                     f"{max(gaps):.1f}" if gaps else "-", late))
    return rows


def _signals_text(f: dict[str, Any], units: dict[tuple[str, str], str]) -> str:
    """A frame's signals as "name value unit, ..." (its data in hex if it did not decode)."""
    if f["signals"] is None:
        return f.get("error") or f"data {f['data']}"
    return ", ".join(" ".join(filter(None, (k, f"{v:.6g}", units.get((f["name"], k)))))
                     for k, v in f["signals"].items())


def run(args: argparse.Namespace) -> int:
    ui = ui_of(args)
    run_dir = Path(args.run_dir)
    prov = read_provenance(run_dir)
    db = _dbc(run_dir, prov)
    log = _log_file(run_dir, prov)
    names = set(args.message) if args.message else None
    known = {m.name for m in db.messages}
    if names and not names <= known:
        raise EhssError(f"--message: got {', '.join(sorted(names - known))}; allowed: "
                        f"{', '.join(sorted(known))}")
    units = {(m.name, s.name): s.unit for m in db.messages for s in m.signals}
    ui.show(f"{log} decoded with {run_dir / prov['dbc_file']} (config "
            f"{prov.get('config_name')}, sha256 {str(prov.get('config_sha256'))[:12]}...)")
    widths = (12, 5, max(len(n) for n in known), None)
    rows: list[tuple[str, ...]] = []
    chunks = 0

    def flush() -> None:
        nonlocal chunks
        if rows or not chunks:
            ui.show(table(COLUMNS, rows, right=(0,), widths=widths, show_header=not chunks))
        rows.clear()
        chunks += 1

    stats: dict[str, list[float]] = {}
    for i, f in enumerate(frames(log, db, names)):
        if args.limit is not None and i >= args.limit:
            break
        if f["name"] is not None:
            gaps = stats.setdefault(f["name"], [])
            if f["gap_us"] is not None:
                gaps.append(f["gap_us"])
        if ui.json:
            ui.emit(f)     # JSON lines: one document per frame
        elif ui.people:
            rows.append((f"{f['t_s']:.6f}", f"0x{f['id']:03x}", f["name"] or "unknown",
                         _signals_text(f, units)))
            if len(rows) == CHUNK:
                flush()
    if ui.people:
        flush()
        periods = {m.name: period_us(m) for m in db.messages}
        ui.show(table(("message", "period us (DBC)", "frames", "mean gap us", "max gap us",
                       f"gaps > {LATE:g} periods"), timing_rows(stats, periods),
                      title="Frame timing against the DBC's periods"))
    return 0

"""ehss decode RUN_DIR: the frames of a run's CAN log, decoded with the run's own DBC.

RUN_DIR is a run folder of ehss hil (one compensator setting, or its comp-on or comp-off
folder). Its provenance.json names the DBC the run packed its frames with (ehss.dbc beside
the log, checked against the hash recorded), so each signal is scaled as the run's config
scaled it. Every log format python-can reads is decoded (the reader is chosen by the file
suffix: .log candump, .asc, .blf, ...). A folder without provenance, or whose provenance.json
does not match its schema, is refused; so is a DBC or log that is not a regular file (nothing
is opened that could block or never end).

A candump log is read line by line: a line that is not a frame (text, binary, a bad identifier
or data, a line longer than 512 bytes) is skipped and counted, and the decode goes on; the
lines skipped are named by number on stderr at the end.

Each frame carries its message's period from the DBC (EHSS_CycleTimeUs, exact in
microseconds) and the gap since the previous frame of that message; after the frames a table
says, per message, how the gaps compare with the period (gaps over 1.5 periods are frames
late or lost).
"""

from __future__ import annotations

import argparse
import hashlib
import re
import sys
from pathlib import Path
from typing import Any, BinaryIO, Iterator

from ehss.codegen.dbc import load_dbc, period_us
from ehss.config.errors import EhssError, InputFileError, IOFailure
from ehss.codegen.provenance import PROVENANCE_FILE, read_provenance
from ehss.config.files import DBC_BYTES_MAX, read_bytes, regular_file
from ehss.config.tables import table

from .console import ui_of
from .options import bounded_int

LOG_STEM = "can"   # the log of a run: can.log, can.asc, can.blf, ...
COLUMNS = ("t s", "id", "message", "signals")
CHUNK = 200        # frames a table: the output streams, in columns that line up
LOG_BYTES_MAX = 1 << 40   # a log is streamed: this bounds the time a decode takes, not memory
LINE_BYTES_MAX = 512      # a candump line of a CAN FD frame of 64 bytes is under 200
BAD_LINES_SHOWN = 20
# candump -L: (seconds) channel id#data, or id##<flags>data for CAN FD, or id#R[dlc] for a
# remote frame; python-can's writer adds R or T (received, sent)
CANDUMP = re.compile(rb"\(([0-9]{1,12}(?:\.[0-9]{1,9})?)\) +([A-Za-z0-9_.:-]{1,64}) +"
                     rb"([0-9A-Fa-f]{3}|[0-9A-Fa-f]{8})#(?:#([0-9A-Fa-f]))?"
                     rb"((?:[0-9A-Fa-f]{2}){0,64}|R[0-9]?)(?: +([RT]))?")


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
    try:
        regular_file(logs[0], LOG_BYTES_MAX)
    except InputFileError as e:
        raise EhssError(f"RUN_DIR {run_dir}: {logs[0].name}: {e.detail}") from None
    return logs[0]


def _dbc(run_dir: Path, prov: dict[str, Any]) -> Any:
    name = prov.get("dbc_file")
    if not name:
        raise EhssError(f"RUN_DIR {run_dir}: its {PROVENANCE_FILE} names no DBC (not a run "
                        "over CAN)")
    path = run_dir / name
    try:
        raw = read_bytes(path, DBC_BYTES_MAX)
    except InputFileError as e:
        raise EhssError(f"RUN_DIR {run_dir}: {name}: {e.detail}") from None
    digest = hashlib.sha256(raw).hexdigest()
    if digest != prov.get("dbc_sha256"):
        raise EhssError(f"RUN_DIR {run_dir}: {name} differs from the DBC the run recorded "
                        f"(sha256 {digest[:12]}..., recorded "
                        f"{str(prov.get('dbc_sha256'))[:12]}...)")
    try:
        return load_dbc(raw.decode("utf-8"))
    except Exception as e:  # noqa: BLE001 - cantools raises several types
        raise EhssError(f"RUN_DIR {run_dir}: {name}: not a valid DBC: "
                        f"{str(e).splitlines()[0][:200] if str(e) else type(e).__name__}"
                        ) from None


LATE = 1.5    # a gap of more than this many periods: a frame late or lost


def _lines(f: BinaryIO) -> Iterator[tuple[int, bytes | None]]:
    """(number, text) of each line of ``f``, text None for one longer than LINE_BYTES_MAX
    (read past in bounded pieces, never held whole)."""
    number = 0
    while True:
        line = f.readline(LINE_BYTES_MAX + 1)
        if not line:
            return
        number += 1
        if len(line) > LINE_BYTES_MAX and not line.endswith(b"\n"):
            while line and not line.endswith(b"\n"):
                line = f.readline(LINE_BYTES_MAX + 1)
            yield number, None
            continue
        yield number, line.rstrip(b"\r\n")


def candump_frames(log: Path, bad: list[int]) -> Iterator[Any]:
    """Each frame of a candump -L log as a :class:`can.Message`; the number of each line that
    is not a frame is appended to ``bad`` (blank lines are no frames and no fault)."""
    import can

    with open(log, "rb") as f:
        for number, line in _lines(f):
            if line is not None and not line.strip():
                continue
            m = CANDUMP.fullmatch(line.strip()) if line is not None else None
            if m is None:
                bad.append(number)
                continue
            stamp, channel, ident, fd_flags, data, direction = m.groups()
            remote = data.startswith(b"R")
            payload = b"" if remote else bytes.fromhex(data.decode("ascii"))
            if (fd_flags is None and len(payload) > 8) or remote and fd_flags is not None:
                bad.append(number)
                continue
            flags = int(fd_flags, 16) if fd_flags is not None else 0
            yield can.Message(timestamp=float(stamp), arbitration_id=int(ident, 16),
                              is_extended_id=len(ident) == 8, is_remote_frame=remote,
                              is_fd=fd_flags is not None, bitrate_switch=bool(flags & 1),
                              error_state_indicator=bool(flags & 2),
                              dlc=int(data[1:] or b"0") if remote else len(payload),
                              data=None if remote else payload,
                              is_rx=direction != b"T", channel=channel.decode("ascii"))


def _reader(log: Path, bad: list[int]) -> Iterator[Any]:
    """The frames of the log: candump read here (bad lines counted), other formats by
    python-can's reader (a fault there ends the decode with one line)."""
    import can

    if log.suffix == ".log":
        yield from candump_frames(log, bad)
        return
    try:
        reader = iter(can.LogReader(str(log)))
        n = 0
        while True:
            try:
                msg = next(reader)
            except StopIteration:
                return
            n += 1
            yield msg
    except OSError as e:
        raise IOFailure(f"{log}: cannot read: {e.strerror or e}") from None
    except Exception as e:  # noqa: BLE001 - python-can's readers raise several types
        raise EhssError(f"{log}: not a readable {log.suffix} log after {n} frames: "
                        f"{type(e).__name__}") from None


def frames(log: Path, db: Any, names: set[str] | None,
           bad: list[int] | None = None) -> Iterator[dict[str, Any]]:
    """Each frame of the log as a dict: time, id, message name, signals (physical values),
    the message's period in the DBC and the gap since its previous frame (us; None: the
    first, or not a message of the DBC). ``bad`` collects the numbers of the candump lines
    that are not frames."""
    t0 = None
    last: dict[int, float] = {}
    for msg in _reader(log, [] if bad is None else bad):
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

    bad: list[int] = []
    stats: dict[str, list[float]] = {}
    for i, f in enumerate(frames(log, db, names, bad)):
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
    if bad:
        shown = ", ".join(map(str, bad[:BAD_LINES_SHOWN])) + (", ..." if len(bad) >
                                                               BAD_LINES_SHOWN else "")
        print(f"ehss: warning: {log}: {len(bad)} line{'s' * (len(bad) > 1)} not a CAN frame, "
              f"skipped: line{'s' * (len(bad) > 1)} {shown}", file=sys.stderr)
    return 0

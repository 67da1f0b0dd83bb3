"""The closed-loop records ``ehss identify --run`` fits: the axis's command, pressures and
position, period by period (docs/identify.md, "From the axis's own logs").

A run folder is read as

* ``run.csv`` of ``ehss sim`` or ``ehss hil`` (the columns of
  :data:`ehss.hil.sim.records.SINE_COLUMNS`; ``t_s``, ``u_cmd``, ``p1_pa``, ``p2_pa``,
  ``ps_pa``, ``pr_pa``, ``pos_m`` are used, ``oil_temp_c`` where present), or in
  ``comp-off/`` and ``comp-on/`` each, when the folder holds several runs;
* else a CAN log (``can.log``, candump -L; ``can.asc``; ``can.blf``) decoded with a DBC: the
  folder's ``ehss.dbc`` (what ``ehss hil`` writes beside its log), or the one generated from
  the config. Per control period the plant sends EHSS_Sensor (P_1, P_2, P_S) and then
  EHSS_Position (position, P_R, oil temperature); the controller answers with EHSS_Command
  (UCmd). A period is one EHSS_Sensor frame, the EHSS_Position frame after it and the
  command after those; the time is the period's index times ``controller.sample_period_s``
  (in lockstep the frames' own times are wall-clock times, not the plant's). A period whose
  command is missing holds the last one.

Every file is checked: a missing column, a value that is not a finite number, a frame that
does not decode, too few periods, are one :class:`~ehss.config.errors.EhssError` naming the
file.
"""

from __future__ import annotations

import csv
import hashlib
import io
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ehss.codegen.dbc import load_dbc
from ehss.config import Config
from ehss.config.errors import EhssError
from ehss.config.files import (DBC_BYTES_MAX, RUN_RECORD_BYTES_MAX, read_bytes, read_text,
                               regular_file)
from ehss.config.numbers import parse_float

Array = NDArray[np.float64]

RUN_CSV = "run.csv"
LOGS = ("can.log", "can.asc", "can.blf")
DBC = "ehss.dbc"
SUBRUNS = ("comp-off", "comp-on")
COLUMNS = ("t_s", "u_cmd", "p1_pa", "p2_pa", "ps_pa", "pr_pa", "pos_m")
MIN_PERIODS = 100
Q15 = 32767.0
TO_SI = {"Pa": 1.0, "kPa": 1e3, "MPa": 1e6, "bar": 1e5, "m": 1.0, "mm": 1e-3, "um": 1e-6}


@dataclass(frozen=True)
class RunData:
    """One closed-loop record, one row per control period (SI units; u_cmd a fraction of
    the maximum opening, the command held over the period from t)."""

    source: Path              # the file read
    sha256: str
    t: Array
    u_cmd: Array
    p1: Array
    p2: Array
    ps: Array
    pr: Array
    y: Array                  # piston position, m
    temp_c: Array | None      # oil temperature, degC (None: not recorded)

    @property
    def n(self) -> int:
        return len(self.t)


def read_run_csv(path: Path) -> RunData:
    """A run.csv of ehss sim or hil (a regular file of at most
    :data:`~ehss.config.files.RUN_RECORD_BYTES_MAX` bytes), streamed into its columns; an
    error names the line (as an editor counts them) and the column, and quotes nothing."""
    raw = read_bytes(path, RUN_RECORD_BYTES_MAX)
    sha = hashlib.sha256(raw).hexdigest()
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as e:
        raise EhssError(f"{path}: not UTF-8 text ({e.reason} at byte {e.start}); expected "
                        "the run.csv of ehss sim or hil") from None
    del raw
    reader = csv.reader(io.StringIO(text, newline=""), strict=True)
    try:
        header = [h.strip(" \t") for h in next(reader, [])]
        if not header:
            raise EhssError(f"{path}: empty; expected the run.csv of ehss sim or hil")
        missing = [c for c in COLUMNS if c not in header]
        if missing:
            raise EhssError(f"{path}: line 1: missing column {missing[0]}; a sine run's "
                            f"run.csv has {', '.join(COLUMNS)} (a steady flow map is no "
                            "closed loop)")
        col = {h: i for i, h in enumerate(header)}
        names = [*COLUMNS, *(["oil_temp_c"] if "oil_temp_c" in col else [])]
        # at most a row a line, and a row holds a cell and a comma a column
        rows_max = min(text.count("\n") + text.count("\r"), len(text) // (2 * len(header)))
        data = np.empty((rows_max + 1, len(names)))
        k = 0
        while True:
            n = reader.line_num + 1
            row = next(reader, None)
            if row is None:
                break
            if len(row) != len(header):
                raise EhssError(f"{path}: line {n}: {len(row)} cells; expected "
                                f"{len(header)}")
            for j, name in enumerate(names):
                v = parse_float(row[col[name]].strip(" \t"))
                if v is None:
                    raise EhssError(f"{path}: line {n}, column {name}: not a finite number "
                                    "in plain decimal; allowed: a finite number")
                data[k, j] = v
            k += 1
    except csv.Error as e:
        raise EhssError(f"{path}: line {reader.line_num}: not a CSV: {e}") from None
    data = data[:k]
    return _checked(RunData(source=path, sha256=sha, t=data[:, 0], u_cmd=data[:, 1],
                            p1=data[:, 2], p2=data[:, 3], ps=data[:, 4], pr=data[:, 5],
                            y=data[:, 6], temp_c=data[:, 7] if len(names) > 7 else None))


def _checked(r: RunData) -> RunData:
    if r.n < MIN_PERIODS:
        raise EhssError(f"{r.source}: {r.n} periods; at least {MIN_PERIODS} are needed")
    if not np.all(np.abs(r.u_cmd) <= 1.0 + 1e-9):
        raise EhssError(f"{r.source}: u_cmd outside -1..1: not a valve command")
    return r


# what an ehss axis's DBC must hold: the messages and signals a run's log is decoded with
AXIS_SIGNALS = {"EHSS_Sensor": ("P_1", "P_2", "P_S"),
                "EHSS_Position": ("P_R", "Position", "OilTemp"), "EHSS_Command": ("UCmd",)}
IN_SI = ("P_1", "P_2", "P_S", "P_R", "Position")     # the signals in a unit of TO_SI
AXIS_DBC = ("the DBC of an ehss axis (EHSS_Sensor with P_1, P_2, P_S in Pa, kPa, MPa or bar, "
            "EHSS_Position with P_R and Position in m, mm or um and OilTemp, EHSS_Command with "
            "UCmd)")


def _unreadable(e: Exception) -> str:
    """What is wrong with a DBC the library refused, without its text (the library's message
    quotes the file)."""
    cause = getattr(e, "e_dbc", None) or e
    line, column = getattr(cause, "line", None), getattr(cause, "column", None)
    if isinstance(line, int) and isinstance(column, int):
        return f"not DBC syntax at line {line}, column {column}"
    return ("not a consistent DBC (cantools refuses its messages: signals that overlap or do "
            "not fit their frame, names given twice, or the like)")


def axis_messages(dbc_text: str, dbc_name: str) -> tuple[dict[str, Any], dict[str, float]]:
    """The messages of :data:`AXIS_SIGNALS` in the DBC ``dbc_text`` (``dbc_name`` says which
    file it is) and the SI factor of each signal of :data:`IN_SI`; an error names the file
    and what is wrong, and quotes nothing of it."""
    try:
        db = load_dbc(dbc_text)
    except Exception as e:  # noqa: BLE001 - cantools raises many kinds for a bad database
        raise EhssError(f"{dbc_name}: {_unreadable(e)}; allowed: {AXIS_DBC}") from None
    messages, si = {}, {}
    for name, signals in AXIS_SIGNALS.items():
        try:
            messages[name] = m = db.get_message_by_name(name)
        except KeyError:
            raise EhssError(f"{dbc_name}: no message {name}; allowed: {AXIS_DBC}") from None
        for n in signals:
            try:
                unit = m.get_signal_by_name(n).unit or ""
            except KeyError:
                raise EhssError(f"{dbc_name}: message {name} has no signal {n}; allowed: "
                                f"{AXIS_DBC}") from None
            if n in IN_SI:
                if unit not in TO_SI:
                    raise EhssError(f"{dbc_name}: signal {name}.{n} is in a unit ehss does not "
                                    f"read; allowed: {AXIS_DBC}")
                si[n] = TO_SI[unit]
    return messages, si


def read_can_log(path: Path, dbc_text: str, period_s: float, dbc_name: str) -> RunData:
    """A CAN log decoded with the DBC ``dbc_text`` (module docstring; ``dbc_name`` says
    where that DBC is from)."""
    import can

    regular_file(path, RUN_RECORD_BYTES_MAX)      # read by python-can, streamed
    sha = hashlib.sha256(read_bytes(path, RUN_RECORD_BYTES_MAX)).hexdigest()
    messages, si = axis_messages(dbc_text, dbc_name)
    sensor, position, command = (messages[n] for n in AXIS_SIGNALS)
    rows: list[list[float]] = []
    cur: list[float] | None = None
    last_cmd = 0.0
    try:
        for msg in can.LogReader(str(path)):
            fid = msg.arbitration_id
            if fid == sensor.frame_id:
                if cur is not None:
                    rows.append(cur + [last_cmd])
                v = _decoded(sensor, msg.data)
                cur = [v[n] * si[n] for n in ("P_1", "P_2", "P_S")]
                cur += [math.nan, math.nan, math.nan]
            elif fid == position.frame_id and cur is not None:
                v = _decoded(position, msg.data)
                cur[3:6] = [v["P_R"] * si["P_R"], v["Position"] * si["Position"],
                            v["OilTemp"]]
            elif fid == command.frame_id and cur is not None:
                last_cmd = _decoded(command, msg.data)["UCmd"] / Q15
                rows.append(cur + [last_cmd])
                cur = None
    except EhssError:
        raise
    except Exception as e:  # noqa: BLE001 - a damaged log: python-can and cantools errors
        raise EhssError(f"{path}: not a readable CAN log of an ehss axis: "
                        f"{type(e).__name__}: {str(e)[:100]}") from None
    a = np.asarray([r for r in rows if all(math.isfinite(x) for x in r)], dtype=np.float64)
    if a.size == 0:
        raise EhssError(f"{path}: no period with EHSS_Sensor, EHSS_Position and EHSS_Command "
                        "frames")
    t = np.arange(len(a), dtype=np.float64) * period_s
    return _checked(RunData(source=path, sha256=sha, t=t, u_cmd=a[:, 6], p1=a[:, 0],
                            p2=a[:, 1], ps=a[:, 2], pr=a[:, 3], y=a[:, 4], temp_c=a[:, 5]))


def _decoded(message: Any, data: bytearray) -> dict[str, float]:
    """A frame's signals as numbers (their physical values)."""
    return {k: float(v) for k, v in message.decode(bytes(data), decode_choices=False).items()}


def read_run(run: Path, cfg: Config, dbc_text: str) -> list[RunData]:
    """The records of a run folder (module docstring); ``dbc_text``: the DBC to decode a CAN
    log with where the folder has no ehss.dbc. ``run`` may also name run.csv or a CAN log."""
    if run.is_file():
        if run.name == RUN_CSV:
            return [read_run_csv(run)]
        if run.suffix in (".log", ".asc", ".blf"):
            dbc = run.with_name(DBC)
            if dbc.is_file():
                return [read_can_log(run, read_text(dbc, DBC_BYTES_MAX),
                                     cfg.controller.sample_period_s, str(dbc))]
            return [read_can_log(run, dbc_text, cfg.controller.sample_period_s,
                                 f"the DBC of the config (no {DBC} beside {run})")]
        raise EhssError(f"--run {run}: expected a run folder, its run.csv or a CAN log "
                        "(.log, .asc, .blf)")
    if not run.is_dir():
        raise EhssError(f"--run {run}: no such folder")
    if (run / RUN_CSV).is_file():
        return [read_run_csv(run / RUN_CSV)]
    subs = [run / s / RUN_CSV for s in SUBRUNS if (run / s / RUN_CSV).is_file()]
    if subs:
        return [read_run_csv(p) for p in subs]
    for name in LOGS:
        if (run / name).is_file():
            return read_run(run / name, cfg, dbc_text)
    raise EhssError(f"--run {run}: neither run.csv (ehss sim, hil) nor a CAN log "
                    f"({', '.join(LOGS)}) there")

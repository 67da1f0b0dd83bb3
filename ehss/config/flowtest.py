"""Flow tests: the CSV an engineer measures their valve with (docs/flowtest.md).

A header row, then one row per point, with the columns (in any order; others are refused)::

    edge     PA, AT, PB or BT: the metering edge the flow went through
    spool    spool position, a signed fraction of the maximum opening, -1..1
    dp_pa    the drop across that edge, Pa, >= 0
    q_m3s    the flow through that edge, m^3/s, >= 0
    temp_c   optional: the oil temperature, degC (without it the config's viscosity holds)

A datasheet's points (``datasheet=True``, read by ``ehss identify`` only) may also name, in
the edge column, a path through two edges in series with dp_pa the total valve drop
(``PA-BT``: P->A, the load ports joined, B->T; ``PB-AT``) or the null leakage (``PT``: P->T
at spool 0 with the ports A and B blocked, dp_pa the supply drop); docs/flowtest.md.

:func:`read` checks every cell and refuses a file with one :class:`~ehss.config.errors.EhssError`
naming the file, the line and the column of the first bad cell and what is allowed there.
``ehss identify`` fits the valve to it; the plant's law ``table`` interpolates it.
"""

from __future__ import annotations

import csv
import dataclasses
import hashlib
import io
import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from .errors import EhssError
from .files import FLOW_TABLE_BYTES_MAX, read_bytes, replaced
from .numbers import parse_float

EDGES = ("PA", "AT", "PB", "BT")
PATHS = {"PA-BT": ("PA", "BT"), "PB-AT": ("PB", "AT")}   # two edges in series
LEAK = "PT"                                              # the null leakage, P->T at spool 0
DATASHEET = (*PATHS, LEAK)
REQUIRED = ("edge", "spool", "dp_pa", "q_m3s")
OPTIONAL = ("temp_c",)
COLUMNS = REQUIRED + OPTIONAL
MAX_ROWS = 1_000_000
# what each numeric column may hold: (low, high, description)
LIMITS = {"spool": (-1.0, 1.0, "a number from -1 to 1"),
          "dp_pa": (0.0, 1e9, "a number from 0 to 1e9 Pa"),
          "q_m3s": (0.0, 1.0, "a number from 0 to 1 m^3/s"),
          "temp_c": (-60.0, 250.0, "a number from -60 to 250 degC")}


@dataclass(frozen=True)
class EdgePoints:
    """The points of one edge, as float arrays of equal length."""

    spool: NDArray[np.float64]
    dp_pa: NDArray[np.float64]
    q_m3s: NDArray[np.float64]
    temp_c: NDArray[np.float64] | None   # None: the file has no temp_c column
    lines: NDArray[np.int64]             # the CSV line of each point (1 is the header)
    # where each point came from when not from a row of its own edge: the datasheet row's
    # path or PT (ehss.identify.datasheet); None: every point is its edge's own row
    source: NDArray[np.str_] | None = None

    @property
    def sources(self) -> NDArray[np.str_]:
        """``source``, with "" for the edge's own rows."""
        return np.full(len(self.lines), "") if self.source is None else self.source


@dataclass(frozen=True)
class FlowTest:
    path: Path
    sha256: str
    edges: dict[str, EdgePoints]         # only the edges the file has points for
    # a datasheet's rows of a path (PA-BT, PB-AT: dp_pa the total valve drop) or of the null
    # leakage (PT), only those the file has
    datasheet: dict[str, EdgePoints] = dataclasses.field(default_factory=dict)

    @property
    def has_temperature(self) -> bool:
        return any(e.temp_c is not None for e in self.edges.values())


def _fail(path: Path, line: int, column: str, what: str) -> EhssError:
    where = f"{path}: line {line}" + (f", column {column}" if column else "")
    return EhssError(f"{where}: {what}")


def _line_of(raw: bytes, at: int) -> int:
    """The line (as an editor counts them: ends are \\n, \\r\\n or \\r) of byte ``at``."""
    return len(re.split(rb"\r\n|\r|\n", raw[:at]))


def _number(cell: str) -> float | None:
    """A cell's number: plain decimal (:func:`~ehss.config.numbers.parse_float`) between
    blanks and tabs."""
    return parse_float(cell.strip(" \t"))


def read(path: str | Path, *, datasheet: bool = False) -> FlowTest:
    """Read and check a flow-test CSV (a regular file of at most
    :data:`~ehss.config.files.FLOW_TABLE_BYTES_MAX` bytes; anything else is an
    :class:`~ehss.config.errors.InputFileError`); with ``datasheet``, a datasheet's path and
    leakage rows are read too (else they are refused). See :func:`parse`."""
    p = Path(path)
    return parse(read_bytes(p, FLOW_TABLE_BYTES_MAX), p, datasheet=datasheet)


def parse(raw: bytes, path: Path, *, datasheet: bool = False) -> FlowTest:
    """The flow test of the bytes ``raw`` read from ``path``, checked row by row as it is
    parsed (more than :data:`MAX_ROWS` points are refused when the next row is reached).

    The lines an error names are those an editor shows: a line ends at ``\\n``, ``\\r\\n`` or
    ``\\r`` (not at a form feed or U+2028), a row with a quoted line end spans its lines and is
    named by its first. An error names the file, the line, the column and what is allowed
    there, and never quotes the file: the file could be any file."""
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise _fail(path, _line_of(raw, e.start), "", f"not UTF-8 text ({e.reason}); "
                    "allowed: a CSV in UTF-8") from None
    reader = csv.reader(io.StringIO(text, newline=""), strict=True)
    try:
        header = [h.strip(" \t") for h in next(reader, [])]
    except csv.Error as e:
        raise _fail(path, reader.line_num, "", f"not a CSV: {e}") from None
    if not header:
        raise _fail(path, 1, "", "no header row; expected a header row with the columns "
                    + ", ".join(REQUIRED) + " (and optionally temp_c)")
    for i, h in enumerate(header):
        if h not in COLUMNS:
            raise _fail(path, 1, str(i + 1), "not a column name of a flow test; allowed: "
                        + ", ".join(COLUMNS))
    for h in REQUIRED:
        if h not in header:
            raise _fail(path, 1, "", f"no column {h}; the header must name "
                        + ", ".join(REQUIRED) + " (temp_c optional)")
    if len(set(header)) != len(header):
        dup = next(h for h in header if header.count(h) > 1)
        raise _fail(path, 1, dup, "column given twice")
    col = {h: i for i, h in enumerate(header)}
    kinds = EDGES + DATASHEET if datasheet else EDGES
    points: dict[str, list[tuple[float, ...]]] = {e: [] for e in kinds}
    count, n = 0, reader.line_num + 1
    while True:
        n = reader.line_num + 1                          # the first line of the next row
        try:
            row = next(reader, None)
        except csv.Error as e:
            raise _fail(path, reader.line_num, "", f"not a CSV: {e}") from None
        if row is None:
            break
        if all(not c or c.isspace() for c in row):
            continue                                     # blank line
        count += 1
        if count > MAX_ROWS:                             # refused while reading
            raise _fail(path, n, "", f"more than {MAX_ROWS} points; allowed: at most {MAX_ROWS}")
        if len(row) != len(header):
            raise _fail(path, n, "", f"{len(row)} cells; expected {len(header)} (as the header)")
        edge = row[col["edge"]].strip(" \t")
        edge = edge.upper() if edge.isascii() else edge
        if edge not in kinds:
            why = (f" ({edge} is a datasheet's row, read by ehss identify only)"
                   if edge in DATASHEET else "")
            raise _fail(path, n, "edge", f"not an edge{why}; allowed: " + ", ".join(kinds))
        vals = []
        for name in ("spool", "dp_pa", "q_m3s", "temp_c"):
            if name not in col:
                vals.append(math.nan)
                continue
            lo, hi, allowed = LIMITS[name]
            v = _number(row[col[name]])
            if v is None:
                raise _fail(path, n, name, f"not a number in plain decimal (the digits 0-9, a "
                            f"point, an exponent); allowed: {allowed}")
            if not lo <= v <= hi:
                raise _fail(path, n, name, f"{v:g} is out of range; allowed: {allowed}")
            vals.append(v)
        if edge == LEAK and vals[0] != 0.0:
            raise _fail(path, n, "spool", "not 0; allowed: 0 (the null leakage PT is measured "
                        "at null)")
        points[edge].append((*vals, float(n)))
    if not any(points.values()):
        raise _fail(path, n, "", "no points; expected one row per measured point")
    edges = {}
    for name, pts in points.items():
        if not pts:
            continue
        a = np.asarray(pts, dtype=np.float64)
        edges[name] = EdgePoints(spool=a[:, 0], dp_pa=a[:, 1], q_m3s=a[:, 2],
                                 temp_c=a[:, 3] if "temp_c" in col else None,
                                 lines=a[:, 4].astype(np.int64))
    return FlowTest(path=path, sha256=hashlib.sha256(raw).hexdigest(),
                    edges={k: v for k, v in edges.items() if k in EDGES},
                    datasheet={k: v for k, v in edges.items() if k in DATASHEET})


def write(path: str | Path, rows: list[tuple[str, float, float, float, float | None]]) -> None:
    """Write a flow test (edge, spool, dp_pa, q_m3s, temp_c or None) in the format
    :func:`read` reads, all at once."""
    with_temp = any(r[4] is not None for r in rows)
    with replaced(path) as tmp, open(tmp, "w", newline="") as f:
        w = csv.writer(f, lineterminator="\n")
        w.writerow(COLUMNS if with_temp else REQUIRED)
        for edge, s, dp, q, t in rows:
            cells = [edge, f"{s:.6g}", f"{dp:.6g}", f"{q:.6g}"]
            w.writerow(cells + ([f"{t:.4g}"] if with_temp else []))

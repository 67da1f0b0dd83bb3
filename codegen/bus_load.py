"""Bus load and worst-case response times of a CAN message set. Pure.

Frame lengths follow ISO 11898-1 (docs/can.md, "Bus load" has the bit counts):

* classic frame, n data bytes: g + 8n + 13 bits without stuffing (g = 34 bits that are
  stuffed for an 11-bit identifier, 54 for a 29-bit one; 13 that are not: CRC delimiter, ACK,
  end of frame, intermission), and up to floor((g + 8n - 1) / 4) stuff bits;
* CAN FD frame: the arbitration phase (SOF to BRS, 17 or 36 bits) and the trailer (CRC
  delimiter to intermission, 13 bits) at the nominal bit rate; ESI, DLC, the data, the stuff
  count (4), the CRC (17 bits up to 16 data bytes, 21 above) and its fixed stuff bits
  (ceil((4 + CRC) / 4)) at the data bit rate; dynamic stuff bits, up to
  floor((arbitration + 5 + 8n - 1) / 4), are counted at the nominal rate as far as the
  arbitration phase could hold them (floor((arbitration - 1) / 4)), the rest at the data rate.

Worst-case response times are the analysis of Davis, Burns, Bril and Lukkien (2007,
"Controller Area Network (CAN) schedulability analysis: refuted, revisited and revised",
section 5): non-preemptive fixed priorities (the lower identifier wins), blocking by the
longest lower-priority frame of the set, the busy period of each priority level and every
instance in it, no queuing jitter (each frame is queued at the start of its period), deadline
= period. Times are exact fractions of a second; the set is the ehss frames alone, other traffic
is what ``can.max_bus_load`` leaves room for.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from fractions import Fraction
from typing import Any, Iterable, Sequence

# The payload lengths a CAN FD frame can have (the DLC codes 0..15).
FD_LENGTHS = (0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64)
CLASSIC_MAX = 8
_TRAILER = 13           # CRC delimiter 1, ACK slot 1, ACK delimiter 1, EOF 7, intermission 3
US = Fraction(1, 1_000_000)


@dataclass(frozen=True)
class FrameBits:
    """A frame's length in bits: at the nominal rate (``arb``) and at the data rate (``data``,
    0 for a classic frame), without stuff bits and with the most a payload can need."""

    arb: int
    data: int
    arb_worst: int
    data_worst: int

    @property
    def nominal(self) -> int:
        return self.arb + self.data

    @property
    def worst(self) -> int:
        return self.arb_worst + self.data_worst


def classic_bits(n: int, extended: bool = False) -> FrameBits:
    """A classic data frame of ``n`` (0..8) bytes."""
    if not 0 <= n <= CLASSIC_MAX:
        raise ValueError(f"a classic frame carries 0..{CLASSIC_MAX} bytes, not {n}")
    g = 54 if extended else 34
    stuffed = g + 8 * n
    return FrameBits(stuffed + _TRAILER, 0, stuffed + _TRAILER + (stuffed - 1) // 4, 0)


def fd_bits(n: int, extended: bool = False) -> FrameBits:
    """A CAN FD data frame of ``n`` bytes (one of :data:`FD_LENGTHS`)."""
    if n not in FD_LENGTHS:
        raise ValueError(f"a CAN FD frame carries one of {FD_LENGTHS} bytes, not {n}")
    arb = 36 if extended else 17    # SOF, identifier (SRR, IDE, 18 more bits), RRS, FDF, res, BRS
    crc = 17 if n <= 16 else 21
    dynamic = 1 + 4 + 8 * n                # ESI, DLC, data: the rest of the stuffed part
    fixed = 4 + crc + math.ceil((4 + crc) / 4)     # stuff count, CRC, fixed stuff bits
    stuff = (arb + dynamic - 1) // 4
    stuff_arb = (arb - 1) // 4
    return FrameBits(arb + _TRAILER, dynamic + fixed,
                     arb + _TRAILER + stuff_arb, dynamic + fixed + stuff - stuff_arb)


def fd_length(n: int) -> int:
    """The shortest CAN FD payload that holds ``n`` bytes."""
    return next(x for x in FD_LENGTHS if x >= n)


@dataclass(frozen=True)
class Frame:
    """One periodic frame of the set, as the analysis needs it."""

    name: str
    frame_id: int
    length: int             # data bytes
    period_us: int
    fd: bool = False
    extended: bool = False

    @property
    def bits(self) -> FrameBits:
        return (fd_bits if self.fd else classic_bits)(self.length, self.extended)

    @property
    def priority(self) -> tuple[int, int, int]:
        """Sorts as arbitration does: the 11 base identifier bits, then a standard frame before
        an extended one (its SRR bit is recessive), then the 18 extension bits."""
        if self.extended:
            return (self.frame_id >> 18, 1, self.frame_id & 0x3FFFF)
        return (self.frame_id, 0, 0)


@dataclass(frozen=True)
class Row:
    """One frame's figures; times in seconds, loads as fractions of the bus."""

    frame: Frame
    time_nominal: Fraction
    time_worst: Fraction
    response_worst: Fraction | None     # None: the busy period does not end (load >= 1)

    @property
    def load_nominal(self) -> Fraction:
        return self.time_nominal / (self.frame.period_us * US)

    @property
    def load_worst(self) -> Fraction:
        return self.time_worst / (self.frame.period_us * US)

    @property
    def meets_period(self) -> bool:
        return (self.response_worst is not None
                and self.response_worst <= self.frame.period_us * US)


@dataclass(frozen=True)
class BusLoad:
    """The analysis of a set at its bit rates (``data_bitrate``: the FD data phase)."""

    bitrate: int
    data_bitrate: int
    rows: tuple[Row, ...]           # by priority, highest first

    @property
    def load_nominal(self) -> Fraction:
        return sum((r.load_nominal for r in self.rows), Fraction(0))

    @property
    def load_worst(self) -> Fraction:
        return sum((r.load_worst for r in self.rows), Fraction(0))

    @property
    def fd(self) -> bool:
        return any(r.frame.fd for r in self.rows)


def frame_time(bits: FrameBits, bitrate: int, data_bitrate: int, worst: bool) -> Fraction:
    """Seconds on the bus: the nominal-rate bits at ``bitrate``, the data phase at
    ``data_bitrate``."""
    arb, data = (bits.arb_worst, bits.data_worst) if worst else (bits.arb, bits.data)
    return Fraction(arb, bitrate) + Fraction(data, data_bitrate)


# The busy period is given up (the set is not schedulable) past this many longest periods.
BUSY_PERIODS_MAX = 1000


def _ceil(a: Fraction, b: Fraction) -> int:
    return -(-a // b)


def response_times(frames: Sequence[Frame], cost: Sequence[Fraction], tau_bit: Fraction
                   ) -> list[Fraction | None]:
    """The worst-case response time of each frame (in the order given), by the analysis of
    Davis et al. (2007, eqs. 11-15 of its section 5): frames ``frames`` with worst-case
    transmission times ``cost``; None where the busy period does not end."""
    order = sorted(range(len(frames)), key=lambda i: frames[i].priority)
    periods = [f.period_us * US for f in frames]
    limit = BUSY_PERIODS_MAX * max(periods, default=Fraction(0))
    out: list[Fraction | None] = [None] * len(frames)
    for rank, m in enumerate(order):
        hp = order[:rank]
        blocking = max((cost[k] for k in order[rank + 1:]), default=Fraction(0))
        t = cost[m]                    # the priority level's busy period (eq. 14)
        while True:
            nxt = blocking + sum(_ceil(t, periods[k]) * cost[k] for k in (*hp, m))
            if nxt == t or nxt > limit:
                break
            t = nxt
        if nxt > limit:
            continue
        worst = Fraction(0)
        for q in range(_ceil(t, periods[m])):  # every instance in the busy period (eq. 15)
            w = blocking + q * cost[m]
            while True:
                nxt = blocking + q * cost[m] + sum(_ceil(w + tau_bit, periods[k]) * cost[k]
                                                   for k in hp)
                if nxt == w or nxt > limit:
                    break
                w = nxt
            if nxt > limit:
                break
            worst = max(worst, w - q * periods[m] + cost[m])
        else:
            out[m] = worst
    return out


def analyse(frames: Iterable[Frame], bitrate: int, data_bitrate: int | None = None) -> BusLoad:
    """Load and response times of ``frames`` at ``bitrate`` (and ``data_bitrate`` for the data
    phase of FD frames; None: the nominal rate, no bit-rate switch)."""
    fs = sorted(frames, key=lambda f: f.priority)
    dbr = data_bitrate or bitrate
    worst = [frame_time(f.bits, bitrate, dbr, True) for f in fs]
    resp = response_times(fs, worst, Fraction(1, bitrate))
    return BusLoad(bitrate, dbr, tuple(
        Row(f, frame_time(f.bits, bitrate, dbr, False), w, r)
        for f, w, r in zip(fs, worst, resp)))


# --------------------------------------------------------------------------------------------
# As the manifest holds it and as people read it


def _us(t: Fraction | None) -> float | None:
    return None if t is None else float(t / US)


def manifest_entry(load: BusLoad, budget: float) -> dict[str, Any]:
    """The ``"bus_load"`` value of manifest.json's ``"can"``: times in microseconds, loads as
    fractions of the bus."""
    return {
        "bitrate": load.bitrate, "data_bitrate": load.data_bitrate, "fd": load.fd,
        "max_bus_load": budget,
        "load_nominal": float(load.load_nominal), "load_worst": float(load.load_worst),
        "analysis": "frame lengths per ISO 11898-1 with worst-case bit stuffing; response "
                    "times per Davis, Burns, Bril, Lukkien (2007), deadline = period",
        "messages": [{
            "name": r.frame.name, "id": r.frame.frame_id, "bytes": r.frame.length,
            "fd": r.frame.fd, "period_us": r.frame.period_us,
            "bits_nominal": r.frame.bits.nominal, "bits_worst": r.frame.bits.worst,
            "time_us_nominal": _us(r.time_nominal), "time_us_worst": _us(r.time_worst),
            "load_nominal": float(r.load_nominal), "load_worst": float(r.load_worst),
            "response_us_worst": _us(r.response_worst)} for r in load.rows],
    }


TABLE_COLUMNS = ("id", "message", "bytes", "period us", "bits", "bits worst", "time us worst",
                 "load %", "load % worst", "response us worst")


def table_rows(entry: dict[str, Any]) -> list[tuple[str, ...]]:
    """The rows of the load table from a manifest entry (:func:`manifest_entry`), the total
    last; every value read defensively (a manifest from a run folder is input)."""
    def num(v: Any, fmt: str) -> str:
        return format(v, fmt) if isinstance(v, (int, float)) and not isinstance(v, bool) \
            else "-"

    rows: list[tuple[str, ...]] = []
    msgs = entry.get("messages")
    for m in msgs if isinstance(msgs, list) else []:
        if not isinstance(m, dict):
            continue
        fid = m.get("id")
        rows.append((f"0x{fid:03X}" if isinstance(fid, int) else "-", str(m.get("name", "-")),
                     num(m.get("bytes"), "d") + (" FD" if m.get("fd") is True else ""),
                     num(m.get("period_us"), "d"), num(m.get("bits_nominal"), "d"),
                     num(m.get("bits_worst"), "d"), num(m.get("time_us_worst"), ".2f"),
                     num(_pct(m.get("load_nominal")), ".2f"),
                     num(_pct(m.get("load_worst")), ".2f"),
                     num(m.get("response_us_worst"), ".2f")))
    rows.append(("", "total", "", "", "", "", "", num(_pct(entry.get("load_nominal")), ".2f"),
                 num(_pct(entry.get("load_worst")), ".2f"), ""))
    return rows


def _pct(v: Any) -> Any:
    return 100.0 * v if isinstance(v, (int, float)) and not isinstance(v, bool) else None


def title(entry: dict[str, Any]) -> str:
    """The table's title line: bit rates and budget."""
    rate = entry.get("bitrate")
    text = f"Bus load at {rate} bit/s" if isinstance(rate, int) else "Bus load"
    drate = entry.get("data_bitrate")
    if entry.get("fd") is True and isinstance(drate, int):
        text += f", CAN FD data phase {drate} bit/s"
    budget = entry.get("max_bus_load")
    if isinstance(budget, (int, float)) and not isinstance(budget, bool):
        text += f" (budget {100 * budget:g} % worst case)"
    return text

"""Faults the simulated plant injects on purpose, and the names of the reasons it rejects frames.

An :class:`Injection` is one fault of kind ``kind`` at control period ``period`` (the plant's
step count, 0 = its first sensor pair). The kinds (:data:`PLANT_FAULT_KINDS`):

* ``bad-crc``: the EHSS_Sensor frame of the period carries a wrong CRC (byte 0 inverted);
* ``repeated-counter``: the sensor pair of the period carries the alive counter of the previous
  pair;
* ``counter-jump``: from the period on, the pair's counter runs 5 ahead of where it would be
  (the receiver sees the counter step by 6: 5 pairs lost), and goes on from there;
* ``short-frame``: the EHSS_Sensor frame of the period is one length short: 7 bytes (its last
  byte cut), on CAN FD the next shorter FD length (12 bytes for 16);
* ``out-of-range``: the EHSS_Sensor frame of the period carries a P_S raw value one above its
  declared range (CRC and counter valid);
* ``stale-frame``: at the period the plant re-sends the previous period's pair as it was (old
  counter, old values) instead of the new one;
* ``sensor-stall``: from the period on the plant sends no sensor pair at all;
* ``supply-loss``: from the period on the plant's supply pressure is the tank pressure (the
  valve's P port sees P_R, and the P_S it measures drops with it);
* ``p1-high``: from the period on the P_1 the plant reports is the sensor's full scale (a
  sensor failed high; the frames stay valid).

On a CAN FD set the frames are its one EHSS_Sensor frame a period with its E2E profile 5
(CRC-16, 8-bit counter): the same kinds, corrupting that frame.

The frame-level kinds (:data:`ONCE`) hit one period; the others (:data:`FROM_ON`) last. The
Python plant (:class:`ehss.hil.rig.plant_on_bus.PlantNode`) and the native plant
(``hil/native/plant_faults.c``, option ``--inject``) apply them the same way, frame bytes and all.
A lockstep plant checks each pair it sends as the controller will (:class:`PairCheck`) and does not
wait for the command of one the controller refuses; :func:`unanswered` works those periods out
ahead, for
the host.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Mapping, Sequence
from typing import Any

from ehss.config import Config
from ehss.codegen.bus_load import FD_LENGTHS
from ehss.codegen.e2e import (E2E_BAD_COUNTER, E2E_BAD_CRC, E2E_BAD_LENGTH, E2E_BAD_RANGE,
                              E2E_OK)
from ehss.config.errors import EhssError
from ehss.codegen.protocol import Codec, E2EReceiver

PLANT_FAULT_KINDS = ("bad-crc", "repeated-counter", "counter-jump", "short-frame",
                     "out-of-range", "stale-frame", "sensor-stall", "supply-loss", "p1-high")
ONCE = ("bad-crc", "repeated-counter", "short-frame", "out-of-range", "stale-frame")
FROM_ON = ("counter-jump", "sensor-stall", "supply-loss", "p1-high")
NEED_PREVIOUS = ("repeated-counter", "stale-frame")   # there is no pair before period 0
COUNTER_JUMP = 5

# Why a frame the plant decoded was refused: the keys of its ``rejected_by_reason`` counter.
# Every E2E result not named here is the sequence check's (a repeated counter, a jump).
REJECT_REASONS = ("length", "crc", "counter", "sequence", "range", "unknown_id")
REASON_OF_E2E = {E2E_BAD_LENGTH: "length", E2E_BAD_CRC: "crc", E2E_BAD_COUNTER: "counter",
                 E2E_BAD_RANGE: "range"}
# Lockstep: a setpoint this many periods early at most is kept for its period; one with the
# counter of the present period or of one behind it is stale (rejected as "sequence").
SETPOINT_AHEAD = 7


def reason(code: int) -> str:
    """The ``rejected_by_reason`` key of a rejecting E2E result."""
    return REASON_OF_E2E.get(code, "sequence")


@dataclasses.dataclass(frozen=True)
class Injection:
    """One injected fault: ``kind`` at control period ``period``. The plant applies the kinds
    of :data:`PLANT_FAULT_KINDS` (:func:`from_spec` accepts no other); the host's own kinds
    (:mod:`ehss.hil.rig.inject`) use the same record."""

    kind: str
    period: int

    def __post_init__(self) -> None:
        if isinstance(self.period, bool) or not isinstance(self.period, int):
            raise EhssError(f"plant fault {self.kind}: period {self.period!r}; allowed: a "
                            "whole number of control periods")
        low = 1 if self.kind in NEED_PREVIOUS else 0
        if not low <= self.period <= 1_000_000_000:
            raise EhssError(f"plant fault {self.kind}@{self.period}: allowed: period "
                            f"{low}..1000000000"
                            + (" (there is no pair before period 0)" if low else ""))


def from_spec(items: Iterable[Mapping[str, Any]]) -> tuple[Injection, ...]:
    """The ``inject`` list of a run spec (``[{"kind": ..., "period": ...}, ...]``)."""
    out = []
    for it in items:
        if not isinstance(it, Mapping) or set(it) != {"kind", "period"}:
            raise EhssError(f"plant fault: got {it!r}; allowed: {{'kind': KIND, 'period': N}}")
        if it["kind"] not in PLANT_FAULT_KINDS:
            raise EhssError(f"plant fault: got {it['kind']!r}; allowed: "
                            f"{', '.join(PLANT_FAULT_KINDS)}")
        out.append(Injection(str(it["kind"]), it["period"]))
    return tuple(out)


def to_spec(injections: Sequence[Injection]) -> list[dict[str, Any]]:
    return [dataclasses.asdict(i) for i in injections]


def cli_arg(injections: Sequence[Injection]) -> str:
    """The native plant's ``--inject`` value: ``kind@period,...``."""
    return ",".join(f"{i.kind}@{i.period}" for i in injections)


def check_for(cfg: Config, injections: Sequence[Injection]) -> None:
    """Refuse an injection this config cannot carry (one line)."""
    if any(i.kind == "out-of-range" for i in injections):
        s = next(s for s in Codec(cfg).specs["sensor"].signals if s.name == "P_S")
        if s.raw_max >= (1 << s.length) - 1:
            raise EhssError(f"plant fault out-of-range: P_S's declared range 0..{s.raw_max} "
                            f"fills its {s.length} bits, so no raw value lies outside it; "
                            "allowed: a config whose sensors.pressure.max_counts is below "
                            f"{(1 << s.length) - 1}")


def at(injections: Sequence[Injection], period: int) -> set[str]:
    """The one-period kinds that hit ``period``."""
    return {i.kind for i in injections if i.kind in ONCE and i.period == period}


def since(injections: Sequence[Injection], kind: str) -> int | None:
    """The first period of a lasting kind, None if it is not injected."""
    ps = [i.period for i in injections if i.kind == kind]
    return min(ps) if ps else None


def out_of_range_sensor(codec: Codec, frame: bytes) -> bytes:
    """``frame`` (a protected EHSS_Sensor) with P_S one above its declared maximum, CRC and
    counter made valid again."""
    spec = codec.specs["sensor"]
    s = next(s for s in spec.signals if s.name == "P_S")
    word = int.from_bytes(frame, "little")
    mask = ((1 << s.length) - 1) << s.start
    word = (word & ~mask) | ((s.raw_max + 1) << s.start)
    data = bytearray(word.to_bytes(len(frame), "little"))
    return bytes(codec.profile.protect(data, spec.data_id, codec.profile.alive(data)))


def short_length(codec: Codec, n: int) -> int:
    """The length of a ``short-frame`` of ``n`` bytes: one byte less, on CAN FD the next
    shorter length an FD frame can have."""
    return max(x for x in FD_LENGTHS if x < n) if codec.fd else n - 1


def mangle_sensor(codec: Codec, kinds: set[str], sensor: bytes) -> bytes:
    """A fresh EHSS_Sensor frame with the frame faults of ``kinds`` (out-of-range, then bad-crc,
    then short-frame)."""
    if "out-of-range" in kinds:
        sensor = out_of_range_sensor(codec, sensor)
    if "bad-crc" in kinds:
        sensor = bytes([sensor[0] ^ 0xFF]) + sensor[1:]
    if "short-frame" in kinds:
        sensor = sensor[:short_length(codec, len(sensor))]
    return sensor


class PairCheck:
    """The controller's check of the plant's sensor pairs: the receivers it has (length, CRC,
    counter, ranges, sequence, as the config sets them), and the same counter on both frames.
    A lockstep plant runs its own pairs through one, so it never waits for the command of a
    pair the controller refuses."""

    def __init__(self, codec: Codec) -> None:
        self.codec = codec
        self.rx: dict[str, E2EReceiver] = {k: codec.receiver(k) for k in ("sensor", "position")
                                           if k in codec.specs}

    def answers(self, sensor: bytes, position: bytes | None = None) -> bool:
        """Whether the controller answers the pair (CAN FD: the one sensor frame, no
        ``position``)."""
        if position is None:
            return self.codec.receive("sensor", self.rx["sensor"], sensor)[0] == E2E_OK
        ok = [self.codec.receive(k, self.rx[k], d)[0] == E2E_OK
              for k, d in (("sensor", sensor), ("position", position))]
        return all(ok) and sensor[1] & 0x0F == position[1] & 0x0F


def unanswered(cfg: Config, injections: Sequence[Injection], periods: int) -> list[int]:
    """The lockstep periods (of 0..periods-1) whose command will not come: the plant sends no
    pair, or one the controller refuses (the plant's own :class:`PairCheck` verdicts, worked
    out ahead for a host that must not wait for those commands). On CAN FD the "pair" is the
    one sensor frame."""
    codec = Codec(cfg)
    check = PairCheck(codec)
    counters = codec.profile.alive_max + 1
    stall = since(injections, "sensor-stall")
    alive = last_alive = 0
    last: tuple[bytes, ...] | None = None
    out = []
    for k in range(periods):
        alive = (alive + COUNTER_JUMP * sum(1 for i in injections if i.kind == "counter-jump"
                                            and i.period == k)) % counters
        if stall is not None and k >= stall:
            out.append(k)
            continue
        kinds = at(injections, k)
        if "stale-frame" in kinds and last is not None:
            pair = last
        else:
            a = last_alive if "repeated-counter" in kinds else alive
            sensor = mangle_sensor(codec, kinds, codec.encode_raw("sensor", {}, alive=a))
            pair = (sensor,) if codec.fd else (sensor, codec.encode_raw("position", {}, alive=a))
            last_alive = a
        last = pair
        if not check.answers(*pair):
            out.append(k)
        alive = codec.profile.next_alive(alive)
    return out

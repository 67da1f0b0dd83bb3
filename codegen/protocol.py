"""The runtime protocol of the Python nodes: E2E receive state and the frame codec.

The Python twin of the generated ``ehss_can.c``: :class:`E2EReceiver` checks length, CRC and
alive counter of each frame of one message as the C ``ehss_unpack_*`` functions do;
:class:`Codec` encodes and decodes the ehss frames (the layout of :mod:`ehss.codegen.dbc`,
cantools for decoding, our E2E on top). The plant node, the host and the Python controller
node all use it; nothing here writes files.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable, Mapping

from ehss.config import Config
from ehss.config.errors import EhssError
from .dbc import FAULT_CODES, load_dbc, message_specs, period_us, render_dbc
from .e2e import (E2E_BAD_COUNTER, E2E_BAD_CRC, E2E_BAD_LENGTH, E2E_BAD_RANGE, E2E_NAMES,
                  E2E_OK, FRAME_LEN, P01, PROFILES, Profile, sequence)

# Controller-task fault codes beyond the loop's (EHSS_FAULT_* 0..3 of ehss_ctrl.h).
_FAULT = {name: code for code, name in FAULT_CODES}
FAULT_SENSOR_TIMEOUT = _FAULT["SENSOR_TIMEOUT"]
FAULT_SETPOINT_TIMEOUT = _FAULT["SETPOINT_TIMEOUT"]
FAULT_SUPPLY_LOSS = _FAULT["SUPPLY_LOSS"]


@dataclass
class E2EReceiver:
    """Receive-side state of one message: the last accepted counter, and why frames failed.

    ``max_delta`` is the largest counter step accepted (``can.max_delta_counter``; the default,
    14, accepts any step of profile 1 but a repeat): :func:`ehss.codegen.e2e.sequence` has the
    rule; ``profile`` the E2E profile of the frames (1 on classic CAN, 5 on CAN FD).
    """

    data_id: int
    length: int = FRAME_LEN
    max_delta: int = P01.alive_max
    profile: Profile = P01
    last: int | None = None
    resync: int | None = None               # latest counter rejected as a jump
    accepted: int = 0
    rejected: int = 0
    lost: int = 0                           # counter gaps (frames missing between accepted ones)
    reasons: dict[str, int] = field(default_factory=dict)

    def check(self, data: bytes | bytearray,
              in_range: Callable[[bytes], bool] | None = None) -> int:
        """E2E_OK or the E2E_* reason; a rejection is counted.

        In the order of the C unpack: length, CRC, counter value, then (``in_range``, if given)
        the signals' declared ranges, and only then the counter sequence, with the state
        changes of the C ``ehss_e2e_sequence`` (a rejected jump is remembered, nothing else).
        """
        p = self.profile
        if len(data) != self.length:
            return self._reject(E2E_BAD_LENGTH)
        if p.crc(self.data_id, data) != p.stored_crc(data):
            return self._reject(E2E_BAD_CRC)
        alive = p.alive(data)
        if alive > p.alive_max:
            return self._reject(E2E_BAD_COUNTER)
        if in_range is not None and not in_range(bytes(data)):
            return self._reject(E2E_BAD_RANGE)
        code, self.last, self.resync, lost = sequence(self.last, self.resync, alive,
                                                      self.max_delta, p.alive_max)
        if code != E2E_OK:
            return self._reject(code)
        self.lost += lost
        self.accepted += 1
        return E2E_OK

    def _reject(self, code: int) -> int:
        self.rejected += 1
        name = E2E_NAMES[code]
        self.reasons[name] = self.reasons.get(name, 0) + 1
        return code


# --------------------------------------------------------------------------------------------
# Python codec: cantools for the signals, our E2E on top


class Codec:
    """Encode/decode the ehss frames with cantools plus E2E (plant, host and log tools)."""

    def __init__(self, cfg: Config, db: Any | None = None) -> None:
        self.cfg = cfg
        self.db = db if db is not None else load_dbc(render_dbc(cfg))
        self.specs = {m.key: m for m in message_specs(cfg)}
        self.profile = PROFILES[cfg.can.fd]
        self.fd = cfg.can.fd                            # CAN FD frames
        self.brs = cfg.can.fd and cfg.can.data_bitrate != 0   # with the bit-rate switch
        self.by_key = {k: self.db.get_message_by_frame_id(m.frame_id)
                       for k, m in self.specs.items()}
        self._alive = {k: 0 for k in self.specs}
        self._sig = {k: {s.name: s for s in m.signals} for k, m in self.specs.items()}

    def id(self, key: str) -> int:
        return self.specs[key].frame_id

    def data_id(self, key: str) -> int:
        return self.specs[key].data_id

    def period_s(self, key: str) -> float:
        """The period of ``key``'s frames as the DBC says it (EHSS_CycleTimeUs), in s."""
        us = period_us(self.by_key[key])
        if us is None:
            raise EhssError(f"{self.by_key[key].name}: the DBC gives it no period")
        return us / 1e6

    def length(self, key: str) -> int:
        return self.specs[key].length

    def receiver(self, key: str) -> E2EReceiver:
        return E2EReceiver(self.specs[key].data_id, self.specs[key].length,
                           max_delta=self.cfg.can.max_delta_counter, profile=self.profile)

    def encode_raw(self, key: str, raw: Mapping[str, int], alive: int | None = None) -> bytes:
        """Raw signal values (saturated to their declared range) -> protected frame bytes.

        ``alive`` None takes the next counter of this codec's own sequence.
        """
        sig = self._sig[key]
        word = 0
        for name, v in raw.items():
            s = sig[name]
            v = min(max(int(v), s.raw_min), s.raw_max)
            word |= (v & ((1 << s.length) - 1)) << s.start
        data = bytearray(word.to_bytes(self.specs[key].length, "little"))
        if alive is None:
            alive = self._alive[key]
            self._alive[key] = self.profile.next_alive(alive)
        return bytes(self.profile.protect(data, self.specs[key].data_id, alive))

    def encode_cantools(self, key: str, raw: Mapping[str, int], alive: int) -> bytes:
        """The same frame as :meth:`encode_raw`, packed by cantools (the tests' reference;
        encode_raw packs the DBC layout itself because it is ~10x faster at 1 kHz)."""
        sig = self._sig[key]
        vals = {n: 0 for n in sig}
        vals.update({n: min(max(int(v), sig[n].raw_min), sig[n].raw_max)
                     for n, v in raw.items()})
        data = bytearray(self.by_key[key].encode(vals, scaling=False, strict=False))
        return bytes(self.profile.protect(data, self.specs[key].data_id, alive))

    def decode(self, frame_id: int, data: bytes, scaling: bool = True) -> dict[str, Any]:
        return dict(self.db.decode_message(frame_id, bytes(data), scaling=scaling,
                                           decode_choices=False))

    def receive(self, key: str, rx: E2EReceiver, data: bytes | bytearray
                ) -> tuple[int, dict[str, Any] | None]:
        """Check one frame of ``key`` as the C unpack does (E2E, ranges, sequence) with ``rx``'s
        state: (E2E_OK, raw signal values), or (the reason, None), counted in ``rx``."""
        raw: dict[str, Any] = {}

        def in_range(d: bytes) -> bool:
            raw.update(self.decode(self.specs[key].frame_id, d, scaling=False))
            return self.check_range(key, raw)

        code = rx.check(data, in_range)
        return code, (raw if code == E2E_OK else None)

    def check_range(self, key: str, raw: Mapping[str, Any]) -> bool:
        sig = self._sig[key]
        return all(sig[n].raw_min <= int(v) <= sig[n].raw_max for n, v in raw.items()
                   if n in sig)

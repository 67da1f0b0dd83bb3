"""The E2E protection of every ehss frame, as the generated C and the Python nodes share it.

Classic CAN, AUTOSAR E2E profile 1 style (identical to profile 11 in data-ID mode "both"):
byte 0 is a CRC-8 SAE J1850 (polynomial 0x1D) taken with start value 0x00 and no final XOR over
the data ID's low byte, its high byte and payload bytes 1..7; the low nibble of byte 1 is a
4-bit alive counter 0..14. The CRC core is :func:`crc8_sae_j1850`, the AUTOSAR CRC library
function (start 0xFF, final XOR 0xFF), pinned to its published check values in the tests.

CAN FD, AUTOSAR E2E profile 5 (meant for frames of up to 4096 bytes, so for every FD length):
bytes 0 and 1 are a CRC-16 (``Crc_CalculateCRC16``: CCITT polynomial 0x1021, start 0xFFFF, no
final XOR; low byte first) over bytes 2 to the end of the frame and then the data ID's low and
high byte (the data ID is not sent); byte 2 is an 8-bit counter 0..255, every value valid.

:data:`PROFILES` describes both for the layout and the C; pure functions and constants:
:mod:`ehss.codegen.dbc` prints the CRC tables and the check codes into ``ehss_can.[ch]``;
:mod:`ehss.codegen.protocol` checks frames at run time with the same.
"""

from __future__ import annotations

from dataclasses import dataclass

FRAME_LEN = 8
ALIVE_MAX = 14          # profile 1: 15 is not a valid counter value
ALIVE_BIT = 8           # low nibble of byte 1


# E2E check results (same numbers as the C EHSS_E2E_* codes).
E2E_OK = 0
E2E_BAD_LENGTH = 1
E2E_BAD_CRC = 2
E2E_BAD_COUNTER = 3     # 15, not a valid alive counter
E2E_REPEATED = 4        # same counter as the previous accepted frame
E2E_BAD_RANGE = 5       # a raw value outside the signal's declared range
E2E_WRONG_SEQUENCE = 6  # counter more than can.max_delta_counter ahead (or behind) the last
# (C name, value) in the order ehss_can.h defines them
E2E_CODES = (("EHSS_E2E_OK", E2E_OK), ("EHSS_E2E_BAD_LENGTH", E2E_BAD_LENGTH),
             ("EHSS_E2E_BAD_CRC", E2E_BAD_CRC), ("EHSS_E2E_BAD_COUNTER", E2E_BAD_COUNTER),
             ("EHSS_E2E_REPEATED", E2E_REPEATED), ("EHSS_E2E_BAD_RANGE", E2E_BAD_RANGE),
             ("EHSS_E2E_WRONG_SEQUENCE", E2E_WRONG_SEQUENCE))
E2E_NAMES = {E2E_OK: "ok", E2E_BAD_LENGTH: "wrong length", E2E_BAD_CRC: "bad CRC",
             E2E_BAD_COUNTER: "invalid alive counter", E2E_REPEATED: "repeated alive counter",
             E2E_BAD_RANGE: "value out of range", E2E_WRONG_SEQUENCE: "alive counter jump"}


def _crc8_table() -> tuple[int, ...]:
    table = []
    for i in range(256):
        r = i
        for _ in range(8):
            r = ((r << 1) ^ 0x1D) & 0xFF if r & 0x80 else (r << 1) & 0xFF
        table.append(r)
    return tuple(table)


CRC8_TABLE = _crc8_table()


def crc8_sae_j1850(data: bytes | bytearray | memoryview, start: int = 0xFF,
                   first_call: bool = True) -> int:
    """AUTOSAR ``Crc_CalculateCRC8``: poly 0x1D, start 0xFF, final XOR 0xFF (check 0x4B).

    For a continued call pass the previous result as ``start`` with ``first_call=False``.
    """
    r = 0xFF if first_call else (start ^ 0xFF)
    for b in data:
        r = CRC8_TABLE[r ^ b]
    return r ^ 0xFF


def _crc16_table() -> tuple[int, ...]:
    table = []
    for i in range(256):
        r = i << 8
        for _ in range(8):
            r = ((r << 1) ^ 0x1021) & 0xFFFF if r & 0x8000 else (r << 1) & 0xFFFF
        table.append(r)
    return tuple(table)


CRC16_TABLE = _crc16_table()


def crc16_ccitt(data: bytes | bytearray | memoryview, start: int = 0xFFFF,
                first_call: bool = True) -> int:
    """AUTOSAR ``Crc_CalculateCRC16``: poly 0x1021, start 0xFFFF, no final XOR (check 0x29B1).

    For a continued call pass the previous result as ``start`` with ``first_call=False``.
    """
    r = 0xFFFF if first_call else start
    for b in data:
        r = ((r << 8) & 0xFFFF) ^ CRC16_TABLE[(r >> 8) ^ b]
    return r


@dataclass(frozen=True)
class Profile:
    """Where an E2E profile keeps its CRC and counter, and the counter's range."""

    name: str               # the DBC's EHSS_E2EProfile
    title: str              # for people (manifest.json, the C's comments)
    crc_bits: int           # the CRC: from bit 0
    alive_bit: int          # the counter's first bit
    alive_bits: int
    alive_max: int          # its largest valid value; it wraps to 0 after it

    @property
    def header_bits(self) -> int:
        """Bits before the first signal may start (CRC and counter, with P01's spare nibble
        before byte 2 left to 4-bit signals)."""
        return self.alive_bit + self.alive_bits

    def crc(self, data_id: int, frame: bytes | bytearray | memoryview) -> int:
        return e2e_crc(data_id, frame) if self.crc_bits == 8 else e2e_p05_crc(data_id, frame)

    def stored_crc(self, frame: bytes | bytearray | memoryview) -> int:
        return frame[0] if self.crc_bits == 8 else frame[0] | (frame[1] << 8)

    def alive(self, frame: bytes | bytearray | memoryview) -> int:
        return (frame[self.alive_bit // 8] >> (self.alive_bit % 8)) & ((1 << self.alive_bits) - 1)

    def protect(self, frame: bytearray, data_id: int, alive: int) -> bytearray:
        """Write the counter (0..alive_max) and then the CRC into ``frame``."""
        if not 0 <= alive <= self.alive_max:
            raise ValueError(f"alive counter {alive} outside 0..{self.alive_max}")
        if self.crc_bits == 8:
            return e2e_protect(frame, data_id, alive)
        frame[self.alive_bit // 8] = alive
        crc = e2e_p05_crc(data_id, frame)
        frame[0], frame[1] = crc & 0xFF, crc >> 8
        return frame

    def next_alive(self, alive: int) -> int:
        return 0 if alive >= self.alive_max else alive + 1


def e2e_p05_crc(data_id: int, frame: bytes | bytearray | memoryview) -> int:
    """The profile 5 CRC of a frame: over bytes 2.. , then the data ID low and high byte."""
    return crc16_ccitt(bytes((data_id & 0xFF, (data_id >> 8) & 0xFF)),
                       crc16_ccitt(bytes(frame[2:])), first_call=False)


def e2e_crc(data_id: int, frame: bytes | bytearray | memoryview) -> int:
    """The E2E CRC of a frame: start 0x00, no final XOR, over id lo, id hi, bytes 1.. ."""
    r = 0
    for b in (data_id & 0xFF, (data_id >> 8) & 0xFF, *bytes(frame[1:])):
        r = CRC8_TABLE[r ^ b]
    return r


def e2e_protect(frame: bytearray, data_id: int, alive: int) -> bytearray:
    """Write the alive counter (0..14) into byte 1's low nibble and the CRC into byte 0."""
    if not 0 <= alive <= ALIVE_MAX:
        raise ValueError(f"alive counter {alive} outside 0..{ALIVE_MAX}")
    frame[1] = (frame[1] & 0xF0) | alive
    frame[0] = e2e_crc(data_id, frame)
    return frame


def next_alive(alive: int) -> int:
    return 0 if alive >= ALIVE_MAX else alive + 1


P01 = Profile("P01_BOTH", "AUTOSAR E2E profile 1 (= 11), data ID mode both", 8, ALIVE_BIT, 4,
              ALIVE_MAX)
P05 = Profile("P05", "AUTOSAR E2E profile 5", 16, 16, 8, 255)
PROFILES = {False: P01, True: P05}      # by CAN FD


def _step(ref: int, alive: int, alive_max: int) -> int:
    return (alive - ref) % (alive_max + 1)


def sequence(last: int | None, resync: int | None, alive: int, max_delta: int,
             alive_max: int = ALIVE_MAX) -> tuple[int, int | None, int | None, int]:
    """The alive-counter sequence check (AUTOSAR E2E profile 1's MaxDeltaCounter) exactly as
    the generated ``ehss_e2e_sequence`` does it: (result, new last, new resync, frames lost).

    ``last`` is the last accepted counter (None: none yet, any valid counter is accepted);
    ``resync`` the counter of the latest frame rejected as a jump (None: none since the last
    acceptance). The step ``(alive - last) mod 15`` decides: 0 is E2E_REPEATED; 1..max_delta is
    E2E_OK with step - 1 frames lost. A larger step (a far jump, or an older frame: one behind
    is 14 ahead) is E2E_WRONG_SEQUENCE unless the frame follows the remembered jump by
    1..max_delta: then the sender really jumped (a loss burst, a restart) and the frame is
    accepted as the new sequence (lost: its step from the jump - 1). A rejected jump is
    remembered (``resync``); every other result leaves the state as it was. So a single stale
    frame costs the real sequence nothing, and a sender that jumps is followed again from its
    second frame after the jump. ``alive_max`` is the profile's largest counter (14 for
    profile 1, 255 for profile 5); the steps are taken modulo ``alive_max + 1``.
    """
    if not 0 <= alive <= alive_max:
        return E2E_BAD_COUNTER, last, resync, 0
    if last is None:
        return E2E_OK, alive, None, 0
    step = _step(last, alive, alive_max)
    if step == 0:
        return E2E_REPEATED, last, resync, 0
    if step > max_delta and resync is not None and \
            1 <= _step(resync, alive, alive_max) <= max_delta:
        step = _step(resync, alive, alive_max)
    elif step > max_delta:
        return E2E_WRONG_SEQUENCE, last, alive, 0
    return E2E_OK, alive, None, step - 1

"""Run in a child process with the sanitizer runtime preloaded (see test_sanitize.py): the
CANopen device (firmware/core co_*.c, ehss_cia408.c, the generated object dictionary) built
with UBSan+ASan, driven as tests/co_drive.py does (an SDO read of every entry, a segmented
write, aborts, boot and SYNC periods into ACTIVE, then a set-point out of range: the fault, its
EMCY and the reset, whose EMCY is held for the inhibit time 0x1015 and then sent), and compared
frame for frame with the same C built without them.

``python -m tests.san_canopen CONFIG CC``
"""

from __future__ import annotations

import struct
import sys
from typing import Any

from ehss import config
from ehss.codegen.build import Flavor
from ehss.codegen.cache import generated_dir
from ehss.firmware.canopen_cycles import period_frames

from .co_drive import HostNode, drive, sdo_session

PERIODS = 30


def session(dev: Any, cfg: config.Config) -> list[Any]:
    gen = generated_dir(cfg)
    out: list[Any] = [dev.sent()]
    out += sdo_session(dev, cfg, gen)
    out += drive(dev, cfg, gen, PERIODS)
    node_id = cfg.can.node_id
    far = cfg.sensors.position.max_counts * 4                 # set-point out of range
    for k, (cw, ref) in enumerate(((0x0007, far), (0x0008, 0), (0x0000, 0)), PERIODS):
        now = k * cfg.controller.sample_period_us            # fault, then reset (R)
        _hb, frames = period_frames(cfg, gen, k)
        frames[0] = (0x200 + node_id, struct.pack("<Hi", cw, ref))
        for cob, data in frames:
            dev.receive(cob, data, now)
        dev.process(now)
        out += dev.sent()
    dev.process(now + 1000 * cfg.can.emcy_inhibit_ms)       # the held EMCY goes out
    out += dev.sent()
    return out


def main(cfg_path: str, cc: str) -> int:
    cfg = config.load(cfg_path)
    gen = generated_dir(cfg)
    san = session(HostNode(gen, Flavor(cc=cc, sanitize=True)), cfg)
    plain = session(HostNode(gen, Flavor(cc=cc)), cfg)
    node_id = cfg.can.node_id
    emcy = [f for f in san if isinstance(f, tuple) and len(f) == 2 and f[0] == 0x80 + node_id]
    bad = sum(a != b for a, b in zip(san, plain)) + abs(len(san) - len(plain))
    print(f"sanitizer build of the CANopen device ({cc}): {len(san)} answers and frames, "
          f"{len(emcy)} EMCY, {bad} mismatches")
    return 1 if bad or len(emcy) < 2 else 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1], sys.argv[2]))

"""A canned CAN script for the control task: the frames that arrive in each control period.

The same script drives the task in every build that runs it: the host's cffi node, the ARM test
image in Unicorn, the flash image on the emulated STM32F4 and the QEMU image, which has it
compiled in as ``ehss_script.h`` (:func:`script_header`, from ``templates/ehss_script.h.j2``).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from ehss import __version__
from ehss.config import Config, config_sha256
from ehss.codegen.dbc import oil_temp_raw
from ehss.codegen.e2e import next_alive
from ehss.codegen.protocol import Codec
from ehss.codegen.templating import banner_lines, environment

ScriptFrame = tuple[int, int, bytes]  # (period, CAN id, payload)


def task_script(cfg: Config, periods: int = 300, seed: int = 17) -> list[ScriptFrame]:
    """Frames received per control period by the control task: a setpoint and a sensor pair
    each period along a position trajectory, with the events the task must handle: a corrupted
    setpoint (CRC), a lost pair (alive gap), a frame of another node, a short frame, a sensor
    timeout that latches a fault, a disable/enable that clears it, a P_1 at the sensor's full
    scale for controller.p1_implausible_periods pairs (the loop's fault where the force
    balance's bound lies below full scale), a disable/enable that clears it, and the
    compensator switched off and on again."""
    codec = Codec(cfg)
    rng = np.random.default_rng(seed)
    lsb = cfg.sensors.pressure.lsb_pa
    pos_max = int(cfg.sensors.position.max_counts)
    ps_n = int(round(cfg.supply.P_S / lsb))
    pr_n = int(round(cfg.supply.P_R / lsb))
    timeout = int(cfg.can.timeout_periods)
    out: list[ScriptFrame] = []
    alive = 0
    gap0 = periods // 3
    gap1 = gap0 + timeout + 5  # no sensor pair in [gap0, gap1): the sensor timeout latches
    high0 = 2 * periods // 3   # P_1 at full scale in [high0, high1): the loop's fault latches
    high1 = high0 + int(cfg.controller.p1_implausible_periods)
    for k in range(periods):
        ref = pos_max // 2 + int((pos_max // 40) * np.sin(2 * np.pi * k / 120.0))
        pos = ref - int(rng.integers(-4000, 4001))
        enable = 0 if k in (gap1 + 2, high1 + 3) else 1
        comp = 0 if periods // 2 <= k < periods // 2 + 20 else 1
        sp = codec.encode_raw("setpoint", {"PositionRef": ref, "Enable": enable,
                                           "CompensatorOn": comp})
        if k == 10:
            sp = bytes([sp[0] ^ 0x40]) + sp[1:]  # corrupted: CRC fails
        out.append((k, codec.id("setpoint"), sp))
        if k == 15:
            out.append((k, 0x7A5, bytes([1, 2, 3])))   # another node's frame
        if k == 20:
            out.append((k, codec.id("sensor"), b"\x00\x01"))  # wrong length
        if gap0 <= k < gap1:
            continue
        p_s = int(np.clip(rng.normal(ps_n, 0.01 * ps_n), 0, cfg.sensors.pressure.max_counts))
        p_1 = int(p_s * (0.3 + 0.4 * np.sin(2 * np.pi * k / 90.0) ** 2))
        if high0 <= k < high1:
            p_1 = int(cfg.sensors.pressure.max_counts)
        if k == 40:
            alive = next_alive(alive)  # a lost pair: the counter jumps
        sen = codec.encode_raw("sensor", {"P_1": p_1, "P_2": p_s // 3, "P_S": p_s}, alive=alive)
        po = codec.encode_raw("position", {"Position": pos, "P_R": pr_n + 20,
                                           "OilTemp": oil_temp_raw(cfg.oil.temperature_c)},
                              alive=alive)
        alive = next_alive(alive)
        out.append((k, codec.id("sensor"), sen))
        out.append((k, codec.id("position"), po))
    return out


def script_header(cfg: Config, script: Sequence[ScriptFrame], periods: int) -> str:
    """ehss_script.h for main_qemu.c: the canned frames as a C table (each row's initializer
    is formatted here; the template lays the file out)."""
    rows = []
    for k, fid, data in script:
        d = ", ".join(f"{b}u" for b in data.ljust(8, b"\0"))
        rows.append(f"{{{k}u, 0x{fid:03X}u, {len(data)}u, {{{d}}}}}")
    return environment().get_template("ehss_script.h.j2").render(
        banner=banner_lines(__version__, config_sha256(cfg)), periods=periods,
        n_frames=len(script), frames=rows)

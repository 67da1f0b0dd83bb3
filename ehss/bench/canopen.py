"""CANopen benchmark (not a test): the device of ``can.profile = "cia408"`` as a master sees it,
and on the Cortex-M cores.

:func:`bench` runs the device hosted in Python (:class:`ehss.hil.rig.canopen_node.
CanopenPythonNode`, the C of firmware/core in a cffi module on a thread) on python-can's
``virtual`` bus, with the ``canopen`` package's RemoteNode (built from the generated EDS) as
the master, and times, per request, from the master's call to its return: an expedited SDO
upload (0x1000) and download (0x1017), a segmented upload (0x1008, the device name) and download
(0x2130, a 20-byte tag); then one SYNC period as a PLC would run it: RPDO1 (control word D H M,
set-point), RPDO2, RPDO3 (the sensors) and the SYNC sent, until TPDO1 (status word, valve
command) arrives. Then, for every Cortex-M target, the flash image's flash (text + data) and
RAM (data + bss), and one SYNC period priced in Unicorn (:mod:`ehss.firmware.canopen_cycles`).
A config with the ehss profile is benchmarked as the same bench with ``can.profile =
"cia408"``. Wall times are this machine's (shared, loaded), printed, never asserted.

Run alone: ``python -m ehss.bench.canopen [--config CONFIG] [-n N]``.
"""

from __future__ import annotations

import argparse
import dataclasses
import itertools
import struct
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np
from rich.console import RenderableType

from ehss.codegen.cache import generated_dir
from ehss.config import Config, load
from ehss.config.errors import EhssError
from ehss.config.resources import example_config
from ehss.config.tables import table
from ehss.firmware.canopen_cycles import period_frames, sync_period_cost
from ehss.firmware.image import build
from ehss.firmware.targets import TARGETS
from ehss.firmware.toolchain import check_toolchain
from ehss.hil.rig.can_bus import parse_bus
from ehss.hil.rig.canopen_node import CanopenPythonNode

from .result import Result

_channels = itertools.count()


def as_cia408(cfg: Config) -> Config:
    """``cfg`` with the CANopen profile (itself if it has it)."""
    if cfg.can.profile == "cia408":
        return cfg
    return cfg.replace(can=dataclasses.replace(cfg.can, profile="cia408"))


def _ms(samples: list[float]) -> dict[str, float]:
    a = np.asarray(samples) * 1e3
    return {"n": len(a), "p50": float(np.percentile(a, 50)), "p99": float(np.percentile(a, 99)),
            "mean": float(a.mean()), "max": float(a.max())}


def _timed(fn: Callable[[], Any], n: int) -> dict[str, float]:
    fn()                                    # warm
    out = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return _ms(out)


def bus_round_trips(cfg: Config, n: int) -> dict[str, dict[str, float]]:
    """SDO round trips and SYNC periods against the Python-hosted node, in ms."""
    import can
    import canopen

    gen = generated_dir(cfg)
    ch = f"ehss-bench-canopen-{next(_channels)}"
    node_id = cfg.can.node_id
    dev = CanopenPythonNode(cfg, gen, parse_bus(f"virtual:{ch}"))
    net = canopen.Network()
    raw = can.Bus(interface="virtual", channel=ch, receive_own_messages=False)
    try:
        net.connect(interface="virtual", channel=ch, receive_own_messages=False)
        dev.start()
        node = net.add_node(node_id, str(gen / "ehss.eds"))
        node.sdo.RESPONSE_TIMEOUT = 2.0
        hb = node.sdo.upload(0x1017, 0)
        tag = b"axis 1 bench cylinde"
        out = {
            "sdo expedited upload (0x1000)": _timed(lambda: node.sdo.upload(0x1000, 0), n),
            "sdo expedited download (0x1017)": _timed(
                lambda: node.sdo.download(0x1017, 0, hb), n),
            "sdo segmented upload (0x1008)": _timed(lambda: node.sdo.upload(0x1008, 0), n),
            f"sdo segmented download (0x2130, {len(tag)} B)": _timed(
                lambda: node.sdo.download(0x2130, 0, tag), n),
        }
        # SYNC monitoring off (0x1006 = 0): the periods below are not paced at the control
        # period (each follows the previous answer, plus whatever this machine's scheduler
        # adds), so the watchdog would fault on the host's delays instead of being measured
        node.sdo.download(0x1006, 0, struct.pack("<I", 0))
        raw.send(can.Message(arbitration_id=0, data=bytes((0x01, node_id)),
                             is_extended_id=False))
        tpdo1 = 0x180 + node_id
        periods = []
        for k in range(n + 3):
            hb_frames, frames = period_frames(cfg, gen, k)
            while raw.recv(0.0) is not None:
                pass
            t0 = time.perf_counter()
            for cob, data in (*hb_frames, *frames):
                raw.send(can.Message(arbitration_id=cob, data=data, is_extended_id=False))
            end = t0 + 2.0
            while time.perf_counter() < end:
                m = raw.recv(0.05)
                if m is not None and m.arbitration_id == tpdo1:
                    break
            else:
                raise EhssError(f"no TPDO1 (0x{tpdo1:03X}) within 2 s of SYNC {k}")
            if k >= 3:                  # D, D H, then D H M: ACTIVE from here
                status = struct.unpack_from("<H", bytes(m.data))[0]
                if status & 0xF != 0xF:
                    raise EhssError(f"the device is not ACTIVE (status 0x{status:04X})")
                periods.append(time.perf_counter() - t0)
        out["sync period (3 RPDOs + SYNC -> TPDO1)"] = _ms(periods)
        return out
    finally:
        dev.stop()
        net.disconnect()
        raw.shutdown()


def cortexm(cfg: Config, out_root: Path) -> list[dict[str, Any]]:
    """Flash, RAM and one SYNC period's cost of the device on every target."""
    check_toolchain()
    rows = []
    for name in TARGETS:
        res = build(cfg, name, out_root / name)
        t = res.sizes["total"]
        c = sync_period_cost(cfg, res.test.elf, res.gen_dir, res.target)
        rows.append({"target": name, "flash": t["text"] + t["data"], "ram": t["data"] + t["bss"],
                     "stack_reserved": res.settings.stack_bytes,
                     "controller_core_flash": res.sizes["controller_core"]["flash"],
                     **c})
    return rows


def tables(bus: dict[str, dict[str, float]], cm: list[dict[str, Any]]) -> list[RenderableType]:
    t1 = table(("request", "n", "p50 ms", "p99 ms", "mean ms", "max ms"),
               [(k, v["n"], f"{v['p50']:.3f}", f"{v['p99']:.3f}", f"{v['mean']:.3f}",
                 f"{v['max']:.3f}") for k, v in bus.items()],
               title="CANopen device hosted in Python, canopen master, python-can virtual bus "
                     "(wall time on this machine)")

    def rng(r: tuple[float, float]) -> str:
        return f"{r[0]:.0f}-{r[1]:.0f}"

    t2 = table(("target", "flash B", "RAM B", "SYNC period instr.", "SYNC period cycles",
                "co_node_process cycles"),
               [(r["target"], r["flash"], r["ram"], r["sync_period_instructions"][2],
                 rng(r["sync_period_cycles"]["max"]), rng(r["process_cycles"]["max"]))
                for r in cm],
               title="CANopen device on Cortex-M (flash image: text + data, data + bss; one "
                     "SYNC period = RPDO1..3 + SYNC through co_node_receive, the loop step and "
                     "the TPDOs; cycles estimated from the cores' instruction timings, "
                     "zero-wait-state memory; the most of any measured period)")
    return [t1, t2]


def bench(cfg: Config, n: int = 200) -> Result:
    co = as_cia408(cfg)
    bus = bus_round_trips(co, n)
    with tempfile.TemporaryDirectory(prefix="ehss-bench-canopen-") as d:
        cm = cortexm(co, Path(d))
    return Result({"bus": bus, "cortexm": cm}, tables(bus, cm))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m ehss.bench.canopen",
                                 description=__doc__.splitlines()[0] if __doc__ else None)
    ap.add_argument("--config", default=str(example_config()))
    ap.add_argument("-n", type=int, default=200, help="requests and periods per row")
    a = ap.parse_args(argv)
    try:
        print(bench(load(a.config), a.n).text(), end="")
    except EhssError as e:
        print(f"ehss: error: {e}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())

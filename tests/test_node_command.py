"""``ehss node`` with ``can.profile = "cia408"`` and the native node: the command runs the
native CANopen device (firmware/linux/main_canopen.c) on a bus another process reaches (a
udp_multicast group), a ``canopen`` master boots it and reads its identity by SDO, and SIGTERM
ends it with its counters (exit 0)."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import canopen

from ehss import config
from ehss.codegen.cache import generated_dir

from .conftest import CONFIGS

NODE = 16
GROUP = "239.74.163.24"


def test_ehss_node_native_cia408_until_sigterm(tmp_path: Path) -> None:
    toml = tmp_path / "co.toml"
    text = CONFIGS["bench"].read_text()
    toml.write_text(text + f'\n[can]\nprofile = "cia408"\nnode_id = {NODE}\n')
    cfg = config.load(toml)
    eds = generated_dir(cfg) / "ehss.eds"
    proc = subprocess.Popen([sys.executable, "-m", "ehss.cli.main", "node", "--config", str(toml),
                             "--node", "native", "--bus", f"udp_multicast:{GROUP}", "--json"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    net = canopen.Network()
    net.NOTIFIER_CYCLE = 0.05
    net.connect(interface="udp_multicast", channel=GROUP)
    try:
        node = net.add_node(NODE, str(eds))
        node.sdo.RESPONSE_TIMEOUT = 2.0
        end = time.monotonic() + 60.0
        while True:                                  # until the command has built and started
            try:
                vendor = node.sdo[0x1018][1].raw
                break
            except canopen.SdoCommunicationError:
                assert proc.poll() is None and time.monotonic() < end, proc.communicate()
        assert vendor == cfg.can.identity.vendor_id
        node.nmt.state = "OPERATIONAL"
        node.nmt.wait_for_heartbeat(2.0)
        assert node.nmt.state == "OPERATIONAL"
    finally:
        net.disconnect()
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=30)
    assert proc.returncode == 0, err
    doc = json.loads(out)
    assert (doc["profile"], doc["node"], doc["signal"], doc["died"]) == \
        ("cia408", "native", "SIGTERM", None)
    c = doc["counters"]
    assert c["nmt_state"] == 5 and c["rx_frames"] >= 2 and c["tx_failed"] == 0

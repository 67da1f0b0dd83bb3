"""The native CANopen node (firmware/linux/main_canopen.c): its arguments, and ``ehss node
--node native`` with ``can.profile = "cia408"``: the command runs it on a bus another process
reaches (a udp_multicast group), a ``canopen`` master boots it and reads its identity by SDO,
and SIGTERM ends it with its counters (exit 0). Its conformance as a device is
tests/test_canopen_device.py's."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import canopen
import pytest

from ehss import config
from ehss.codegen.cache import generated_dir
from ehss.hil.rig.canopen_node import build_canopen_native_node

from .conftest import CONFIGS

NODE = 16
GROUP = "239.74.163.24"


@pytest.fixture(scope="module")
def co_toml(tmp_path_factory: pytest.TempPathFactory) -> Path:
    toml = tmp_path_factory.mktemp("co") / "co.toml"
    toml.write_text(CONFIGS["bench"].read_text()
                    + f'\n[can]\nprofile = "cia408"\nnode_id = {NODE}\n')
    return toml


@pytest.mark.parametrize("cc", ["gcc", "clang"])
def test_builds_without_a_warning(co_toml: Path, cc: str) -> None:
    """(the build fails on any compiler output: the strict flags, -Werror)"""
    assert build_canopen_native_node(generated_dir(config.load(co_toml)), cc=cc).is_file()


@pytest.mark.parametrize("args", [
    [], ["--stdio", "--can", "vcan0"], ["--frobnicate"], ["--stdio", "--compensator", "maybe"],
    ["--stdio", "--cpu", "x"], ["--stdio", "--priority", "100"],
    ["--stdio", "--idle-timeout-ms", "-1"], ["--can"],
])
def test_bad_arguments_exit_2_with_one_usage(co_toml: Path, args: list[str]) -> None:
    exe = build_canopen_native_node(generated_dir(config.load(co_toml)))
    r = subprocess.run([str(exe), *args], stdin=subprocess.DEVNULL, capture_output=True,
                       text=True, timeout=30)
    assert r.returncode == 2 and r.stderr.startswith("ehss-canopen-node: "), r.stderr
    assert "usage" in r.stderr.splitlines()[1]


def test_ehss_node_native_cia408_until_sigterm(co_toml: Path) -> None:
    toml = co_toml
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

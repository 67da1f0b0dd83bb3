"""The files of the CANopen profile, checked by tools that did not write them: the EDS by
Lely's dcfchk and canopen.import_od, the DBC by cantools (every frame of a run decodes); and
the config's refusals of a bad CANopen set-up (one line naming the key, exit 2); the example
config, and the DBC that ``ehss generate`` writes and its provenance names."""

from __future__ import annotations

import dataclasses
import shutil
import subprocess
import sys
from pathlib import Path

import canopen
import pytest

from ehss import config
from ehss.codegen.canopen_dbc import signal_name
from ehss.codegen.dbc import load_dbc
from ehss.codegen.generate import generate
from ehss.config.canopen import PROCESS_BY_NAME
from ehss.config.cross_checks import pdo_map


@pytest.fixture(scope="module")
def co_cfg(bench_cfg: config.Config) -> config.Config:
    return bench_cfg.replace(can=dataclasses.replace(bench_cfg.can, profile="cia408"))


@pytest.fixture(scope="module")
def files(co_cfg: config.Config) -> dict[str, str]:
    return generate(co_cfg)


def test_the_profile_writes_the_device_files_instead_of_the_ehss_frames(
        files: dict[str, str], bench_cfg: config.Config) -> None:
    assert {"ehss_od.c", "ehss_od.h", "ehss.eds", "ehss.dbc"} <= set(files)
    assert "ehss_can.c" not in files
    assert "ehss_can.c" in generate(bench_cfg) and "ehss.eds" not in generate(bench_cfg)


def test_regenerating_is_byte_stable(co_cfg: config.Config, files: dict[str, str]) -> None:
    assert generate(co_cfg) == files


def test_dcfchk_passes_the_eds(files: dict[str, str], tmp_path: Path) -> None:
    exe = shutil.which("dcfchk") or str(Path(sys.executable).parent / "dcfchk")
    eds = tmp_path / "ehss.eds"
    eds.write_text(files["ehss.eds"])
    r = subprocess.run([exe, "-n", "16", str(eds)], capture_output=True, text=True)
    assert r.returncode == 0 and not r.stderr.strip(), r.stderr
    bad = tmp_path / "bad.eds"
    bad.write_text(files["ehss.eds"].replace("DataType=0x0007", "DataType=0x7777", 1))
    assert subprocess.run([exe, "-n", "16", str(bad)], capture_output=True).returncode != 0


def test_import_od_reads_identity_pdos_and_limits(files: dict[str, str], tmp_path: Path,
                                                  co_cfg: config.Config) -> None:
    eds = tmp_path / "ehss.eds"
    eds.write_text(files["ehss.eds"])
    od = canopen.import_od(str(eds), 21)
    assert od[0x1000].default == 408
    assert od[0x1018][3].default == co_cfg.can.identity.revision
    assert od[0x1400][1].default == 0x200 + 21          # $NODEID+0x200 at node 21
    assert od[0x1014].default == 0x80 + 21
    assert od[0x6042].max == od[0x6042].min == 1
    tpdo1 = [od[0x1A00][s].default for s in range(1, od[0x1A00][0].default + 1)]
    assert tpdo1 == [PROCESS_BY_NAME[n].mapping for n in pdo_map(co_cfg, "tpdo1")]


def test_the_dbc_has_every_pdo_laid_out_as_mapped(files: dict[str, str],
                                                  co_cfg: config.Config) -> None:
    db = load_dbc(files["ehss.dbc"])
    rpdo2 = db.get_message_by_frame_id(0x300 + co_cfg.can.node_id)
    assert [s.name for s in rpdo2.signals] == [signal_name(n) for n in pdo_map(co_cfg, "rpdo2")]
    lsb = rpdo2.get_signal_by_name("PressureA").scale
    data = rpdo2.encode({"PressureA": 15000 * lsb, "PressureB": 0, "PressureSupply": 0,
                         "PressureTank": 0})
    assert int.from_bytes(data[:2], "little") == 15000
    for cob in (0x000, 0x080, 0x080 + 16, 0x700 + 16, 0x600 + 16, 0x580 + 16, 0x180 + 16):
        db.get_message_by_frame_id(cob)


BAD = [
    ("[can]\nprofile = \"cia408\"\nnode_id = 0\n", "can.node_id"),
    ("[can]\nnode_id = 128\n", "can.node_id"),
    ("[can.identity]\nvendor_id = 0x100000000\n", "can.identity.vendor_id"),
    ("[can.pdo.tpdo2]\ncob_id = 0x210\n", "can.pdo.tpdo2.cob_id"),
    ("[can.pdo.tpdo1]\nmap = \"status_word valve_command valve_demand loop_flags fault_code "
     "position_demand\"\n", "can.pdo.tpdo1.map"),
    ("[can.pdo.rpdo1]\nmap = \"status_word\"\n", "can.pdo.rpdo1.map"),
    ("[can.pdo.rpdo1]\ntransmission_type = 250\n", "can.pdo.rpdo1.transmission_type"),
]


@pytest.mark.parametrize("extra, key", BAD)
def test_a_bad_canopen_setup_names_the_key(extra: str, key: str) -> None:
    from tests.conftest import CONFIGS
    with pytest.raises(config.ConfigError) as e:
        config.loads(CONFIGS["bench"].read_text() + "\n" + extra)
    assert e.value.key == key


def test_the_cli_refuses_it_in_one_line_and_writes_nothing(tmp_path: Path) -> None:
    from tests.conftest import CONFIGS
    extra, key = BAD[3]
    cfg = tmp_path / "c.toml"
    cfg.write_text(CONFIGS["bench"].read_text() + "\n" + extra)
    r = subprocess.run([sys.executable, "-m", "ehss", "generate", str(cfg), "-o",
                        str(tmp_path / "out")], capture_output=True, text=True)
    assert r.returncode == 2 and not (tmp_path / "out").exists()
    assert r.stderr.count("\n") == 1 and r.stderr.startswith(f"ehss: error: {key}:"), r.stderr


def test_the_example_is_the_bench_as_a_canopen_device(bench_cfg: config.Config) -> None:
    from tests.conftest import EXAMPLES
    ex = config.load(EXAMPLES / "bench-cia408.toml")
    assert ex.can.profile == "cia408" and ex.can != bench_cfg.can
    assert ex.replace(can=bench_cfg.can) == bench_cfg          # every other value the bench's


def test_the_cli_writes_the_devices_dbc_and_names_it_in_the_provenance(tmp_path: Path) -> None:
    import hashlib
    import json
    from tests.conftest import EXAMPLES
    example = EXAMPLES / "bench-cia408.toml"
    r = subprocess.run([sys.executable, "-m", "ehss", "generate", str(example), "-o",
                        str(tmp_path)], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    text = (tmp_path / "ehss.dbc").read_text()
    assert text == generate(config.load(example))["ehss.dbc"]
    assert {m.name for m in load_dbc(text).messages} >= {"CO_TPDO1", "CO_RPDO1", "CO_SDO_TX"}
    prov = json.loads((tmp_path / "provenance.json").read_text())
    assert prov["dbc_sha256"] == hashlib.sha256(text.encode()).hexdigest()

"""Bus load and response times of the CAN set: frame lengths against closed forms and a
bit-level frame builder, the response-time analysis against the worked example of Davis et al.
(2007), the generator's refusals and warning, and the periods the DBC carries."""

from __future__ import annotations

import json
import random
import warnings
from fractions import Fraction
from pathlib import Path

import pytest

from ehss.cli.main import main
from ehss.codegen import bus_check, bus_load, dbc
from ehss.codegen.bus_load import Frame, classic_bits
from ehss.codegen.generate import generate
from ehss.config import Config, from_dict, to_dict
from ehss.config.errors import BusLoadWarning, ConfigError

MS = Fraction(1, 1000)


# -- frame lengths -------------------------------------------------------------------------

@pytest.mark.parametrize("n", range(9))
def test_classic_lengths_are_the_closed_forms(n: int) -> None:
    """Davis et al. (2007), eq. 1: (55 + 10n) bits worst case with an 11-bit identifier,
    (80 + 10n) with a 29-bit one; 47 + 8n and 67 + 8n without stuff bits."""
    assert (classic_bits(n).nominal, classic_bits(n).worst) == (47 + 8 * n, 55 + 10 * n)
    ext = classic_bits(n, extended=True)
    assert (ext.nominal, ext.worst) == (67 + 8 * n, 80 + 10 * n)


def _crc15(bits: list[int]) -> list[int]:
    reg = 0
    for b in bits:
        top = ((reg >> 14) & 1) ^ b
        reg = (reg << 1) & 0x7FFF
        if top:
            reg ^= 0x4599
    return [(reg >> (14 - i)) & 1 for i in range(15)]


def _stuffed_length(frame_id: int, data: bytes) -> int:
    """A classic base-format data frame built bit by bit (ISO 11898-1), stuffed, plus its
    13 unstuffed bits: the length on the wire."""
    head = [0] + [(frame_id >> (10 - i)) & 1 for i in range(11)] + [0, 0, 0]  # SOF ID RTR IDE r0
    head += [(len(data) >> (3 - i)) & 1 for i in range(4)]
    head += [(byte >> (7 - i)) & 1 for byte in data for i in range(8)]
    bits = head + _crc15(head)
    out, run, last = 0, 0, None
    for b in bits:
        if b == last:
            run += 1
        else:
            last, run = b, 1
        out += 1
        if run == 5:                      # a stuff bit of the other value starts the next run
            out += 1
            last, run = 1 - b, 1
    return out + 13


def test_real_frames_stay_within_the_worst_case() -> None:
    rng = random.Random(21)
    most = {n: 0 for n in range(9)}
    cases = [(0, bytes(n)) for n in range(9)] + [(0x7FF, b"\xff" * n) for n in range(9)]
    cases += [(0x0F0, bytes([0x78, 0x3C, 0x1E, 0x0F, 0x87, 0xC3, 0xE1, 0xF0])[:n])
              for n in range(9)]
    cases += [(rng.randrange(0x800), rng.randbytes(rng.randrange(9))) for _ in range(3000)]
    for fid, data in cases:
        length = _stuffed_length(fid, data)
        bits = classic_bits(len(data))
        assert bits.nominal <= length <= bits.worst, (hex(fid), data.hex())
        most[len(data)] = max(most[len(data)], length)
    # zeros stuff heavily: the 8-byte frame of zeros on id 0 comes within 8 bits of the bound
    assert _stuffed_length(0, bytes(8)) >= classic_bits(8).worst - 8


def test_fd_lengths() -> None:
    """CAN FD (ISO 11898-1:2015): 17 + 13 bits at the nominal rate for an 11-bit identifier,
    ESI, DLC, data, the 4-bit stuff count, CRC-17 (CRC-21 above 16 bytes) and its fixed stuff
    bits at the data rate."""
    b = bus_load.fd_bits(8)
    assert (b.arb, b.data) == (30, 1 + 4 + 64 + 4 + 17 + 6)
    b = bus_load.fd_bits(64)
    assert (b.arb, b.data) == (30, 1 + 4 + 512 + 4 + 21 + 7)
    assert b.worst - b.nominal == (17 + 5 + 512 - 1) // 4       # the dynamic stuff bits
    assert b.arb_worst - b.arb == 4
    ext = bus_load.fd_bits(12, extended=True)
    assert ext.arb == 36 + 13 and ext.data == 1 + 4 + 96 + 4 + 17 + 6
    assert [bus_load.fd_length(n) for n in (0, 8, 9, 13, 17, 21, 25, 33, 49, 64)] == \
        [0, 8, 12, 16, 20, 24, 32, 48, 64, 64]
    for bad in (9, 65, -1):
        with pytest.raises(ValueError):
            bus_load.fd_bits(bad)
    with pytest.raises(ValueError):
        classic_bits(12)


# -- response times ------------------------------------------------------------------------

def test_response_times_of_the_refuted_example() -> None:
    """Davis et al. (2007), section 3: A, B, C of 1 ms each, periods 2.5, 3.5, 3.5 ms. The
    original analysis gave C 3 ms; its second instance in the busy period takes 3.5 ms."""
    frames = [Frame("A", 1, 8, 2500), Frame("B", 2, 8, 3500), Frame("C", 3, 8, 3500)]
    got = bus_load.response_times(frames, [MS, MS, MS], Fraction(1, 125_000))
    # A waits for one lower-priority frame: 1 + 1; B for a lower one and A: 3
    assert got == [2 * MS, 3 * MS, Fraction(7, 2) * MS]


def test_response_times_of_the_bench_set(bench_cfg: Config) -> None:
    """Four frames every 1 ms and the status every 100 ms at 1 Mbit/s, 135 us each: a frame
    waits for one lower-priority frame (135 us), the frames above it and itself."""
    load = bus_check.analyse(bench_cfg)
    got = {r.frame.name: r.response_worst for r in load.rows}
    us = Fraction(1, 10**6)
    assert got == {"EHSS_Sensor": 270 * us, "EHSS_Position": 405 * us,
                   "EHSS_Command": 540 * us, "EHSS_Setpoint": 675 * us,
                   "EHSS_Status": 675 * us}
    assert load.load_worst == Fraction(4 * 135, 1000) + Fraction(135, 100_000)


def test_an_overloaded_level_has_no_response_time() -> None:
    frames = [Frame("A", 1, 8, 100), Frame("B", 2, 8, 100)]
    got = bus_load.response_times(frames, [60 * Fraction(1, 10**6)] * 2, Fraction(1, 10**6))
    assert got[0] is not None and got[1] is None


# -- the generator's check -------------------------------------------------------------------

def _cfg(bench_cfg: Config, **changes: dict[str, object]) -> Config:
    d = to_dict(bench_cfg)
    for section, values in changes.items():
        d.setdefault(section, {}).update(values)
    return from_dict(d)


def _written_only(bench_cfg: Config, drop: tuple[str, ...]) -> dict[str, object]:
    """The bench config as a TOML document would give it, without the keys ``drop``."""
    import tomllib
    from .conftest import CONFIGS
    d = tomllib.loads(CONFIGS["bench"].read_text())
    for k in drop:
        sec, name = k.split(".")
        d[sec].pop(name, None)
        if not d[sec]:
            del d[sec]
    return d


def test_over_the_whole_bus_is_refused(bench_cfg: Config) -> None:
    d = _written_only(bench_cfg, ("firmware.can_bitrate",))
    with pytest.raises(ConfigError) as e:
        generate(from_dict(d))
    msg = str(e.value)
    assert e.value.key == "firmware.can_bitrate" and "\n" not in msg
    for words in ("108.3 %", "500000 bit/s, by default", "every 1 ms (controller.sample_period_s)",
                  "EHSS_Status every 100 ms (can.status.period_s, by default)"):
        assert words in msg, msg


def test_a_response_time_over_the_period_is_refused(bench_cfg: Config) -> None:
    cfg = _cfg(bench_cfg, firmware={"can_bitrate": 600_000, "can_pclk_hz": 48_000_000})
    assert bus_check.analyse(cfg).load_worst < 1
    with pytest.raises(ConfigError) as e:
        bus_check.check(cfg)
    assert e.value.key == "can.setpoint.period_s"      # to_dict wrote every key
    assert "EHSS_Setpoint" in str(e.value) and "1125.0 us" in str(e.value)


def test_over_the_budget_is_a_warning(bench_cfg: Config) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        bus_check.check(bench_cfg)                     # 54 %: inside 0.7
    cfg = _cfg(bench_cfg, can={"max_bus_load": 0.5})
    with pytest.warns(BusLoadWarning, match=r"54\.1 % .* can.max_bus_load = 0.5"):
        files = generate(cfg)
    load = json.loads(files["manifest.json"])["can"]["bus_load"]
    assert load["max_bus_load"] == 0.5 and load["load_worst"] == pytest.approx(0.54135)


def test_generate_prints_the_table_and_refuses_in_one_line(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], bench_cfg: Config) -> None:
    from .conftest import CONFIGS
    assert main(["generate", str(CONFIGS["bench"]), "-o", str(tmp_path / "ok")]) == 0
    out = capsys.readouterr().out
    assert "Bus load at 1000000 bit/s" in out and "54.13" in out and "675.00" in out
    bad = tmp_path / "bad.toml"
    bad.write_text(CONFIGS["bench"].read_text().replace("can_bitrate = 1000000", ""))
    assert main(["generate", str(bad), "-o", str(tmp_path / "no")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("ehss: error: firmware.can_bitrate: ") and err.count("\n") == 1
    assert not (tmp_path / "no").exists()


def test_example_configs_fit_their_budget() -> None:
    from ehss.bench.bus import example_configs
    configs = example_configs()
    assert len(configs) >= 7
    for name, cfg in configs:
        with warnings.catch_warnings():
            warnings.simplefilter("error")
            load = bus_check.check(cfg)
        assert load.load_worst <= cfg.can.max_bus_load, name
        assert all(r.meets_period for r in load.rows), name


def test_a_derived_status_period_names_the_key_the_user_wrote(bench_cfg: Config) -> None:
    d = _written_only(bench_cfg, ())
    d["controller"]["sample_period_s"] = 0.55e-3
    with pytest.raises(ConfigError) as e:
        from_dict(d)
    assert e.value.key == "controller.sample_period_s"
    assert "can.status.period_s, not given, is 0.1 s by default" in str(e.value)
    d["can"] = {"status": {"period_s": 0.1}}
    with pytest.raises(ConfigError) as e:
        from_dict(d)
    assert e.value.key == "can.status.period_s"


# -- periods in the DBC ----------------------------------------------------------------------

def test_every_periodic_message_has_its_exact_period(alt_cfg: Config, bench_cfg: Config) -> None:
    assert alt_cfg.controller.sample_period_us == 800
    for cfg in (alt_cfg, bench_cfg):
        db = dbc.load_dbc(dbc.render_dbc(cfg))
        for m in dbc.message_specs(cfg):
            msg = db.get_message_by_frame_id(m.frame_id)
            us = msg.dbc.attributes["EHSS_CycleTimeUs"].value
            assert us == m.period_us == dbc.period_us(msg)
            # GenMsgCycleTime only where the period is whole milliseconds
            assert msg.cycle_time == (us // 1000 if us % 1000 == 0 else None)
    alt = {m.lname: m for m in dbc.c_view(dbc.load_dbc(dbc.render_dbc(alt_cfg)))}
    assert alt["sensor"].period_us == 800 and alt["status"].period_us == 100_000
    h = dbc.render_files(alt_cfg)["ehss_can.h"]
    assert "#define EHSS_CAN_SETPOINT_PERIOD_US 800u" in h


# -- the CANopen device's set ----------------------------------------------------------------

def _canopen(bench_cfg: Config, **can: object) -> dict[str, object]:
    d = _written_only(bench_cfg, ())
    d["can"] = {"profile": "cia408", **can}
    return d


def test_the_canopen_set_is_its_pdos_sync_emcy_and_heartbeat(bench_cfg: Config) -> None:
    """The device's periodic frames at their periods: a synchronous PDO every
    transmission-type-th SYNC, SYNC every control period, the EMCY every inhibit time (10 ms
    by default), the heartbeat every can.heartbeat_ms; the PDOs as long as their mappings; in
    manifest.json."""
    cfg = from_dict(_canopen(bench_cfg, pdo={"rpdo2": {"transmission_type": 4}}))
    got = {f.name: (f.frame_id, f.length, f.period_us) for f in bus_check.frames(cfg)}
    assert got == {"CO_RPDO1": (0x210, 6, 1000), "CO_RPDO2": (0x310, 8, 4000),
                   "CO_RPDO3": (0x410, 6, 1000), "CO_TPDO1": (0x190, 8, 1000),
                   "CO_TPDO2": (0x290, 7, 1000), "CO_SYNC": (0x080, 0, 1000),
                   "CO_EMCY": (0x090, 8, 10_000), "CO_HEARTBEAT": (0x710, 1, 100_000)}
    load = bus_check.analyse(cfg)
    assert [r.frame.name for r in load.rows][:2] == ["CO_SYNC", "CO_EMCY"]   # by identifier
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", BusLoadWarning)
        entry = json.loads(generate(cfg)["manifest.json"])["can"]["bus_load"]
    assert {m["name"] for m in entry["messages"]} == set(got)
    assert entry["load_worst"] == pytest.approx(float(load.load_worst))
    silent = from_dict(_canopen(bench_cfg, heartbeat_ms=0))
    assert "CO_HEARTBEAT" not in {f.name for f in bus_check.frames(silent)}


def test_the_emcy_is_counted_at_its_inhibit_time(bench_cfg: Config) -> None:
    """The EMCY's period in the table is can.emcy_inhibit_ms (0x1015), the closest two EMCYs
    may come; without an inhibit time, every control period; the load follows."""
    def emcy(cfg: Config) -> tuple[int, str]:
        s = next(s for s in bus_check.sent_frames(cfg) if s.frame.name == "CO_EMCY")
        return s.frame.period_us, s.period_key

    slow = from_dict(_canopen(bench_cfg, emcy_inhibit_ms=25))
    none = from_dict(_canopen(bench_cfg, emcy_inhibit_ms=0))
    assert emcy(slow) == (25_000, "can.emcy_inhibit_ms")
    assert emcy(none) == (1000, "controller.sample_period_s")
    rows = {c: {r.frame.name: r for r in bus_check.analyse(c).rows} for c in (slow, none)}
    assert float(rows[none]["CO_EMCY"].load_worst) == pytest.approx(
        25 * float(rows[slow]["CO_EMCY"].load_worst))
    assert "CO_EMCY every 25 ms (can.emcy_inhibit_ms)" in bus_check.periods_text(slow)
    assert generate(slow)["ehss_od.c"].count("od->emcy_inhibit_100us = 0xFAu;") == 1


@pytest.mark.parametrize("bad", [-1, 6554, 2.5])
def test_an_emcy_inhibit_time_out_of_its_range_is_one_line(
        bad: object, bench_cfg: Config, tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    from .conftest import CONFIGS
    path = tmp_path / "inhibit.toml"
    path.write_text(CONFIGS["bench"].read_text()
                    + f'\n[can]\nprofile = "cia408"\nemcy_inhibit_ms = {bad}\n')
    assert main(["generate", str(path), "-o", str(tmp_path / "gen")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("ehss: error: can.emcy_inhibit_ms") and err.count("\n") == 1
    assert not (tmp_path / "gen").exists()


def test_a_canopen_set_over_the_bus_is_refused_naming_its_frames(bench_cfg: Config) -> None:
    d = _canopen(bench_cfg, emcy_inhibit_ms=0)
    d.setdefault("firmware", {})["can_bitrate"] = 500_000      # type: ignore[index]
    with pytest.raises(ConfigError) as e:
        bus_check.check(from_dict(d))
    msg = str(e.value)
    assert msg.startswith("firmware.can_bitrate: the CAN message set needs 163.1 %")
    assert "CO_SYNC, CO_EMCY every 1 ms (controller.sample_period_s)" in msg
    assert "CO_HEARTBEAT every 100 ms (can.heartbeat_ms, by default)" in msg
    assert "can.fd" not in msg                  # CAN FD is no way out for the device


def test_can_fd_with_the_canopen_profile_is_one_line(tmp_path: Path,
                                                     capsys: pytest.CaptureFixture[str]) -> None:
    from .conftest import CONFIGS
    path = tmp_path / "fd-cia408.toml"
    path.write_text(CONFIGS["bench"].read_text()
                    + '\n[can]\nprofile = "cia408"\nfd = true\ndata_bitrate = 2000000\n')
    assert main(["generate", str(path), "-o", str(tmp_path / "gen")]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "can.fd" in err and 'can.profile = "cia408"' in err
    assert "CiA 1301" in err and not (tmp_path / "gen").exists()

"""CAN FD in the generator: the merged sensor frame, FD payload lengths, AUTOSAR E2E profile 5
(against its published CRC check values and the autosar-e2e package), the DBC cantools reads as
FD, the generated pack/unpack against cantools' own generated C (classic and FD alike), the
8-bit counter's sequence check, the config's and the targets' refusals, and the bus load at
FD's two bit rates."""

from __future__ import annotations

import random
import shutil
import subprocess
from pathlib import Path
from typing import Any

import pytest

from ehss import config
from ehss.codegen import bus_check, bus_load, dbc, e2e, protocol
from ehss.codegen.build import STRICT_FLAGS, Flavor, build, build_executable
from ehss.config import Config, from_dict, to_dict
from ehss.config.errors import ConfigError, EhssError

from .conftest import EXAMPLES, missing_tool

FAST = EXAMPLES / "fast-0.5ms.toml"
# AUTOSAR SWS CRC Library, Crc_CalculateCRC16 (CCITT-FALSE) check values.
AUTOSAR_CRC16_VECTORS = [
    ("00000000", 0x84C0), ("F20183", 0xD374), ("0FAA0055", 0x2023), ("00FF5511", 0xB8F9),
    ("332255AABBCCDDEEFF", 0xF53F), ("926B55", 0x0745), ("FFFFFFFF", 0x1D0F),
    ("313233343536373839", 0x29B1),
]


@pytest.fixture(scope="module")
def fd_cfg() -> Config:
    return config.load(FAST)


@pytest.fixture(scope="module")
def fd_gen(tmp_path_factory: pytest.TempPathFactory, fd_cfg: Config) -> Path:
    d = tmp_path_factory.mktemp("can-fd-gen")
    for name, text in dbc.render_files(fd_cfg).items():
        (d / name).write_text(text)
    return d


@pytest.fixture(scope="module")
def fd_lib(fd_gen: Path) -> Any:
    return build([fd_gen / "ehss_can.c"], [fd_gen / "ehss_can.h"], Flavor())


@pytest.fixture(scope="module")
def fd_codec(fd_cfg: Config) -> protocol.Codec:
    return protocol.Codec(fd_cfg)


# -- profile 5 ------------------------------------------------------------------------------

@pytest.mark.parametrize("hexdata,crc", AUTOSAR_CRC16_VECTORS)
def test_crc16_published_vectors(fd_lib: Any, hexdata: str, crc: int) -> None:
    data = bytes.fromhex(hexdata)
    assert e2e.crc16_ccitt(data) == crc
    assert fd_lib.lib.ehss_crc16_ccitt(data, len(data), 0xFFFF, 1) == crc
    part = e2e.crc16_ccitt(data[:2])
    assert e2e.crc16_ccitt(data[2:], part, first_call=False) == crc


def test_profile5_matches_autosar_e2e_package(fd_lib: Any) -> None:
    from e2e import p05  # autosar-e2e, a dev dependency
    rng = random.Random(5)
    for n in (6, 8, 12, 16, 20, 24, 32, 48, 64):
        for _ in range(60):
            data_id = rng.randrange(0x10000)
            frame = bytearray(rng.randbytes(n))
            alive = rng.randrange(256)
            frame[2] = alive
            ref = bytearray(frame)
            p05.e2e_p05_protect(ref, data_id, length=n, increment_counter=False)
            assert e2e.P05.protect(bytearray(frame), data_id, alive) == ref
            assert p05.e2e_p05_check(bytes(ref), data_id, length=n)
            assert fd_lib.lib.ehss_e2e_crc(data_id, bytes(ref), n) == ref[0] | ref[1] << 8


# -- the message set and its DBC ------------------------------------------------------------

def test_fd_set_merges_the_sensor_frames(fd_cfg: Config) -> None:
    specs = {m.key: m for m in dbc.message_specs(fd_cfg)}
    assert set(specs) == {"sensor", "setpoint", "command", "status"}
    sensor = specs["sensor"]
    assert [s.name for s in sensor.signals] == ["CRC", "AliveCounter", "P_1", "P_2", "P_S",
                                                "Position", "P_R", "OilTemp"]
    assert all(m.length in bus_load.FD_LENGTHS for m in specs.values())
    assert sensor.length == 16       # 24 E2E bits + 3 x 16 + 18 + 16 + 11 = 117 bits
    alive = next(s for s in specs["command"].signals if s.name == "SensorAlive")
    assert (alive.length, alive.raw_max) == (8, 255)


def test_cantools_reads_the_frames_as_fd(fd_cfg: Config, bench_cfg: Config) -> None:
    import cantools
    db = cantools.database.load_string(dbc.render_dbc(fd_cfg), database_format="dbc")
    assert {m.name for m in db.messages} == {"EHSS_Sensor", "EHSS_Setpoint", "EHSS_Command",
                                             "EHSS_Status"}
    for m in db.messages:
        assert m.is_fd and m.length in bus_load.FD_LENGTHS
        assert m.dbc.attributes["EHSS_CycleTimeUs"].value == dbc.period_us(m)
    assert db.dbc.attribute_definitions["EHSS_E2EProfile"].default_value == "P05"
    assert db.get_message_by_name("EHSS_Sensor").length == 16
    classic = cantools.database.load_string(dbc.render_dbc(bench_cfg), database_format="dbc")
    assert not any(m.is_fd for m in classic.messages)
    # no bit-rate switch: every frame says so (CANFD_BRS 0)
    d = to_dict(fd_cfg)
    d["can"]["data_bitrate"] = 0
    nobrs = cantools.database.load_string(dbc.render_dbc(from_dict(d)), database_format="dbc")
    # (an ENUM attribute is stored as the index of its choice: 0 is "0")
    assert {m.dbc.attributes["CANFD_BRS"].value for m in nobrs.messages} == {0}
    assert all("CANFD_BRS" not in m.dbc.attributes for m in db.messages)   # the default, 1


@pytest.mark.parametrize("cc,extra", [("gcc", []), ("clang", []),
                                      ("arm-none-eabi-gcc", ["-mcpu=cortex-m4", "-mthumb"])])
def test_fd_c_compiles_strict(fd_gen: Path, tmp_path: Path, cc: str, extra: list[str]) -> None:
    if shutil.which(cc) is None:
        missing_tool(f"{cc} not installed")
    r = subprocess.run([cc, *STRICT_FLAGS, "-O2", *extra, "-c", str(fd_gen / "ehss_can.c"),
                        "-o", str(tmp_path / "x.o")], capture_output=True, text=True)
    assert r.returncode == 0 and not r.stderr, r.stderr


# -- against cantools' own generated C -------------------------------------------------------

def _harness(msgs: tuple[dbc.CMessage, ...], fd: bool) -> str:
    """A C program: for each line "k alive v..." it packs message k with our C and with
    cantools' C (the E2E fields copied from ours), prints both frames in hex, then what
    cantools' unpack reads from ours."""
    from cantools.database.can.c_source import camel_to_snake_case as snake
    out = ['#include <stdio.h>', '#include <string.h>', '#include "ehss_can.h"',
           '#include "ref.h"', '',
           'static void hex(const uint8_t *b, unsigned n) { unsigned i; '
           'for (i = 0; i < n; i++) printf("%02x", b[i]); printf(" "); }', '']
    for k, m in enumerate(msgs):
        ref = f"ref_{snake(m.name)}"
        out += [f"static void run{k}(unsigned alive, const long long *v) {{",
                f"    ehss_can_{m.lname}_t o; struct {ref}_t r, back; uint8_t a[64], b[64];",
                "    memset(&o, 0, sizeof o); memset(&r, 0, sizeof r);"]
        for i, s in enumerate(m.signals):
            out.append(f"    o.{s.member} = ({s.ctype})v[{i}]; "
                       f"r.{snake(s.name)} = v[{i}];")
        out.append(f"    ehss_can_{m.lname}_pack(a, &o, (uint8_t)alive);")
        if fd:
            out.append("    r.crc = (uint16_t)(a[0] | (a[1] << 8)); r.alive_counter = a[2];")
        else:
            out.append("    r.crc = a[0]; r.alive_counter = (uint8_t)(a[1] & 0x0f);")
        out += [f"    {ref}_pack(b, &r, sizeof b);",
                f"    hex(a, {m.length}u); hex(b, {m.length}u);",
                f"    {ref}_unpack(&back, a, {m.length}u);",
                "    printf(\"%lld\", (long long)back.alive_counter);"]
        out += [f"    printf(\" %lld\", (long long)back.{snake(s.name)});" for s in m.signals]
        out += ['    printf("\\n");', "}", ""]
    out += ["int main(void) {", "    unsigned k, alive, i, n; long long v[16];",
            '    while (scanf("%u %u %u", &k, &alive, &n) == 3) {',
            '        for (i = 0; i < n; i++) if (scanf("%lld", &v[i]) != 1) return 1;',
            "        switch (k) {"]
    out += [f"        case {k}: run{k}(alive, v); break;" for k in range(len(msgs))]
    out += ["        default: return 1;", "        }", "    }", "    return 0;", "}"]
    return "\n".join(out) + "\n"


@pytest.mark.parametrize("which", ["classic", "fd"])
def test_pack_unpack_equal_cantools_generated_c(which: str, bench_cfg: Config, fd_cfg: Config,
                                                tmp_path: Path) -> None:
    import cantools
    from cantools.database.can.c_source import generate as cantools_c
    cfg = bench_cfg if which == "classic" else fd_cfg
    for name, text in dbc.render_files(cfg).items():
        (tmp_path / name).write_text(text)
    db = cantools.database.load_string(dbc.render_dbc(cfg), database_format="dbc")
    h, c, _fz, _mk = cantools_c(db, "ref", "ref.h", "ref.c", "ref_fuzzer.c",
                                floating_point_numbers=False)
    (tmp_path / "ref.h").write_text(h)
    (tmp_path / "ref.c").write_text(c)
    msgs = dbc.c_view(dbc.load_dbc(dbc.render_dbc(cfg)))
    (tmp_path / "harness.c").write_text(_harness(msgs, cfg.can.fd))
    exe = build_executable(f"cantools-{which}", [tmp_path / "ehss_can.c", tmp_path / "ref.c",
                                                 tmp_path / "harness.c"],
                           [tmp_path / "ehss_can.h", tmp_path / "ref.h"],
                           ["-std=c99", "-O2", "-Wall", "-Wextra"])
    rng = random.Random(31)
    cases = []
    alive_max = e2e.PROFILES[cfg.can.fd].alive_max
    for k, m in enumerate(msgs):
        for _ in range(150):
            vals = [rng.randint(int(s.lo_lit.strip("()u")), int(s.hi_lit.strip("()u")))
                    for s in m.signals]
            cases.append((k, rng.randrange(alive_max + 1), vals))
    stdin = "".join(f"{k} {a} {len(v)} {' '.join(map(str, v))}\n" for k, a, v in cases)
    r = subprocess.run([str(exe)], input=stdin, capture_output=True, text=True, check=True)
    lines = r.stdout.splitlines()
    assert len(lines) == len(cases)
    for (k, alive, vals), line in zip(cases, lines):
        ours, theirs, *back = line.split()
        assert ours == theirs, (msgs[k].name, vals)
        assert [int(x) for x in back] == [alive, *vals], msgs[k].name


# -- the generated C and the Python codec on FD frames ---------------------------------------

def _pack(lib: Any, m: dbc.CMessage, vals: dict[str, int], alive: int) -> bytes:
    ffi = lib.ffi
    src = ffi.new(f"ehss_can_{m.lname}_t *")
    for k, v in vals.items():
        setattr(src, k, v)
    buf = ffi.new(f"uint8_t[{m.length}]")
    getattr(lib.lib, f"ehss_can_{m.lname}_pack")(buf, src, alive)
    return bytes(ffi.buffer(buf, m.length))


def _unpack(lib: Any, m: dbc.CMessage, data: bytes) -> tuple[int, dict[str, int], int]:
    ffi = lib.ffi
    dst = ffi.new(f"ehss_can_{m.lname}_t *")
    alive = ffi.new("uint8_t *")
    rc = getattr(lib.lib, f"ehss_can_{m.lname}_unpack")(dst, alive, data, len(data))
    return int(rc), {f: int(getattr(dst, f)) for f, _ in ffi.typeof(dst[0]).fields}, \
        int(alive[0])


def test_fd_c_and_python_codec_agree(fd_lib: Any, fd_codec: protocol.Codec,
                                     fd_cfg: Config) -> None:
    rng = random.Random(8)
    view = dbc.c_view(fd_codec.db)
    for m in view:
        key = next(k for k, s in fd_codec.specs.items() if s.name == m.name)
        for _ in range(100):
            raw = {s.name: rng.randint(int(s.lo_lit.strip("()u")), int(s.hi_lit.strip("()u")))
                   for s in m.signals}
            alive = rng.randrange(256)
            data = _pack(fd_lib, m, {s.member: raw[s.name] for s in m.signals}, alive)
            assert data == fd_codec.encode_raw(key, raw, alive=alive) == \
                fd_codec.encode_cantools(key, raw, alive)
            code, dec = fd_codec.receive(key, fd_codec.receiver(key), data)
            assert code == e2e.E2E_OK and dec is not None and dec["AliveCounter"] == alive
            assert _unpack(fd_lib, m, data) == (e2e.E2E_OK, {s.member: raw[s.name]
                                                             for s in m.signals}, alive)


def test_fd_unpack_rejects_flips_lengths_and_ranges(fd_lib: Any, fd_codec: protocol.Codec,
                                                    fd_cfg: Config) -> None:
    m = next(x for x in dbc.c_view(fd_codec.db) if x.lname == "sensor")
    good = _pack(fd_lib, m, {"p_1": 12345, "p_2": 2222, "p_s": 35000, "position": 1234,
                             "p_r": 500, "oil_temp": 800}, 200)
    assert _unpack(fd_lib, m, good)[0] == e2e.E2E_OK
    for bit in range(8 * len(good)):
        bad = bytearray(good)
        bad[bit // 8] ^= 1 << (bit % 8)
        assert _unpack(fd_lib, m, bytes(bad))[0] == e2e.E2E_BAD_CRC, bit
    for n in (0, 8, 12, 15, 17, 20):
        assert _unpack(fd_lib, m, (good * 2)[:n])[0] == e2e.E2E_BAD_LENGTH
    p1 = next(s for s in m.signals if s.name == "P_1")
    f = bytearray(m.length)
    f[:] = ((fd_cfg.sensors.pressure.max_counts + 1) << p1.start).to_bytes(m.length, "little")
    e2e.P05.protect(f, m.data_id, 7)
    assert _unpack(fd_lib, m, bytes(f))[0] == e2e.E2E_BAD_RANGE
    rx = fd_codec.receiver("sensor")
    assert fd_codec.receive("sensor", rx, bytes(f)) == (e2e.E2E_BAD_RANGE, None)


def test_fd_sequence_c_equals_python(fd_lib: Any) -> None:
    ffi, lib = fd_lib.ffi, fd_lib.lib
    rng = random.Random(9)
    for _ in range(200):
        seq, last = [], rng.randrange(256)
        for _ in range(40):
            last = (last + rng.choice([1, 1, 1, 2, 0, 4, 200])) % 256
            seq.append(last)
        rx = ffi.new("ehss_e2e_rx_t *")
        lost = ffi.new("uint8_t *")
        got = [(int(lib.ehss_e2e_sequence(rx, a, lost)), int(lost[0])) for a in seq]
        state: tuple[int | None, int | None] = (None, None)
        want = []
        for a in seq:
            code, new_last, new_resync, n = e2e.sequence(*state, a, 3, 255)
            state = (new_last, new_resync)
            want.append((code, n))
        assert got == want, seq
    # 255 -> 0 is one step: the counter wraps after its largest value
    rx = ffi.new("ehss_e2e_rx_t *")
    lost = ffi.new("uint8_t *")
    assert [lib.ehss_e2e_sequence(rx, a, lost) for a in (254, 255, 0, 3)] == [e2e.E2E_OK] * 4
    assert lost[0] == 2


# -- refusals and the load at two bit rates --------------------------------------------------

@pytest.mark.parametrize("change,key,words", [
    ({"fd": False}, "can.data_bitrate", "only with can.fd = true"),
    ({"data_bitrate": 500_000}, "can.data_bitrate", "at least the arbitration rate"),
])
def test_fd_keys_are_checked(fd_cfg: Config, change: dict[str, Any], key: str,
                             words: str) -> None:
    d = to_dict(fd_cfg)
    d["can"].update(change)
    with pytest.raises(ConfigError) as e:
        from_dict(d)
    assert e.value.key == key and words in str(e.value)


def test_the_position_frame_is_refused_on_fd() -> None:
    import tomllib
    d = tomllib.loads(FAST.read_text())
    d["can"]["position"] = {"id": 0x103}     # the default (0x102, as to_dict writes it) passes
    with pytest.raises(ConfigError) as e:
        from_dict(d)
    assert e.value.key == "can.position" and "can.fd = true" in str(e.value)


def test_classic_targets_refuse_an_fd_config(fd_cfg: Config, tmp_path: Path) -> None:
    from ehss.cli.main import main
    from ehss.firmware.image import build as fw_build
    from ehss.firmware.targets import TARGETS
    assert not any(t.can_fd for t in TARGETS.values())
    for name in TARGETS:
        with pytest.raises(EhssError, match=f"--target {name}: .*classic CAN only.*can.fd"):
            fw_build(fd_cfg, name, tmp_path / name)
    assert not any((tmp_path / n).exists() for n in TARGETS)
    assert main(["firmware", "--target", "all", "--config", str(FAST),
                 "-o", str(tmp_path / "all")]) == 2
    assert not (tmp_path / "all").exists()


def test_fd_load_at_both_bit_rates(fd_cfg: Config) -> None:
    load = bus_check.analyse(fd_cfg)
    assert (load.bitrate, load.data_bitrate, load.fd) == (1_000_000, 5_000_000, True)
    sensor = load.rows[0]
    bits = bus_load.fd_bits(16)
    assert sensor.time_worst * 10**6 == bits.arb_worst + bus_load.Fraction(bits.data_worst, 5)
    # without the bit-rate switch the same set takes more of the bus, and at 500 kbit/s with a
    # 1 Mbit/s data phase it no longer fits: the refusal names both rates
    d = to_dict(fd_cfg)
    d["can"]["data_bitrate"] = 0
    assert bus_check.analyse(from_dict(d)).load_worst > load.load_worst
    d["firmware"]["can_bitrate"], d["can"]["data_bitrate"] = 500_000, 1_000_000
    with pytest.raises(ConfigError) as e:
        bus_check.check(from_dict(d))
    assert "500000 bit/s" in str(e.value) and "can.data_bitrate = 1000000 bit/s" in str(e.value)


def test_fd_example_fits_and_classic_would_not(fd_cfg: Config) -> None:
    assert float(bus_check.analyse(fd_cfg).load_worst) <= fd_cfg.can.max_bus_load
    d = to_dict(fd_cfg)
    d["can"].update(fd=False, data_bitrate=0)
    with pytest.raises(ConfigError, match="108.1 %"):
        bus_check.check(from_dict(d))

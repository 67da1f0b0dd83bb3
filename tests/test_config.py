"""Config: validation of every key, with one clear error naming it; the CLI's exit 2."""

from __future__ import annotations

import copy
import dataclasses
import math
import subprocess
import sys
import tomllib
import warnings
from pathlib import Path
from typing import Any, Callable

import pytest
from tomli_w import dumps

from ehss import config
from ehss.config.errors import ConfigError, DeprecatedKeyWarning

from .conftest import CONFIGS, ROOT


BENCH = tomllib.loads(CONFIGS["bench"].read_text())


def _set(path: str, value: Any) -> Callable[[dict[str, Any]], None]:
    def f(d: dict[str, Any]) -> None:
        *parents, last = path.split(".")
        for p in parents:
            d = d.setdefault(p, {})
        d[last] = value
    return f


def _del(path: str) -> Callable[[dict[str, Any]], None]:
    def f(d: dict[str, Any]) -> None:
        *parents, last = path.split(".")
        for p in parents:
            d = d[p]
        del d[last]
    return f


def _walther(**viscosity: float) -> Callable[[dict[str, Any]], None]:
    """The Walther law in place of the fixed viscosity, with these [oil.viscosity] keys."""
    def f(d: dict[str, Any]) -> None:
        d["oil"].pop("nu_m2_s", None)
        d["oil"]["viscosity"] = {"law": "walther", **viscosity}
    return f


# (label, mutation, the key the message must name, a fragment of what is allowed)
BAD = [
    ("unknown top-level key", _set("colour", "red"), "colour", "allowed here"),
    ("unknown key in a section", _set("valve.Cdt", 0.6), "valve.Cdt", "c_dt"),
    ("unknown key with a newline", _set("valve.a\nb", 1), 'valve."a\\nb"', "allowed here"),
    ("missing key", _del("oil.nu_m2_s"), "oil.nu_m2_s", "missing"),
    ("missing section", _del("valve"), "valve",
     "missing; expected a table with keys c_dt, r_c, w_m, x_max_m"),
    ("missing sensor table", _del("sensors.pressure"), "sensors.pressure",
     "expected a table with keys lsb_pa, max_counts"),
    ("a number for a table", _set("sensors.pressure", 3), "sensors.pressure",
     "got 3; expected a table with keys lsb_pa, max_counts"),
    ("string for a number", _set("valve.w_m", "wide"), "valve.w_m", "number"),
    ("bool for a number", _set("supply.p_s_pa", True), "supply.p_s_pa", "number"),
    ("an integer beyond a float", _set("supply.p_s_pa", 10 ** 400), "supply.p_s_pa", "finite"),
    ("float for an integer", _set("sensors.pressure.max_counts", 500.5),
     "sensors.pressure.max_counts", "integer"),
    ("NaN", _set("oil.rho_kg_m3", math.nan), "oil.rho_kg_m3", "finite"),
    ("infinity", _set("valve.x_max_m", math.inf), "valve.x_max_m", "finite"),
    ("nu = 0", _set("oil.nu_m2_s", 0.0), "oil.nu_m2_s", "missing; expected the kinematic"),
    ("tiny nu", _set("oil.nu_m2_s", 1e-9), "oil.nu_m2_s", ">= 1e-07 and <= 0.01 m^2/s"),
    ("negative nu", _set("oil.nu_m2_s", -1e-5), "oil.nu_m2_s", ">= 1e-07"),
    ("density of air", _set("oil.rho_kg_m3", 1.2), "oil.rho_kg_m3", ">= 500 and <= 2000"),
    ("bulk modulus 5e-324", _set("oil.bulk_modulus_pa", 5e-324), "oil.bulk_modulus_pa",
     ">= 1e+08"),
    ("C_dt > 1", _set("valve.c_dt", 1.5), "valve.c_dt", "<= 1"),
    ("a 1e300 m spool", _set("valve.x_max_m", 1e300), "valve.x_max_m", "<= 0.01 m"),
    ("a bore of 1.7e308 m", _set("cylinder.bore_m", 1.7e308), "cylinder.bore_m", "<= 1 m"),
    ("P_S <= P_R", _set("supply.p_r_pa", 6e6), "supply.p_s_pa", "supply above tank"),
    ("supply beyond 70 MPa", _set("supply.p_s_pa", 80e6), "supply.p_s_pa", "<= 7e+07 Pa"),
    ("sensor range below P_S", _set("sensors.pressure.max_counts", 20000),
     "sensors.pressure.max_counts", "full scale >= supply.p_s_pa"),
    ("pressure counts beyond 16 bits", _set("sensors.pressure.max_counts", 70000),
     "sensors.pressure.max_counts", "<= 65535"),
    ("position range below the stroke", _set("sensors.position.max_counts", 1000),
     "sensors.position.max_counts", "cylinder.stroke_m"),
    ("rod as wide as the bore", _set("cylinder.rod_m", 0.05), "cylinder.rod_m", "rod < bore"),
    ("load rod as wide as its bore", _set("plant.load_rod_m", 0.06), "plant.load_rod_m",
     "rod < bore"),
    ("bad bore reading", _set("cylinder.bore_means", "radiuses"), "cylinder.bore_means",
     "'diameter', 'radius'"),
    ("delta_min = 0", _set("controller.delta_min", 0.0), "controller.delta_min", ">= 0.0001"),
    ("delta_min below a count", lambda d: (_set("sensors.pressure.lsb_pa", 1000.0)(d),
                                           _set("sensors.pressure.max_counts", 10000)(d),
                                           _set("controller.delta_min", 1e-4)(d)),
     "controller.delta_min", "at least one count"),
    ("K_p <= 0", _set("controller.k_p_per_m", -3.0), "controller.k_p_per_m", ">= 0.01"),
    ("K_p overflowing its Q form", lambda d: (_set("controller.k_p_per_m", 1e5)(d),
                                              _set("sensors.position.lsb_m", 1e-4)(d),
                                              _set("sensors.position.max_counts", 4000)(d)),
     "controller.k_p_per_m", "would overflow"),
    ("K_p below one LSB", lambda d: (_set("controller.k_p_per_m", 0.01)(d),
                                     _set("sensors.position.lsb_m", 1e-6)(d),
                                     _set("sensors.position.max_counts", 1000)(d),
                                     _set("cylinder.stroke_m", 1e-3)(d)),
     "controller.k_p_per_m", "less than 1 LSB"),
    ("u_limit > 1", _set("controller.u_limit", 1.2), "controller.u_limit", "<= 1"),
    ("compensator not a bool", _set("controller.compensator", "yes"),
     "controller.compensator", "true or false"),
    ("a sample period of 1e-300 s", _set("controller.sample_period_s", 1e-300),
     "controller.sample_period_s", ">= 2e-05"),
    ("a period of a fraction of a microsecond", _set("controller.sample_period_s", 333.3e-6),
     "controller.sample_period_s", "whole number of microseconds"),
    ("a sensor frame slower than the loop", _set("can.sensor.period_s", 2e-3),
     "can.sensor.period_s", "the control period"),
    ("a status period of 2.5 periods", _set("can.status.period_s", 2.5e-3),
     "can.status.period_s", "whole multiple of the control period"),
    ("p1 margin of 4.3e11 Pa", _set("controller.p1_margin_pa", 4.294966e11),
     "controller.p1_margin_pa", "<= 7e+07 Pa"),
    ("a negative maximum force", _set("cylinder.max_external_force_n", -1.0),
     "cylinder.max_external_force_n", "> 0"),
    ("no periods before the P_1 fault", _set("controller.p1_implausible_periods", 0),
     "controller.p1_implausible_periods", ">= 1"),
    ("feedforward not a bool", _set("controller.feedforward", 1),
     "controller.feedforward", "true or false"),
    ("CAN id reused", _set("can.status.id", 0x101), "can.status.id", "distinct"),
    ("CAN data ID reused", _set("can.position.data_id", 0x0201), "can.setpoint.data_id",
     "distinct E2E data IDs"),
    ("CAN id beyond 11 bits", _set("can.sensor.id", 0x800), "can.sensor.id", "<= 0x7ff"),
    ("a 1 Hz core clock", _set("firmware.core_hz", 1), "firmware.core_hz", ">= 1000000 and"),
    ("a SysTick reload beyond 24 bits", lambda d: (_set("firmware.core_hz", 1_000_000_000)(d),
                                                   _set("controller.sample_period_s", 0.1)(d),
                                                   _set("plant.step_s", 1e-5)(d)),
     "firmware.core_hz", "24-bit SysTick"),
    ("a bit rate the clock cannot divide", _set("firmware.can_bitrate", 333_333),
     "firmware.can_bitrate", "prescaler"),
    ("a plant step of 1e-300 s", _set("plant.step_s", 1e-300), "plant.step_s", ">= 1e-07"),
    ("too many plant steps per period", lambda d: (_set("plant.step_s", 1e-7)(d),
                                                   _set("controller.sample_period_s", 2e-3)(d)),
     "plant.step_s", "at most 10000 steps"),
    ("an unstable plant step", _set("plant.spool_freq_hz", 2000.0), "plant.step_s",
     "fastest mode"),
    # the oil's viscosity law (ehss/config/loader.py _check_oil; the grade's range, codegen/oil.py)
    ("walther with both grade and points",
     _walther(iso_vg=46.0, viscosity_index=100.0, nu1_m2_s=4.6e-5, nu2_m2_s=6.8e-6),
     "oil.viscosity", "got both"),
    ("walther with neither grade nor points", _walther(), "oil.viscosity", "got neither"),
    ("walther grade without its index", _walther(iso_vg=46.0),
     "oil.viscosity.viscosity_index", "an ISO VG grade needs both"),
    ("walther index without its grade", _walther(viscosity_index=100.0),
     "oil.viscosity.iso_vg", "an ISO VG grade needs both"),
    ("walther missing a point", _walther(nu1_m2_s=4.6e-5),
     "oil.viscosity.nu2_m2_s", "needs nu1_m2_s and nu2_m2_s"),
    ("walther points not falling", _walther(nu1_m2_s=4.6e-5, nu2_m2_s=5e-5),
     "oil.viscosity.nu2_m2_s", "must fall as the temperature rises"),
    ("walther points at one temperature", _walther(nu1_m2_s=4.6e-5, nu2_m2_s=4e-5, t2_c=40.5),
     "oil.viscosity.t2_c", "at least 1 degC apart"),
    ("walther point below the law's domain", _walther(nu1_m2_s=2e-6, nu2_m2_s=1e-7),
     "oil.viscosity.nu2_m2_s", "allowed: above 1.153e-07 m^2/s"),
    ("walther with nu_m2_s", lambda d: (_walther(iso_vg=46.0, viscosity_index=100.0)(d),
                                        _set("oil.nu_m2_s", 4.6e-5)(d)),
     "oil.nu_m2_s", "0 or left out"),
    ("a grade with law fixed", _set("oil.viscosity.iso_vg", 46.0), "oil.viscosity.iso_vg",
     "only with law = \"walther\""),
    ("an index no oil of the grade has", _walther(iso_vg=5.0, viscosity_index=100.0),
     "oil.viscosity.viscosity_index", "allowed for this grade: 276.7 <= viscosity_index < 1646"),
    ("a grade with a first point temperature",
     _walther(iso_vg=46.0, viscosity_index=100.0, t1_c=50.0),
     "oil.viscosity.t1_c", "allowed: 40 or left out"),
    ("schedule with law fixed", _set("controller.oil_temp_schedule", True),
     "controller.oil_temp_schedule", "only with law = \"walther\""),
    ("oil temperature outside the schedule",
     lambda d: (_walther(iso_vg=46.0, viscosity_index=100.0)(d),
                _set("controller.oil_temp_schedule", True)(d), _set("oil.temperature_c", 90.0)(d)),
     "oil.temperature_c", "within the schedule, 20 to 60 degC"),
    ("schedule upside down",
     lambda d: (_walther(iso_vg=46.0, viscosity_index=100.0)(d),
                _set("controller.oil_temp_schedule", True)(d),
                _set("controller.oil_temp_max_c", 10.0)(d)),
     "controller.oil_temp_max_c", "above oil_temp_min_c"),
    ("schedule of too many steps",
     lambda d: (_walther(iso_vg=46.0, viscosity_index=100.0)(d),
                _set("controller.oil_temp_schedule", True)(d),
                _set("controller.oil_temp_min_c", 0.0)(d),
                _set("controller.oil_temp_step_c", 0.1)(d)),
     "controller.oil_temp_step_c", "at most 400 steps"),
    # config text that would reach the generated C: refused, never escaped into it
    *[(f"name {label}", _set("name", name), "name", "A-Z a-z 0-9 space _ . + -")
      for label, name in (("closing a comment", "x */ #undef EHSS_P1_MARGIN /*"),
                          ("with a line comment", "a // b"), ("with a newline", "a\nb"),
                          ("with a preprocessor hash", "#define X 1"),
                          ("with a backslash", "a\\"), ("non-ASCII", "Prüfstand"),
                          ("with a quote", 'a"b'), ("empty", ""), ("too long", "a" * 65),
                          ("starting with a space", " a"))],
]


@pytest.mark.parametrize("name", ["zeng2021", "alt-21mpa", "Bench 3 v1.2+", "a" * 64])
def test_safe_names_are_accepted_and_reach_the_c_verbatim(name: str) -> None:
    from ehss.codegen.generate import generate
    d = copy.deepcopy(BENCH)
    d["name"] = name
    files = generate(config.from_dict(d))
    assert f'Bench "{name}"' in files["ehss_ctrl.h"]


def _mutated(mut: Callable[[dict[str, Any]], None]) -> dict[str, Any]:
    d = copy.deepcopy(BENCH)
    mut(d)
    return d


@pytest.mark.parametrize("label,mut,key,allowed", BAD, ids=[b[0] for b in BAD])
def test_bad_config_names_its_key(label: str, mut: Any, key: str, allowed: str) -> None:
    from ehss.codegen.design import design
    with pytest.raises(ConfigError) as e:
        design(config.from_dict(_mutated(mut)))
    assert e.value.key == key
    assert str(e.value).startswith(key + ":")
    assert allowed in str(e.value)


def _cli(*args: str, cwd: Path = ROOT) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "ehss", *args], capture_output=True,
                          text=True, cwd=cwd)


@pytest.mark.parametrize("label,mut,key,allowed", BAD, ids=[b[0] for b in BAD])
def test_bad_config_cli_exit_2_nothing_written(tmp_path: Path, label: str, mut: Any, key: str,
                                               allowed: str) -> None:
    cfg = tmp_path / "bad.toml"
    cfg.write_text(dumps(_mutated(mut)))
    out = tmp_path / "out"
    r = _cli("generate", str(cfg), "-o", str(out))
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and key in lines[0] and "Traceback" not in r.stderr
    assert not out.exists()


def test_not_toml_is_a_clear_error(tmp_path: Path) -> None:
    cfg = tmp_path / "broken.toml"
    cfg.write_text("[oil\nrho = 850\n")
    r = _cli("generate", str(cfg), "-o", str(tmp_path / "out"))
    assert r.returncode == 2 and "not valid TOML" in r.stderr and "Traceback" not in r.stderr


def test_debug_shows_the_traceback(tmp_path: Path) -> None:
    cfg = tmp_path / "bad.toml"
    cfg.write_text(dumps(_mutated(_set("oil.nu", 0.0))))
    r = _cli("--debug", "generate", str(cfg), "-o", str(tmp_path / "out"))
    assert r.returncode != 0 and "Traceback" in r.stderr


def test_bench_values_and_defaults(bench_cfg: config.Config) -> None:
    assert bench_cfg.valve.C_dt == 0.61 and bench_cfg.valve.R_c == 170.0
    assert bench_cfg.cylinder.bore_diameter == pytest.approx(0.05)
    assert bench_cfg.cylinder.area_a == pytest.approx(math.pi / 4 * 0.05 ** 2)
    radius = config.from_dict(_mutated(_set("cylinder.bore_means", "radius")))
    assert radius.cylinder.bore_diameter == pytest.approx(0.1)
    assert bench_cfg.controller.sample_period_s == 1e-3


def test_hash_ignores_layout_but_not_values() -> None:
    a = config.from_dict(BENCH)
    b = config.load(CONFIGS["bench"])
    c = config.from_dict(_mutated(_set("oil.nu_m2_s", 6.1e-5)))
    assert config.config_sha256(a) == config.config_sha256(b)
    assert config.config_sha256(a) != config.config_sha256(c)


def test_partial_can_section_keeps_defaults() -> None:
    cfg = config.from_dict(_mutated(_set("can.sensor.id", 0x120)))
    assert cfg.can.sensor.id == 0x120
    assert cfg.can.sensor.period_s == config.Can().sensor.period_s
    assert cfg.can.status == config.Can().status


def _old_names(d: dict[str, Any], cls: type = config.Config) -> dict[str, Any]:
    """``d`` with every renamed key under its deprecated name (how configs were written)."""
    out: dict[str, Any] = {}
    fields = {config.toml_name(f): f for f in dataclasses.fields(cls)}
    for k, v in d.items():
        f = fields[k]
        tp = config.field_type(f)
        out[config.old_name(f) or k] = _old_names(v, tp) if isinstance(v, dict) else v
    return out


def test_old_key_names_load_to_equal_values_with_one_warning_per_key() -> None:
    old = _old_names(BENCH)
    assert "rho" in old["oil"] and "P_S" in old["supply"] and "L" in old["valve"]
    with pytest.warns(DeprecatedKeyWarning) as rec:
        cfg = config.from_dict(old)
    assert cfg == config.from_dict(BENCH)
    assert config.config_sha256(cfg) == config.config_sha256(config.from_dict(BENCH))
    msgs = [str(w.message) for w in rec]
    assert len(msgs) == len(set(msgs)) == 13
    assert "supply.P_S: deprecated key name, write supply.p_s_pa" in " ".join(msgs)
    assert all(m.count("\n") == 0 for m in msgs)


def test_old_key_names_are_one_warning_line_each_on_the_cli(tmp_path: Path) -> None:
    cfg = tmp_path / "old.toml"
    cfg.write_text(dumps(_old_names(BENCH)))
    r = _cli("config", "--check", str(cfg))
    assert r.returncode == 0, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 13 and all(ln.startswith("ehss: warning: ") for ln in lines)
    assert "ehss: warning: valve.L: deprecated key name, write valve.x_max_m" in lines[6]
    # what --check prints is the config under the new names, which loads without a warning
    new = tmp_path / "new.toml"
    new.write_text(r.stdout)
    r2 = _cli("config", "--check", str(new))
    assert r2.returncode == 0 and r2.stderr == "" and r2.stdout == r.stdout


def test_a_key_under_both_names_is_an_error() -> None:
    d = _mutated(_set("valve.w", 9e-3))
    with pytest.raises(ConfigError) as e:
        config.from_dict(d)
    assert e.value.key == "valve.w_m" and "given twice" in str(e.value)


def test_to_dict_round_trips_without_warnings(any_cfg: config.Config) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert config.from_dict(config.to_dict(any_cfg)) == any_cfg


def test_periodic_can_frames_follow_the_control_period(alt_cfg: config.Config,
                                                       bench_cfg: config.Config) -> None:
    T = alt_cfg.controller.sample_period_s
    assert T != bench_cfg.controller.sample_period_s
    for n in config.PERIODIC_MESSAGES:
        assert getattr(alt_cfg.can, n).period_s == T
        assert getattr(bench_cfg.can, n).period_s == bench_cfg.controller.sample_period_s
    assert alt_cfg.can.status.period_s == config.Can().status.period_s


def test_key_maps_attributes_to_toml_names() -> None:
    assert config.key("supply.P_S") == "supply.p_s_pa"
    assert config.key("sensors.pressure.lsb_pa") == "sensors.pressure.lsb_pa"
    assert config.key("plant.R_c") == "plant.r_c"


@pytest.mark.parametrize("text,fragment", [
    ("a = " + "[" * 5000 + "]" * 5000, "not valid TOML"),
    ("a = " + "{b = " * 3000 + "1" + "}" * 3000, "not valid TOML"),
    ("name = " + "9" * 5000, "not valid TOML"),
    ("[oil\nrho = 850\n", "not valid TOML"),
])
def test_toml_the_parser_chokes_on_is_a_config_error(tmp_path: Path, text: str,
                                                     fragment: str) -> None:
    p = tmp_path / "c.toml"
    p.write_text(text)
    with pytest.raises(ConfigError) as e:
        config.load(p)
    assert e.value.key == str(p) and fragment in str(e.value)
    assert "\n" not in str(e.value) and len(str(e.value)) < 400


def test_not_utf8_is_a_config_error(tmp_path: Path) -> None:
    p = tmp_path / "c.toml"
    p.write_bytes(b'name = "\xff"\n')
    with pytest.raises(ConfigError, match="not UTF-8"):
        config.load(p)

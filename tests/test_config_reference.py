"""The config reference: docs/config.md and `ehss config --schema` generated
from the field metadata, up to date, valid, and agreeing with what the loader accepts."""

from __future__ import annotations

import json
import subprocess
import sys
import tomllib
from typing import Any

import jsonschema
import pytest

from ehss import config
from ehss.codegen import reference

from .conftest import CONFIGS, ROOT
from .test_config import BENCH, _old_names

DOC = ROOT / "docs" / "config.md"

# the unit of a key and the suffix its TOML name ends in (docs/config.md, "Key names")
SUFFIX = {"m": "_m", "Pa": "_pa", "s": "_s", "Hz": "_hz", "kg": "_kg", "m^2/s": "_m2_s",
          "kg/m^3": "_kg_m3", "1/m": "_per_m", "m^3": "_m3", "m^3/(s Pa)": "_m3_s_pa",
          "N s/m": "_n_s_m", "N": "_n", "m/s": "_m_s", "counts": "_counts", "KiB": "_kb",
          "bytes": "_bytes", "bit/s": "_bitrate", "degC": "_c", "ms": "_ms"}


def test_docs_config_md_is_up_to_date() -> None:
    assert DOC.read_text(encoding="utf-8") == reference.markdown(), (
        "docs/config.md is out of date: run `python -m ehss.codegen.reference docs/config.md`")


def test_every_key_has_a_meaning_limits_and_a_unit_suffix() -> None:
    keys = list(reference.keys())
    assert len(keys) >= 70
    for k in keys:
        assert k.doc, k.key
        assert k.limits or k.type is bool, k.key
        if k.type in (int, float):
            assert " and " in k.limits and (">" in k.limits and "<" in k.limits), k.key
        if k.unit:
            assert k.key.endswith(SUFFIX[k.unit]), (k.key, k.unit)
        assert k.key == k.key.lower() or k.key.startswith("name"), k.key


def test_the_reference_names_every_renamed_key() -> None:
    text = DOC.read_text(encoding="utf-8")
    renamed = [k for k in reference.keys() if k.old]
    assert len(renamed) >= 15
    for k in renamed:
        leaf, old = k.key.rsplit(".", 1)[-1], k.old.rsplit(".", 1)[-1]
        assert any(f"| `{leaf}` |" in ln and ln.endswith(f"| `{old}` |")
                   for ln in text.splitlines()), k.key


@pytest.fixture(scope="module")
def validator() -> jsonschema.protocols.Validator:
    schema = reference.json_schema()
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)


@pytest.mark.parametrize("name", sorted(CONFIGS))
def test_the_examples_validate_against_the_schema(validator: Any, name: str) -> None:
    validator.validate(tomllib.loads(CONFIGS[name].read_text()))


def test_old_names_validate_but_are_marked_deprecated(validator: Any) -> None:
    validator.validate(_old_names(BENCH))
    props = reference.json_schema()["properties"]["supply"]["properties"]
    assert props["P_S"]["deprecated"] is True and "deprecated" not in props["p_s_pa"]


def _with(path: str, value: Any) -> dict[str, Any]:
    d = json.loads(json.dumps(BENCH))
    *parents, last = path.split(".")
    t = d
    for p in parents:
        t = t.setdefault(p, {})
    t[last] = value
    return d


@pytest.mark.parametrize("path,value", [
    ("oil.rho_kg_m3", 1.2), ("oil.rho_kg_m3", "heavy"), ("valve.colour", 1),
    ("supply.P_S", 5e6), ("cylinder.bore_means", "width"), ("name", "a */ b"),
    ("plant.nu_m2_s", 1e-9), ("firmware.flash_kb", 8), ("can.sensor.id", 0x800),
])
def test_what_the_schema_refuses_the_loader_refuses(validator: Any, path: str,
                                                    value: Any) -> None:
    d = _with(path, value)
    assert list(validator.iter_errors(d))
    with pytest.raises(config.ConfigError):
        config.from_dict(d)


@pytest.mark.parametrize("path,value", [("plant.nu_m2_s", 0.0), ("firmware.flash_kb", 0),
                                        ("firmware.flash_kb", 512)])
def test_zero_as_the_default_is_allowed_by_both(validator: Any, path: str, value: Any) -> None:
    d = _with(path, value)
    validator.validate(d)
    config.from_dict(d)


def test_schema_defaults_are_the_loaders() -> None:
    cfg = config.from_dict(BENCH)
    props = reference.json_schema()["properties"]
    assert props["plant"]["properties"]["step_s"]["default"] == cfg.plant.step_s
    assert props["can"]["properties"]["status"]["properties"]["period_s"]["default"] == \
        config.Can().status.period_s
    required = props["oil"]["allOf"]
    assert {"anyOf": [{"required": ["rho_kg_m3"]}, {"required": ["rho"]}]} in required


def test_cli_prints_the_schema() -> None:
    r = subprocess.run([sys.executable, "-m", "ehss", "config", "--schema"],
                       capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 0 and r.stderr == ""
    assert json.loads(r.stdout) == json.loads(json.dumps(reference.json_schema()))


def test_cli_check_refuses_a_bad_config_in_one_line(tmp_path: Any) -> None:
    import tomli_w
    p = tmp_path / "bad.toml"
    p.write_text(tomli_w.dumps({k: v for k, v in BENCH.items() if k != "sensors"}))
    r = subprocess.run([sys.executable, "-m", "ehss", "config", "--check", str(p)],
                       capture_output=True, text=True, cwd=ROOT)
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr.strip() == ("ehss: error: sensors: missing; expected a table with keys "
                                "pressure, position")


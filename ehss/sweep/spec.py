"""What a sweep varies and the cases it draws.

A ``--vary KEY=DIST`` names a dotted TOML key of the config's ``[plant]`` or ``[oil]``
sections (``plant.c_dt``, ``plant.pa.underlap``, ``oil.temperature_c``, ``plant.law``) or a
number of the scenario (``scenario.relief_extend_pa``, ``scenario.periods``) and how it varies:

``normal(mu,sigma)``  a normal draw per case (sigma >= 0)
``uniform(a,b)``      a uniform draw per case (a <= b)
``pct(p)``            uniform within +-p % of the config's (or scenario's) value (p >= 0); of
                      the key's value in effect where 0 means another key's (plant.c_dt 0 is
                      valve.c_dt)
``grid(a,b,n)``       n evenly spaced values from a to b, every one of them
``choice(x,y,...)``   one of the values, drawn per case with equal chances (numbers or words)

Keys are also read in any case, with an edge's table under ``plant.edges`` and the scenario's
load under ``scenario.load``, and without a unit suffix where that names one key:
``plant.C_dt``, ``plant.edges.PA.underlap``, ``oil.temperature``,
``scenario.load.relief_extend_pa`` are ``plant.c_dt``, ``plant.pa.underlap``,
``oil.temperature_c``, ``scenario.relief_extend_pa``; the cases record the TOML spelling.

Grid keys form a product (the first ``--vary`` varies slowest); at each grid point ``-n``
cases draw the random keys, so a sweep has (product of the grid sizes) x n cases. The random
keys are drawn from one ``numpy.random.Generator`` seeded by ``--seed``, key after key in the
order of the ``--vary`` options, all cases at once: the same command draws the same cases.
Integer keys take the nearest whole number of their draw. A key the generated controller
depends on (valve, supply, sensors, controller, cylinder, can, firmware) cannot vary: the
controller is generated once from the config and is the same in every case. Limits are checked
per case when its config is built (:func:`ehss.config.from_dict`): a value outside them
is that case's error, not the sweep's.
"""

from __future__ import annotations

import dataclasses
import hashlib
import itertools
import json
import math
import re
import warnings
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from ehss.config import Config, config_sha256, field_type, input_path, toml_name
from ehss.config.errors import EhssError
from ehss.hil.sim.scenarios import Scenario

SECTIONS = ("plant", "oil")        # the config sections a case may change
SCENARIO = "scenario"
DISTRIBUTIONS = {"normal": "normal(mu,sigma)", "uniform": "uniform(a,b)", "pct": "pct(p)",
                 "grid": "grid(a,b,n)", "choice": "choice(x,y,...)"}
GRID_MAX = 100_000                 # values of one grid
# the numbers of a sine scenario a case may change
SCENARIO_KEYS = ("amplitude_m", "frequency_hz", "periods", "center_m", "relief_extend_pa",
                 "relief_retract_pa", "force_n", "settle_s")

Value = float | int | str


@dataclass(frozen=True)
class Vary:
    """One ``--vary``: the key, its type and the distribution with its arguments."""

    key: str                      # in its TOML spelling: plant.pa.underlap, scenario.periods
    text: str                     # the whole option, KEY=DIST
    dist: str                     # one of DISTRIBUTIONS
    args: tuple[Value, ...]
    tp: type                      # float, int or str
    base: Value                   # the config's (or scenario's) value

    @property
    def is_grid(self) -> bool:
        return self.dist == "grid"

    @property
    def numeric(self) -> bool:
        return self.tp is not str

    def grid_values(self) -> list[Value]:
        a, b, n = self.args
        return [self._cast(v) for v in np.linspace(float(a), float(b), int(n))]

    def draw(self, rng: np.random.Generator, n: int) -> list[Value]:
        """n random values (not for a grid)."""
        a = self.args
        if self.dist == "normal":
            vals: Any = rng.normal(float(a[0]), float(a[1]), n)
        elif self.dist == "uniform":
            vals = rng.uniform(float(a[0]), float(a[1]), n)
        elif self.dist == "pct":
            base = float(self.base)
            half = abs(base) * float(a[0]) / 100.0
            vals = rng.uniform(base - half, base + half, n)
        else:   # choice
            vals = [a[i] for i in rng.integers(0, len(a), n)]
        return [self._cast(v) for v in vals]

    def _cast(self, v: Any) -> Value:
        if self.tp is int:
            return int(round(float(v)))
        if self.tp is float:
            return float(v)
        return str(v)


def _bad(text: str, why: str) -> EhssError:
    return EhssError(f"--vary {text}: {why}")


def _match(names: Sequence[str], part: str) -> str | None:
    """The name a key's part means: itself in any case, or (written without its unit) the one
    name that is it plus a unit suffix (``temperature`` for ``temperature_c``)."""
    part = part.lower()
    if part in names:
        return part
    with_unit = [n for n in names if n.startswith(part + "_")]
    return with_unit[0] if len(with_unit) == 1 else None


def _config_field(cfg: Config, parts: list[str], text: str) -> tuple[str, type, Any]:
    """(the key in its TOML spelling, its type, the config's value) of a key of the config. A
    value 0 that means the value of another key (its field's ``zero`` is "as KEY", e.g.
    plant.c_dt's "as valve.c_dt") is that key's value, followed as far as it goes."""
    obj: Any = cfg
    tp: type = type(cfg)
    names: list[str] = []
    zero = None
    for i, part in enumerate(parts):
        fields = {toml_name(f): f for f in dataclasses.fields(obj)}
        name = _match(list(fields), part)
        if name is None:
            where = ".".join(names) or "the config"
            scalars = sorted(n for n, g in fields.items()
                             if not dataclasses.is_dataclass(field_type(g)))
            tables = sorted(n for n, g in fields.items()
                            if dataclasses.is_dataclass(field_type(g)))
            raise _bad(text, f"unknown key {'.'.join(parts)!r}; allowed in {where}: "
                       + ", ".join(scalars)
                       + (f"; its tables: {', '.join(tables)} ({where}.TABLE.KEY)"
                          if tables else ""))
        names.append(name)
        f = fields[name]
        tp, obj, zero = field_type(f), getattr(obj, f.name), f.metadata.get("zero")
        if dataclasses.is_dataclass(tp) and i == len(parts) - 1:
            key = ".".join(names)
            raise _bad(text, f"{key} is a table; allowed: one of its keys ({key}.KEY)")
    if tp not in (float, int, str):
        raise _bad(text, f"{'.'.join(names)} is true or false; allowed: a number or a word key")
    same_as = re.fullmatch(r"as ([a-z0-9_.]+)", zero or "")
    if obj == 0 and same_as:
        obj = _config_field(cfg, same_as.group(1).split("."), text)[2]
    return ".".join(names), tp, obj


def _key_type(cfg: Config, sc: Scenario, key: str, text: str) -> tuple[str, type, Any]:
    """(the key in its TOML spelling, its type, its value in the config or scenario). Also
    read: any case (``plant.C_dt``), an edge's table under ``plant.edges`` (``plant.edges.PA
    .underlap``), the scenario's load under ``scenario.load`` and a name without its unit
    (``oil.temperature``, ``scenario.load.relief_extend``)."""
    parts = key.split(".")
    section = parts[0].lower()
    if section == SCENARIO:
        rest = parts[2:] if len(parts) > 2 and parts[1].lower() == "load" else parts[1:]
        name = _match(SCENARIO_KEYS, rest[0]) if len(rest) == 1 else None
        if name is None:
            raise _bad(text, f"unknown scenario key {key!r}; allowed: "
                       + ", ".join(f"scenario.{k}" for k in SCENARIO_KEYS))
        return f"{SCENARIO}.{name}", float, getattr(sc, name)
    if section not in SECTIONS:
        names = {toml_name(f) for f in dataclasses.fields(cfg)}
        why = (f"{section}.* may not vary: the controller is generated once from the config "
               "and is the same in every case" if section in names else f"unknown key {key!r}")
        raise _bad(text, f"{why}; allowed: plant.KEY, oil.KEY or scenario.KEY")
    if section == "plant" and len(parts) > 2 and parts[1].lower() == "edges":
        parts = parts[:1] + parts[2:]
    return _config_field(cfg, [section, *parts[1:]], text)


def _number(text: str, arg: str) -> float:
    try:
        x = float(arg)
    except ValueError:
        x = math.nan
    if not math.isfinite(x):
        raise _bad(text, f"got {arg!r}; expected a finite number")
    return x


def parse_vary(text: str, cfg: Config, sc: Scenario) -> Vary:
    """One ``--vary KEY=DIST`` checked against the config's keys; an :class:`EhssError` naming
    what is wrong otherwise."""
    key, eq, dist_text = text.partition("=")
    key, dist_text = key.strip(), dist_text.strip()
    if not eq or not key:
        raise _bad(text, "expected KEY=DIST, e.g. plant.c_dt=pct(20)")
    key, tp, base = _key_type(cfg, sc, key, text)
    m = re.fullmatch(r"([a-z]+)\((.*)\)", dist_text)
    if not m or m.group(1) not in DISTRIBUTIONS:
        raise _bad(text, f"unknown distribution {dist_text!r}; allowed: "
                   + ", ".join(DISTRIBUTIONS.values()))
    dist = m.group(1)
    raw = [a.strip() for a in m.group(2).split(",")] if m.group(2).strip() else []
    if dist == "choice":
        if not raw or any(not a for a in raw):
            raise _bad(text, "choice needs one or more values, e.g. choice(paper,pcr)")
        if tp is str:
            return Vary(key, text, dist, tuple(raw), tp, base)
        return Vary(key, text, dist, tuple(_number(text, a) for a in raw), tp, base)
    if tp is str:
        raise _bad(text, f"{key} is a word ({base!r}); allowed: choice(x,y,...)")
    want = {"normal": 2, "uniform": 2, "pct": 1, "grid": 3}[dist]
    if len(raw) != want:
        raise _bad(text, f"{DISTRIBUTIONS[dist]} takes {want} number{'s' * (want > 1)}; "
                   f"got {len(raw)}")
    args = tuple(_number(text, a) for a in raw)
    if dist == "normal" and args[1] < 0:
        raise _bad(text, f"negative width: sigma = {raw[1]}; allowed: sigma >= 0")
    if dist in ("uniform", "grid") and args[1] < args[0]:
        raise _bad(text, f"negative width: b = {raw[1]} < a = {raw[0]}; allowed: a <= b")
    if dist == "pct":
        if args[0] < 0:
            raise _bad(text, f"negative width: p = {raw[0]}; allowed: p >= 0")
        if float(base) == 0.0:
            raise _bad(text, f"pct needs a value to vary about, and {key} is 0; give it in the "
                       "config or use uniform(a,b)")
    if dist == "grid":
        n = args[2]
        if n != int(n) or not 1 <= n <= GRID_MAX:
            raise _bad(text, f"grid size n = {raw[2]}; allowed: a whole number 1..{GRID_MAX}")
        args = (args[0], args[1], int(n))
    return Vary(key, text, dist, args, tp, base)


class NoEffectWarning(UserWarning):
    """A varied key that changes nothing in this config's cases."""


def _warn_no_effect(cfg: Config, varies: Sequence[Vary]) -> None:
    """The oil's temperature and viscosity law act only through the plant's viscosity (a
    Walther law, unless plant.nu_m2_s fixes it) and a scheduled compensator."""
    keys = {v.key for v in varies}
    if cfg.controller.oil_temp_schedule or keys & {"oil.viscosity.law", "plant.nu_m2_s"}:
        return
    if cfg.oil.viscosity.law == "walther" and not cfg.plant.nu:
        return
    for v in varies:
        if v.key == "oil.temperature_c" or v.key.startswith("oil.viscosity."):
            warnings.warn(NoEffectWarning(
                f"--vary {v.text}: {v.key} changes nothing in these cases: the plant's "
                "viscosity does not follow the oil (oil.viscosity.law is fixed, or "
                "plant.nu_m2_s is set) and the compensator is not scheduled; give the oil a "
                "walther law (docs/oil.md) to sweep its temperature"), stacklevel=3)


def parse_all(texts: Sequence[str], cfg: Config, sc: Scenario, n: int) -> list[Vary]:
    """Every ``--vary``, each key at most once; -n > 1 needs a random key to draw. A key that
    changes nothing in the cases is a :class:`NoEffectWarning`."""
    out: list[Vary] = []
    for t in texts:
        v = parse_vary(t, cfg, sc)
        if any(o.key == v.key for o in out):
            raise _bad(t, f"{v.key} is varied twice; allowed: one --vary per key")
        out.append(v)
    if n > 1 and out and all(v.is_grid for v in out):
        raise EhssError(f"-n {n}: every --vary is a grid, so the cases of a grid point would "
                        "all be the same; allowed: -n 1, or a random --vary")
    _warn_no_effect(cfg, out)
    return out


def draw_cases(varies: Sequence[Vary], n: int, seed: int) -> list[dict[str, Value]]:
    """The sampled values of every case, in case order (see the module docstring)."""
    grids = [v for v in varies if v.is_grid]
    points = list(itertools.product(*(v.grid_values() for v in grids)))
    total = len(points) * n
    rng = np.random.default_rng(seed)
    drawn = {v.key: v.draw(rng, total) for v in varies if not v.is_grid}
    cases = []
    for i in range(total):
        vals: dict[str, Value] = dict(zip((g.key for g in grids), points[i // n]))
        vals.update({k: d[i] for k, d in drawn.items()})
        cases.append({v.key: vals[v.key] for v in varies})
    return cases


def flow_table_sha256(cfg: Config) -> str | None:
    """The sha256 of the flow-test CSV ``plant.flow_table`` names (None: no table). The
    config's hash covers the path only, and every case reads the file."""
    if not cfg.plant.flow_table:
        return None
    path = input_path(cfg, cfg.plant.flow_table)
    try:
        return hashlib.sha256(path.read_bytes()).hexdigest()
    except OSError as e:
        raise EhssError(f"plant.flow_table: cannot read {path}: {e.strerror or e}") from None


def definition(scenario: Scenario, cfg: Config, varies: Sequence[Vary], n: int,
               seed: int) -> dict[str, Any]:
    """What makes the cases and their results: a resumed sweep must have the same."""
    return {"scenario": scenario.name,
            "scenario_values": json.loads(json.dumps(dataclasses.asdict(scenario))),
            "config_sha256": config_sha256(cfg), "flow_table_sha256": flow_table_sha256(cfg),
            "vary": [v.text for v in varies], "n": n, "seed": seed}


def definition_sha256(defn: dict[str, Any]) -> str:
    return hashlib.sha256(json.dumps(defn, sort_keys=True, separators=(",", ":"))
                          .encode()).hexdigest()


def difference(old: dict[str, Any], new: dict[str, Any]) -> str | None:
    """The first entry in which two definitions differ, said for the user (None: equal)."""
    for k in new:
        if old.get(k) != new[k]:
            what = {"scenario_values": "the scenario's values", "config_sha256":
                    "the config (sha256)", "flow_table_sha256":
                    "the contents of plant.flow_table (sha256)", "vary": "the --vary options",
                    "n": "-n", "seed": "--seed"}.get(k, k)
            return f"{what}: {json.dumps(old.get(k))} there, {json.dumps(new[k])} now"
    return None

"""Every config is refused with one line naming its key, or designed; the accepted ones
generate C that compiles, proves and runs.

The bulk: ``EHSS_CONFIG_FUZZ_N`` (10,000 in `make test`) configs mutated from the two examples
by a seeded generator (values scaled by powers of ten, limits and their neighbours, extremes,
log-uniform values inside the limits, wrong types, missing, unknown, renamed and doubled keys,
sections replaced, deep nesting, huge integers), every tenth one through TOML text, plus the
corpus of tricky TOML texts in tests/config_corpus.txt; each goes through
:func:`ehss.config.from_dict` (or :func:`~ehss.config.loads`), the fixed-point
design and the bus-load check of the generator (:func:`ehss.codegen.bus_check.check`).
Then a seeded sample of ``EHSS_CONFIG_FUZZ_BUILT`` (50) accepted ones, in a pool of
two processes: the generated C compiled with the strict flags (both arithmetic paths), the
verify check of `ehss verify` (the same check, on a reduced pressure grid of 4 p1 values
instead of 64: 1M vectors per config instead of 16.7M) and a short closed-loop simulation
(`ehss sim`'s :func:`~ehss.hil.sim.loop_stepped.simulate`, 60 control periods, the generated C
against the plant). `make fuzz` runs a larger version (more configs, more built).
"""

from __future__ import annotations

import concurrent.futures
import copy
import dataclasses
import math
import multiprocessing
import os
import random
import re
import tempfile
import tomllib
import traceback
import warnings
from pathlib import Path
from typing import Any, Callable

import pytest
import tomli_w

from ehss import config
from ehss.codegen import bus_check, reference
from ehss.config import Config
from ehss.codegen.design import design
from ehss.config.errors import BusLoadWarning, ConfigError, DeprecatedKeyWarning

from .conftest import CONFIGS

N_CONFIGS = int(os.environ.get("EHSS_CONFIG_FUZZ_N", "10000"))
N_BUILT = int(os.environ.get("EHSS_CONFIG_FUZZ_BUILT", "50"))
SEED = int(os.environ.get("EHSS_CONFIG_FUZZ_SEED", "20261215"))
CORPUS = Path(__file__).with_name("config_corpus.txt")
WHERE = "bench.toml"        # the name a TOML text is loaded under (its parse errors name it)

BASES = [tomllib.loads(p.read_text()) for _, p in sorted(CONFIGS.items())]
KEYS = list(reference.keys())
SCALAR_KEYS = {k.key: k for k in KEYS}
SECTIONS = sorted({k.key.rsplit(".", 1)[0] for k in KEYS if "." in k.key}
                  | {"sensors"})
# every dotted key a message may name: the keys, their old names, the sections
NAMEABLE = (set(SCALAR_KEYS) | {k.old for k in KEYS if k.old} | set(SECTIONS)
            | {"sensors"})
EXTREMES: tuple[Any, ...] = (0, -1, 1, 0.0, -0.0, 0.5, 1e-300, 5e-324, 1e300, 1.7e308, -1e308,
                             2 ** 31, 2 ** 32, 2 ** 63, 2 ** 64 + 1, -2 ** 63, math.nan,
                             math.inf, -math.inf)
WRONG: tuple[Any, ...] = ("x", "", True, False, [1, 2], [], {"a": 1}, {}, 1.5, 3)


# --------------------------------------------------------------------------------------------
# The mutations


def _table(d: dict[str, Any], dotted: str, create: bool = False) -> dict[str, Any] | None:
    for part in dotted.split("."):
        nxt = d.get(part)
        if nxt is None and create:
            nxt = d[part] = {}
        if not isinstance(nxt, dict):
            return None
        d = nxt
    return d


def _leaf(k: str) -> tuple[str, str]:
    sec, _, name = k.rpartition(".")
    return sec, name


def _value_inside(rng: random.Random, k: reference.Key) -> Any:
    """A value within the key's limits (log-uniform for positive ranges), or a choice."""
    meta = next(f.metadata for f in _fields_of(k))
    if meta.get("choices"):
        return rng.choice(meta["choices"])
    if k.type is bool:
        return rng.random() < 0.5
    if k.type is str:
        return rng.choice(["bench", "a", "Bench 3 v1.2+", "x" * 64])
    lo = meta.get("ge") if meta.get("ge") is not None else meta.get("gt")
    hi = meta.get("le") if meta.get("le") is not None else meta.get("lt")
    if lo is None or hi is None:
        return k.default if k.default is not dataclasses.MISSING else 1
    if lo > 0:
        v = math.exp(rng.uniform(math.log(lo), math.log(hi)))
    else:
        v = rng.uniform(lo, hi) if rng.random() < 0.3 else hi * 10 ** rng.uniform(-6, 0)
    return int(round(v)) if k.type is int else v


def _fields_of(k: reference.Key) -> list[dataclasses.Field[Any]]:
    cls: type = Config
    fields = []
    for part in k.key.split("."):
        f = next(f for f in dataclasses.fields(cls) if config.toml_name(f) == part)
        fields.append(f)
        cls = config.field_type(f)
    return fields[-1:]


def _edge(rng: random.Random, k: reference.Key) -> Any:
    meta = next(f.metadata for f in _fields_of(k))
    bounds = [meta[n] for n in ("gt", "ge", "lt", "le") if meta.get(n) is not None]
    if not bounds or k.type not in (int, float):
        return rng.choice(EXTREMES)
    b = rng.choice(bounds)
    if k.type is int:
        return b + rng.choice((-1, 0, 1))
    return b * rng.choice((1.0, 1 + 1e-12, 1 - 1e-12, 1 + 1e-6, 1 - 1e-6)) + \
        rng.choice((0.0, 0.0, 5e-324, -5e-324))


def _nested(rng: random.Random) -> Any:
    v: Any = 1
    for _ in range(rng.randint(5, 300)):
        v = [v] if rng.random() < 0.5 else {"a": v}
    return v


def _set_key(d: dict[str, Any], k: str, v: Any) -> None:
    sec, name = _leaf(k)
    t = _table(d, sec, create=True) if sec else d
    if t is not None:
        t[name] = v


def _present(d: dict[str, Any], k: reference.Key) -> tuple[dict[str, Any] | None, str | None]:
    """The table holding key k and the name it is written under there (new or old)."""
    sec, name = _leaf(k.key)
    t = _table(d, sec) if sec else d
    if t is None:
        return None, None
    if name in t:
        return t, name
    if k.old and _leaf(k.old)[1] in t:
        return t, _leaf(k.old)[1]
    return t, None


def mutate(rng: random.Random, d: dict[str, Any]) -> None:
    """One random mutation of the TOML document d, in place."""
    k = SCALAR_KEYS[rng.choice(sorted(SCALAR_KEYS))]
    t, name = _present(d, k)
    kind = rng.choices(["inside", "scale", "edge", "extreme", "wrong", "delete", "unknown",
                        "old", "both", "nested", "huge", "section"],
                       weights=[30, 12, 12, 6, 6, 4, 3, 6, 2, 2, 2, 3])[0]
    cur = t.get(name) if t is not None and name else k.default
    if kind == "inside":
        _set_key(d, k.key, _value_inside(rng, k))
    elif kind == "scale" and isinstance(cur, (int, float)) and not isinstance(cur, bool):
        e = rng.choice((-300, -30, -9, -6, -3, -2, -1, 1, 2, 3, 6, 9, 30, 300))
        if isinstance(cur, int):
            _set_key(d, k.key, cur * 10 ** e if e > 0 else cur // 10 ** -e)
        else:
            _set_key(d, k.key, cur * 10.0 ** e)
    elif kind == "edge":
        _set_key(d, k.key, _edge(rng, k))
    elif kind == "extreme":
        _set_key(d, k.key, rng.choice(EXTREMES))
    elif kind == "wrong":
        _set_key(d, k.key, rng.choice(WRONG))
    elif kind == "delete" and t is not None and name:
        del t[name]
    elif kind == "unknown":
        sec = rng.choice(["", *SECTIONS])
        tt = _table(d, sec, create=True) if sec else d
        if tt is not None:
            tt[rng.choice(["colour", "Cdt", "a\nb", "x" * 200, "P_s", "", " "])] = 1
    elif kind == "old" and k.old and t is not None and name and name != _leaf(k.old)[1]:
        t[_leaf(k.old)[1]] = t.pop(name)
    elif kind == "both" and k.old:
        _set_key(d, k.key, cur)
        _set_key(d, k.old, cur)
    elif kind == "nested":
        _set_key(d, k.key, _nested(rng))
    elif kind == "huge":
        _set_key(d, k.key, rng.choice((1, -1)) * 10 ** rng.randint(20, 6000))
    elif kind == "section":
        sec = rng.choice(SECTIONS)
        parent, _, leaf = sec.rpartition(".")
        tt = _table(d, parent) if parent else d
        if tt is not None:
            if rng.random() < 0.5:
                tt.pop(leaf, None)
            else:
                tt[leaf] = rng.choice((1, "x", [1], [{"a": 1}], True))


def configs(n: int, seed: int) -> list[dict[str, Any]]:
    rng = random.Random(seed)
    out = []
    for _ in range(n):
        d = copy.deepcopy(rng.choice(BASES))
        for _ in range(1 + min(int(rng.expovariate(0.7)), 6)):
            mutate(rng, d)
        out.append(d)
    return out


# --------------------------------------------------------------------------------------------
# Load and design


def names_a_key(e: ConfigError) -> bool:
    """The message is one line and starts with a dotted key the config has, or an unknown
    key (quoted when it is not a bare key) under a section it has."""
    if "\n" in str(e) or len(str(e)) > 600 or not str(e).startswith(e.key + ": "):
        return False
    if e.key in NAMEABLE or (e.key == WHERE and "not valid TOML" in str(e)):
        return True
    m = re.fullmatch(r'(?:(.*)\.)?("[^"\n]*"|[A-Za-z0-9_-]{1,64})', e.key)
    return bool(m) and "unknown key" in str(e) and (m.group(1) or "") in NAMEABLE | {""}


def load_and_design(load: Callable[[], Config]) -> tuple[str, Any]:
    """("ok", config), ("refused", error) or ("bug", traceback)."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", DeprecatedKeyWarning)
            warnings.simplefilter("ignore", BusLoadWarning)
            cfg = load()
            design(cfg)
            bus_check.check(cfg)
    except ConfigError as e:
        return ("refused", e) if names_a_key(e) else ("bug", f"badly named: {e!s:.300}")
    except Exception:   # noqa: BLE001 - any other exception is what this test looks for
        return "bug", traceback.format_exc(limit=6)
    return "ok", cfg


def _via_toml(d: dict[str, Any]) -> Callable[[], Config] | None:
    try:
        text = tomli_w.dumps(d)
    except (TypeError, ValueError, RecursionError):
        return None
    return lambda: config.loads(text, WHERE)


def corpus() -> list[tuple[str, Callable[[], Config]]]:
    """The corpus entries: ``### full: name`` texts loaded as files, ``### patch: name``
    fragments merged into examples/bench.toml."""
    out: list[tuple[str, Callable[[], Config]]] = []
    parts = re.split(r"^### (full|patch): (.*)$", CORPUS.read_text(encoding="utf-8"),
                     flags=re.M)
    for kind, name, body in zip(parts[1::3], parts[2::3], parts[3::3]):
        text = body.strip("\n") + "\n"
        if kind == "full":
            out.append((name, lambda t=text: config.loads(t, WHERE)))
        else:
            d = copy.deepcopy(BASES[0])
            for sec, table in tomllib.loads(text).items():
                if isinstance(table, dict) and isinstance(d.get(sec), dict):
                    d[sec].update(table)
                else:
                    d[sec] = table
            out.append((name, lambda d=d: config.from_dict(d)))
    return out


def test_corpus_is_refused_or_designed() -> None:
    entries = corpus()
    assert len(entries) >= 40
    results = {name: load_and_design(f) for name, f in entries}
    bugs = {n: r[1] for n, r in results.items() if r[0] == "bug"}
    assert not bugs, "\n\n".join(f"{n}:\n{b}" for n, b in list(bugs.items())[:5])
    # the filing session's cases are refused, each naming its key
    for name, key in (("p1 margin beyond int32", "controller.p1_margin_pa"),
                      ("a 1e300 m spool (old name)", "valve.x_max_m"),
                      ("a 1e-300 s sample period", "controller.sample_period_s"),
                      ("a bore of 1.8e308 m", "cylinder.bore_m"),
                      ("a bulk modulus of 5e-324 Pa", "oil.bulk_modulus_pa"),
                      ("a 1 Hz core clock", "firmware.core_hz"),
                      ("deep nesting", WHERE), ("a 5000-digit integer", WHERE)):
        status, e = results[name]
        assert status == "refused" and e.key == key, (name, status, str(e))


@pytest.fixture(scope="module")
def bulk() -> dict[str, Any]:
    """The mutated configs through load and design: counts, bugs, accepted configs and the
    keys the refusals named."""
    counts = {"ok": 0, "refused": 0, "bug": 0}
    bugs: list[str] = []
    accepted: list[Config] = []
    keys: set[str] = set()
    for i, d in enumerate(configs(N_CONFIGS, SEED)):
        via = _via_toml(d) if i % 10 == 0 else None
        status, what = load_and_design(via or (lambda d=d: config.from_dict(d)))
        counts[status] += 1
        if status == "bug":
            bugs.append(what)
        elif status == "ok":
            accepted.append(what)
        else:
            keys.add(what.key)
    return dict(counts=counts, bugs=bugs, accepted=accepted, keys=keys)


def test_mutated_configs_are_refused_with_their_key_or_designed(bulk: dict[str, Any]) -> None:
    assert sum(bulk["counts"].values()) == N_CONFIGS
    assert not bulk["bugs"], (f"{len(bulk['bugs'])} of {N_CONFIGS}:\n\n"
                              + "\n\n".join(bulk["bugs"][:5]))
    # the generator reaches both outcomes, and refusals name many different keys
    assert bulk["counts"]["ok"] >= N_BUILT and bulk["counts"]["refused"] >= N_CONFIGS // 4
    assert len(bulk["keys"]) >= 60, sorted(bulk["keys"])


# --------------------------------------------------------------------------------------------
# A sample of the accepted ones: compile, verify, simulate


def prove(d: dict[str, Any]) -> str | None:
    """Generate, compile strictly (both paths), verify on a reduced grid and simulate 60
    periods; None, or what went wrong (a traceback or the failed table)."""
    try:
        from ehss.codegen.build import Flavor, compile_objects
        from ehss.codegen.cache import generated_dir
        from ehss.codegen.host import HostController
        from ehss.codegen.verify import envelope, pressure_grid
        from ehss.hil.sim.loop_stepped import simulate
        from ehss.hil.sim.controllers import make_controller
        from ehss.hil.sim.scenarios import Scenario

        cfg = config.from_dict(d)
        dz = design(cfg)
        gen = generated_dir(cfg)
        with tempfile.TemporaryDirectory() as tmp:
            narrow = Path(tmp) / "ehss_ctrl_narrow.c"
            narrow.write_text('#define EHSS_NARROW_ARITH 1\n#include "ehss_ctrl.c"\n')
            # ehss_ctrl.c itself is compiled with the same flags by the host build below
            compile_objects([gen / "ehss_can.c", narrow], [gen], Path(tmp), Flavor())
        host = HostController(cfg)
        rep = envelope(dz, host.compensate, pressure_grid(dz, n_p1=4))
        if not rep.ok:
            return f"verify failed:\n{rep.table()}"
        T, stroke = cfg.controller.sample_period_s, cfg.cylinder.stroke
        sc = Scenario(name="property", kind="sine", center_m=stroke / 2,
                      amplitude_m=stroke / 10, frequency_hz=1.0 / (50 * T), periods=1.0,
                      settle_s=10 * T)
        rec = simulate(cfg, sc, compensator=True, ctrl=make_controller(cfg, "fixed"))
        bad = [k for k, v in rec.summary.items()
               if isinstance(v, float) and not math.isfinite(v)]
        if bad:
            return f"simulation summary not finite: {bad}"
    except Exception:   # noqa: BLE001 - reported with the config
        return traceback.format_exc(limit=8)
    return None


def test_accepted_configs_compile_verify_and_simulate(bulk: dict[str, Any]) -> None:
    rng = random.Random(SEED + 1)
    unique = list({config.config_sha256(c): c for c in bulk["accepted"]}.values())
    sample = rng.sample(unique, N_BUILT)
    docs = [config.to_dict(c) for c in sample]
    ctx = multiprocessing.get_context("spawn")
    with concurrent.futures.ProcessPoolExecutor(max_workers=2, mp_context=ctx) as pool:
        problems = [(d, p) for d, p in zip(docs, pool.map(prove, docs)) if p is not None]
    assert not problems, f"{len(problems)} of {len(docs)}; the first:\n" + \
        tomli_w.dumps(problems[0][0]) + "\n" + problems[0][1]

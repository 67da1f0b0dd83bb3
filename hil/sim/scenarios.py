"""Scenarios: what a run does, as data (``hil/sim/scenarios/<name>.toml`` bundled, or any TOML
file given by path), documented key by key in docs/scenarios.md.

Kinds:

``sine``    the P position loop tracks ``center_m + amplitude_m sin(2 pi frequency_hz t)`` for
            ``periods`` periods;
``step``    the reference steps from ``from_m`` to ``to_m`` at ``step_at_s``, recorded for
            ``duration_s``;
``move``    point-to-point moves through ``positions_m`` under the limits ``velocity_m_s``,
            ``acceleration_m_s2`` and (optionally) ``jerk_m_s3``, ``dwell_s`` at each point, the
            sequence run ``repeat`` times (:mod:`ehss.hil.sim.move_plan`);
``profile`` a reference recorded on a machine: the CSV ``profile_file`` with the columns
            ``t_s,ref_m`` and optionally ``force_n``, linearly interpolated on the control
            period (:mod:`ehss.hil.sim.profile_file`);
``steady``  the valve test of the paper's Figs. 3-9: for every demanded opening in ``inputs``
            and valve drop in ``dps_pa`` the valve command is held (through the compensator when
            it is on) while the bench trims the load force until the active edge sees that drop;
            the flow is measured from the piston velocity over the last ``measure_s`` of
            ``hold_s``.

The first four are position-loop runs: the reference is held at its start for ``settle_s``
(not recorded), then recorded from t = 0. Their load is any sum of the load cylinder's relief
valves (``relief_extend_pa`` resists driving out, ``relief_retract_pa`` driving in), a constant
``force_n``, a spring (``spring_n_m`` about ``spring_free_m``) and a force profile
(``force_profile``, a CSV ``t_s,force_n``, or the ``force_n`` column of a profile); every force
is positive where it opposes extension (:meth:`Scenario.force_at`). Their oil may follow a
temperature profile: ``oil_temp_start_c`` (degC) at the start of the run (the start of
settling), warming or cooling linearly to ``oil_temp_end_c`` at its end (:attr:`Scenario.run_s`);
with only the start, the oil stays there; without either it stays at the config's
``oil.temperature_c``. The plant follows it (:mod:`ehss.hil.sim.plant`).

A scenario is named by its file stem (``sine-heavy-load``) or given as a path to a TOML file
(a regular file of at most 1 MiB); file paths inside it are relative to its folder. Unknown
keys, missing keys and bad values are an :class:`~ehss.config.errors.EhssError` naming them.
The work a scenario asks for is bounded (:func:`check_work`): at most :data:`RUN_S_MAX`
simulated seconds a run (settling and the loop's run, a steady test's points times
``hold_s``; a run's records take about 0.2 MB a simulated second, docs/limits.md) and
:data:`POINTS_MAX` points of a steady test.
"""

from __future__ import annotations

import bisect
import math
import tomllib
from dataclasses import dataclass, field, fields, replace
from functools import cached_property
from pathlib import Path
from typing import Any

from ehss.config import Oil
from ehss.config.errors import EhssError, InputFileError
from ehss.config.files import SCENARIO_BYTES_MAX, read_text
from ehss.config.resources import package_dir

from .move_plan import Plan, plan
from .profile_file import read_series

SCENARIO_DIR = package_dir("ehss.hil.sim") / "scenarios"
RUN_S_MAX = 1000.0      # simulated seconds a run: its records take ~0.2 GB (docs/limits.md)
POINTS_MAX = 10_000     # (input, drop) points of a steady test

LOOP_KINDS = ("sine", "step", "move", "profile")     # runs of the position loop
KINDS = (*LOOP_KINDS, "steady")
_RELIEF = {"relief_extend_pa", "relief_retract_pa", "force_n"}
_LOADS = _RELIEF | {"spring_n_m", "spring_free_m", "force_profile"}
_OIL = {"oil_temp_start_c", "oil_temp_end_c"}
_LOOP = {"kind", "description", "settle_s"} | _LOADS | _OIL
_KEYS = {
    "sine": _LOOP | {"center_m", "amplitude_m", "frequency_hz", "periods"},
    "step": _LOOP | {"from_m", "to_m", "step_at_s", "duration_s"},
    "move": _LOOP | {"positions_m", "velocity_m_s", "acceleration_m_s2", "jerk_m_s3", "dwell_s",
                     "repeat"},
    "profile": _LOOP | {"profile_file"},
    "steady": {"kind", "description", "center_m", "inputs", "dps_pa", "hold_s", "measure_s"}
    | _RELIEF,
}
_REQUIRED = {
    "sine": {"amplitude_m", "frequency_hz", "periods", "center_m"},
    "step": {"from_m", "to_m", "duration_s"},
    "move": {"positions_m", "velocity_m_s", "acceleration_m_s2"},
    "profile": {"profile_file"},
    "steady": {"inputs", "dps_pa", "center_m"},
}
# a profile's temperatures lie where the config's oil.temperature_c may
_OIL_TEMP = next(f for f in fields(Oil) if f.name == "temperature_c").metadata
OIL_TEMP_MIN_C, OIL_TEMP_MAX_C = float(_OIL_TEMP["ge"]), float(_OIL_TEMP["le"])
MAX_REPEAT = 1000       # the most repeats of a move sequence
MAX_POINTS = 1000       # the most points of a move


@dataclass(frozen=True)
class Scenario:
    name: str
    kind: str
    description: str = ""
    center_m: float = 0.1
    relief_extend_pa: float = 0.0
    relief_retract_pa: float = 0.0
    force_n: float = 0.0
    spring_n_m: float = 0.0               # spring rate (N/m) ...
    spring_free_m: float | None = None    # ... free at this position (None: the start)
    load_t_s: tuple[float, ...] = field(default_factory=tuple)      # force profile: times ...
    load_force_n: tuple[float, ...] = field(default_factory=tuple)  # ... and forces
    force_profile: str = ""               # the file the force profile came from ("": none)
    settle_s: float = 1.0
    oil_temp_start_c: float | None = None   # None: the config's oil.temperature_c
    oil_temp_end_c: float | None = None     # None: as the start (no change)
    # sine
    amplitude_m: float = 0.0
    frequency_hz: float = 0.0
    periods: float = 0.0
    # step
    from_m: float = 0.0
    to_m: float = 0.0
    step_at_s: float = 0.0
    # step, move, profile: the recorded time (a step's duration_s; a move's and a profile's
    # from their plan and file)
    length_s: float = 0.0
    # move
    positions_m: tuple[float, ...] = field(default_factory=tuple)
    velocity_m_s: float = 0.0
    acceleration_m_s2: float = 0.0
    jerk_m_s3: float = 0.0                # 0: no jerk limit
    dwell_s: float = 0.5
    repeat: int = 1
    # profile (times from its first row)
    profile_file: str = ""
    profile_t_s: tuple[float, ...] = field(default_factory=tuple)
    profile_ref_m: tuple[float, ...] = field(default_factory=tuple)
    # steady
    inputs: tuple[float, ...] = field(default_factory=tuple)
    dps_pa: tuple[float, ...] = field(default_factory=tuple)
    hold_s: float = 1.0
    measure_s: float = 0.3

    @property
    def loop(self) -> bool:
        """Whether this is a run of the position loop (every kind but steady)."""
        return self.kind in LOOP_KINDS

    @property
    def start_m(self) -> float:
        """The reference before and at t = 0 (where the plant starts)."""
        if self.kind == "step":
            return self.from_m
        if self.kind == "move":
            return self.positions_m[0]
        if self.kind == "profile":
            return self.profile_ref_m[0]
        return self.center_m

    @property
    def duration_s(self) -> float:
        """Recorded time of a position-loop run (s)."""
        if self.kind == "sine":
            return self.periods / self.frequency_hz
        return self.length_s if self.loop else 0.0

    @property
    def run_s(self) -> float:
        """Simulated time of a position-loop run, settling included (s): the span of the oil's
        temperature profile."""
        return self.settle_s + self.duration_s if self.loop else 0.0

    def oil_temp_profile(self, default_c: float) -> tuple[float, float]:
        """(start, end) oil temperature of the run (degC); ``default_c`` where not given."""
        start = default_c if self.oil_temp_start_c is None else self.oil_temp_start_c
        return start, start if self.oil_temp_end_c is None else self.oil_temp_end_c

    @cached_property
    def plan(self) -> Plan:
        """A move's plan (:mod:`ehss.hil.sim.move_plan`)."""
        return plan(self.positions_m, velocity=self.velocity_m_s,
                    acceleration=self.acceleration_m_s2,
                    jerk=self.jerk_m_s3 if self.jerk_m_s3 > 0.0 else math.inf,
                    dwell_s=self.dwell_s, repeat=self.repeat)

    def reference(self, t: float) -> float:
        """Position reference (m) at recorded time t (t < 0: settling, held at the start)."""
        if t <= 0.0 or not self.loop:
            return self.start_m
        if self.kind == "sine":
            return self.center_m + self.amplitude_m * math.sin(
                2.0 * math.pi * self.frequency_hz * t)
        if self.kind == "step":
            return self.to_m if t >= self.step_at_s else self.from_m
        if self.kind == "move":
            return self.plan.position(t)
        return _interp(self.profile_t_s, self.profile_ref_m, t)

    @property
    def varying_load(self) -> bool:
        """Whether the load force changes during the run (a spring or a force profile)."""
        return self.spring_n_m != 0.0 or bool(self.load_t_s)

    def force_at(self, t: float, y: float) -> float:
        """The external force (N, positive opposes extension) at recorded time t and piston
        position y: the constant force, the spring's k (y - y_free) and the force profile
        (linear between its rows, held at its first and last value outside them)."""
        f = self.force_n
        if self.spring_n_m:
            free = self.start_m if self.spring_free_m is None else self.spring_free_m
            f += self.spring_n_m * (y - free)
        if self.load_t_s:
            f += _interp(self.load_t_s, self.load_force_n, t)
        return f

    def with_(self, **changes: Any) -> "Scenario":
        """A modified copy (e.g. fewer periods for a quick test)."""
        return replace(self, **changes)


def _interp(ts: tuple[float, ...], vs: tuple[float, ...], t: float) -> float:
    """vs at t, linear between the rows of ts, held at the first and last value outside."""
    if t <= ts[0]:
        return vs[0]
    if t >= ts[-1]:
        return vs[-1]
    i = bisect.bisect_right(ts, t) - 1
    f = (t - ts[i]) / (ts[i + 1] - ts[i])
    return vs[i] + f * (vs[i + 1] - vs[i])


def available(kind: str | None = None) -> list[str]:
    """The bundled scenarios' names (of that kind only, given one)."""
    return sorted(p.stem for p in SCENARIO_DIR.glob("*.toml")
                  if kind is None or tomllib.loads(p.read_text()).get("kind") == kind)


def bundled() -> list[tuple[str, str, str]]:
    """(name, kind, description) of every bundled scenario, by name."""
    out = []
    for name in available():
        data = tomllib.loads((SCENARIO_DIR / f"{name}.toml").read_text())
        out.append((name, str(data.get("kind", "")), str(data.get("description", ""))))
    return out


def _number(name: str, key: str, v: Any, *, gt: float | None = None,
            ge: float | None = None, le: float | None = None) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise EhssError(f"scenario {name}: {key}: got {v!r}; expected a finite number")
    if gt is not None and not v > gt:
        raise EhssError(f"scenario {name}: {key}: got {v!r}; allowed: > {gt:g}")
    if ge is not None and not v >= ge:
        raise EhssError(f"scenario {name}: {key}: got {v!r}; allowed: >= {ge:g}")
    if le is not None and not v <= le:
        raise EhssError(f"scenario {name}: {key}: got {v!r}; allowed: <= {le:g}")
    return float(v)


def _within(name: str, key: str, lo_m: float, hi_m: float, stroke_m: float | None) -> None:
    """The motion lo_m..hi_m inside the stroke."""
    if stroke_m is not None and (lo_m < 0.0 or hi_m > stroke_m):
        raise EhssError(f"scenario {name}: {key}: the motion {lo_m:g}..{hi_m:g} m leaves the "
                        f"stroke; allowed: within 0..{stroke_m:g} m (cylinder.stroke)")


def _file(name: str, key: str, v: Any, base_dir: Path | None) -> Path:
    if not isinstance(v, str) or not v.strip():
        raise EhssError(f"scenario {name}: {key}: got {v!r}; expected the path of a CSV file")
    p = Path(v)
    return p if p.is_absolute() or base_dir is None else base_dir / p


# numbers by kind of bound: > 0, >= 0, any finite
_POSITIVE = {"amplitude_m", "frequency_hz", "periods", "hold_s", "measure_s", "duration_s",
             "velocity_m_s", "acceleration_m_s2", "jerk_m_s3"}
_NONNEG = {"relief_extend_pa", "relief_retract_pa", "settle_s", "center_m", "from_m", "to_m",
           "step_at_s", "dwell_s", "spring_n_m"}
_ANY = {"force_n", "spring_free_m"}


def from_dict(name: str, data: dict[str, Any], stroke_m: float | None = None,
              base_dir: Path | None = None) -> Scenario:
    """Validate a parsed scenario table (file paths relative to ``base_dir``, default the
    working folder)."""
    kind = data.get("kind")
    if kind not in _KEYS:
        raise EhssError(f"scenario {name}: kind: got {kind!r}; allowed: "
                        f"{', '.join(map(repr, KINDS))}")
    for k in data:
        if k not in _KEYS[kind]:
            raise EhssError(f"scenario {name}: {k}: unknown key; allowed for kind {kind!r}: "
                            f"{', '.join(sorted(_KEYS[kind]))}")
    for k in sorted(_REQUIRED[kind]):
        if k not in data:
            raise EhssError(f"scenario {name}: {k}: missing (required for kind {kind!r})")
    kw: dict[str, Any] = {"name": name, "kind": kind}
    if "description" in data:
        if not isinstance(data["description"], str):
            raise EhssError(f"scenario {name}: description: expected a string")
        kw["description"] = data["description"]
    for k in _POSITIVE | _NONNEG | _ANY:
        if k in data:
            kw[k] = _number(name, k, data[k], gt=0.0 if k in _POSITIVE else None,
                            ge=0.0 if k in _NONNEG else None)
    if "duration_s" in kw:
        kw["length_s"] = _number(name, "duration_s", kw.pop("duration_s"), le=RUN_S_MAX)
    if "oil_temp_end_c" in data and "oil_temp_start_c" not in data:
        raise EhssError(f"scenario {name}: oil_temp_end_c: given without oil_temp_start_c; "
                        "allowed: both (a profile), only the start (a constant) or neither")
    for k in ("oil_temp_start_c", "oil_temp_end_c"):
        if k in data:
            v = _number(name, k, data[k])
            if not OIL_TEMP_MIN_C <= v <= OIL_TEMP_MAX_C:
                raise EhssError(f"scenario {name}: {k}: got {v:g} degC; allowed: "
                                f"{OIL_TEMP_MIN_C:g} to {OIL_TEMP_MAX_C:g} degC (as "
                                "oil.temperature_c)")
            kw[k] = v
    for k, lo, hi in (("inputs", -1.0, 1.0), ("dps_pa", 0.0, math.inf)):
        if k in data:
            vals = data[k]
            if not isinstance(vals, list) or not vals:
                raise EhssError(f"scenario {name}: {k}: expected a non-empty list of numbers")
            out = tuple(_number(name, f"{k}[{i}]", v) for i, v in enumerate(vals))
            bad = [v for v in out if not (lo <= v <= hi) or (k == "dps_pa" and v <= 0)]
            if bad:
                allowed = "-1 <= u <= 1" if k == "inputs" else "dp > 0 Pa"
                raise EhssError(f"scenario {name}: {k}: got {bad[0]!r}; allowed: {allowed}")
            kw[k] = out
    if kind == "move":
        _move(name, data, kw)
    if kind == "profile":
        path = _file(name, "profile_file", data["profile_file"], base_dir)
        cols = read_series(path, f"scenario {name}: profile_file", ("t_s", "ref_m"),
                           ("force_n",))
        t0 = cols["t_s"][0]
        ts = tuple(t - t0 for t in cols["t_s"])
        kw.update(profile_file=str(data["profile_file"]), profile_t_s=ts,
                  profile_ref_m=cols["ref_m"], length_s=_number(
                      name, "profile_file (its time span)", ts[-1], le=RUN_S_MAX))
        if "force_n" in cols:
            if "force_profile" in data:
                raise EhssError(f"scenario {name}: force_profile: given with a force_n column "
                                "in profile_file; allowed: one force profile")
            kw.update(load_t_s=ts, load_force_n=cols["force_n"])
    if "force_profile" in data:
        path = _file(name, "force_profile", data["force_profile"], base_dir)
        cols = read_series(path, f"scenario {name}: force_profile", ("t_s", "force_n"))
        kw.update(force_profile=str(data["force_profile"]), load_t_s=cols["t_s"],
                  load_force_n=cols["force_n"])
    if kind == "step":
        if kw.get("step_at_s", 0.0) >= kw["length_s"]:
            raise EhssError(f"scenario {name}: step_at_s: got {kw.get('step_at_s', 0.0):g} s "
                            f"with duration_s = {kw['length_s']:g} s; allowed: step_at_s < "
                            "duration_s")
        if kw["from_m"] == kw["to_m"]:
            raise EhssError(f"scenario {name}: to_m: equal to from_m ({kw['to_m']:g} m); "
                            "allowed: a step of some size")
    sc = check_work(Scenario(**kw))
    if sc.kind == "steady" and sc.measure_s >= sc.hold_s:
        raise EhssError(f"scenario {name}: measure_s: got {sc.measure_s:g} s with hold_s = "
                        f"{sc.hold_s:g} s; allowed: measure_s < hold_s")
    if sc.kind == "sine":
        _within(name, "center_m/amplitude_m", sc.center_m - sc.amplitude_m,
                sc.center_m + sc.amplitude_m, stroke_m)
        if sc.duration_s > RUN_S_MAX:
            raise EhssError(f"scenario {name}: periods: {sc.duration_s:g} s of sine; allowed: "
                            f"at most {RUN_S_MAX:g} s")
    elif sc.kind == "step":
        _within(name, "from_m/to_m", min(sc.from_m, sc.to_m), max(sc.from_m, sc.to_m), stroke_m)
    elif sc.kind == "move":
        _within(name, "positions_m", min(sc.positions_m), max(sc.positions_m), stroke_m)
        if sc.plan.duration > RUN_S_MAX:
            raise EhssError(f"scenario {name}: repeat: the moves take {sc.plan.duration:g} s; "
                            f"allowed: at most {RUN_S_MAX:g} s")
        sc = sc.with_(length_s=sc.plan.duration)
    elif sc.kind == "profile":
        _within(name, "profile_file ref_m", min(sc.profile_ref_m), max(sc.profile_ref_m),
                stroke_m)
    else:
        _within(name, "center_m", sc.center_m, sc.center_m, stroke_m)
    return sc


def _move(name: str, data: dict[str, Any], kw: dict[str, Any]) -> None:
    """The move's points and repeat into kw."""
    pts = data["positions_m"]
    if not isinstance(pts, list) or not 2 <= len(pts) <= MAX_POINTS:
        raise EhssError(f"scenario {name}: positions_m: expected a list of 2..{MAX_POINTS} "
                        "positions (m), the first the start")
    kw["positions_m"] = tuple(_number(name, f"positions_m[{i}]", v, ge=0.0)
                              for i, v in enumerate(pts))
    if "repeat" in data:
        r = data["repeat"]
        if isinstance(r, bool) or not isinstance(r, int) or not 1 <= r <= MAX_REPEAT:
            raise EhssError(f"scenario {name}: repeat: got {r!r}; allowed: a whole number "
                            f"1..{MAX_REPEAT}")
        kw["repeat"] = r


def check_work(sc: Scenario) -> Scenario:
    """``sc`` once the work it asks for is within the bounds (see the module docstring)."""
    points = len(sc.inputs) * len(sc.dps_pa)
    if sc.kind == "steady" and points > POINTS_MAX:
        raise EhssError(f"scenario {sc.name}: inputs x dps_pa: {points} points; allowed: at "
                        f"most {POINTS_MAX}")
    work_s = points * sc.hold_s if sc.kind == "steady" else sc.run_s
    if not work_s <= RUN_S_MAX:
        what = {"steady": "points x hold_s",
                "sine": "settle_s + periods / frequency_hz"}.get(sc.kind, "settle_s + its run")
        raise EhssError(f"scenario {sc.name}: {what}: a run of {work_s:g} simulated seconds; "
                        f"allowed: at most {RUN_S_MAX:g} s")
    return sc


def load(name_or_path: str, stroke_m: float | None = None) -> Scenario:
    """A scenario by name (``hil/sim/scenarios/<name>.toml``) or by path to a TOML file."""
    p = Path(name_or_path)
    if p.suffix == ".toml" and p.exists():
        path, name = p, p.stem
    else:
        path, name = SCENARIO_DIR / f"{name_or_path}.toml", str(name_or_path)
        if not path.exists():
            raise EhssError(f"scenario: got {name_or_path!r}; allowed: "
                            f"{', '.join(available())} or a path to a .toml file")
    try:
        data = tomllib.loads(read_text(path, SCENARIO_BYTES_MAX))
    except InputFileError as e:
        raise EhssError(f"scenario {name}: {e}") from None
    except (tomllib.TOMLDecodeError, RecursionError) as e:
        raise EhssError(f"scenario {name}: cannot read {path}: "
                        f"{str(e)[:200] if str(e) else 'nested too deeply'}") from None
    return from_dict(name, data, stroke_m, path.parent)

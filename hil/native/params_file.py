"""The native plant's parameter file: what the executable needs to know about one run.

:func:`params_text` writes it in the format of ``hil/native/plant_params.h``: one number a line,
the count in the header (:data:`FILE_FIELDS` names them), then the table of the edges of law
table (``TABLE_N`` numbers, the last field says how many); the C refuses any other file with one
line and exit status 2.

The fields here are the one definition of the file's layout: the C reader includes
``plant_params_fields.h``, which :func:`header_text` writes from them (``python -m
ehss.hil.native.params_file`` rewrites it; a test checks that the file in the package is current).
"""

from __future__ import annotations

import math
from pathlib import Path

from ehss.codegen.protocol import Codec
from ehss.config import Config
from ehss.config.errors import EhssError
from ehss.config.resources import package_dir

from ..sim.plant import Plant
from ..sim.plant_layout import PARAMS, STATE, rewrite_header
from ..sim.scenarios import Scenario
from .plant_pdos import pdo_layout

MAGIC, VERSION = "ehss-plant-params", 4
# (name, meaning) of the fields after PARAMS and the initial state, in order (C: EHSS_PF_<name>)
TAIL_FIELD_MEANINGS = (
    ("P_LSB_PA", "pressure sensor LSB, Pa"),
    ("P_MAX_COUNTS", "pressure sensor full scale, counts"),
    ("X_LSB_M", "position sensor LSB, m"),
    ("X_MAX_COUNTS", "position sensor full scale, counts"),
    ("PERIOD_S", "control period, s"),
    ("SUBSTEPS", "RK4 steps per period (Plant.substeps)"),
    ("STEP_H_S", "RK4 step, s: period / substeps as the host computed it"),
    ("MODE", "0 lockstep, 1 real time"),
    ("PERIODS", "lockstep: periods to serve; real time: on the clock"),
    ("PEER_TIMEOUT_S", "silence that means a lost peer, s (0: never, --no-bus)"),
    ("START_DELAY_S", "real time: first period this long after \"ready\", s"),
    ("END_GRACE_S", "real time: wait this long for the last command, s"),
    ("COMMAND_TIMEOUT_PERIODS", "periods without a valid command before fail-safe"),
    ("FAILSAFE_OPENING", "the valve's fail-safe opening, fraction of L, -1..1"),
    ("PS_START_BIT", "EHSS_Sensor's P_S field: first bit (out-of-range fault)"),
    ("PS_BITS", "and its width"),
    ("CO_SYNC_COB", "COB-ID of SYNC, 0: not a CANopen run (plant_canopen.h; all 0 for ehss)"),
    ("CO_SETPOINT_COB", "the master's set-point PDO: a period begins"),
    ("CO_COMMAND_COB", "the device's PDO with the valve command (0x2110.1)"),
    ("CO_COMMAND_AT", "byte offset of the valve command in it"),
    ("CO_SENSOR_COB_1", "first sensor PDO the plant sends (0: none)"),
    ("CO_SENSOR_MAP_1", "its objects: code j (PLANT_CO_*) at bits 3j..3j+2"),
    ("CO_SENSOR_COB_2", "second sensor PDO (0: none)"),
    ("CO_SENSOR_MAP_2", "its objects"),
    ("CO_SENSOR_COB_3", "third sensor PDO (0: none)"),
    ("CO_SENSOR_MAP_3", "its objects"),
    ("TABLE_N", "numbers in the table, 0..EHSS_PLANT_TABLE_MAX"))
TAIL_FIELDS = tuple(n for n, _ in TAIL_FIELD_MEANINGS)
FILE_FIELDS = (*(f"param {p}" for p in PARAMS), *(f"state {s}" for s in STATE), *TAIL_FIELDS)

HEADER = "plant_params_fields.h"


def params_text(cfg: Config, sc: Scenario | None, *, mode: str, periods: int,
                peer_timeout_s: float, period_s: float | None = None,
                start_delay_s: float = 0.01, end_grace_s: float | None = None) -> str:
    """The parameter file of the run: the plant exactly as :class:`ehss.hil.sim.plant.Plant` sets it
    up for ``sc`` (PARAMS with the scenario's load, the initial state), the sensor scaling, the
    period split into RK4 steps as ``Plant.step`` splits it, mode, periods and timeouts, the
    valve's command timeout and fail-safe opening, where P_S lies in EHSS_Sensor (for the
    out-of-range fault), the PDOs of a CANopen run (:func:`~ehss.hil.native.plant_pdos.
    pdo_layout`; 0 for the ehss profile), then the table (the flow grids of the edges of law
    table)."""
    if mode not in ("lockstep", "realtime"):
        raise EhssError(f"native plant mode: got {mode!r}; allowed: lockstep, realtime")
    plant = Plant(cfg, sc, backend="numpy")       # set-up only: PARAMS and the initial state
    T = cfg.controller.sample_period_s if period_s is None else period_s
    n = plant.substeps(T)
    pz, xz = cfg.sensors.pressure, cfg.sensors.position
    grace = min(0.05, 20 * T) if end_grace_s is None else end_grace_s
    ps = next(s for s in Codec(cfg).specs["sensor"].signals if s.name == "P_S")
    values = [*plant.params.vector(), *plant.state.tolist(), pz.lsb_pa, pz.max_counts, xz.lsb_m,
              xz.max_counts, T, n, T / n, 0 if mode == "lockstep" else 1, periods,
              peer_timeout_s, start_delay_s, grace, cfg.plant.command_timeout_periods,
              cfg.plant.failsafe_opening, ps.start, ps.length, *pdo_layout(cfg).fields(),
              len(plant.params.table)]
    assert len(values) == len(FILE_FIELDS)
    table = plant.params.table.tolist()
    names = [*FILE_FIELDS, *(f"table[{i}]" for i in range(len(table)))]
    lines = [f"{MAGIC} {VERSION} {len(names)}"]
    for name, v in zip(names, values + table):
        x = float(v)
        if not math.isfinite(x):
            raise EhssError(f"native plant: {name} is {x!r}; allowed: a finite number")
        lines.append(f"{x!r}  # {name}")
    return "\n".join(lines) + "\n"


def header_text() -> str:
    """``plant_params_fields.h`` from the fields above (byte-stable)."""
    first, *rest = TAIL_FIELD_MEANINGS
    items = [("EHSS_PF_PARAMS = 0,", f"PARAMS, {len(PARAMS)} numbers"),
             ("EHSS_PF_STATE = EHSS_PF_PARAMS + EHSS_PLANT_NPARAMS,",
              f"initial state, {len(STATE)} numbers"),
             (f"EHSS_PF_{first[0]} = EHSS_PF_STATE + EHSS_PLANT_NSTATE,", first[1]),
             *((f"EHSS_PF_{name},", meaning) for name, meaning in rest)]
    width = max(len(item) for item, _ in items[3:])   # the first three are aligned alone
    lines = [
        "/* plant_params_fields.h - the fields of the native plant's parameter file, in order.",
        " *",
        " * Generated from hil/native/params_file.py (python -m ehss.hil.native.params_file); do",
        " * not edit. The file's format and its reader: plant_params.h.",
        " */",
        "#ifndef EHSS_PLANT_PARAMS_FIELDS_H",
        "#define EHSS_PLANT_PARAMS_FIELDS_H",
        "",
        '#include "plant_layout.h"',
        "",
        f'#define EHSS_PF_MAGIC "{MAGIC}"',
        f"#define EHSS_PF_VERSION {VERSION}",
        "",
        "/* The index of each field's number; the table's numbers follow EHSS_PF_COUNT of them. */",
        "enum {",
        *(f"    {item}  /* {meaning} */" for item, meaning in items[:3]),
        *(f"    {item:<{width}}  /* {meaning} */" for item, meaning in items[3:]),
        "    EHSS_PF_COUNT",
        "};",
        "",
        "#endif",
        "",
    ]
    return "\n".join(lines)


def header_path() -> Path:
    return package_dir("ehss.hil.native") / HEADER


def main(argv: list[str] | None = None) -> int:
    """Rewrite ``plant_params_fields.h`` in the package folder (``--check``: exit 1 if it is
    stale)."""
    return rewrite_header(header_path(), header_text(), argv)


if __name__ == "__main__":
    raise SystemExit(main())

"""The native plant's parameter file: what the executable needs to know about one run.

:func:`params_text` writes it in the format of ``hil/native/plant_params.h``: one number a line,
the count in the header (:data:`FILE_FIELDS` names them), then the table of the edges of law
table (``TABLE_N`` numbers, the last field says how many); the C refuses any other file with one
line and exit status 2.
"""

from __future__ import annotations

import math

from ehss.codegen.protocol import Codec
from ehss.config import Config
from ehss.config.errors import EhssError

from ..sim.plant import Plant
from ..sim.plant_layout import PARAMS, STATE
from ..sim.scenarios import Scenario
from .plant_pdos import pdo_layout

MAGIC, VERSION = "ehss-plant-params", 4
# the fields of the parameter file in order (hil/native/plant_params.h: EHSS_PF_*)
TAIL_FIELDS = ("P_LSB_PA", "P_MAX_COUNTS", "X_LSB_M", "X_MAX_COUNTS", "PERIOD_S", "SUBSTEPS",
               "STEP_H_S", "MODE", "PERIODS", "PEER_TIMEOUT_S", "START_DELAY_S", "END_GRACE_S",
               "COMMAND_TIMEOUT_PERIODS", "FAILSAFE_OPENING", "PS_START_BIT", "PS_BITS",
               "CO_SYNC_COB", "CO_SETPOINT_COB", "CO_COMMAND_COB", "CO_COMMAND_AT",
               "CO_SENSOR_COB_1", "CO_SENSOR_MAP_1", "CO_SENSOR_COB_2", "CO_SENSOR_MAP_2",
               "CO_SENSOR_COB_3", "CO_SENSOR_MAP_3", "TABLE_N")
FILE_FIELDS = (*(f"param {p}" for p in PARAMS), *(f"state {s}" for s in STATE), *TAIL_FIELDS)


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

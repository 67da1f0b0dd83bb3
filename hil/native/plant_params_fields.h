/* plant_params_fields.h - the fields of the native plant's parameter file, in order.
 *
 * Generated from hil/native/params_file.py (python -m ehss.hil.native.params_file); do
 * not edit. The file's format and its reader: plant_params.h.
 */
#ifndef EHSS_PLANT_PARAMS_FIELDS_H
#define EHSS_PLANT_PARAMS_FIELDS_H

#include "plant_layout.h"

#define EHSS_PF_MAGIC "ehss-plant-params"
#define EHSS_PF_VERSION 4

/* The index of each field's number; the table's numbers follow EHSS_PF_COUNT of them. */
enum {
    EHSS_PF_PARAMS = 0,  /* PARAMS, 61 numbers */
    EHSS_PF_STATE = EHSS_PF_PARAMS + EHSS_PLANT_NPARAMS,  /* initial state, 11 numbers */
    EHSS_PF_P_LSB_PA = EHSS_PF_STATE + EHSS_PLANT_NSTATE,  /* pressure sensor LSB, Pa */
    EHSS_PF_P_MAX_COUNTS,             /* pressure sensor full scale, counts */
    EHSS_PF_X_LSB_M,                  /* position sensor LSB, m */
    EHSS_PF_X_MAX_COUNTS,             /* position sensor full scale, counts */
    EHSS_PF_PERIOD_S,                 /* control period, s */
    EHSS_PF_SUBSTEPS,                 /* RK4 steps per period (Plant.substeps) */
    EHSS_PF_STEP_H_S,                 /* RK4 step, s: period / substeps as the host computed it */
    EHSS_PF_MODE,                     /* 0 lockstep, 1 real time */
    EHSS_PF_PERIODS,                  /* lockstep: periods to serve; real time: on the clock */
    EHSS_PF_PEER_TIMEOUT_S,           /* silence that means a lost peer, s (0: never, --no-bus) */
    EHSS_PF_START_DELAY_S,            /* real time: first period this long after "ready", s */
    EHSS_PF_END_GRACE_S,              /* real time: wait this long for the last command, s */
    EHSS_PF_COMMAND_TIMEOUT_PERIODS,  /* periods without a valid command before fail-safe */
    EHSS_PF_FAILSAFE_OPENING,         /* the valve's fail-safe opening, fraction of L, -1..1 */
    EHSS_PF_PS_START_BIT,             /* EHSS_Sensor's P_S field: first bit (out-of-range fault) */
    EHSS_PF_PS_BITS,                  /* and its width */
    EHSS_PF_CO_SYNC_COB,              /* COB-ID of SYNC, 0: not a CANopen run (plant_canopen.h; all 0 for ehss) */
    EHSS_PF_CO_SETPOINT_COB,          /* the master's set-point PDO: a period begins */
    EHSS_PF_CO_COMMAND_COB,           /* the device's PDO with the valve command (0x2110.1) */
    EHSS_PF_CO_COMMAND_AT,            /* byte offset of the valve command in it */
    EHSS_PF_CO_SENSOR_COB_1,          /* first sensor PDO the plant sends (0: none) */
    EHSS_PF_CO_SENSOR_MAP_1,          /* its objects: code j (PLANT_CO_*) at bits 3j..3j+2 */
    EHSS_PF_CO_SENSOR_COB_2,          /* second sensor PDO (0: none) */
    EHSS_PF_CO_SENSOR_MAP_2,          /* its objects */
    EHSS_PF_CO_SENSOR_COB_3,          /* third sensor PDO (0: none) */
    EHSS_PF_CO_SENSOR_MAP_3,          /* its objects */
    EHSS_PF_TABLE_N,                  /* numbers in the table, 0..EHSS_PLANT_TABLE_MAX */
    EHSS_PF_COUNT
};

#endif

/*
 * plant_params.h - the parameter file of the native plant node (hil/native/plant_main.c): its
 * layout, and the reader (plant_params.c) that holds the numbers for the other modules.
 *
 * Hand-written (not generated). The host (ehss.hil.native.build) writes the file; the plant
 * reads it before anything else and refuses it (exit 2, one line on stderr) unless it is
 * exactly this:
 *
 *     ehss-plant-params 4 <EHSS_PF_COUNT + TABLE_N>
 *     <number>   [# comment]        one line per field below, in this order
 *     ...
 *     <number>                      then TABLE_N numbers: the table (ehss_pf_table)
 *
 * Every number must parse whole (strtod), be finite and lie in the field's range; integer
 * fields must be whole numbers. The first EHSS_PLANT_NPARAMS numbers are the PARAMS vector of
 * hil/sim/plant.py (struct layout of plant_core.c), the next EHSS_PLANT_NSTATE the initial state
 * (STATE of hil/sim/plant.py). ehss.hil.native.build.FILE_FIELDS lists the same names; a test
 * holds the two lists equal. The table (the flow grids of the edges of law table, layout in
 * plant_core.h) follows; every edge's law, its grid and the oil's viscosity law are checked before
 * the plant runs.
 */
#ifndef EHSS_PLANT_PARAMS_H
#define EHSS_PLANT_PARAMS_H

#include "plant_core.h"

#define EHSS_PF_MAGIC "ehss-plant-params"
#define EHSS_PF_VERSION 4

enum {
    EHSS_PF_PARAMS = 0,                                    /* PARAMS, 61 numbers */
    EHSS_PF_STATE = EHSS_PF_PARAMS + EHSS_PLANT_NPARAMS,   /* initial state, 11 numbers */
    EHSS_PF_P_LSB_PA = EHSS_PF_STATE + EHSS_PLANT_NSTATE,  /* pressure sensor LSB, Pa */
    EHSS_PF_P_MAX_COUNTS,       /* pressure sensor full scale, counts */
    EHSS_PF_X_LSB_M,            /* position sensor LSB, m */
    EHSS_PF_X_MAX_COUNTS,       /* position sensor full scale, counts */
    EHSS_PF_PERIOD_S,           /* control period, s */
    EHSS_PF_SUBSTEPS,           /* RK4 steps per period (Plant.substeps) */
    EHSS_PF_STEP_H_S,           /* RK4 step, s: period / substeps as the host computed it */
    EHSS_PF_MODE,               /* 0 lockstep, 1 real time */
    EHSS_PF_PERIODS,            /* lockstep: periods to serve; real time: periods on the clock */
    EHSS_PF_PEER_TIMEOUT_S,     /* silence that means a lost peer, s (0: never, --no-bus) */
    EHSS_PF_START_DELAY_S,      /* real time: first period this long after "ready", s */
    EHSS_PF_END_GRACE_S,        /* real time: wait this long for the last command, s */
    EHSS_PF_COMMAND_TIMEOUT_PERIODS,  /* periods without a valid command before fail-safe */
    EHSS_PF_FAILSAFE_OPENING,   /* the valve's fail-safe opening, fraction of L, -1..1 */
    EHSS_PF_PS_START_BIT,       /* EHSS_Sensor's P_S field: first bit (out-of-range fault) */
    EHSS_PF_PS_BITS,            /* and its width */
    /* a CANopen run (plant_canopen.h; ehss.hil.native.plant_pdos), all 0 for the ehss
     * profile, whose plant ignores them; plant_canopen_check() checks their ranges */
    EHSS_PF_CO_SYNC_COB,        /* COB-ID of SYNC, 0: not a CANopen run */
    EHSS_PF_CO_SETPOINT_COB,    /* the master's set-point PDO: a period begins */
    EHSS_PF_CO_COMMAND_COB,     /* the device's PDO with the valve command (0x2110.1) */
    EHSS_PF_CO_COMMAND_AT,      /* byte offset of the valve command in it */
    EHSS_PF_CO_SENSOR_COB_1,    /* the sensor PDOs the plant sends (0: none), each with */
    EHSS_PF_CO_SENSOR_MAP_1,    /* its objects: code j (PLANT_CO_*) at bits 3j..3j+2 */
    EHSS_PF_CO_SENSOR_COB_2,
    EHSS_PF_CO_SENSOR_MAP_2,
    EHSS_PF_CO_SENSOR_COB_3,
    EHSS_PF_CO_SENSOR_MAP_3,
    EHSS_PF_TABLE_N,            /* numbers in the table after these fields, 0..EHSS_PLANT_TABLE_MAX */
    EHSS_PF_COUNT
};

#define EHSS_PLANT_PROG "ehss-plant"   /* the program's name, first word of its error lines */

/* The numbers of the parameter file, in the order above (filled by ehss_pf_load). */
extern double ehss_pf[EHSS_PF_COUNT];

/* The table (the inner loop's second array), ehss_pf[EHSS_PF_TABLE_N] numbers. */
extern double ehss_pf_table[EHSS_PLANT_TABLE_MAX];

/* Read the parameter file at path into ehss_pf and ehss_pf_table and check every field's
 * range: 0, or -1 with one line "ehss-plant: parameter file PATH line N: ..." on stderr. */
int ehss_pf_load(const char *path);

#endif /* EHSS_PLANT_PARAMS_H */

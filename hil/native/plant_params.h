/*
 * plant_params.h - the parameter file of the native plant node (hil/native/plant_main.c): its
 * layout, and the reader (plant_params.c) that holds the numbers for the other modules.
 *
 * Hand-written (not generated). The host (ehss.hil.native.params_file) writes the file; the plant
 * reads it before anything else and refuses it (exit 2, one line on stderr) unless it is
 * exactly this:
 *
 *     ehss-plant-params <EHSS_PF_VERSION> <EHSS_PF_COUNT + TABLE_N>
 *     <number>   [# comment]        one line per field EHSS_PF_*, in their order
 *     ...
 *     <number>                      then TABLE_N numbers: the table (ehss_pf_table)
 *
 * Every number must parse whole (strtod), be finite and lie in the field's range; integer
 * fields must be whole numbers. The first EHSS_PLANT_NPARAMS numbers are the PARAMS vector of
 * hil/sim/plant.py (struct layout of plant_core.c), the next EHSS_PLANT_NSTATE the initial state
 * (STATE of hil/sim/plant.py), then the other fields of plant_params_fields.h (generated from
 * the field list the host writes by, hil/native/params_file.py). The table (the flow grids of
 * the edges of law table, layout in plant_core.h) follows; every edge's law, its grid and the
 * oil's viscosity law are checked before the plant runs.
 */
#ifndef EHSS_PLANT_PARAMS_H
#define EHSS_PLANT_PARAMS_H

#include "plant_core.h"
#include "plant_params_fields.h"   /* EHSS_PF_MAGIC, EHSS_PF_VERSION, the fields EHSS_PF_* */

#define EHSS_PLANT_PROG "ehss-plant"   /* the program's name, first word of its error lines */

/* The numbers of the parameter file, indexed by EHSS_PF_* (filled by ehss_pf_load). */
extern double ehss_pf[EHSS_PF_COUNT];

/* The table (the inner loop's second array), ehss_pf[EHSS_PF_TABLE_N] numbers. */
extern double ehss_pf_table[EHSS_PLANT_TABLE_MAX];

/* Read the parameter file at path into ehss_pf and ehss_pf_table and check every field's
 * range (PS_START_BIT + PS_BITS inside a sensor frame of sensor_len bytes): 0, or -1 with one
 * line "ehss-plant: parameter file PATH line N: ..." on stderr. */
int ehss_pf_load(const char *path, unsigned sensor_len);

#endif /* EHSS_PLANT_PARAMS_H */

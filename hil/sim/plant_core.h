/* The plant's inner loop: RK4 integration of the bench model of hil/sim/plant.py.
 *
 * Hand-written (not generated). The equations, the state and parameter layouts (indexed by the
 * names of the generated plant_layout.h: ehss.hil.sim.plant_layout) and the table
 * layout (ehss.hil.sim.flow_table: per edge of law table, at its table_at, ns, nd, the spool axis,
 * the sqrt(dp) axis, the flows row by row of spool) are those of hil/sim/plant.py, whose numpy
 * model is the reference that the tests hold this code to. Double precision throughout; no
 * allocation, no globals.
 */
#ifndef EHSS_PLANT_H
#define EHSS_PLANT_H

#include "plant_layout.h"   /* the vectors' layout: EHSS_PLANT_NSTATE, EHSS_PLANT_NPARAMS, ... */

/* Most doubles a table may hold: four edges of 128 x 128 nodes (ehss.hil.sim.flow_table.AXIS_MAX). */
#define EHSS_PLANT_TABLE_MAX (4 * (2 + 2 * 128 + 128 * 128))

/* cffi-begin */
/* Advance the state by n RK4 steps of size h (s) with the valve command u_cmd (fraction of L,
 * clipped to [-1, 1]) held; end stops applied after every step. The viscosity is params' nu,
 * or (nu_walther) ehss_plant_viscosity at the state's oil temperature when the call begins.
 * params: PARAMS order; table: the grids of the edges of law table (unread otherwise). */
void ehss_plant_advance(const double *params, const double *table, double *state,
                        double u_cmd, double h, int n);

/* The state derivative at the viscosity params' nu (the numpy reference's `derivatives`). */
void ehss_plant_derivatives(const double *params, const double *table, const double *state,
                            double u_cmd, double *dstate);

/* What the bench's pressure sensors see (Pa) at the state: m[0] P_1, m[1] P_2 (chamber
 * pressures, ehss.hil.sim.plant.Plant.pressures), m[2] P_S, m[3] P_R. */
void ehss_plant_measure(const double *params, const double *state, double *m);

/* Kinematic viscosity (m^2/s) at temp_c (degC) of the Walther law of params (walther_A,
 * walther_B): ehss.codegen.oil.nu_at. */
double ehss_plant_viscosity(const double *params, double temp_c);

/* Signed flow (m^3/s) of the grid at table[at] at spool position s under the drop dp (Pa):
 * ehss.hil.sim.flow_table.EdgeGrid.flow. */
double ehss_plant_table_flow(const double *table, int at, double s, double dp);
/* cffi-end */

#endif

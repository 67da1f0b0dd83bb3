/* The plant's inner loop: RK4 integration of the bench model of hil/plant.py.
 *
 * Hand-written (not generated). The equations, the state layout (STATE) and the parameter
 * layout (PARAMS) are those of hil/plant.py, whose numpy model is the reference that the tests
 * hold this code to. Double precision throughout; no allocation, no globals.
 */
#ifndef EHSS_PLANT_H
#define EHSS_PLANT_H

/* cffi-begin */
/* Number of doubles in the state and parameter vectors. */
#define EHSS_PLANT_NSTATE 10
#define EHSS_PLANT_NPARAMS 31

/* Advance the state by n RK4 steps of size h (s) with the valve command u_cmd (fraction of L,
 * clipped to [-1, 1]) held; end stops applied after every step. params: PARAMS order. */
void ehss_plant_advance(const double *params, double *state, double u_cmd, double h, int n);

/* The state derivative (the numpy reference's `derivatives`), for tests. */
void ehss_plant_derivatives(const double *params, const double *state, double u_cmd,
                            double *dstate);
/* cffi-end */

#endif

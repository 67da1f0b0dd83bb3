/* The closed loop of a sine run in C; see loop_in_c.h and ehss.hil.sim.loop_stepped.simulate_sine. */
#include "loop_in_c.h"

#include <math.h>
#include <stddef.h>
#include <stdint.h>

#include "plant_core.h"
#include "ehss_ctrl.h"

/* pi as Python's math.pi (the nearest double) */
#define PI_DOUBLE 3.141592653589793

enum { T_S, REF_M, POS_M, ERR_M, U_DEMAND, U_CMD, P1_PA, P2_PA, PS_PA, PR_PA, DP_PA, V_M_S,
       OIL_TEMP_C };
/* the state's places (STATE of hil/sim/plant.py) that a recorded step reads */

/* counts = clamp(round(value / lsb), 0, max) with Python's round (half to even, the default
 * rounding mode of nearbyint): ehss.hil.sim.sensors.quantise, for a finite value. */
static double quantise(double value, double lsb, double max_counts)
{
    double r = nearbyint(value / lsb);
    if (r < 0.0) {
        return 0.0;
    }
    return r > max_counts ? max_counts : r;
}

/* The oil temperature in 0.1 degC, rounded half to even and saturated to int16_t, as
 * ehss.hil.sim.controllers.FixedController.set_oil_temp; temp_c is finite. */
static int16_t oil_temp_dc(double temp_c)
{
    double r = nearbyint(temp_c * 10.0);
    if (r < -32768.0) {
        return INT16_MIN;
    }
    return r > 32767.0 ? INT16_MAX : (int16_t)r;
}

/* Scenario.reference: the centre while settling (t <= 0), then the sine. */
static double reference(const ehss_sine_run_t *run, double t)
{
    if (t <= 0.0) {
        return run->center_m;
    }
    return run->center_m + run->amplitude_m * sin(2.0 * PI_DOUBLE * run->frequency_hz * t);
}

int ehss_sine_run(const ehss_sine_run_t *run, const double *params, const double *table,
                  double *state, double *cols, unsigned char *flags, unsigned char *faults,
                  double *t_fail)
{
    const size_t rows = (size_t)run->n_steps + 1u;
    ehss_loop_t loop;
    int k;
    ehss_loop_init(&loop);
    loop.compensator_on = run->compensator_on ? 1u : 0u;
    for (k = -run->n_settle; k <= run->n_steps; ++k) {
        double t = (double)k * run->period_s;
        double ref = reference(run, t);
        double m[4], pos = state[ST_Y], temp = state[ST_TEMP_C];
        double u_cmd;
        int16_t out;
        ehss_plant_measure(params, state, m);
        if (!(isfinite(m[0]) && isfinite(m[1]) && isfinite(pos) && isfinite(state[ST_V])
              && isfinite(temp))) {
            *t_fail = t;
            return 1;
        }
        if (run->follow_oil_temp) {
            ehss_loop_set_oil_temp(&loop, oil_temp_dc(temp));
        }
        /* the counts lie in 0..max, which the config keeps within each argument's type */
        out = ehss_loop_step(
            &loop, (int32_t)quantise(ref, run->pos_lsb_m, run->pos_max_counts),
            (int32_t)quantise(pos, run->pos_lsb_m, run->pos_max_counts),
            (uint16_t)quantise(m[0], run->p_lsb_pa, run->p_max_counts),
            (uint16_t)quantise(m[2], run->p_lsb_pa, run->p_max_counts),
            (uint16_t)quantise(m[3], run->p_lsb_pa, run->p_max_counts));
        u_cmd = (double)out / (double)EHSS_Q15_ONE;
        if (k >= 0) {
            size_t i = (size_t)k;
            cols[(size_t)T_S * rows + i] = t;
            cols[(size_t)REF_M * rows + i] = ref;
            cols[(size_t)POS_M * rows + i] = pos;
            cols[(size_t)ERR_M * rows + i] = ref - pos;
            cols[(size_t)U_DEMAND * rows + i] = (double)loop.u_demand_q15 / (double)EHSS_Q15_ONE;
            cols[(size_t)U_CMD * rows + i] = u_cmd;
            cols[(size_t)P1_PA * rows + i] = m[0];
            cols[(size_t)P2_PA * rows + i] = m[1];
            cols[(size_t)PS_PA * rows + i] = m[2];
            cols[(size_t)PR_PA * rows + i] = m[3];
            cols[(size_t)DP_PA * rows + i] = u_cmd >= 0.0 ? m[2] - m[0] : m[0] - m[3];
            cols[(size_t)V_M_S * rows + i] = state[ST_V];
            cols[(size_t)OIL_TEMP_C * rows + i] = temp;
            flags[i] = loop.flags;
            faults[i] = loop.fault;
        }
        if (k < run->n_steps) {
            ehss_plant_advance(params, table, state, u_cmd, run->step_s, run->substeps);
        }
    }
    return 0;
}

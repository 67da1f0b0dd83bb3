/* The closed loop of a sine run in one C call: the generated fixed-point controller
 * (ehss_ctrl.h) and the plant's inner loop (plant_core.h) in lockstep at the control period.
 *
 * Hand-written (not generated). The same sequence, step for step, as
 * ehss.hil.sim.loop_stepped.simulate_sine with the "fixed" controller, whose Python loop is the
 * reference that tests/test_closed_loop_c.py holds this code to, bit for bit: each period the
 * plant's sensors are read and quantised (ehss.hil.sim.sensors.quantise: round half to even, the
 * default rounding mode of nearbyint), the oil temperature goes to ehss_loop_set_oil_temp when
 * the config schedules the compensator, ehss_loop_step computes the command, and
 * ehss_plant_advance integrates the period with it held. No allocation, no globals.
 */
#ifndef EHSS_CLOSED_LOOP_H
#define EHSS_CLOSED_LOOP_H

/* cffi-begin */
/* The columns of a recorded step, in the order of ehss.hil.sim.records.SINE_COLUMNS. */
#define EHSS_SINE_NCOLS 13

/* One sine run, as numbers (ehss.hil.sim.loop_in_c.simulate_sine_c fills it). */
typedef struct {
    double period_s;        /* control period T (s) */
    double step_s;          /* the plant's RK4 step: T / substeps (s) */
    int substeps;           /* RK4 steps per period, >= 1 */
    int n_settle;           /* periods before t = 0, reference at the centre, not recorded */
    int n_steps;            /* recorded periods: rows k = 0..n_steps at t = k T */
    double center_m, amplitude_m, frequency_hz;  /* the reference (Scenario.reference) */
    double pos_lsb_m, pos_max_counts;            /* the position sensor */
    double p_lsb_pa, p_max_counts;               /* the pressure sensors */
    int compensator_on;     /* 1: compensator after the P loop */
    int follow_oil_temp;    /* 1: ehss_loop_set_oil_temp every period (oil_temp_schedule) */
} ehss_sine_run_t;

/* Run it from the plant's state (advanced in place). cols: EHSS_SINE_NCOLS columns of
 * n_steps + 1 doubles, one after the other; flags, faults: n_steps + 1 each, the loop's
 * EHSS_FLAG_* and EHSS_FAULT_* of each recorded step. Returns 0, or 1 when the plant's state
 * read at a period was not finite; *t_fail is then that period's time (s), and the rows from
 * there on are not written. */
int ehss_sine_run(const ehss_sine_run_t *run, const double *params, const double *table,
                  double *state, double *cols, unsigned char *flags, unsigned char *faults,
                  double *t_fail);
/* cffi-end */

#endif

/* The closed loop of a sine run in one C call: the generated fixed-point controller
 * (ehss_ctrl.h) and the plant's inner loop (plant_core.h) in lockstep at the control period.
 *
 * Hand-written (not generated). The same sequence, step for step, as
 * ehss.hil.sim.loop_stepped.simulate_loop with the "fixed" controller on a sine scenario, whose
 * Python loop is the reference that tests/test_closed_loop_c.py holds this code to, bit for bit:
 * each period the plant's sensors are read and quantised (ehss.hil.sim.sensors.quantise: round
 * half to even, the default rounding mode of nearbyint), the oil temperature goes to
 * ehss_loop_set_oil_temp when the config schedules the compensator, ehss_loop_step computes the
 * command inside the control task's fault latch (ehss.hil.sim.control_task: a P_S below
 * supply_min_counts, or a fault of the loop, latches; from then on the command is 0), and
 * ehss_plant_advance integrates the period with it held. No allocation, no globals.
 */
#ifndef EHSS_CLOSED_LOOP_H
#define EHSS_CLOSED_LOOP_H

/* cffi-begin */
/* The measured columns of a recorded step, in the order of
 * ehss.hil.sim.records.MEASURED_COLUMNS (the flags and the fault go into arrays of their own). */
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
    double supply_min_counts;  /* a measured P_S below it latches the supply-loss fault */
    int fault_supply_loss;  /* that fault's code */
    int fault_period;       /* out: the period (from the first of settling) a fault latched
                             * in, -1: none */
} ehss_sine_run_t;

/* Run it from the plant's state (advanced in place). cols: EHSS_SINE_NCOLS columns of
 * n_steps + 1 doubles, one after the other; flags, faults: n_steps + 1 each, the loop's
 * EHSS_FLAG_* (with EHSS_FLAG_FAULT while a fault is latched) and the latched fault code of
 * each recorded step. Returns 0, or 1 when the plant's state
 * read at a period was not finite; *t_fail is then that period's time (s), and the rows from
 * there on are not written. */
int ehss_sine_run(ehss_sine_run_t *run, const double *params, const double *table,
                  double *state, double *cols, unsigned char *flags, unsigned char *faults,
                  double *t_fail);
/* cffi-end */

#endif

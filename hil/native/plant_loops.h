/*
 * plant_loops.h - the native plant's loops.
 *
 * Lockstep (mode 0): for each period wait for an EHSS_Setpoint, send EHSS_Sensor and
 * EHSS_Position, wait for the EHSS_Command answering them (its SensorAlive), advance one
 * period with it held: the same sequence as ehss.hil.rig.plant_on_bus.PlantNode.run_lockstep.
 *
 * Real time (mode 1): a periodic loop on clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME); a
 * receive thread time-stamps every frame into a lock-free ring (plant_rx.c). Each period:
 * drain the ring (the latest valid command becomes u; each command is matched to the sensor
 * pair it answers for the latency), count a deadline miss if the previous pair is unanswered,
 * advance the plant by the time since the last served period with u held, send the pair. A
 * late period is counted and skipped, as ros2_control_node does (next += period; if next <
 * now: n = ceil((now - next) / period) overruns, next += n periods); it is never caught up in
 * a burst. The plant still integrates the skipped time (the bench does not stop); skipped
 * periods count as deadline misses. Inside the loop nothing allocates, prints or takes a lock.
 *
 * The loops return the program's exit status: 0 done, 3 peer lost, 4 transport error, 5
 * stopped by a signal; the reason is in plant_error.
 */
#ifndef EHSS_PLANT_LOOPS_H
#define EHSS_PLANT_LOOPS_H

/* Why a loop ended early (one line, empty if it did not). */
extern char plant_error[200];

/* The lockstep loop over ehss_pf[EHSS_PF_PERIODS] periods. */
int plant_run_lockstep(void);

/* The real-time loop; the receive thread must be running unless there is no bus. */
int plant_run_realtime(void);

/* The period's work (advance, measure, pack, send) PERIODS times back to back, no waiting:
 * its duration into the compute histogram. */
void plant_run_compute_bench(void);

#endif /* EHSS_PLANT_LOOPS_H */

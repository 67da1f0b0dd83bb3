/*
 * ehss_task.h - the portable control task: CAN frames in, ehss_loop_step, CAN frames out.
 *
 * Per control period the plant side sends EHSS_Sensor (P_1, P_2, P_S) then EHSS_Position
 * (position, P_R, oil temperature) with the same alive counter; a complete, verified pair runs
 * one ehss_loop_step() with the latest verified EHSS_Setpoint and sends EHSS_Command (and every
 * EHSS_CAN_STATUS_EVERY steps EHSS_Status). The oil temperature of the pair a step runs on is
 * kept in oil_temp_dc (0.1 degC), so it is always the last verified one. Frames are checked by
 * the generated unpack (length, E2E CRC, counter value, raw ranges) and by the alive-counter
 * sequence (a repeat, or a step above EHSS_CAN_MAX_DELTA_COUNTER, is rejected:
 * ehss_e2e_sequence); a failed frame is counted in rx_rejected and otherwise ignored.
 *
 * Faults latch (the command is 0 with its Fault bit set; codes, DBC names and reactions in
 * firmware/README.md, "Faults"): a loop fault (EHSS_FAULT_* of ehss_ctrl.h); no sensor pair for
 * EHSS_CAN_TIMEOUT_PERIODS control periods once a setpoint or a pair came (so also none after
 * the first setpoint); no setpoint for EHSS_CAN_TIMEOUT_PERIODS control steps; a measured P_S
 * below EHSS_CAN_SUPPLY_MIN_COUNTS while enabled. A setpoint with Enable = 0 clears the latch
 * (and re-initialises the loop) only while sensor pairs flow (the last one at most
 * EHSS_CAN_TIMEOUT_PERIODS periods ago); Enable = 1 then runs the loop again.
 *
 * Lockstep (set t->lockstep = 1 after init; test benches only): the host numbers its setpoints
 * with the same alive counter as the plant's sensor pairs, and a pair runs its step only with
 * the setpoint of the same counter, whichever of them arrives first, and each setpoint runs
 * one step. So a lockstep run gives
 * the same commands however the frames of different senders interleave on the bus. The host
 * is the clock: ehss_task_tick() does nothing, and each accepted setpoint is one control period
 * of the sensor watchdog (a plant that stops while the host goes on is a sensor timeout); a
 * pair that arrives while an earlier one still waits for its setpoint is one period of the
 * setpoint watchdog, and once that latches (the host is gone) pairs are answered at once.
 * With every peer alive neither watchdog can fire, so the commands are those of a run without
 * them.
 *
 * Not reentrant: one ehss_task_t per control task, all calls from that task.
 */
#ifndef EHSS_TASK_H
#define EHSS_TASK_H

#include <stdint.h>

#include "ehss_port.h"
#include "ehss_ctrl.h"
#include "ehss_can.h"

#define EHSS_TASK_API_VERSION 1

/* cffi-begin */
/* Task fault codes beyond the loop's EHSS_FAULT_* (0..3). */
#define EHSS_TASK_FAULT_SENSOR_TIMEOUT 4
#define EHSS_TASK_FAULT_SETPOINT_TIMEOUT 5
#define EHSS_TASK_FAULT_SUPPLY_LOSS 6

typedef struct {
    ehss_loop_t loop;               /* the generated position loop */
    ehss_e2e_rx_t rx_sensor;        /* E2E receive state per message */
    ehss_e2e_rx_t rx_position;
    ehss_e2e_rx_t rx_setpoint;
    ehss_can_sensor_t sensor;       /* latest verified EHSS_Sensor */
    ehss_can_setpoint_t setpoint;   /* latest verified EHSS_Setpoint */
    uint8_t sensor_alive;           /* its alive counter */
    uint8_t have_sensor;            /* an EHSS_Sensor waits for its EHSS_Position */
    uint8_t have_setpoint;          /* a setpoint was received since init */
    uint8_t fault;                  /* latched fault code, 0: none */
    uint8_t tx_command_alive;       /* next alive counter to send */
    uint8_t tx_status_alive;
    uint16_t sensor_age;            /* control periods since the last sensor pair */
    uint16_t setpoint_age;          /* control steps since the last setpoint */
    uint32_t steps;                 /* control steps run (ehss_loop_step calls) */
    uint32_t rx_ok;                 /* frames of ours accepted */
    uint32_t rx_rejected;           /* frames of ours rejected (length, CRC, counter, range) */
    uint32_t rx_lost;               /* alive-counter gaps seen (frames missing) */
    uint32_t rx_unpaired;           /* EHSS_Position without a matching EHSS_Sensor */
    uint32_t rx_ignored;            /* frames with other identifiers */
    uint32_t tx_ok;                 /* frames queued */
    uint32_t tx_failed;             /* ehss_port_can_send() refused */
    uint32_t rx_errors;             /* ehss_port_can_recv() errors */
    uint32_t exec_us_max;           /* longest step, receive to command queued (ehss_port_micros) */
    uint8_t lockstep;               /* 1: a sensor pair waits for the setpoint with its counter */
    uint8_t setpoint_alive;         /* alive counter of the latest setpoint */
    uint8_t have_pending;           /* lockstep: a verified pair waits for its setpoint */
    ehss_can_last_input_t pending;  /* that pair's EHSS_Position (its EHSS_Sensor is in sensor;
                                     * CAN FD: the one EHSS_Sensor, also in sensor) */
    uint8_t pending_alive;
    uint8_t setpoint_unused;        /* lockstep: the latest setpoint has not run its step yet (so
                                     * a pair 15 periods later cannot take it: the counter wraps) */
    int16_t oil_temp_dc;            /* oil temperature of the latest pair a step ran on, 0.1 degC
                                     * (EHSS_Position.OilTemp; 0 before the first) */
} ehss_task_t;

/* Start state; compensator_on is the mode before the first setpoint arrives. */
void ehss_task_init(ehss_task_t *t, uint8_t compensator_on);

/* Take every waiting frame (at most 64 per call) and act on it. Returns the number of control
 * steps run (commands sent). Never blocks. */
int ehss_task_poll(ehss_task_t *t);

/* Call once per control period from a timer (not in lockstep, where it does nothing): ages the
 * sensor data and latches EHSS_TASK_FAULT_SENSOR_TIMEOUT (sending one faulted command and
 * status) when no sensor pair came for EHSS_CAN_TIMEOUT_PERIODS periods. It starts counting at
 * the first setpoint or sensor pair. */
void ehss_task_tick(ehss_task_t *t);

/* The fault code in force: the latched one, else 0. */
uint8_t ehss_task_fault(const ehss_task_t *t);
/* cffi-end */

#endif /* EHSS_TASK_H */

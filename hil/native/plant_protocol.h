/*
 * plant_protocol.h - the plant's side of the CAN protocol and its model: the state, the
 * counters, measuring and sending the sensor pair (EHSS_Sensor, EHSS_Position), checking an
 * EHSS_Command (E2E and sequence), advancing the plant with the command held. The same
 * sequence of operations as ehss.hil.rig.plant_on_bus.PlantNode, so that lockstep is bit-identical.
 */
#ifndef EHSS_PLANT_PROTOCOL_H
#define EHSS_PLANT_PROTOCOL_H

#include <stdint.h>

#include "plant_core.h"
#include "plant_rx.h"

/* Why a frame was refused: the keys of the result's rejected_by_reason, in this order
 * (ehss.hil.native.plant_faults.REJECT_REASONS); every E2E result but length, CRC, counter value and
 * range is the sequence check's. */
enum { RJ_LENGTH, RJ_CRC, RJ_COUNTER, RJ_SEQUENCE, RJ_RANGE, RJ_UNKNOWN_ID, RJ_COUNT };
extern const char *const plant_reject_names[RJ_COUNT];

/* What the result file reports. */
typedef struct {
    uint32_t steps;            /* periods served */
    uint32_t frames_sent, tx_failed;
    uint32_t cmd_accepted, cmd_rejected, cmd_lost, cmd_mismatched, cmd_unmatched;
    uint32_t reject_codes[8];  /* commands, by E2E status code (0: any other) */
    uint32_t rejected[RJ_COUNT];   /* every frame decoded (commands, setpoints), by reason */
    uint32_t setpoints_accepted, pending_dropped;
    uint32_t deadline_misses, overruns;
    /* the valve's command timeout */
    uint32_t periods_without_command, command_timeouts, failsafe_periods, silence_periods;
    int64_t failsafe_since;    /* first period at the fail-safe opening, -1 never */
} plant_counts_t;

extern plant_counts_t plant_count;

/* The plant's state (STATE of hil/sim/plant.py); main copies the initial state in. */
extern double plant_state[EHSS_PLANT_NSTATE];

/* The alive counter of the next sensor pair. */
extern uint8_t plant_alive;

/* Measure (Plant.measure + sensors.sense), pack and send EHSS_Sensor then EHSS_Position with
 * alive counter plant_alive and the faults injected at periods lo..k (plant_faults.h: k, and
 * in real time the periods skipped before it); each frame counted as sent or failed. Returns
 * whether the controller will answer the pair: the plant checks it as the controller does
 * (the generated unpack and sequence check on receive states of its own; the same counter on
 * both frames: ehss.hil.native.plant_faults.PairCheck). */
int plant_send_pair(uint32_t lo, uint32_t k);

/* E2E-check a command frame with the generated unpack and the sequence check: 1 with its
 * SensorAlive and u (fraction of L), or 0 (rejected and counted, as E2EReceiver does). */
int plant_take_command(const frame_t *f, uint8_t *answers, double *u);

/* An EHSS_Setpoint (lockstep): length, CRC, counter, ranges (its sequence is the pairing by
 * counter, plant_loops.c): 1 with its alive counter, or 0 (rejected, counted). */
int plant_take_setpoint(const frame_t *f, uint8_t *alive);

/* Count a frame with an identifier that is none of the message set's. */
void plant_take_other(const frame_t *f);

/* Count a stale setpoint (this period's again, or an older one): reason "sequence". */
void plant_reject_stale(void);

/* The valve command held over the next period given the command of period k (has_u 0: no
 * valid one): after the parameter file's COMMAND_TIMEOUT_PERIODS periods without one, the
 * fail-safe opening (PlantNode._valve). */
double plant_valve(int has_u, double u, uint32_t k);

/* The peer is lost in period k: the valve goes to its fail-safe opening if it is not there. */
void plant_failsafe_now(uint32_t k);

/* Advance `periods` control periods with u held, one Plant.step(u, T) each. */
void plant_advance(double u, uint32_t periods);

/* At the start of period k (after lo..k-1 were skipped): the injected faults that begin
 * there, counter jumps (plant_alive) and the supply loss (P_S falls to P_R from now on). */
void plant_begin_period(uint32_t lo, uint32_t k);

/* Step plant_alive to the next pair's counter (wrapping after EHSS_CAN_ALIVE_MAX). */
void plant_next_alive(void);

#endif /* EHSS_PLANT_PROTOCOL_H */

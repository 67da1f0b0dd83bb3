/*
 * ehss_cia408.h - the CiA 408 application of the CANopen device: the device state machine
 * (0x6040 control word, 0x6041 status word) around the generated position loop, run once per
 * SYNC in operational, with device mode 0x6042 = 1 (set-point via the bus) and control mode
 * 0x6043 = 8 (axis position control).
 *
 * States (status word bits R M H D, bit 3..0): INIT 1000, DISABLED 1001, HOLD 1011, ACTIVE
 * 1111, FAULT_REACTION 0111, FAULT_DISABLED 0001. The control word's D, H and M bits (bits
 * 0..2) ask for DISABLED (D), HOLD (D H) or ACTIVE (D H M), anything else INIT; above DISABLED
 * only in NMT operational. ACTIVE runs the loop on the set-point 0x6600; HOLD on the position
 * where HOLD began (0x6601 on entry from below, the last demand from ACTIVE); the others send
 * the valve command 0. A fault (the loop's, a sensor or set-point RPDO missing for
 * EHSS_OD_TIMEOUT_PERIODS SYNCs, the supply below EHSS_OD_SUPPLY_MIN_COUNTS, SYNC or the
 * master's heartbeat lost) sends its EMCY and reacts at once: FAULT_REACTION, then
 * FAULT_DISABLED (valve command 0, the fail-safe). A rising R bit (bit 3) leaves
 * FAULT_DISABLED for INIT once the sensor RPDOs flow again; the device then stays at most
 * DISABLED until a control word with H = 0 came, so a master must raise H and M again.
 */
#ifndef EHSS_CIA408_H
#define EHSS_CIA408_H

#include <stdint.h>

#include "ehss_ctrl.h"
#include "co_od.h"

/* cffi-begin */
/* Device states (the low 4 bits of the status word are the state's R M H D). */
#define EHSS_CIA408_INIT 0x8u
#define EHSS_CIA408_DISABLED 0x9u
#define EHSS_CIA408_HOLD 0xBu
#define EHSS_CIA408_ACTIVE 0xFu
#define EHSS_CIA408_FAULT_REACTION 0x7u
#define EHSS_CIA408_FAULT_DISABLED 0x1u

/* Control word bits. */
#define EHSS_CIA408_CW_D 0x1u
#define EHSS_CIA408_CW_H 0x2u
#define EHSS_CIA408_CW_M 0x4u
#define EHSS_CIA408_CW_R 0x8u

typedef struct {
    ehss_loop_t loop;           /* the generated position loop */
    uint8_t state;              /* EHSS_CIA408_* */
    uint8_t fault;              /* latched ehss fault code (0x2111), 0: none */
    uint8_t reset_bit;          /* the R bit of the last control word */
    uint8_t capped;             /* after a fault reset: at most DISABLED until H = 0 */
    uint8_t fresh;              /* inputs written since the last SYNC (bits, see .c) */
    uint16_t sensor_age;        /* SYNCs in HOLD/ACTIVE without a new sensor set */
    uint16_t setpoint_age;      /* SYNCs in ACTIVE without a new set-point */
    int32_t hold_counts;        /* HOLD's position, position sensor counts */
    uint32_t steps;             /* loop steps run */
} ehss_cia408_t;
/* cffi-end */

struct co_node;

/* Start state (NMT reset node): the loop initialised, INIT. */
void ehss_cia408_init(struct co_node *n);

/* An input entry was written (by an RPDO or an SDO): note it for the step. */
void ehss_cia408_written(struct co_node *n, const ehss_od_entry_t *e);

/* Act on the control word (after it or the NMT state changed). */
void ehss_cia408_control(struct co_node *n);

/* The NMT state changed. */
void ehss_cia408_nmt_changed(struct co_node *n);

/* One SYNC in operational: the watchdogs, the loop step and its outputs. */
void ehss_cia408_step(struct co_node *n);

/* Latch fault `code` (EHSS_OD_FAULT_*): its EMCY, the fault reaction. A second fault while
 * one is latched only adds its EMCY. */
void ehss_cia408_fault(struct co_node *n, uint8_t code);

#endif /* EHSS_CIA408_H */

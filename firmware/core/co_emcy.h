/*
 * co_emcy.h - EMCY producer (CiA 301 7.2.7) with the error register 0x1001, the
 * pre-defined error field 0x1003 (the newest error at sub-index 1) and the inhibit time
 * 0x1015 (100 us units; 0: none). An EMCY frame is 8 bytes: error code (2, little-endian),
 * error register, the ehss fault code (0x2111), 4 bytes 0.
 *
 * Inhibit time: an EMCY is sent at once unless another went out less than 0x1015 ago; then it
 * is held, in the order reported, and the held ones go out one per inhibit time from
 * co_emcy_process (so at the first co_node_process call once the time has passed). At most
 * CO_EMCY_HELD are held: an EMCY equal to the newest held one (code, register, fault) is not
 * held twice, and one reported while CO_EMCY_HELD wait is not sent (0x1001 and 0x1003 still
 * record it). None is sent or held in stopped, nor while 0x1014 bit 31 marks the EMCY not
 * valid: the held ones are dropped then.
 */
#ifndef CO_EMCY_H
#define CO_EMCY_H

#include <stdint.h>

#define CO_EMCY_HELD 8u     /* EMCYs held during an inhibit time, at most */

/* One EMCY as reported: its error code, 0x1001 at the time and the ehss fault code. */
typedef struct {
    uint16_t code;
    uint8_t reg;
    uint8_t fault;
} co_emcy_msg_t;

typedef struct {
    co_emcy_msg_t held[CO_EMCY_HELD];   /* a ring: the oldest at held[first] */
    uint8_t first;
    uint8_t count;                      /* EMCYs held */
    uint8_t inhibiting;                 /* 1 while the inhibit time since last_us runs */
    uint32_t last_us;                   /* when the last EMCY went out */
} co_emcy_t;

struct co_node;

/* Record an error: 0x1001 |= 1 | reg_bits, the code into 0x1003, and send (or hold) the
 * EMCY. */
void co_emcy_report(struct co_node *n, uint16_t code, uint8_t reg_bits, uint8_t fault);

/* The error is gone: 0x1001 = 0 and the EMCY "error reset" (code 0x0000), sent or held
 * like any EMCY. */
void co_emcy_clear(struct co_node *n);

/* Empty 0x1003 (a 0 written to its sub-index 0). */
void co_emcy_clear_history(struct co_node *n);

/* Send the held EMCYs whose inhibit time has passed (at n->now_us). */
void co_emcy_process(struct co_node *n);

/* Nothing held, no inhibit time running (a reset of the communication). */
void co_emcy_restart(struct co_node *n);

#endif /* CO_EMCY_H */

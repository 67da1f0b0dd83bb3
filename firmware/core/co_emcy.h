/*
 * co_emcy.h - EMCY producer (CiA 301 7.2.7) with the error register 0x1001 and the
 * pre-defined error field 0x1003 (the newest error at sub-index 1). An EMCY frame is 8 bytes:
 * error code (2, little-endian), error register, the ehss fault code (0x2111), 4 bytes 0.
 */
#ifndef CO_EMCY_H
#define CO_EMCY_H

#include <stdint.h>

struct co_node;

/* Record an error: 0x1001 |= 1 | reg_bits, the code into 0x1003, and send the EMCY (not in
 * stopped, nor while 0x1014 bit 31 marks it not valid). */
void co_emcy_report(struct co_node *n, uint16_t code, uint8_t reg_bits, uint8_t fault);

/* The error is gone: 0x1001 = 0 and the EMCY "error reset" (code 0x0000). */
void co_emcy_clear(struct co_node *n);

/* Empty 0x1003 (a 0 written to its sub-index 0). */
void co_emcy_clear_history(struct co_node *n);

#endif /* CO_EMCY_H */

/*
 * ehss_port_shim.h - an in-memory port for hosting ehss_task.c in another program (the
 * Python node loads it through cffi): received frames are pushed in, sent frames popped out,
 * the microsecond clock is set by the host. Queues hold EHSS_SHIM_QUEUE frames each.
 */
#ifndef EHSS_PORT_SHIM_H
#define EHSS_PORT_SHIM_H

#include <stdint.h>

#include "ehss_port.h"

/* A build may make the queues shorter (the CANopen device's Cortex-M test image: 16, so two
 * queues of 72-byte frames fit a 16 KiB part beside the device). */
#ifndef EHSS_SHIM_QUEUE
#define EHSS_SHIM_QUEUE 64
#endif

/* cffi-begin */
/* Queue a received frame for ehss_port_can_recv(). 0 when queued, -1 when the queue is full
 * or len > 64 (lengths 0..64 are passed through; the task rejects the wrong ones). */
int ehss_shim_push_rx(uint32_t id, uint8_t len, const uint8_t *data);

/* Take the oldest frame the task sent: 1 with id, len and data[0..len) filled (data holds
 * 64 bytes), 0 when none. */
int ehss_shim_pop_tx(uint32_t *id, uint8_t *len, uint8_t *data);

/* The value ehss_port_micros() returns from now on. */
void ehss_shim_set_micros(uint32_t us);

/* The last ehss_port_fault() state. */
uint8_t ehss_shim_fault_output(void);

/* Empty both queues. */
void ehss_shim_reset(void);
/* cffi-end */

#endif /* EHSS_PORT_SHIM_H */

/*
 * plant_rx.h - the native plant's bus and what it receives: the transport it opened (the
 * shared ehss_linux_can.[ch]), a frame with the time it was read, a blocking receive for the
 * lockstep loop, and for real time the receive thread with its lock-free ring (one producer,
 * one consumer) that the loop drains every period.
 */
#ifndef EHSS_PLANT_RX_H
#define EHSS_PLANT_RX_H

#include <stdint.h>

#include "ehss_linux_can.h"

#define PLANT_RING 1024u   /* received frames in flight between the threads (power of 2) */

typedef struct {
    uint32_t id;
    uint8_t len;
    uint8_t data[EHSS_LINUX_CAN_DATA_MAX];
    int64_t t_ns;     /* when it was read */
} frame_t;

/* The plant's bus (EHSS_LINUX_CAN_NONE until main opens one: --no-bus). */
extern ehss_linux_can_t plant_bus;

/* Commands the ring had no room for, counted by the receive thread. */
extern uint32_t ring_dropped;

/* Wait up to timeout_ms (-1: forever) for one frame: 1 with *f filled and time-stamped, 0
 * timeout or interrupted, -1 end of input or error. One thread at a time calls it. */
int plant_recv(frame_t *f, int timeout_ms);

/* The receive thread (pthread start routine): every EHSS_Command into the ring until stopped
 * or the input ends. */
void *plant_rx_thread(void *arg);

/* 1 once the receive thread has seen the end of input or an error. */
int plant_rx_ended(void);

/* Hand every frame queued so far to take, oldest first, then free their slots. */
void plant_ring_drain(void (*take)(const frame_t *f));

#endif /* EHSS_PLANT_RX_H */
